//! A LiDAR message waits for odometry past its stamp: its pose is interpolated between the
//! odometry samples around it whether its odometry came just before or just after it (or
//! it came before the first odometry), a
//! message whose odometry stopped is placed after a bounded wait, and the end of the input
//! places every message still waiting.

use bags::{Header, LaserScan, Odometry};
use mapping::pipeline::{LIDAR_WAIT_NS, OnboardPipeline, PipelineConfig, SensorMessage};

const T0: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

/// The robot drives along x at 2 m/s.
fn odom(t: u64) -> SensorMessage {
    let mut o = Odometry {
        header: Header::new("odom", t),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    o.pose.orientation.w = 1.0;
    o.pose.position.x = 2.0 * (t - T0) as f64 * 1e-9;
    SensorMessage::Odometry(o)
}

fn scan(t: u64) -> SensorMessage {
    SensorMessage::LaserScan(LaserScan {
        header: Header::new("base_link", t),
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 0.1,
        range_min: 0.1,
        range_max: 20.0,
        ranges: vec![3.0; 31],
        ..Default::default()
    })
}

fn pipeline() -> OnboardPipeline {
    OnboardPipeline::new(PipelineConfig::default()).unwrap()
}

fn feed(p: &mut OnboardPipeline, messages: Vec<SensorMessage>) {
    for m in messages {
        let topic = match m {
            SensorMessage::Odometry(_) => "/odom",
            _ => "/scan",
        };
        let out = p.push(topic, 0, m);
        assert!(out.warnings.is_empty(), "{:?}", out.warnings);
    }
}

fn position(p: &OnboardPipeline) -> (f64, f64) {
    p.ugv().robot_position().expect("a scan was integrated")
}

#[test]
fn a_scan_before_its_odometry_gets_the_pose_of_a_scan_after_it() {
    let at = T0 + 150 * MS;
    let mut before = pipeline();
    feed(&mut before, vec![odom(T0), odom(T0 + 100 * MS), scan(at)]);
    assert_eq!(
        before.ugv().stats().scans,
        0,
        "the scan waits for odometry past its stamp"
    );
    feed(&mut before, vec![odom(T0 + 200 * MS)]);
    assert_eq!(before.ugv().stats().scans, 1);

    let mut after = pipeline();
    feed(
        &mut after,
        vec![odom(T0), odom(T0 + 100 * MS), odom(T0 + 200 * MS), scan(at)],
    );
    assert_eq!(after.ugv().stats().scans, 1);

    let (x, y) = position(&before);
    assert!((x - 0.3).abs() < 1e-9 && y.abs() < 1e-9, "({x}, {y})");
    assert_eq!(position(&before), position(&after));

    // A scan that comes before the first odometry waits for it too.
    let mut first = pipeline();
    feed(&mut first, vec![scan(at)]);
    assert_eq!(first.ugv().stats().scans, 0, "no odometry yet: it waits");
    feed(
        &mut first,
        vec![odom(T0), odom(T0 + 100 * MS), odom(T0 + 200 * MS)],
    );
    assert_eq!(first.ugv().stats().scans, 1);
    assert_eq!(position(&first), position(&after));
}

#[test]
fn a_scan_whose_odometry_stopped_is_placed_after_the_wait_and_the_end_places_the_rest() {
    let mut p = pipeline();
    feed(&mut p, vec![odom(T0), odom(T0 + 100 * MS)]);
    // The first scan is 50 ms past the last odometry, within the buffer's extrapolation.
    let first = T0 + 150 * MS;
    let mut stamps = vec![first];
    feed(&mut p, vec![scan(first)]);
    let mut t = first;
    while t - first <= LIDAR_WAIT_NS {
        assert_eq!(p.ugv().stats().scans, 0, "still waiting at {t}");
        t += 100 * MS;
        stamps.push(t);
        let out = p.push("/scan", 0, scan(t));
        // Placing the first one is not an error: its pose is the last odometry, 50 ms old.
        assert!(out.warnings.is_empty(), "{:?}", out.warnings);
    }
    assert_eq!(
        p.ugv().stats().scans,
        1,
        "placed once a scan 0.5 s newer came"
    );
    // At the end of the input each waiting scan is placed: with the last odometry when it
    // is within the pipeline's 0.5 s of extrapolation, else skipped with a warning naming
    // the frame. None is left waiting silently.
    let last_odom = T0 + 100 * MS;
    let too_far = stamps.iter().filter(|s| **s - last_odom > 500 * MS).count();
    assert!(too_far >= 1 && too_far < stamps.len() - 1, "{stamps:?}");
    let out = p.finish(t);
    let skipped = out
        .warnings
        .iter()
        .filter(|w| w.message.contains("no pose for frame \"base_link\""))
        .count();
    assert_eq!(skipped, too_far, "{:?}", out.warnings);
    assert_eq!(p.ugv().stats().scans, stamps.len() - too_far);
    assert_eq!(p.stats().lidar_scans, stamps.len());
}
