//! The 7-Scenes kitchen bag replayed to the agent over ROS 2 (Eclipse Cyclone DDS from PyPI,
//! `tests/cyclone_replay.py`, at its recorded rate, stamps as recorded) gives the same
//! objects as `mapping map-bag BAG --labels chair,table,mug,tv` (the same pipeline run offline,
//! the detector on every frame on this thread): the same labels and counts, each position
//! within 0.3 m.
//!
//! Ignored by default: it runs YOLOX on 200 real 640x480 frames twice, and the live side's
//! detector thread must keep up with the recorded 10 Hz to see what the offline pass sees.
//! The agent hands the detector thread the newest frame whenever it is free
//! (`ros2.detection_period_s` 0 here: every frame is due). In release on two busy cores
//! (load 3.1–3.8) it detected 199 of the 200 frames live and mapped the same 8 objects as
//! map-bag, the farthest 0.017 m from its map-bag twin, in 44 s (a second run at load 4–4.6:
//! 200 of 200 frames, every object within 0.001 m):
//! `cargo test --release -p agent --test replay_7scenes -- --ignored --nocapture`. A debug
//! build detects 14 of the 200 frames live (YOLOX's pre- and post-processing unoptimised) and
//! maps 5 of the 8 objects (2 of 4 chairs, no TV), so the test stays ignored. Without
//! the bag, the models or cyclonedds it fails under `SPINE_REQUIRE_DATA=1`, else it says what
//! is missing and passes.
#![cfg(feature = "ros2")]

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::replay::{self, required};

use agent::ros2::Ros2Robot;
use agent::{Agent, AgentProfile, Timing};
use bags::{Bag, CameraInfo, CompressedImage, Image, MessageFilter, Odometry, TfMessage};
use mapping::pipeline::{OnboardPipeline, PipelineConfig, SensorMessage};
use models::DetectOptions;
use semantic_map::{NodeKind, SemanticMap};

const LABELS: [&str; 4] = ["chair", "table", "mug", "tv"];
const COLOR: &str = "/camera/color/image_raw/compressed";
const COLOR_INFO: &str = "/camera/color/camera_info";
const DEPTH: &str = "/camera/depth/image_raw";
const DEPTH_INFO: &str = "/camera/depth/camera_info";

fn bag_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/bags/7scenes_redkitchen_200.mcap")
}

fn labels() -> Vec<String> {
    LABELS.iter().map(|l| l.to_string()).collect()
}

/// (label, x, y, z) of every object node of `map`.
fn objects(map: &SemanticMap) -> Vec<(String, [f64; 3])> {
    map.nodes()
        .filter(|n| n.kind == NodeKind::Object)
        .map(|n| {
            let p = n.position;
            (n.label.clone(), [p.x, p.y, p.z.unwrap_or(0.0)])
        })
        .collect()
}

/// What `mapping map-bag BAG --labels chair,table,mug,tv` maps: TF static and odometry
/// first, then the sensor topics in log order, the detector on every due frame.
fn offline(bag: &Bag, models: &Path) -> Vec<(String, [f64; 3])> {
    let mut p = OnboardPipeline::new(PipelineConfig {
        labels: labels(),
        detection_period: 0.0,
        ..PipelineConfig::default()
    })
    .unwrap();
    for m in bag.messages(&MessageFilter::all().topics(["/tf_static"])) {
        p.push(
            "/tf_static",
            m.log_time,
            SensorMessage::TfStatic(m.decode_as::<TfMessage>().unwrap()),
        );
    }
    for m in bag.messages(&MessageFilter::all().topics(["/odom"])) {
        p.push(
            "/odom",
            m.log_time,
            SensorMessage::Odometry(m.decode_as::<Odometry>().unwrap()),
        );
    }
    let mut detector = agent::detector::load_detector(models).unwrap();
    let opts = DetectOptions::default();
    for m in bag.messages(&MessageFilter::all().topics([COLOR, COLOR_INFO, DEPTH, DEPTH_INFO])) {
        let msg = match m.topic.name.as_str() {
            COLOR => SensorMessage::ColorCompressed(m.decode_as::<CompressedImage>().unwrap()),
            COLOR_INFO => SensorMessage::ColorInfo(m.decode_as::<CameraInfo>().unwrap()),
            DEPTH => SensorMessage::DepthImage(m.decode_as::<Image>().unwrap()),
            _ => SensorMessage::DepthInfo(m.decode_as::<CameraInfo>().unwrap()),
        };
        p.push(&m.topic.name, m.log_time, msg);
        p.detect_now(detector.as_mut(), &opts);
    }
    let last = p.stats().clone();
    eprintln!("offline: {last:?}");
    objects(p.map())
}

fn profile(domain: u16) -> AgentProfile {
    let json = format!(
        r#"{{"name":"kitchen_1","platform":"spot","speeds":{{"max":1.0,"nominal":0.8}},
            "topics":{{"odom":"/odom","scan":"","points":"","image":"",
                       "image_compressed":"{COLOR}","camera_info":"{COLOR_INFO}",
                       "depth":"{DEPTH}","depth_info":"{DEPTH_INFO}"}},
            "ros2":{{"domain_id":{domain},"navigation":"cmd_vel","service_mapping":"cyclone",
                     "labels":["chair","table","mug","tv"],"detection_period_s":0.0}}}}"#
    );
    AgentProfile::from_json(&json, "replay test").unwrap()
}

/// The agent's objects after the bag was replayed to it over Cyclone DDS.
fn live(bag: &Path, models: &Path) -> Vec<(String, [f64; 3])> {
    let domain = 157;
    let p = profile(domain);
    let mut robot = Ros2Robot::connect(&p).expect("ROS 2 robot interface on loopback");
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, SemanticMap::new(), dir.path(), Timing::default()).unwrap();
    agent.enable_free_space_mapper(0.4).unwrap();
    agent.set_detector(
        agent::detector::load_detector(models).unwrap(),
        DetectOptions::default(),
    );
    let child = replay::start(
        domain,
        bag,
        &[
            "/tf_static",
            "/odom",
            "/tf",
            COLOR,
            COLOR_INFO,
            DEPTH,
            DEPTH_INFO,
        ],
        &[],
    );
    // The replay (2 s discovery + 20 s of bag), then the detector's last results.
    replay::run(
        &mut agent,
        &mut robot,
        child,
        Duration::from_secs(90),
        Duration::from_secs(3),
    );
    eprintln!(
        "live: {:?}; received {:?}",
        agent.pipeline().stats(),
        robot.received()
    );
    objects(agent.map())
}

#[test]
#[ignore = "YOLOX on 200 real frames twice, live at 10 Hz: run with --release -- --ignored"]
fn the_kitchen_replayed_over_ros2_gives_the_objects_of_map_bag() {
    let bag = bag_path();
    let models = agent::detector::models_dir(None);
    let cyclone = replay::cyclone_available();
    for (ok, what) in [
        (bag.is_file(), bag.display().to_string()),
        (
            models.join("yolox/yolox_nano.onnx").is_file(),
            models.join("yolox/yolox_nano.onnx").display().to_string(),
        ),
        (cyclone, "the cyclonedds and mcap Python packages".into()),
    ] {
        if !ok {
            assert!(!required(), "{what} is missing");
            eprintln!("SKIPPED: {what} is missing");
            return;
        }
    }
    let reference = offline(&Bag::open(&bag).unwrap(), &models);
    let got = live(&bag, &models);
    eprintln!("map-bag objects: {reference:?}");
    eprintln!("agent objects:   {got:?}");
    let count = |v: &[(String, [f64; 3])], l: &str| v.iter().filter(|o| o.0 == l).count();
    for l in LABELS {
        assert_eq!(
            count(&got, l),
            count(&reference, l),
            "{l}: agent {got:?} vs map-bag {reference:?}"
        );
    }
    // Each reference object has its own live object of the label within 0.3 m (nearest
    // pairs first).
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, r) in reference.iter().enumerate() {
        for (j, g) in got.iter().enumerate() {
            if r.0 == g.0 {
                let d = (0..3)
                    .map(|k| (r.1[k] - g.1[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                pairs.push((d, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_r, mut used_g) = (vec![false; reference.len()], vec![false; got.len()]);
    let mut worst: f64 = 0.0;
    for (d, i, j) in pairs {
        if !used_r[i] && !used_g[j] {
            used_r[i] = true;
            used_g[j] = true;
            worst = worst.max(d);
            eprintln!("{}: {d:.3} m", reference[i].0);
        }
    }
    assert!(used_r.iter().all(|u| *u), "unmatched map-bag objects");
    assert!(worst <= 0.3, "an object is {worst:.2} m from map-bag's");
}
