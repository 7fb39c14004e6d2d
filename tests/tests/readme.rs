//! The README's `basestation run` example runs to an answer: the mission "Go to ground 3."
//! for one Jackal on the triage prior, with `agent --profile profiles/agents/jackal_1.json
//! --sim triage_park --map maps/triage_prior.json` started beside it. The Jackal starts
//! 16.1 m off the prior graph (its profile's `sim_start`): it drives to `ground_1` by itself,
//! its regions join the prior, and the subtask (which may arrive during that drive and then
//! waits for it) succeeds.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use integration_tests::{binaries, free_port, last_json, repo};

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("readme_test_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An agent process, killed when dropped.
struct AgentProcess(Child);

impl Drop for AgentProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

const SPEED: f64 = 10.0;

fn start_jackal(agent: &Path, dir: &Path, port: u16, prior: &Path) -> AgentProcess {
    let log = std::fs::File::create(dir.join("jackal_1.log")).unwrap();
    let child = Command::new(agent)
        .arg("--profile")
        .arg(repo().join("profiles/agents/jackal_1.json"))
        .args(["--sim", "triage_park", "--map"])
        .arg(prior)
        .arg("--connect")
        .arg(format!("tcp/127.0.0.1:{port}"))
        .arg("--state")
        .arg(dir.join("jackal_state"))
        .args(["--speed", &SPEED.to_string()])
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    AgentProcess(child)
}

/// Runs `basestation run` for "Go to ground 3." with one Jackal; returns the JSON report
/// and the agent's log.
fn run_mission(tag: &str, prior: &Path) -> (serde_json::Value, String) {
    let (basestation, agent) = binaries();
    let dir = temp_dir(tag);
    let port = free_port();
    let _jackal = start_jackal(&agent, &dir, port, prior);
    let output = Command::new(&basestation)
        .args([
            "run",
            "--mission",
            "Go to ground 3.",
            "--team",
            "One Clearpath Jackal.",
            "--prior",
        ])
        .arg(prior)
        .arg("--listen")
        .arg(format!("tcp/127.0.0.1:{port}"))
        .args([
            "--time-scale",
            &SPEED.to_string(),
            "--max-wall",
            "240",
            "--json",
        ])
        .arg("--out")
        .arg(dir.join("out"))
        .current_dir(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let log = std::fs::read_to_string(dir.join("jackal_1.log")).unwrap_or_default();
    eprintln!("{stdout}\n{stderr}\n--- jackal_1 ---\n{log}");
    assert!(
        output.status.success(),
        "basestation run failed: {}",
        output.status
    );
    (last_json(&stdout), log)
}

#[test]
fn the_readme_run_example_reaches_an_answer_from_off_the_prior_graph() {
    let prior = repo().join("maps/triage_prior.json");
    let (report, log) = run_mission("run", &prior);
    assert_eq!(report["completed"], true, "{report}");
    assert!(!report["answer"].as_str().unwrap().trim().is_empty());
    let subtasks = report["subtasks"].as_array().unwrap();
    assert!(
        subtasks.iter().any(|s| s["robot"] == "jackal_1"
            && s["state"] == "succeeded"
            && s["call"].as_str().unwrap().contains("'ground_3'")),
        "no subtask on ground_3 succeeded: {report}"
    );
    assert_eq!(report["robots"]["jackal_1"]["region"], "ground_3");
    assert!(
        log.contains("driving to its nearest region ground_1"),
        "{log}"
    );
}
