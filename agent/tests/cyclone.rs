//! Interoperability with a ROS 2 stack we did not write: Eclipse Cyclone DDS from PyPI
//! (`cyclonedds`, the default RMW of several ROS 2 releases) plays the robot on loopback
//! (`tests/cyclone_robot.py`: odometry, laser scans, TF, and the real 7-Scenes RGB-D camera —
//! JPEG colour on `…/compressed`, 16UC1 depth, both CameraInfos, the recorded camera poses on
//! `/tf` — at its recorded rate; it drives on `cmd_vel`). The agent, on its own `ros2-client`
//! stack, runs its onboard pipeline on them: free space from the scans, YOLOX (with MiniLM
//! label matching) in its detector thread on the colour frames, the boxes placed with the
//! depth image through TF, tracked into object nodes; and it drives the robot to a region
//! with its `cmd_vel` controller.
//!
//! Without the `cyclonedds` Python package, the 7-Scenes bag or the models the test is
//! skipped, loudly; with `SPINE_REQUIRE_DATA=1` or `CI` set it fails instead
//! (`scripts/setup.sh` installs cyclonedds; the data is `../shared/data`).
#![cfg(feature = "ros2")]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use agent::ros2::Ros2Robot;
use agent::{Agent, AgentProfile, RobotInterface, Timing};
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation;
use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, NodeKind, SemanticMap};

/// Loopback only, no multicast, the local host as the one peer.
const CYCLONE_CONFIG: &str = r#"<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"#;

fn cyclone_available() -> bool {
    Command::new("python3")
        .args(["-c", "import cyclonedds, mcap"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn required() -> bool {
    std::env::var("SPINE_REQUIRE_DATA").is_ok_and(|v| v == "1") || std::env::var("CI").is_ok()
}

/// The stand-in robot process; its stdout lines are collected.
struct CycloneRobot {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl CycloneRobot {
    /// The robot, with the real camera of `bag` (or its synthetic one without).
    fn start(domain: u16, namespace: &str, seconds: f64, bag: Option<&Path>) -> CycloneRobot {
        let script = format!("{}/tests/cyclone_robot.py", env!("CARGO_MANIFEST_DIR"));
        let mut child = Command::new("python3")
            .arg(script)
            .args([
                domain.to_string(),
                namespace.to_string(),
                seconds.to_string(),
            ])
            .args(bag)
            .env("CYCLONEDDS_URI", CYCLONE_CONFIG)
            .stdout(Stdio::piped())
            .spawn()
            .expect("python3 runs");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let out = child.stdout.take().unwrap();
        let sink = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                sink.lock().unwrap().push(line);
            }
        });
        CycloneRobot { child, lines }
    }

    /// The last pose the robot printed.
    fn pose(&self) -> Option<[f64; 3]> {
        let lines = self.lines.lock().unwrap();
        let last = lines.iter().rev().find(|l| l.starts_with("pose "))?;
        let v: Vec<f64> = last[5..]
            .split_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        (v.len() == 3).then(|| [v[0], v[1], v[2]])
    }
}

impl Drop for CycloneRobot {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The profile; `compressed`: the colour camera on `…/compressed` (the real one), else raw.
fn profile(domain: u16, compressed: bool) -> AgentProfile {
    let image = if compressed {
        "camera/color/image_raw/compressed"
    } else {
        ""
    };
    let json = format!(
        r#"{{"name":"cyc_1","platform":"jackal","sensors":["lidar","rgbd"],
            "speeds":{{"max":1.0,"nominal":0.8}},"namespace":"/cyc_1",
            "topics":{{"points":"","image_compressed":"{image}"}},
            "ros2":{{"domain_id":{domain},"navigation":"cmd_vel","service_mapping":"cyclone",
                     "labels":["chair","table","tv","mug"]}}}}"#
    );
    AgentProfile::from_json(&json, "cyclone test").unwrap()
}

/// The real RGB-D bag the stand-in robot's camera plays.
fn kitchen_bag() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/bags/7scenes_redkitchen_200.mcap")
}

fn prior() -> SemanticMap {
    let mut map = SemanticMap::new();
    map.apply(
        &DeltaBatch::new("prior", 1, 0.0)
            .with(DeltaOp::AddNodes(vec![
                Node::region("start", 0.0, 0.0),
                Node::region("goal", 5.0, 0.0),
            ]))
            .with(DeltaOp::AddConnections(vec![Connection::new(
                "start", "goal",
            )])),
    )
    .unwrap();
    map
}

#[test]
fn the_agent_maps_and_drives_a_cyclone_dds_robot() {
    if !cyclone_available() {
        assert!(
            !required(),
            "the cyclonedds or mcap Python package is missing (pip install cyclonedds==11.0.1 mcap==1.6.0; scripts/setup.sh installs them)"
        );
        eprintln!("SKIPPED: the cyclonedds or mcap Python package is not installed");
        return;
    }
    let bag = kitchen_bag();
    let models = agent::detector::models_dir(None);
    // Without the real camera the interoperability part still runs, on a synthetic camera.
    let mut real = true;
    for need in [bag.clone(), models.join("yolox/yolox_nano.onnx")] {
        if !need.is_file() {
            assert!(
                !required(),
                "{} is missing (../shared/data: the 7-Scenes bag and the models)",
                need.display()
            );
            eprintln!(
                "SKIPPED (objects): {} is missing; a synthetic camera instead",
                need.display()
            );
            real = false;
        }
    }
    let domain = 151;
    // The agent first, the robot later: discovery must work in this order too.
    let p = profile(domain, real);
    let mut robot = Ros2Robot::connect(&p).expect("ROS 2 robot interface on loopback");
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, prior(), dir.path(), Timing::default()).unwrap();
    agent.enable_free_space_mapper(0.3).unwrap();
    if real {
        let detector = agent::detector::load_detector(&models)
            .unwrap_or_else(|e| panic!("the detector from {}: {e}", models.display()));
        agent.set_detector(detector, models::DetectOptions::default());
    }
    let cyclone = CycloneRobot::start(domain, "cyc_1", 150.0, real.then_some(bag.as_path()));
    let mut logs = Vec::new();
    let step = |agent: &mut Agent,
                robot: &mut Ros2Robot,
                outcomes: &mut Vec<bool>,
                logs: &mut Vec<String>| {
        robot.advance(0.05);
        agent.tick(robot).unwrap();
        for (_, bytes) in agent.take_outgoing() {
            if let Ok(to_basestation::Message::Outcome(o)) = to_basestation::decode(&bytes) {
                eprintln!("{}", o.outcome().render());
                outcomes.push(o.outcome().success);
            }
        }
        for line in agent.take_log().into_iter().chain(robot.take_log()) {
            eprintln!("agent: {line}");
            logs.push(line);
        }
    };
    let mut outcomes = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(30) {
        step(&mut agent, &mut robot, &mut outcomes, &mut logs);
        let r = robot.received();
        if r.odometry > 0 && r.scans > 0 && r.images > 0 && r.depth > 0 && r.tf > 0 {
            break;
        }
    }
    let r = robot.received();
    assert!(
        r.odometry > 0 && r.scans > 0 && r.images > 0 && r.depth > 0 && r.tf > 0,
        "from Cyclone DDS: {r:?}"
    );
    let subtask = Subtask {
        id: 1,
        call: "ugv_navigate(region_node='goal')".into(),
        deadline_s: None,
        mode: Mode::Queue,
    };
    agent
        .handle(to_agent::Message::Subtask(subtask), &mut robot)
        .unwrap();
    let t1 = Instant::now();
    while outcomes.is_empty() && t1.elapsed() < Duration::from_secs(60) {
        step(&mut agent, &mut robot, &mut outcomes, &mut logs);
    }
    assert_eq!(outcomes, vec![true], "the navigation did not succeed");
    std::thread::sleep(Duration::from_millis(300));
    let pose = cyclone.pose().expect("the robot printed its pose");
    assert!(
        (pose[0] - 5.0).hypot(pose[1]) < 1.5,
        "the Cyclone robot ended at {pose:?}, not at the goal (5, 0)"
    );
    // The laser's mount came from /tf_static (transient local).
    assert!(robot.received().mounted > 0, "{:?}", robot.received());
    // Free space from the Cyclone scans: the mapper's regions.
    assert!(agent.stats().scans > 0 && agent.stats().mapper_batches > 0);
    let mapped = agent
        .map()
        .regions()
        .filter(|n| n.name.starts_with("cyc_1_b1_region_"))
        .count();
    assert!(mapped > 0, "no free-space region mapped");
    if !real {
        return;
    }
    // Objects from the real camera: keep the agent running until the detector's tracks of
    // the kitchen are confirmed (the stand-in robot loops the 20 s recording).
    let seen = |agent: &Agent| -> Vec<(String, String)> {
        agent
            .map()
            .nodes()
            .filter(|n| n.kind == NodeKind::Object && n.robot.as_deref() == Some("cyc_1"))
            .map(|n| (n.name.clone(), n.label.clone()))
            .collect()
    };
    let t2 = Instant::now();
    while seen(&agent).is_empty() && t2.elapsed() < Duration::from_secs(60) {
        step(&mut agent, &mut robot, &mut outcomes, &mut logs);
    }
    let objects = seen(&agent);
    let stats = agent.pipeline().stats().clone();
    eprintln!(
        "objects {objects:?}; pipeline {stats:?}; received {:?}",
        robot.received()
    );
    assert!(
        stats.frames_detected > 0,
        "no camera frame was detected: {stats:?}"
    );
    assert!(
        objects
            .iter()
            .any(
                |(name, label)| ["chair", "table", "tv", "mug"].contains(&label.as_str())
                    && name.starts_with("cyc_1_b1_")
            ),
        "no kitchen object mapped: {objects:?}"
    );
}
