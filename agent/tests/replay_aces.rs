//! The agent's 2D SLAM live over ROS 2: the ACES bag (Freiburg's Intel-lab-like building:
//! wheel odometry and a planar laser) replayed to an agent with `"slam": {}` over Eclipse
//! Cyclone DDS from PyPI (`tests/cyclone_replay.py`, stamps as recorded) gives the poses the
//! same agent gives when the same messages are handed to it directly, in bag order: every
//! scan integrated, the same SLAM counters, each scan's optimised pose within 5 cm.
//!
//! By default the bag's first 120 s at twice the recorded rate (the debug build keeps up);
//! `SPINE_ACES_SECONDS` and `SPINE_ACES_RATE` replay more, e.g. the first 800 s at 8× with its
//! loop closures: `SPINE_ACES_SECONDS=800 SPINE_ACES_RATE=8 cargo test --release -p agent
//! --test replay_aces -- --nocapture`. Without the bag or cyclonedds it fails under
//! `SPINE_REQUIRE_DATA=1`, else it says what is missing and passes.
#![cfg(feature = "ros2")]

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use common::replay::{self, required};

use agent::robot::{Motion, Observation, RobotError, Sensed};
use agent::ros2::Ros2Robot;
use agent::{Agent, AgentProfile, RobotInterface, Timing};
use bags::{Bag, LaserScan, MessageFilter, Odometry, TfMessage};
use mapping::pipeline::SensorMessage;
use protocol::to_basestation::Pose2;
use semantic_map::SemanticMap;

const DOMAIN: u16 = 158;

fn bag_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/bags/aces.mcap")
}

fn setting(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name}={v:?} is not a number"))
        })
        .unwrap_or(default)
}

fn profile() -> AgentProfile {
    let json = format!(
        r#"{{"name":"aces_1","platform":"jackal","speeds":{{"max":1.0,"nominal":0.8}},
            "topics":{{"odom":"/odom","scan":"/scan","points":"","image":"",
                       "image_compressed":"","camera_info":"","depth":"","depth_info":""}},
            "ros2":{{"domain_id":{DOMAIN},"navigation":"cmd_vel","service_mapping":"cyclone",
                     "frame_id":"odom"}},
            "slam":{{}}}}"#
    );
    AgentProfile::from_json(&json, "replay_aces test").unwrap()
}

/// The bag's messages handed straight to the agent, all at once in bag order: a robot that
/// only senses.
struct BagRobot {
    sensed: Vec<Sensed>,
    time: f64,
    pose: Option<Pose2>,
}

impl RobotInterface for BagRobot {
    fn time(&self) -> f64 {
        self.time
    }
    fn advance(&mut self, _dt: f64) {}
    fn take_sensed(&mut self) -> Vec<Sensed> {
        std::mem::take(&mut self.sensed)
    }
    fn pose(&self) -> Option<Pose2> {
        self.pose
    }
    fn motion(&self) -> Motion {
        Motion::Idle
    }
    fn go_to(&mut self, _x: f64, _y: f64) -> Result<(), RobotError> {
        Err(self.refused())
    }
    fn set_velocity(&mut self, _v: f64, _w: f64) -> Result<(), RobotError> {
        Err(self.refused())
    }
    fn stop(&mut self) -> Result<(), RobotError> {
        Ok(())
    }
    fn inspect(&mut self, _object: &str, _query: &str) -> Result<Observation, RobotError> {
        Err(self.refused())
    }
}

impl BagRobot {
    fn refused(&self) -> RobotError {
        RobotError::Refused {
            robot: "aces_1".into(),
            problem: "a bag replay does not move".into(),
        }
    }
}

/// Each integrated scan's optimised pose by stamp (ns), and the SLAM's counters.
type Poses = (HashMap<u64, [f64; 3]>, String, usize);

fn poses(agent: &Agent) -> Poses {
    let ugv = agent.pipeline().ugv();
    let by_stamp = ugv
        .trajectory()
        .into_iter()
        .map(|(t, p)| ((t * 1e9).round() as u64, [p.x, p.y, p.th]))
        .collect();
    let stats = ugv.slam_stats().expect("the profile turns the SLAM on");
    (by_stamp, format!("{stats:?}"), stats.accepted)
}

/// The agent given the bag's first `seconds` directly.
fn offline(bag: &Bag, seconds: f64) -> Poses {
    let start = bag
        .messages(&MessageFilter::all().topics(["/odom", "/scan"]))
        .next()
        .expect("the bag has messages")
        .log_time;
    let end = start + (seconds * 1e9) as u64;
    let mut sensed = Vec::new();
    let mut pose = None;
    for m in bag.messages(&MessageFilter::all().topics(["/tf_static", "/odom", "/scan"])) {
        if m.log_time > end && m.topic.name != "/tf_static" {
            break;
        }
        let msg = match m.topic.name.as_str() {
            "/tf_static" => SensorMessage::TfStatic(m.decode_as::<TfMessage>().unwrap()),
            "/odom" => {
                let o = m.decode_as::<Odometry>().unwrap();
                let q = o.pose.orientation;
                pose = Some(Pose2 {
                    x: o.pose.position.x,
                    y: o.pose.position.y,
                    yaw: 2.0 * q.z.atan2(q.w),
                });
                SensorMessage::Odometry(o)
            }
            _ => SensorMessage::LaserScan(m.decode_as::<LaserScan>().unwrap()),
        };
        sensed.push(Sensed::Message {
            topic: m.topic.name.clone(),
            log_time_ns: m.log_time,
            msg: Box::new(msg),
        });
    }
    let mut robot = BagRobot {
        sensed,
        time: seconds,
        pose,
    };
    let dir = tempfile::tempdir().unwrap();
    let mut agent =
        Agent::new(profile(), SemanticMap::new(), dir.path(), Timing::default()).unwrap();
    agent.enable_free_space_mapper(0.3).unwrap();
    agent.tick(&mut robot).unwrap();
    poses(&agent)
}

/// The agent given the bag's first `seconds` over Cyclone DDS at `rate` times real time.
fn live(bag: &Path, seconds: f64, rate: f64) -> Poses {
    let p = profile();
    let mut robot = Ros2Robot::connect(&p).expect("ROS 2 robot interface on loopback");
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, SemanticMap::new(), dir.path(), Timing::default()).unwrap();
    agent.enable_free_space_mapper(0.3).unwrap();
    let child = replay::start(
        DOMAIN,
        bag,
        &["/tf_static", "/odom", "/scan"],
        &[
            ("SPINE_REPLAY_SECONDS", seconds.to_string()),
            ("SPINE_REPLAY_RATE", rate.to_string()),
        ],
    );
    let limit = Duration::from_secs_f64(30.0 + 2.0 * seconds / rate);
    let ended = replay::run(&mut agent, &mut robot, child, limit, Duration::from_secs(2));
    assert!(ended, "the replay did not finish within {limit:?}");
    eprintln!("live: received {:?}", robot.received());
    poses(&agent)
}

#[test]
fn aces_replayed_over_ros2_gives_the_slam_poses_of_the_same_agent_offline() {
    let bag = bag_path();
    let cyclone = replay::cyclone_available();
    for (ok, what) in [
        (bag.is_file(), bag.display().to_string()),
        (cyclone, "the cyclonedds and mcap Python packages".into()),
    ] {
        if !ok {
            assert!(!required(), "{what} is missing");
            eprintln!("SKIPPED: {what} is missing");
            return;
        }
    }
    let seconds = setting("SPINE_ACES_SECONDS", 120.0);
    let rate = setting("SPINE_ACES_RATE", 2.0);
    let (reference, ref_stats, ref_closures) = offline(&Bag::open(&bag).unwrap(), seconds);
    let (got, stats, closures) = live(&bag, seconds, rate);
    println!("offline: {} scans, {ref_stats}", reference.len());
    println!("live:    {} scans, {stats}", got.len());
    assert!(
        reference.len() > 100,
        "the offline agent integrated {} scans",
        reference.len()
    );
    assert_eq!(
        got.len(),
        reference.len(),
        "scans integrated live vs offline"
    );
    assert_eq!(closures, ref_closures, "loop closures accepted");
    let mut worst: f64 = 0.0;
    for (t, r) in &reference {
        let g = got
            .get(t)
            .unwrap_or_else(|| panic!("the live agent has no pose at {t} ns"));
        worst = worst.max((g[0] - r[0]).hypot(g[1] - r[1]));
    }
    println!(
        "largest pose difference {worst:.4} m over {} scans, {closures} closures",
        got.len()
    );
    assert!(
        worst <= 0.05,
        "a live pose is {worst:.3} m from the offline one"
    );
}
