//! Fault drills, counted: the triage mission runs live — four sim
//! agents and `basestation run` over zenoh on loopback — while, in one run,
//!
//! 1. the Husky's subtask silently stalls (`agent --stall-after-s`: the robot stops and the
//!    agent sends nothing more, the paper's real-world failure), and the basestation must
//!    report it failed for silence and give the work to another robot able to do it (the
//!    drill team's Spot is rugged), which succeeds;
//! 2. the Jackal's link (a TCP proxy between it and the basestation) drops for 60 s of
//!    mission time;
//! 3. the UAV's agent is killed with SIGKILL and restarted on its state folder (its lost
//!    subtask comes back as a new subtask, with a new id, which succeeds);
//! 4. the basestation is killed with SIGKILL after its first dispatch and restarted on its
//!    state folder.
//!
//! Afterwards the mission has ended with an answer, and the delta batches are counted: the
//! basestation's event log is replayed through a map replica as the basestation does it, and
//! per robot the applied seqs are 1..=N with no gap and none applied twice, where N is the
//! agent's last delta seq in its outbox (seqs after N the basestation never acknowledged are
//! still in the agent's outbox, so nothing is lost). The counts are printed.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use protocol::Stream;
use semantic_map::{DeltaBatch, MapReplica, Receipt};

use integration_tests::{MISSION, Proxy, TEAM, binaries, free_port, last_json, repo};

/// Mission seconds per wall second.
const SPEED: f64 = 10.0;

/// The paper's triage team, with the Spot (a legged robot, of "superior mobility compared
/// to wheeled platforms" in the paper's words) stated able to cross rough terrain: then the
/// Husky is not the only robot that can map terrain_1, and its stalled subtask can be
/// reassigned. (With the paper's team as written the Husky is the only rugged robot, and
/// the planner reports the stalled work as not reassignable: `basestation/tests/reassign.rs`.)
fn drill_team() -> String {
    format!("{TEAM} The Spot is legged and can traverse rough terrain.")
}
const ROBOTS: [&str; 4] = ["spot_1", "husky_1", "jackal_1", "uav_1"];

/// The agent processes, killed on drop.
struct Agents {
    children: BTreeMap<String, Child>,
    dir: PathBuf,
    bin: PathBuf,
    prior: PathBuf,
}

impl Agents {
    /// Starts `name` at ground_1 (as the demo does), connecting to `port`.
    fn spawn(&mut self, name: &str, port: u16, extra: &[&str]) {
        let start = match name {
            "spot_1" => [0.8, 0.8],
            "husky_1" => [-0.8, -0.8],
            "jackal_1" => [-0.8, 0.8],
            _ => [0.8, -0.8],
        };
        let text =
            std::fs::read_to_string(repo().join(format!("profiles/agents/{name}.json"))).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["sim_start"] = serde_json::json!([start[0], start[1], std::f64::consts::FRAC_PI_2]);
        if name == "spot_1" {
            // The drill team's Spot is rugged (see `drill_team`), in the sim too.
            v["capabilities"] = serde_json::json!(["drive", "camera", "rough_terrain"]);
        }
        let profile = self.dir.join(format!("{name}.json"));
        std::fs::write(&profile, v.to_string()).unwrap();
        let log = std::fs::File::options()
            .create(true)
            .append(true)
            .open(self.dir.join(format!("{name}.log")))
            .unwrap();
        let child = Command::new(&self.bin)
            .arg("--profile")
            .arg(&profile)
            .args(["--sim", "triage_park", "--no-mapper", "--map"])
            .arg(&self.prior)
            .arg("--state")
            .arg(self.state(name))
            .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
            .args(["--speed", &SPEED.to_string(), "--heartbeat", "2"])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        self.children.insert(name.to_string(), child);
    }

    fn state(&self, name: &str) -> PathBuf {
        self.dir.join("agents").join(name)
    }

    fn kill(&mut self, name: &str) {
        let mut c = self.children.remove(name).unwrap();
        c.kill().unwrap(); // SIGKILL
        c.wait().unwrap();
    }

    fn kill_all(&mut self) {
        let names: Vec<String> = self.children.keys().cloned().collect();
        for n in names {
            self.kill(&n);
        }
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(format!("{name}.log"))).unwrap_or_default()
    }
}

impl Drop for Agents {
    fn drop(&mut self) {
        for c in self.children.values_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Per robot, what the basestation's event log shows of its delta stream.
#[derive(Debug, Default)]
struct Counted {
    received: usize,
    duplicates: usize,
    applied: Vec<u64>,
    adopted: usize,
}

/// Replays the log's delta batches (and snapshot adoptions) through a replica of `prior`,
/// in log order, as the basestation applies them.
fn replay_deltas(log: &Path, prior: &Path) -> BTreeMap<String, Counted> {
    let mut replica = MapReplica::new(semantic_map::read_prior_map_file(prior).unwrap());
    let mut streams: BTreeMap<String, Counted> = BTreeMap::new();
    let text = std::fs::read_to_string(log).unwrap();
    for line in text.lines() {
        let Ok(e) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let batch = match e["event"].as_str() {
            Some("inbound") => match e["message"].get("Deltas") {
                Some(d) => d["batch"].clone(),
                None => continue,
            },
            Some("adopted") => e["batch"].clone(),
            _ => continue,
        };
        let adopted = e["event"] == "adopted";
        let batch: DeltaBatch = serde_json::from_value(batch).unwrap();
        let robot = batch.robot.clone();
        let seq = batch.seq;
        let receipt = replica.receive(batch);
        let s = streams.entry(robot.clone()).or_default();
        if adopted {
            s.adopted += 1;
        } else {
            s.received += 1;
        }
        match receipt {
            Ok(Receipt::Applied { unblocked, .. }) => {
                s.applied.push(seq);
                for (r, seq) in unblocked {
                    streams.entry(r).or_default().applied.push(seq);
                }
            }
            Ok(Receipt::Duplicate) => s.duplicates += 1,
            _ => {}
        }
    }
    streams
}

fn spawn_basestation(
    bin: &Path,
    prior: &Path,
    port: u16,
    out: &Path,
    json: bool,
) -> std::process::Child {
    let mut cmd = Command::new(bin);
    cmd.args([
        "run",
        "--mission",
        MISSION,
        "--team",
        &drill_team(),
        "--prior",
    ])
    .arg(prior)
    .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
    .args(["--time-scale", &SPEED.to_string()])
    .args(["--max-wall", "240", "--no-mcap", "--silence", "100"])
    .arg("--out")
    .arg(out)
    .stdout(Stdio::piped())
    .stderr(Stdio::inherit());
    if json {
        cmd.arg("--json");
    }
    cmd.spawn().unwrap()
}

#[test]
fn triage_mission_survives_stall_link_drop_agent_and_basestation_crashes() {
    let (basestation, agent) = binaries();
    let dir = std::env::temp_dir().join(format!("drills_test_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let prior = repo().join("maps/triage_prior.json");
    let port = free_port();
    let proxy = Proxy::start(port);
    let mut agents = Agents {
        children: BTreeMap::new(),
        dir: dir.clone(),
        bin: agent,
        prior: prior.clone(),
    };
    // Drill 1: the Husky's subtask stalls silently after 10 robot seconds.
    agents.spawn("spot_1", port, &[]);
    agents.spawn("husky_1", port, &["--stall-after-s", "10"]);
    agents.spawn("jackal_1", proxy.port, &[]);
    agents.spawn("uav_1", port, &[]);
    let out = dir.join("out");

    // Drill 4: the basestation is killed right after its first dispatch.
    let mut first = spawn_basestation(&basestation, &prior, port, &out, false);
    let reader = BufReader::new(first.stdout.take().unwrap());
    let mut dispatched = false;
    for line in reader.lines() {
        let line = line.unwrap();
        eprintln!("basestation 1: {line}");
        if line.contains("— running on") {
            dispatched = true;
            break;
        }
    }
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(dispatched, "the first basestation dispatched nothing");
    let mut second = spawn_basestation(&basestation, &prior, port, &out, true);
    let reader = BufReader::new(second.stdout.take().unwrap());
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let lines2 = lines.clone();
    let printer = std::thread::spawn(move || {
        for line in reader.lines() {
            let Ok(line) = line else { break };
            if !line.trim_start().starts_with('{') {
                eprintln!("basestation 2: {line}");
            }
            lines2.lock().unwrap().push(line);
        }
    });

    // Drill 2 and 3: the Jackal's link drops for 60 mission seconds; meanwhile the UAV's
    // agent is killed and restarted.
    proxy.cut();
    agents.kill("uav_1");
    std::thread::sleep(Duration::from_millis(500));
    agents.spawn("uav_1", port, &[]);
    std::thread::sleep(Duration::from_secs_f64(60.0 / SPEED - 0.5));
    proxy.restore();

    let status = second.wait().unwrap();
    printer.join().unwrap();
    agents.kill_all();
    let stdout = lines.lock().unwrap().join("\n");
    for name in ROBOTS {
        eprintln!("--- {name}\n{}", agents.log(name));
    }
    assert!(status.success(), "the resumed basestation failed: {status}");
    assert!(
        stdout.contains("resumed from the event log"),
        "the second basestation did not resume"
    );
    let report = last_json(&stdout);
    assert_eq!(report["completed"], true, "{report}");
    assert!(!report["answer"].as_str().unwrap().trim().is_empty());
    let subtasks = report["subtasks"].as_array().unwrap();
    for s in subtasks {
        assert_ne!(s["state"], "pending", "{s}");
        assert_ne!(s["state"], "dispatched", "{s}");
    }

    // Drill 1: the stall is reported with its reason, and the work goes to another robot.
    let stalled: Vec<&serde_json::Value> = subtasks
        .iter()
        .filter(|s| s["robot"] == "husky_1" && s["state"] == "failed")
        .collect();
    assert_eq!(stalled.len(), 1, "no failed Husky subtask: {report}");
    let reason = stalled[0]["reason"].as_str().unwrap_or_default();
    assert!(reason.contains("no heartbeat or outcome"), "{reason}");
    let call = stalled[0]["call"].as_str().unwrap();
    let region = call
        .split("region_node='")
        .nth(1)
        .and_then(|r| r.split('\'').next())
        .unwrap_or_else(|| panic!("no region in {call}"));
    let retry = subtasks
        .iter()
        .find(|s| {
            s["id"] != stalled[0]["id"]
                && s["call"].as_str().unwrap().contains(&format!("'{region}'"))
                && !s["robot"].as_str().unwrap_or_default().is_empty()
                && s["robot"] != "husky_1"
        })
        .unwrap_or_else(|| panic!("`{call}` was not given to another robot: {report}"));
    // The retry went to the other rugged robot, the Spot, and succeeded.
    let retry_reason = retry["reason"].as_str().unwrap_or_default();
    assert_eq!(retry["robot"], "spot_1", "{retry}");
    assert_eq!(
        retry["state"], "succeeded",
        "the reassigned subtask did not succeed: {retry}"
    );
    // The answer reports both: the stall and the reassigned work's success.
    let answer = report["answer"].as_str().unwrap();
    let retry_call = retry["call"].as_str().unwrap();
    assert!(
        answer.contains(&format!("husky_1 {call}: failed (no heartbeat or outcome")),
        "the answer does not report the stall: {answer}"
    );
    assert!(
        answer.contains(&format!("spot_1 {retry_call}: succeeded")),
        "the answer does not report the reassigned subtask: {answer}"
    );
    assert!(!answer.contains("Not done"), "{answer}");
    assert!(stdout.contains("failed"), "no failure status line");
    eprintln!(
        "drill 1: #{} `{call}` on husky_1 failed: {reason}; reassigned as #{} {} to {}: {} {}",
        stalled[0]["id"], retry["id"], retry["call"], retry["robot"], retry["state"], retry_reason
    );
    assert!(
        agents
            .log("husky_1")
            .contains("fault drill: subtask stalled")
    );

    // Drill 3: the UAV's agent booted twice; its subtask, lost with the killed agent, was
    // replaced by a new subtask (a new id: the old one may have started) that succeeded.
    let lost = subtasks
        .iter()
        .find(|s| {
            s["robot"] == "uav_1"
                && s["reason"]
                    .as_str()
                    .is_some_and(|r| r.contains("lost when uav_1 restarted"))
        })
        .unwrap_or_else(|| {
            panic!("the UAV's subtask was not replaced after its restart: {report}")
        });
    let replacement: u64 = lost["reason"]
        .as_str()
        .unwrap()
        .rsplit('#')
        .next()
        .and_then(|n| {
            n.trim_end_matches(|c: char| !c.is_ascii_digit())
                .parse()
                .ok()
        })
        .unwrap();
    let replaced = subtasks
        .iter()
        .find(|s| s["id"] == replacement)
        .unwrap_or_else(|| panic!("no subtask #{replacement}: {report}"));
    assert_eq!(replaced["call"], lost["call"], "{replaced}");
    assert_eq!(replaced["state"], "succeeded", "{replaced}");
    eprintln!(
        "drill 3: #{} {} lost in the restart ({}), replaced by #{replacement} on {}: {}",
        lost["id"], lost["call"], lost["reason"], replaced["robot"], replaced["state"]
    );
    // Drill 3: the UAV's agent booted twice and its work succeeded.
    let uav = agents.log("uav_1");
    assert!(
        uav.contains("boot 2"),
        "the UAV agent did not restart:\n{uav}"
    );
    assert!(
        subtasks
            .iter()
            .any(|s| s["robot"] == "uav_1" && s["state"] == "succeeded"),
        "{report}"
    );
    // Drill 2: the Jackal finished its subtask despite the drop.
    assert!(
        subtasks
            .iter()
            .any(|s| s["robot"] == "jackal_1" && s["state"] == "succeeded"),
        "{report}"
    );

    // Each subtask dispatched once in the log.
    let log_path = out.join("state/mission.jsonl");
    let log = std::fs::read_to_string(&log_path).unwrap();
    let mut ids: Vec<u64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|e| e["event"] == "dispatched")
        .map(|e| e["subtask"].as_u64().unwrap())
        .collect();
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n, "a subtask was dispatched twice");

    // The delta count.
    let streams = replay_deltas(&log_path, &prior);
    for name in ROBOTS {
        let (outbox, _) = agent::Outbox::open(&agents.state(name)).unwrap();
        let last = outbox.next_seq(Stream::Deltas) - 1;
        let acked = outbox.acked(Stream::Deltas);
        let unacked: Vec<u64> = outbox.unacked(Stream::Deltas).map(|(s, _)| s).collect();
        // A robot that adds nothing to the map (the UAV, which has no mapper) has no stream.
        let none = Counted::default();
        let s = streams.get(name).unwrap_or(&none);
        let mut sorted = s.applied.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(
            sorted.len(),
            s.applied.len(),
            "{name}: a batch applied twice"
        );
        let top = sorted.last().copied().unwrap_or(0);
        assert_eq!(
            sorted,
            (1..=top).collect::<Vec<_>>(),
            "{name}: applied seqs have a gap"
        );
        assert!(acked <= top, "{name}: acked {acked} beyond applied {top}");
        // Whatever the basestation did not apply is still in the agent's outbox.
        for seq in top + 1..=last {
            assert!(
                unacked.contains(&seq),
                "{name}: batch {seq} neither applied nor kept"
            );
        }
        eprintln!(
            "deltas {name}: agent last seq {last}, acked {acked}; basestation received {} \
             messages ({} duplicates, {} adopted snapshots), applied {} = 1..={top} once each; \
             {} created after the mission ended, still in the outbox",
            s.received,
            s.duplicates,
            s.adopted,
            s.applied.len(),
            last - top
        );
    }
}
