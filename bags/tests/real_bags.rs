//! Reads the real bags of `../shared/data/bags/` (written by Python `rosbags`, a different
//! implementation) and checks decoded values against what it wrote (values read back with
//! the Python `mcap` + `mcap-ros2-support` reader, see NOTES.md).

// The expected values are verbatim what the Python reader printed (f32 values widened to f64).
#![allow(clippy::excessive_precision)]

use std::path::PathBuf;

use bags::{
    Bag, CompressedImage, LaserScan, MessageFilter, Odometry, PointCloud2, TfBuffer, TfMessage,
};

fn shared(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/bags")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("SKIP: real bag {} is missing", p.display());
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        None
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9 * (1.0 + b.abs())
}

#[test]
fn aces_scans_odometry_and_tf() {
    let Some(p) = shared("aces.mcap") else { return };
    let bag = Bag::open(&p).unwrap();
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    let counts: Vec<(&str, usize)> = bag
        .topics()
        .iter()
        .map(|t| (t.name.as_str(), t.count))
        .collect();
    assert_eq!(
        counts,
        [
            ("/scan", 7374),
            ("/odom", 7374),
            ("/tf", 7374),
            ("/tf_static", 1)
        ]
    );
    assert_eq!(bag.message_count(), 22123);
    assert_eq!(bag.start_time(), Some(110_201_000));
    assert_eq!(bag.end_time(), Some(1_365_630_300_000));
    let scans = bag.read_all::<LaserScan>("/scan").unwrap();
    assert_eq!(scans.len(), 7374);
    assert!(
        scans.iter().all(|(_, s)| s.ranges.len() == 180),
        "every aces scan has 180 ranges"
    );
    let (t0, s0) = &scans[0];
    assert_eq!(*t0, 110_201_000);
    assert_eq!(s0.header.frame_id, "laser");
    assert_eq!(s0.header.stamp.nanos(), 110_201_000);
    assert_eq!(
        &s0.ranges[..3],
        &[
            46.560001373291016f32,
            47.310001373291016,
            12.510000228881836
        ]
    );
    assert_eq!(s0.angle_min, -1.5707963705062866f32);
    assert_eq!(s0.angle_increment, 0.01745329238474369f32);
    assert_eq!(s0.range_max, 50.0);
    // log times are sorted
    let mut last = 0;
    for m in bag.messages(&MessageFilter::all()) {
        assert!(m.log_time >= last);
        last = m.log_time;
    }
    let odom = bag.read_all::<Odometry>("/odom").unwrap();
    let o = &odom[0].1;
    assert_eq!(
        (o.header.frame_id.as_str(), o.child_frame_id.as_str()),
        ("odom", "base_link")
    );
    assert!(close(o.pose.position.x, -0.000602) && close(o.pose.position.y, 0.012727));
    assert!(
        close(o.pose.orientation.z, -0.7071066656470943)
            && close(o.pose.orientation.w, 0.7071068967259818)
    );
    // Odometry and TF agree at every stamp.
    let tf = TfBuffer::from_bag(&bag).unwrap();
    for (t, o) in odom.iter().step_by(97) {
        let iso = tf.lookup("odom", "base_link", *t).unwrap();
        assert!((iso.translation.x - o.pose.position.x).abs() < 1e-12);
        assert!((iso.translation.y - o.pose.position.y).abs() < 1e-12);
        let q = o.pose.orientation;
        let want = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q.w, q.x, q.y, q.z,
        ));
        assert!(iso.rotation.angle_to(&want) < 1e-6);
    }
    let laser = tf.lookup("base_link", "laser", 0).unwrap();
    assert!(close(laser.translation.z, 0.3));
    let first_tf = bag.read_all::<TfMessage>("/tf").unwrap();
    assert_eq!(first_tf[0].1.transforms[0].child_frame_id, "base_link");
    // time range and topic filter
    let n = bag
        .messages(
            &MessageFilter::all()
                .topics(["/scan"])
                .time_range(110_201_000, 110_201_001),
        )
        .count();
    assert_eq!(n, 1);
}

#[test]
fn fr079_counts() {
    let Some(p) = shared("fr079.mcap") else {
        return;
    };
    let bag = Bag::open(&p).unwrap();
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    assert_eq!(bag.topic("/scan").unwrap().count, 4934);
    assert_eq!(bag.message_count(), 14803);
    let scans = bag.read_all::<LaserScan>("/scan").unwrap();
    assert!(
        scans.iter().all(|(_, s)| s.ranges.len() == 360),
        "fr079 scans have 360 ranges"
    );
    let tf = TfBuffer::from_bag(&bag).unwrap();
    let odom = bag.read_all::<Odometry>("/odom").unwrap();
    let (t, o) = &odom[odom.len() / 2];
    let iso = tf.lookup("odom", "base_link", *t).unwrap();
    assert!((iso.translation.x - o.pose.position.x).abs() < 1e-12);
}

#[test]
fn kitti_cloud_points_and_odometry() {
    let Some(p) = shared("kitti_00_000000-000005.mcap") else {
        return;
    };
    let bag = Bag::open(&p).unwrap();
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    let clouds = bag.read_all::<PointCloud2>("/velodyne_points").unwrap();
    assert_eq!(clouds.len(), 6);
    let c = &clouds[0].1;
    assert_eq!(c.header.frame_id, "velodyne");
    let pts = c.points().unwrap();
    assert_eq!(pts.len(), 124_668);
    assert_eq!(pts.names, ["x", "y", "z", "intensity"]);
    assert_eq!(pts.get(0, "x"), Some(52.89794158935547f32 as f64));
    assert_eq!(pts.get(0, "y"), Some(0.02298973873257637f32 as f64));
    assert_eq!(pts.get(0, "intensity"), Some(0.07999999821186066f32 as f64));
    assert_eq!(pts.get(124_667, "z"), Some(-1.8955610990524292f32 as f64));
    let odom = bag.read_all::<Odometry>("/odom").unwrap();
    let (t, o) = odom.last().unwrap();
    assert_eq!(*t, 1_317_000_000_500_000_000);
    assert!(close(o.pose.position.x, 3.6019824051198603));
    let tf = TfBuffer::from_bag(&bag).unwrap();
    let world_from_velodyne = tf.lookup("odom", "velodyne", *t).unwrap();
    assert!((world_from_velodyne.translation.x - (3.6019824051198603 + 0.0)).abs() < 0.01);
    let base_from_velodyne = tf.lookup("base_link", "velodyne", *t).unwrap();
    assert!(close(base_from_velodyne.translation.z, 1.73));
}

#[test]
fn nuscenes_cloud_and_six_jpegs() {
    let Some(p) = shared("nuscenes_one_sweep_six_cameras.mcap") else {
        return;
    };
    let bag = Bag::open(&p).unwrap();
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    let cloud = &bag.read_all::<PointCloud2>("/lidar_top").unwrap()[0].1;
    let pts = cloud.points().unwrap();
    assert_eq!(pts.len(), 34_688);
    assert_eq!(pts.names, ["x", "y", "z", "intensity", "ring"]);
    assert_eq!(pts.get(0, "x"), Some(-3.124373435974121f32 as f64));
    assert_eq!(pts.get(0, "intensity"), Some(4.0));
    let mut n = 0;
    for t in bag
        .topics()
        .iter()
        .filter(|t| t.name.ends_with("/image/compressed"))
    {
        for (_, img) in bag.read_all::<CompressedImage>(&t.name).unwrap() {
            assert_eq!(img.format, "jpeg");
            let d = img.decode().unwrap();
            assert_eq!((d.width(), d.height()), (1600, 900), "{}", t.name);
            n += 1;
        }
    }
    assert_eq!(n, 6);
}
