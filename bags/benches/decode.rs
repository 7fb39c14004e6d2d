//! Decode throughput on the shared real bags: open (read + index) and decode every message to
//! its typed struct, best of several runs. Prints one JSON line per bag. Run with
//! `cargo bench -p bags --bench decode` (or `bags/benches/compare.sh` for the side-by-side
//! comparison with the Python `mcap` + `mcap-ros2-support` reader).

use std::path::PathBuf;
use std::time::Instant;

use bags::*;

fn decode_all(bag: &Bag) -> (usize, usize, usize) {
    let (mut n, mut bytes, mut points) = (0, 0, 0);
    for m in bag.messages(&MessageFilter::all()) {
        n += 1;
        bytes += m.data.len();
        match m.topic.type_name.as_str() {
            "sensor_msgs/msg/LaserScan" => {
                points += m.decode_as::<LaserScan>().unwrap().ranges.len()
            }
            "nav_msgs/msg/Odometry" => drop(m.decode_as::<Odometry>().unwrap()),
            "tf2_msgs/msg/TFMessage" => drop(m.decode_as::<TfMessage>().unwrap()),
            "sensor_msgs/msg/PointCloud2" => {
                points += m.decode_as::<PointCloud2>().unwrap().point_count()
            }
            "sensor_msgs/msg/CompressedImage" => drop(m.decode_as::<CompressedImage>().unwrap()),
            _ => drop(m.decode().unwrap()),
        }
    }
    (n, bytes, points)
}

fn main() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/bags");
    let runs: usize = std::env::var("BAGS_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    for name in [
        "aces.mcap",
        "fr079.mcap",
        "kitti_00_000000-000005.mcap",
        "nuscenes_one_sweep_six_cameras.mcap",
    ] {
        let p = dir.join(name);
        if !p.exists() {
            eprintln!("SKIP: {} is missing", p.display());
            continue;
        }
        let mut best = f64::INFINITY;
        let mut best_points = f64::INFINITY;
        let (mut best_open, mut best_dyn) = (f64::INFINITY, f64::INFINITY);
        let mut out = (0, 0, 0);
        for _ in 0..runs {
            let t = Instant::now();
            let bag = Bag::open(&p).unwrap();
            out = decode_all(&bag);
            best = best.min(t.elapsed().as_secs_f64());
            // Unpacking every cloud to named fields (not part of the Python comparison).
            let t = Instant::now();
            for m in bag.messages(&MessageFilter::all()) {
                if m.topic.type_name == "sensor_msgs/msg/PointCloud2" {
                    std::hint::black_box(m.decode_as::<PointCloud2>().unwrap().points().unwrap());
                }
            }
            best_points = best_points.min(t.elapsed().as_secs_f64());
            // Breakdown: open (read + index) alone, and dynamic (schema-driven) decoding alone.
            let t = Instant::now();
            let bag = Bag::open(&p).unwrap();
            best_open = best_open.min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            for m in bag.messages(&MessageFilter::all()) {
                std::hint::black_box(m.decode().unwrap());
            }
            best_dyn = best_dyn.min(t.elapsed().as_secs_f64());
        }
        let (n, bytes, _) = out;
        println!(
            "{{\"impl\":\"rust-bags\",\"bag\":\"{name}\",\"messages\":{n},\"mb\":{:.3},\"seconds\":{best:.5},\"msgs_per_s\":{:.0},\"mb_per_s\":{:.1},\"cloud_points_seconds\":{best_points:.5},\"open_seconds\":{best_open:.5},\"dynamic_decode_seconds\":{best_dyn:.5}}}",
            bytes as f64 / 1e6,
            n as f64 / best,
            bytes as f64 / 1e6 / best
        );
    }
}
