//! Detections a backend placed in 3D itself (`OnboardPipeline::add_located`, the simulator's
//! camera): the camera pose comes from TF at the frame's stamp, the positions go through the
//! same tracker into object nodes; bad frames give one warning naming topic and stamp and map
//! nothing.

use bags::{CameraInfo, Header, Odometry, TfMessage, TransformStamped};
use mapping::pipeline::{
    LocatedDetection, LocatedFrame, OnboardPipeline, PipelineConfig, SensorMessage,
};
use models::Detection;
use semantic_map::NodeKind;

const T0: u64 = 1_000_000_000;
const STEP: u64 = 250_000_000;

/// `odom ← base_link` at (x, 0), facing +x.
fn odom(t: u64, x: f64) -> Odometry {
    let mut o = Odometry {
        header: Header::new("odom", t),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    o.pose.position.x = x;
    o.pose.orientation.w = 1.0;
    o
}

/// `base_link ← camera_optical`: 0.5 m up, optical axes (z forward = base x, x right = −y).
fn mount() -> TfMessage {
    let mut t = TransformStamped {
        header: Header::new("base_link", 0),
        child_frame_id: "camera_optical".into(),
        ..Default::default()
    };
    t.transform.translation.z = 0.5;
    t.transform.rotation = bags::Quaternion {
        x: -0.5,
        y: 0.5,
        z: -0.5,
        w: 0.5,
    };
    TfMessage {
        transforms: vec![t],
    }
}

fn camera(t: u64, frame: &str) -> CameraInfo {
    CameraInfo {
        header: Header::new(frame, t),
        width: 80,
        height: 60,
        k: [57.0, 0.0, 40.0, 0.0, 57.0, 30.0, 0.0, 0.0, 1.0],
        ..Default::default()
    }
}

fn chair(at_camera: [f64; 3]) -> LocatedDetection {
    LocatedDetection {
        detection: Detection {
            label: "chair".into(),
            class: "chair".into(),
            score: 0.9,
            box_xyxy: [30.0, 20.0, 50.0, 40.0],
        },
        position_camera: at_camera,
        sigma: Some(0.1),
        description: None,
    }
}

/// A pipeline whose robot drives along x at 0.4 m/s, 0..3 s.
fn driving() -> OnboardPipeline {
    let mut p = OnboardPipeline::new(PipelineConfig::default()).unwrap();
    p.push("/tf_static", 0, SensorMessage::TfStatic(mount()));
    for k in 0..=12u64 {
        let t = T0 + k * STEP;
        p.push("/odom", t, SensorMessage::Odometry(odom(t, 0.1 * k as f64)));
    }
    p
}

#[test]
fn located_detections_are_placed_through_tf_and_tracked_into_one_object() {
    let mut p = driving();
    let mut added = Vec::new();
    // A chair at (4, 1, 0.3) in odom, seen from the moving camera (0.1 k, 0, 0.5).
    for k in 0..8u64 {
        let t = T0 + k * STEP;
        let x = 0.1 * k as f64;
        let at = [-1.0, 0.2, 4.0 - x];
        let out = p.add_located(
            "camera/detections",
            t,
            LocatedFrame {
                camera: camera(t, "camera_optical"),
                detections: vec![chair(at)],
                max_range: 8.0,
            },
        );
        assert!(out.warnings.is_empty(), "{:?}", out.warnings);
        let o = &out.observations[0].1;
        assert!(
            (o.point_in_map[0] - 4.0).abs() < 1e-9
                && (o.point_in_map[1] - 1.0).abs() < 1e-9
                && (o.point_in_map[2] - 0.3).abs() < 1e-9,
            "{:?}",
            o.point_in_map
        );
        added.extend(out.batches);
    }
    let objects: Vec<_> = p
        .map()
        .nodes()
        .filter(|n| n.kind == NodeKind::Object)
        .collect();
    assert_eq!(objects.len(), 1, "{objects:?}");
    assert_eq!(objects[0].label, "chair");
    assert!((objects[0].position.x - 4.0).abs() < 0.05);
    assert!(!added.is_empty());
    assert_eq!(p.stats().frames_detected, 8);
}

#[test]
fn bad_located_frames_warn_with_topic_and_stamp_and_map_nothing() {
    let t = T0 + STEP;
    let cases: Vec<(&str, LocatedFrame, &str)> = vec![
        (
            "unknown camera frame",
            LocatedFrame {
                camera: camera(t, "nowhere"),
                detections: vec![chair([0.0, 0.0, 3.0])],
                max_range: 8.0,
            },
            "no pose for frame \"nowhere\"",
        ),
        (
            "no focal length",
            LocatedFrame {
                camera: CameraInfo {
                    k: [0.0; 9],
                    ..camera(t, "camera_optical")
                },
                detections: vec![chair([0.0, 0.0, 3.0])],
                max_range: 8.0,
            },
            "is not a usable pinhole calibration; frame not mapped",
        ),
        (
            "bad range",
            LocatedFrame {
                camera: camera(t, "camera_optical"),
                detections: vec![chair([0.0, 0.0, 3.0])],
                max_range: f64::NAN,
            },
            "max_range NaN must be a positive number of metres; frame not mapped",
        ),
        (
            "behind the camera",
            LocatedFrame {
                camera: camera(t, "camera_optical"),
                detections: vec![chair([0.0, 0.0, -3.0])],
                max_range: 8.0,
            },
            "is not in front of the camera; skipped",
        ),
    ];
    for (case, frame, expected) in cases {
        let mut p = driving();
        let out = p.add_located("camera/detections", t, frame);
        assert_eq!(out.warnings.len(), 1, "{case}: {:?}", out.warnings);
        let w = out.warnings[0].to_string();
        assert!(
            w.starts_with(&format!("camera/detections at {t} ns: ")) && w.contains(expected),
            "{case}: {w}"
        );
        assert!(
            out.observations.is_empty() && out.batches.is_empty(),
            "{case}"
        );
        assert!(p.tracker().tentative().is_empty(), "{case}");
        // The pipeline goes on: a good frame after it is tracked.
        let t2 = t + STEP;
        let out = p.add_located(
            "camera/detections",
            t2,
            LocatedFrame {
                camera: camera(t2, "camera_optical"),
                detections: vec![chair([0.0, 0.0, 3.0])],
                max_range: 8.0,
            },
        );
        assert!(out.warnings.is_empty(), "{case}: {:?}", out.warnings);
        assert_eq!(out.observations.len(), 1, "{case}");
    }
    // A frame older than the last one tracked.
    let mut p = driving();
    for t in [T0 + 2 * STEP, T0 + STEP] {
        let out = p.add_located(
            "camera/detections",
            t,
            LocatedFrame {
                camera: camera(t, "camera_optical"),
                detections: vec![chair([0.0, 0.0, 3.0])],
                max_range: 8.0,
            },
        );
        if t == T0 + STEP {
            assert_eq!(out.warnings.len(), 1);
            assert!(
                out.warnings[0]
                    .to_string()
                    .contains("older than the last frame tracked; ignored")
            );
        }
    }
}
