//! A bag replayed to an agent over Eclipse Cyclone DDS (`tests/cyclone_replay.py`, loopback
//! only), shared by the replay tests.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use agent::ros2::Ros2Robot;
use agent::{Agent, RobotInterface};

/// Cyclone DDS on 127.0.0.1 only, no multicast.
pub const CYCLONE_CONFIG: &str = r#"<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"#;

/// Whether missing data must fail the test (`SPINE_REQUIRE_DATA=1`, or CI).
pub fn required() -> bool {
    std::env::var("SPINE_REQUIRE_DATA").is_ok_and(|v| v == "1") || std::env::var("CI").is_ok()
}

/// Whether the Python replayer's packages import.
pub fn cyclone_available() -> bool {
    Command::new("python3")
        .args(["-c", "import cyclonedds, mcap"])
        .status()
        .is_ok_and(|s| s.success())
}

/// Starts the replay of `topics` of `bag` on `domain`, with the replayer's settings `env`.
pub fn start(domain: u16, bag: &Path, topics: &[&str], env: &[(&str, String)]) -> Child {
    let script = format!("{}/tests/cyclone_replay.py", env!("CARGO_MANIFEST_DIR"));
    let mut cmd = Command::new("python3");
    cmd.arg(script)
        .arg(domain.to_string())
        .arg(bag)
        .args(topics)
        .env("CYCLONEDDS_URI", CYCLONE_CONFIG)
        .stdout(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.spawn().expect("python3 runs")
}

/// Ticks the agent on the ROS 2 robot until the replay has ended and `linger` more passed
/// (the agent's last results), or `limit` is up; the agent's and the robot's log lines go to
/// stderr. Returns whether the replay ended, successfully, in time.
pub fn run(
    agent: &mut Agent,
    robot: &mut Ros2Robot,
    mut child: Child,
    limit: Duration,
    linger: Duration,
) -> bool {
    let t0 = Instant::now();
    let mut ended = None;
    while t0.elapsed() < limit {
        robot.advance(0.05);
        agent.tick(robot).unwrap();
        let _ = agent.take_outgoing();
        for line in agent.take_log().into_iter().chain(robot.take_log()) {
            eprintln!("agent: {line}");
        }
        if ended.is_none()
            && let Some(status) = child.try_wait().unwrap()
        {
            ended = Some((Instant::now(), status.success()));
        }
        if ended.is_some_and(|(t, _)| t.elapsed() > linger) {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    ended.is_some_and(|(_, ok)| ok)
}
