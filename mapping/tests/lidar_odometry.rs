//! The KISS-ICP style LiDAR odometry: a known rigid motion of a synthetic street is recovered;
//! on the six real KITTI scans of `../shared/data/bags/kitti_00_000000-000005.mcap` the poses
//! agree with the bag's own KISS-ICP `/odom` (skipped, naming the path, when the bag is
//! absent; a failure under `SPINE_REQUIRE_DATA=1`); bad scans give errors naming the scan.

mod common;

use bags::{Bag, PointCloud2, PointTable, TfBuffer};
use mapping::ugv::lidar_odometry::{LidarOdometry, LidarOdometryConfig, LidarOdometryError};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// A small deterministic generator (SplitMix64) for the synthetic surfaces.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// A street in the world frame, its surfaces sampled afresh from `seed`: the road, two
/// building fronts with recesses, parked boxes and poles (one fixed layout).
fn street(seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = Rng(seed);
    // The layout is the same in every sampling.
    let mut layout = Rng(1);
    let mut pts = Vec::new();
    let ground = -1.73;
    for _ in 0..32_000 {
        pts.push(Vector3::new(
            rng.range(-50.0, 50.0),
            rng.range(-12.0, 12.0),
            ground,
        ));
    }
    for side in [-12.0, 12.0] {
        for _ in 0..24_000 {
            let x: f64 = rng.range(-50.0, 50.0);
            // Every 10 m the front steps back by 1.5 m for 3 m: structure along the street.
            let y = if x.rem_euclid(10.0) < 3.0 {
                side * 1.125
            } else {
                side
            };
            pts.push(Vector3::new(x, y, rng.range(ground, 6.0)));
        }
    }
    // Parked boxes of varied sizes along both kerbs, and poles between them.
    for i in 0..24 {
        let side = if i % 2 == 0 { -1.0 } else { 1.0 };
        let (cx, cy) = (layout.range(-45.0, 45.0), side * layout.range(6.0, 9.0));
        let (hx, hy, h) = (
            layout.range(0.5, 2.5),
            layout.range(0.5, 1.2),
            layout.range(1.0, 3.0),
        );
        for _ in 0..1_500 {
            let (u, v, w) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.unit());
            let p = match (rng.unit() * 3.0) as u32 {
                0 => Vector3::new(cx + hx * u, cy + hy * v.signum(), ground + h * w),
                1 => Vector3::new(cx + hx * u.signum(), cy + hy * v, ground + h * w),
                _ => Vector3::new(cx + hx * u, cy + hy * v, ground + h),
            };
            pts.push(p);
        }
    }
    for i in 0..16 {
        let side = if i % 2 == 0 { -1.0 } else { 1.0 };
        let (cx, cy) = (layout.range(-45.0, 45.0), side * layout.range(9.5, 11.0));
        for _ in 0..600 {
            let a = rng.range(0.0, std::f64::consts::TAU);
            pts.push(Vector3::new(
                cx + 0.2 * a.cos(),
                cy + 0.2 * a.sin(),
                rng.range(ground, 4.0),
            ));
        }
    }
    pts
}

fn in_sensor(world_from_sensor: &Isometry3<f64>, world: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let inv = world_from_sensor.inverse();
    world
        .iter()
        .map(|p| (inv * Point3::from(*p)).coords)
        .collect()
}

#[test]
fn a_known_motion_of_a_street_is_recovered() {
    // 0.9 m forward, 0.15 m left, 2 cm up and 2° of yaw per scan: about 32 km/h at 10 Hz.
    let motion = Isometry3::from_parts(
        Translation3::new(0.9, 0.15, 0.02),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 2f64.to_radians()),
    );
    let mut odo = LidarOdometry::new(LidarOdometryConfig::default()).unwrap();
    let mut truth = Isometry3::identity();
    for scan in 0..5u64 {
        let cloud = in_sensor(&truth, &street(17 + scan));
        let (pose, stats) = odo.register(&cloud).unwrap();
        let err = pose.inverse() * truth;
        let dt = err.translation.vector.norm();
        let dr = err.rotation.angle().to_degrees();
        eprintln!(
            "scan {scan}: translation error {dt:.4} m, rotation error {dr:.4}°, {} ICP steps, \
             {} of {} source points matched, sigma {:.3} m",
            stats.iterations, stats.correspondences, stats.source_points, stats.sigma
        );
        assert!(dt < 0.03, "scan {scan}: translation off by {dt} m");
        assert!(dr < 0.1, "scan {scan}: rotation off by {dr}°");
        if scan > 0 {
            assert!(stats.iterations > 0 && stats.correspondences > stats.source_points / 2);
        }
        truth *= motion;
    }
    assert_eq!(odo.poses().len(), 5);
}

#[test]
fn kitti_poses_agree_with_the_bags_kiss_icp() {
    let Some(p) = common::shared("bags/kitti_00_000000-000005.mcap") else {
        return;
    };
    let bag = Bag::open(&p).unwrap();
    let tf = TfBuffer::from_bag(&bag).unwrap();
    let clouds = bag.read_all::<PointCloud2>("/velodyne_points").unwrap();
    assert_eq!(clouds.len(), 6);
    let mut odo = LidarOdometry::new(LidarOdometryConfig::default()).unwrap();
    let mut reference_first: Option<Isometry3<f64>> = None;
    let mut worst: f64 = 0.0;
    let mut travelled = 0.0;
    for (scan, (t, cloud)) in clouds.iter().enumerate() {
        assert_eq!(cloud.header.frame_id, "velodyne");
        let (ours, stats) = odo.register_table(&cloud.points().unwrap()).unwrap();
        // The bag's KISS-ICP pose of the sensor, re-anchored so the first scan is the origin
        // like ours (its /odom is base_link; /tf adds base_link -> velodyne, 1.73 m up).
        let odom_from_velodyne = tf.lookup("odom", "velodyne", *t).unwrap();
        let first = *reference_first.get_or_insert(odom_from_velodyne);
        let theirs = first.inverse() * odom_from_velodyne;
        let dt = (ours.translation.vector - theirs.translation.vector).norm();
        let dr = (ours.rotation.inverse() * theirs.rotation)
            .angle()
            .to_degrees();
        travelled = theirs.translation.vector.norm();
        eprintln!(
            "scan {scan}: ours ({:.3}, {:.3}, {:.3}) theirs ({:.3}, {:.3}, {:.3}): \
             translation difference {dt:.4} m, rotation difference {dr:.4}°, {} ICP steps, \
             {} of {} source points matched",
            ours.translation.x,
            ours.translation.y,
            ours.translation.z,
            theirs.translation.x,
            theirs.translation.y,
            theirs.translation.z,
            stats.iterations,
            stats.correspondences,
            stats.source_points
        );
        worst = worst.max(dt);
    }
    eprintln!("worst translation difference {worst:.4} m over {travelled:.2} m travelled");
    assert!(travelled > 3.0, "the reference moves about 3.6 m");
    assert!(
        worst < BOUND_M,
        "worst per-scan translation difference {worst} m"
    );
}

/// The measured worst per-scan difference (0.036 m, scan 2) with margin.
const BOUND_M: f64 = 0.05;

fn table(names: &[&str], values: Vec<f64>) -> PointTable {
    let width = values.len() / names.len().max(1);
    PointTable {
        names: names.iter().map(|s| s.to_string()).collect(),
        height: 1,
        width,
        values,
    }
}

#[test]
fn bad_scans_are_errors_naming_the_scan() {
    let mut odo = LidarOdometry::new(LidarOdometryConfig::default()).unwrap();
    assert_eq!(
        odo.register(&[]).unwrap_err(),
        LidarOdometryError::EmptyCloud { scan: 0 }
    );
    let err = odo
        .register_table(&table(&["x", "y", "intensity"], vec![10.0, 0.0, 1.0]))
        .unwrap_err();
    assert!(matches!(
        err,
        LidarOdometryError::MissingField { field: "z", .. }
    ));
    assert!(err.to_string().contains("x, y, intensity"), "{err}");
    let err = odo
        .register(&[
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(f64::NAN, 1.0, 0.0),
        ])
        .unwrap_err();
    assert!(
        matches!(
            err,
            LidarOdometryError::NonFinite {
                scan: 0,
                point: 1,
                ..
            }
        ),
        "{err}"
    );
    let err = odo.register(&[Vector3::new(150.0, 0.0, 0.0)]).unwrap_err();
    assert!(
        matches!(err, LidarOdometryError::NothingInRange { .. }),
        "{err}"
    );
    assert!(odo.poses().is_empty(), "a bad scan leaves no pose");
    // The odometry still works after bad scans.
    let (pose, _) = odo.register(&street(3)).unwrap();
    assert_eq!(pose, Isometry3::identity());
    let bad = LidarOdometryConfig {
        min_range: 200.0,
        max_range: 100.0,
        ..LidarOdometryConfig::default()
    };
    assert!(matches!(
        LidarOdometry::new(bad).unwrap_err(),
        LidarOdometryError::Config(m) if m.contains("min_range")
    ));
}

#[test]
fn map_bag_with_lidar_odometry_writes_the_path_of_the_scans() {
    let Some(bag_path) = common::shared("bags/kitti_00_000000-000005.mcap") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("lidar_odometry_map_bag_{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mapping"))
        .args(["map-bag", bag_path.to_str().unwrap(), "--out"])
        .arg(&dir)
        .args(["--lidar-odometry", "--no-objects"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("poses from LiDAR odometry on /velodyne_points (6 clouds)"),
        "{stderr}"
    );
    // path.csv is base_link in the odometry frame; the bag's /odom is base_link too.
    let csv = std::fs::read_to_string(dir.join("path.csv")).unwrap();
    let bag = Bag::open(&bag_path).unwrap();
    let odom = bag.read_all::<bags::Odometry>("/odom").unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 6, "{csv}");
    let first = &odom[0].1.pose.position;
    for (row, (_, o)) in rows.iter().zip(&odom) {
        let (dx, dy) = (
            row[1] - (o.pose.position.x - first.x),
            row[2] - (o.pose.position.y - first.y),
        );
        assert!(
            dx.hypot(dy) < BOUND_M,
            "{row:?} against {:?}",
            o.pose.position
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn lidar_odometry_on_a_planar_scan_bag_is_an_error() {
    let Some(bag_path) = common::shared("bags/fr079.mcap") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("lidar_odometry_fr079_{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mapping"))
        .args(["map-bag", bag_path.to_str().unwrap(), "--out"])
        .arg(&dir)
        .args(["--lidar-odometry", "--max-scans", "3"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("--lidar-odometry needs a PointCloud2 LiDAR topic; the scans are /scan"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
