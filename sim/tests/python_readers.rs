//! A recorded bag of each platform opens with the Python `mcap` + `mcap-ros2-support`
//! readers, every message decoding. Installs the packages with pip when missing; skips loudly
//! when Python or pip is unavailable.

use std::process::Command;

use behaviors::team::Platform;
use sim::{RecordOptions, WorldSpec};

fn python_ready() -> bool {
    let ok = |args: &[&str]| {
        Command::new("python3")
            .args(args)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if ok(&["-c", "import mcap, mcap_ros2.decoder"]) {
        return true;
    }
    eprintln!("installing mcap and mcap-ros2-support with pip");
    ok(&[
        "-m",
        "pip",
        "install",
        "-q",
        "mcap==1.6.0",
        "mcap-ros2-support==0.6.0",
    ]) && ok(&["-c", "import mcap, mcap_ros2.decoder"])
}

#[test]
fn every_platform_bag_opens_in_python() {
    if !python_ready() {
        eprintln!("SKIPPED: python3 with mcap + mcap-ros2-support is not available (pip failed)");
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for p in [
        Platform::Jackal,
        Platform::Husky,
        Platform::Spot,
        Platform::Uav,
    ] {
        let path = dir.path().join(format!("{p}.mcap"));
        let opts = RecordOptions {
            platform: p,
            duration: if p == Platform::Uav { 3.0 } else { 1.0 },
            seed: 1,
            drift: 1.0,
        };
        sim::record(WorldSpec::builtin("yard").unwrap(), &opts, &path).unwrap();
        paths.push(path);
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_bags.py");
    let out = Command::new("python3")
        .arg(script)
        .args(&paths)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let reports: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(reports.len(), 4);
    let has = |r: &serde_json::Value, t: &str| r["counts"][t].as_u64().unwrap_or(0) > 0;
    for r in &reports {
        for t in ["/odom", "/tf", "/tf_static", "/ground_truth/pose"] {
            assert!(has(r, t), "{}: no {t}", r["bag"]);
        }
    }
    let (j, h, s, u) = (&reports[0], &reports[1], &reports[2], &reports[3]);
    assert!(has(j, "/lidar/points") && has(j, "/scan") && has(j, "/camera/detections"));
    assert_eq!(j["types"]["/lidar/points"], "sensor_msgs/msg/PointCloud2");
    assert_eq!(j["types"]["/camera/detections"], "std_msgs/msg/String");
    assert!(j["checks"]["cloud_points"].as_u64().unwrap() > 1000);
    assert!(has(h, "/lidar/points") && !has(h, "/camera/color/image_raw"));
    assert!(!has(s, "/lidar/points") && has(s, "/camera/depth/image_rect"));
    assert_eq!(s["checks"]["depth_encoding"], "32FC1");
    assert!(has(u, "/overhead/labels") && has(u, "/gps/fix") && has(u, "/imu/data"));
    assert_eq!(u["types"]["/gps/fix"], "sensor_msgs/msg/NavSatFix");
    assert!(u["checks"]["labels"].as_array().unwrap().len() >= 2);
    eprintln!("{text}");
}
