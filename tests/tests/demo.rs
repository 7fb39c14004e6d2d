//! The demo end to end, as CI runs it from a fresh clone: the real `basestation demo
//! --short` starts four `agent` processes in the simulated triage park, talks zenoh on
//! loopback and ends with the mission answer, a map PNG and an MCAP of the run. The paper's
//! mission end to end: the UAV's road-graph mapper finds the chemical barrel and the people
//! around (45, 100), the Spot inspects them in round 2 (around the fallen tree that blocks
//! the north road), the Husky maps terrain 1, the Jackal relays from ground_3, and the
//! answer reports the barrel.
//!
//! And the basestation kill/restart: `basestation run` with four
//! agents, the basestation killed with SIGKILL mid-mission and started again on the same
//! state folder — the mission resumes and ends, and no subtask is dispatched twice.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use integration_tests::{MISSION, TEAM, binaries, free_port, last_json, repo};

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("demo_test_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn calls(report: &serde_json::Value) -> Vec<String> {
    report["subtasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["call"].as_str().unwrap().to_string())
        .collect()
}

/// Each subtask id dispatched once (assignments) and once in the event log.
fn dispatched_once(report: &serde_json::Value, log: &Path) {
    let mut ids: Vec<u64> = report["assignments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["subtask"].as_u64().unwrap())
        .collect();
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n, "a subtask was assigned twice: {ids:?}");
    let text = std::fs::read_to_string(log).unwrap();
    let mut logged: Vec<u64> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|e| e["event"] == "dispatched")
        .map(|e| e["subtask"].as_u64().unwrap())
        .collect();
    let n = logged.len();
    assert!(n > 0, "no dispatch in the event log");
    logged.sort();
    logged.dedup();
    assert_eq!(logged.len(), n, "the event log dispatches a subtask twice");
}

#[test]
fn short_demo_completes_the_triage_mission() {
    let (basestation, _) = binaries();
    let out = temp_dir("short");
    let port = free_port();
    let output = Command::new(&basestation)
        .args(["demo", "--short", "--json", "--llm", "offline", "--port"])
        .arg(port.to_string())
        .arg("--out")
        .arg(&out)
        .current_dir(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    eprintln!("{stdout}\n{stderr}");
    assert!(output.status.success(), "demo failed: {}", output.status);
    let report = last_json(&stdout);
    assert_eq!(report["completed"], true);
    let answer = report["answer"].as_str().unwrap();
    assert!(!answer.trim().is_empty());
    // The paper's first round, run by the robots it names.
    let calls = calls(&report);
    for expected in [
        "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
        "uav_explore_to(x=45.0, y=100.0)",
        "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
    ] {
        assert!(
            calls.iter().any(|c| c == expected),
            "{expected} not in {calls:?}"
        );
    }
    for s in report["subtasks"].as_array().unwrap() {
        assert_ne!(s["state"], "pending", "{s}");
        assert_ne!(s["state"], "dispatched", "{s}");
    }
    let succeeded = |robot: &str| {
        report["subtasks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["robot"] == robot && s["state"] == "succeeded")
    };
    for robot in ["jackal_1", "husky_1", "uav_1", "spot_1"] {
        assert!(succeeded(robot), "{robot} finished no subtask: {report}");
    }
    // The UAV found the chemical barrel from the air (its road-graph mapper) ...
    let map = semantic_map::read_prior_map_file(&out.join("map.json")).unwrap();
    let barrel = map
        .nodes()
        .find(|n| {
            n.kind == semantic_map::NodeKind::Object
                && n.label == "chemical barrel"
                && n.robot.as_deref() == Some("uav_1")
        })
        .unwrap_or_else(|| panic!("the UAV found no chemical barrel: {}", report["map"]))
        .name
        .clone();
    // ... and the Spot inspected (or mapped) it after the first round, as the mission asks
    // ("Use the Spot to map UAV-discovered regions").
    let round_of = |id: u64| {
        report["assignments"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["subtask"] == id)
            .and_then(|a| a["round"].as_u64())
    };
    let spot_on_barrel = report["subtasks"].as_array().unwrap().iter().find(|s| {
        let call = s["call"].as_str().unwrap();
        (call.starts_with("ugv_inspect(") || call.starts_with("ugv_map_region("))
            && call.contains(&format!("'{barrel}'"))
            && s["robot"] == "spot_1"
            && s["state"] == "succeeded"
    });
    let spot_on_barrel =
        spot_on_barrel.unwrap_or_else(|| panic!("no Spot subtask on {barrel} succeeded: {report}"));
    // Planned from the UAV's findings, so dispatched after the first round.
    assert!(
        round_of(spot_on_barrel["id"].as_u64().unwrap()).is_some_and(|r| r >= 2),
        "{spot_on_barrel}"
    );
    // The answer reports the barrel.
    assert!(
        answer.to_lowercase().contains("chemical barrel"),
        "the answer does not mention the barrel: {answer}"
    );
    // Every robot reported in and the common map grew beyond the prior's 5 regions.
    for robot in ["spot_1", "husky_1", "jackal_1", "uav_1"] {
        assert!(
            report["robots"][robot]["heartbeats"].as_u64().unwrap() > 0,
            "{robot} never heard"
        );
    }
    assert!(report["map"]["regions"].as_u64().unwrap() > 5);
    dispatched_once(&report, &out.join("state/basestation/mission.jsonl"));
    // The files: PNG, MCAP with the map and the robots, the final map.
    let png = std::fs::read(out.join("map.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let mcap = std::fs::read(out.join("run.mcap")).unwrap();
    assert_eq!(&mcap[..8], b"\x89MCAP0\r\n");
    let text = String::from_utf8_lossy(&mcap);
    for topic in [
        "/semantic_map/markers",
        "/robots/markers",
        "/robots/uav_1/pose",
    ] {
        assert!(text.contains(topic), "MCAP has no {topic}");
    }
    assert!(map.contains("ground_3") && map.contains("terrain_1"));
    assert_eq!(map.robot_location("jackal_1"), Some("ground_3"));
}

/// Four agents started by the test, connecting to `port`.
struct Agents(Vec<Child>);

impl Drop for Agents {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[test]
fn basestation_killed_mid_mission_resumes_without_double_dispatch() {
    let (basestation, agent) = binaries();
    let dir = temp_dir("restart");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let speed = 10.0;
    let prior = repo().join("maps/triage_prior.json");
    // The agents, started together at ground_1 as in the demo.
    let mut agents = Agents(Vec::new());
    for (name, start) in [
        ("spot_1", [0.8, 0.8]),
        ("husky_1", [-0.8, -0.8]),
        ("jackal_1", [-0.8, 0.8]),
        ("uav_1", [0.8, -0.8]),
    ] {
        let text =
            std::fs::read_to_string(repo().join(format!("profiles/agents/{name}.json"))).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["sim_start"] = serde_json::json!([start[0], start[1], std::f64::consts::FRAC_PI_2]);
        let profile = dir.join(format!("{name}.json"));
        std::fs::write(&profile, v.to_string()).unwrap();
        let log = std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
        let child = Command::new(&agent)
            .arg("--profile")
            .arg(&profile)
            .args(["--sim", "triage_park", "--no-mapper", "--map"])
            .arg(&prior)
            .arg("--state")
            .arg(dir.join("agents").join(name))
            .args(["--connect", &endpoint, "--speed", &speed.to_string()])
            .args(["--heartbeat", "2"])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        agents.0.push(child);
    }
    let out = dir.join("out");
    let run = |json: bool| {
        let mut cmd = Command::new(&basestation);
        cmd.args(["run", "--mission", MISSION, "--team", TEAM, "--prior"])
            .arg(&prior)
            .args(["--listen", &endpoint, "--time-scale", &speed.to_string()])
            .args(["--max-wall", "400", "--no-mcap", "--silence", "100"])
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if json {
            cmd.arg("--json");
        }
        cmd.spawn().unwrap()
    };
    // First basestation: killed right after its first dispatch, while subtasks run.
    let mut first = run(false);
    let reader = BufReader::new(first.stdout.take().unwrap());
    let mut seen = Vec::new();
    for line in reader.lines() {
        let line = line.unwrap();
        eprintln!("first: {line}");
        let dispatched = line.contains("— running on");
        seen.push(line);
        if dispatched {
            break;
        }
    }
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        seen.iter().any(|l| l.contains("running on")),
        "the first basestation dispatched nothing: {seen:?}"
    );
    // Second basestation on the same state folder.
    let second = run(true);
    let output = second.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    eprintln!("second:\n{stdout}");
    assert!(
        output.status.success(),
        "resumed run failed: {}",
        output.status
    );
    assert!(
        stdout.contains("resumed from the event log"),
        "the second basestation did not resume"
    );
    let report = last_json(&stdout);
    assert_eq!(report["completed"], true, "{report}");
    let calls = calls(&report);
    assert!(
        calls
            .iter()
            .any(|c| c == "ugv_navigate(region_node='ground_3', ugv_type='jackal')"),
        "{calls:?}"
    );
    dispatched_once(&report, &out.join("state/mission.jsonl"));
    // Each agent ran each subtask it was sent once: no more outcomes than dispatches.
    let log = std::fs::read_to_string(out.join("state/mission.jsonl")).unwrap();
    for name in ["spot_1", "husky_1", "jackal_1", "uav_1"] {
        let sent = log
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|e| e["event"] == "dispatched" && e["robot"] == name)
            .count();
        let agent_log = std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap();
        let outcomes = agent_log
            .lines()
            .filter(|l| l.contains("): succeeded") || l.contains("): failed"))
            .count();
        assert!(
            outcomes <= sent,
            "{name}: {outcomes} outcomes for {sent} dispatches:\n{agent_log}"
        );
    }
}

/// A scripted OpenAI-compatible server on 127.0.0.1: the first call gets `first`, every later
/// one `rest`. Returns the base URL and the number of calls so far.
fn llm_server(first: String, rest: String) -> (String, std::sync::Arc<std::sync::Mutex<usize>>) {
    use std::io::{Read, Write};
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let calls = std::sync::Arc::new(std::sync::Mutex::new(0usize));
    let count = calls.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { return };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut length = 0;
            loop {
                let mut line = String::new();
                if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                    break;
                }
                if let Some(v) = line.to_lowercase().strip_prefix("content-length:") {
                    length = v.trim().parse().unwrap_or(0);
                }
            }
            let mut body = vec![0; length];
            let _ = reader.read_exact(&mut body);
            let n = {
                let mut c = count.lock().unwrap();
                *c += 1;
                *c
            };
            let content = if n == 1 { &first } else { &rest };
            let reply = serde_json::json!({
                "choices": [{"message": {"role": "assistant", "content": content}}],
                "usage": {"prompt_tokens": 1234, "completion_tokens": 56}
            })
            .to_string();
            let _ = write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
                reply.len()
            );
        }
    });
    (url, calls)
}

fn plan_json(tasks: &[&str], answer: &str) -> String {
    serde_json::json!({"conceptual_checklist": [], "robot_team": "", "reasoning": "",
        "relevant_regions": [], "grounding_explanation": "", "tasking_explaination": "",
        "relevant_graph": "", "mission_answer": answer, "tasks": tasks,
        "dependency_reasoning": "", "dependency_graph": [], "is_extended": false})
    .to_string()
}

#[test]
fn demo_plans_with_the_llm_when_an_endpoint_is_configured() {
    let (basestation, _) = binaries();
    let first = plan_json(
        &[
            "uav_explore_to(x=45.0, y=100.0)",
            "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
            "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
        ],
        "",
    );
    let answer =
        "The LLM's findings: comms at ground_3, terrain_1 mapped, the UAV reached (45, 100).";
    let (url, llm_calls) = llm_server(first, plan_json(&[], answer));
    let out = temp_dir("llm");
    let output = Command::new(&basestation)
        .args(["demo", "--short", "--json", "--port"])
        .arg(free_port().to_string())
        .arg("--out")
        .arg(&out)
        .env("SPINE_LLM_BASE_URL", &url)
        .env("SPINE_LLM_MODEL", "scripted")
        .env_remove("OPENAI_BASE_URL")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "demo failed: {}", output.status);
    let report = last_json(&stdout);
    assert_eq!(report["tokens"]["planner"], "openai");
    assert_eq!(report["answer"], answer);
    let n = *llm_calls.lock().unwrap();
    assert!(n >= 2, "{n} LLM calls");
    let per_call = report["tokens"]["prompt_per_call"].as_array().unwrap();
    assert_eq!(per_call.len(), n);
    assert!(per_call.iter().all(|t| t == 1234), "{per_call:?}");
    assert_eq!(report["tokens"]["completion_total"], 56 * n as u64);
    let calls = calls(&report);
    assert!(
        calls.iter().any(|c| c == "uav_explore_to(x=45.0, y=100.0)"),
        "{calls:?}"
    );
    assert!(report["warnings"].get("planner").is_none(), "{report}");
}
