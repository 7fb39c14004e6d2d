//! UGV mapping on the real bags of `../shared/data/bags` (skipped, naming the path, when
//! absent): the first minutes of aces.mcap in the normal suite; the whole of aces.mcap and
//! fr079.mcap in release (`cargo test --release -p mapping --test ugv_real -- --ignored`);
//! KITTI and nuScenes regions on observed ground and clear of cars and buildings; the
//! `map-bag` command's outputs and its warnings on a damaged bag.

mod common;

use std::path::Path;
use std::process::Command;

use bags::{Bag, LaserScan, MessageFilter, PointCloud2, TfBuffer};
use mapping::ugv::eval::{MapEvaluation, evaluate};
use mapping::ugv::{GroundLabels, GroundSegmenter, RobotProfile, ScanData, UgvMapper};
use protocol::to_basestation::{self, DeltaEnvelope, Message};
use semantic_map::{DeltaBatch, SemanticMap};

fn profile(name: &str) -> RobotProfile {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../profiles")
        .join(name);
    RobotProfile::from_json(&std::fs::read_to_string(&p).unwrap(), name).unwrap()
}

struct Run {
    mapper: UgvMapper,
    batches: Vec<DeltaBatch>,
    duration: f64,
    eval: MapEvaluation,
}

/// Maps the first `max` laser scans of `bag` (poses from its TF).
fn map_laser_bag(bag: &Path, max: usize) -> Run {
    let bag = Bag::open(bag).unwrap();
    let tf = TfBuffer::from_bag(&bag).unwrap();
    let p = profile("jackal.json");
    let spacing = p.node_spacing;
    let mut m = UgvMapper::new(p).unwrap();
    let mut batches = Vec::new();
    let (mut first, mut last) = (None, 0.0);
    for msg in bag
        .messages(&MessageFilter::all().topics(["/scan"]))
        .take(max)
    {
        let s: LaserScan = msg.decode_as().unwrap();
        let t = s.header.stamp.nanos();
        let pose = tf.lookup("odom", &s.header.frame_id, t).unwrap();
        let stamp = t as f64 * 1e-9;
        m.add_scan(
            stamp,
            &pose,
            ScanData::Planar {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                range_min: s.range_min,
                range_max: s.range_max,
                ranges: &s.ranges,
            },
        );
        first.get_or_insert(stamp);
        last = stamp;
        if let Some(b) = m.poll(stamp).unwrap() {
            batches.push(b);
        }
    }
    if let Some(b) = m.finish(last).unwrap() {
        batches.push(b);
    }
    let eval = evaluate(m.map(), m.grid(), m.path(), spacing);
    Run {
        mapper: m,
        batches,
        duration: last - first.unwrap_or(last),
        eval,
    }
}

/// The protocol message that carries a batch to the basestation.
fn envelope(batch: &semantic_map::DeltaBatch) -> Message {
    Message::Deltas(DeltaEnvelope {
        batch: batch.clone(),
        created_unix_ns: 0,
        subtask: None,
    })
}

/// The free-space checks on a laser bag; prints the figures.
fn check_laser_run(name: &str, r: &Run, max_breaks: f64) {
    let e = &r.eval;
    let bytes: usize = r
        .batches
        .iter()
        .map(|b| to_basestation::encode(&envelope(b)).len())
        .sum();
    let per_s = bytes as f64 / r.duration.max(1e-9);
    eprintln!("{name}: {e:?}");
    eprintln!(
        "{name}: {} batches, {bytes} B over {:.0} s = {per_s:.1} B/s",
        r.batches.len(),
        r.duration
    );
    assert_eq!(
        e.poses_beyond_limit, 0,
        "{name}: poses farther than 2 × spacing from a region"
    );
    assert_eq!(
        e.edges_through_occupied, 0,
        "{name}: edges through occupied cells"
    );
    assert!(
        (e.path_breaks as f64) <= max_breaks * e.path_pairs as f64,
        "{name}: {} of {} path steps between unconnected regions",
        e.path_breaks,
        e.path_pairs
    );
    assert!(per_s <= 1000.0, "{name}: {per_s} B/s of deltas");
    // The batches rebuild the mapper's map, and survive the wire.
    let mut rebuilt = SemanticMap::new();
    for b in &r.batches {
        let Message::Deltas(back) =
            to_basestation::decode(&to_basestation::encode(&envelope(b))).unwrap()
        else {
            panic!("a delta message decoded as another kind");
        };
        rebuilt.apply(&back.batch).unwrap();
    }
    assert_eq!(&rebuilt, r.mapper.map());
}

#[test]
fn aces_first_minutes() {
    let Some(bag) = common::shared("bags/aces.mcap") else {
        return;
    };
    let r = map_laser_bag(&bag, 800);
    check_laser_run("aces (800 scans)", &r, 0.05);
    assert!(r.eval.regions >= 10);
}

#[test]
#[ignore = "whole bags: run in release with --ignored"]
fn aces_whole_bag() {
    let Some(bag) = common::shared("bags/aces.mcap") else {
        return;
    };
    let r = map_laser_bag(&bag, usize::MAX);
    check_laser_run("aces", &r, 0.0);
    check_whole_bag(&r, 20);
}

/// Whole-bag checks: one component joined along the whole driven path, at most
/// `regions / per_revisit_node` nodes placed while re-driving known ground, and the
/// traversed layer (cells the robot's footprint covered are free) overriding few hits.
fn check_whole_bag(r: &Run, per_revisit_node: usize) {
    let e = &r.eval;
    assert_eq!(e.path_breaks, 0, "{e:?}");
    assert_eq!(e.components, 1, "{e:?}");
    // Growth with area, not time: few nodes are placed while re-driving known corridors.
    assert!(
        e.nodes_added_on_revisits * per_revisit_node <= e.regions,
        "{e:?}"
    );
    assert!(
        e.traversed_overriding_occupied * 20 <= e.traversed_cells,
        "{e:?}"
    );
}

#[test]
#[ignore = "whole bags: run in release with --ignored"]
fn fr079_whole_bag() {
    let Some(bag) = common::shared("bags/fr079.mcap") else {
        return;
    };
    let r = map_laser_bag(&bag, usize::MAX);
    // Drift draws copies of walls across doorways the robot drove through; the traversed
    // layer keeps them free, so the path stays joined. A few nodes are placed while
    // re-driving where joining two sides of a loop needs a node (no loop closure).
    check_laser_run("fr079", &r, 0.0);
    check_whole_bag(&r, 20);
}

/// Maps a 3D bag and checks every region against every cloud: no obstacle point (0.3 m to
/// 2.5 m above the ground, beyond the vehicle's own min_range) within the footprint radius,
/// and ground points within `ground_within` unless the vehicle stood there.
fn check_outdoor(bag_rel: &str, topic: &str, ground_within: f64) {
    let Some(path) = common::shared(bag_rel) else {
        return;
    };
    let bag = Bag::open(&path).unwrap();
    let tf = TfBuffer::from_bag(&bag).unwrap();
    let p = profile("husky_outdoor.json");
    let radius = p.footprint_radius;
    let mut m = UgvMapper::new(p.clone()).unwrap();
    let mut clouds = Vec::new();
    let mut last = 0.0;
    for msg in bag.messages(&MessageFilter::all().topics([topic])) {
        let c: PointCloud2 = msg.decode_as().unwrap();
        let t = c.header.stamp.nanos();
        let pose = tf
            .lookup("odom", &c.header.frame_id, t)
            .unwrap_or_else(|_| nalgebra::Isometry3::identity());
        let height = tf
            .lookup("base_link", &c.header.frame_id, t)
            .ok()
            .map(|i| i.translation.vector.z);
        let pts: Vec<[f32; 3]> = c.points().unwrap().xyz_finite();
        let w = m.add_scan(
            t as f64 * 1e-9,
            &pose,
            ScanData::Cloud {
                points: &pts,
                sensor_height: height,
            },
        );
        assert!(w.is_empty(), "{w:?}");
        last = t as f64 * 1e-9;
        clouds.push((pose, height, pts));
    }
    m.finish(last).unwrap();
    let map = m.map();
    assert!(
        map.regions().count() >= 5,
        "{bag_rel}: {} regions",
        map.regions().count()
    );
    // Label every cloud in the odometry frame.
    let mut seg = GroundSegmenter::new(p.ground.clone());
    let mut obstacles = Vec::new();
    let mut ground = Vec::new();
    for (pose, height, pts) in &clouds {
        let rot = pose.rotation.to_rotation_matrix();
        let level: Vec<[f32; 3]> = pts
            .iter()
            .map(|q| {
                let v = rot * nalgebra::Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64);
                [v.x as f32, v.y as f32, v.z as f32]
            })
            .collect();
        let mut out = GroundLabels::default();
        seg.segment(&level, *height, &mut out);
        let t = pose.translation.vector;
        let min_r = p.ground.min_range as f32;
        for (k, q) in level.iter().enumerate() {
            // Returns closer than min_range are the vehicle itself.
            if q[0].hypot(q[1]) < min_r {
                continue;
            }
            let xy = (t.x + q[0] as f64, t.y + q[1] as f64);
            if out.ground[k] {
                ground.push(xy);
            } else if (0.3..=2.5).contains(&out.height[k]) {
                obstacles.push(xy);
            }
        }
    }
    let near = |set: &[(f64, f64)], x: f64, y: f64, r: f64| {
        set.iter().filter(|p| (p.0 - x).hypot(p.1 - y) <= r).count()
    };
    let mut inside = 0;
    let mut off_ground = 0;
    for n in map.regions() {
        let (x, y) = (n.position.x, n.position.y);
        if near(&obstacles, x, y, radius) > 0 {
            inside += 1;
            eprintln!(
                "{bag_rel}: {} at ({x:.1}, {y:.1}) has obstacle points within {radius} m",
                n.name
            );
        }
        // On the observed ground, or where the vehicle stood (its own blind spot).
        let stood = clouds.iter().any(|(pose, _, _)| {
            let t = pose.translation.vector;
            (t.x - x).hypot(t.y - y) <= p.ground.min_range
        });
        if near(&ground, x, y, ground_within) == 0 && !stood {
            off_ground += 1;
            eprintln!(
                "{bag_rel}: {} at ({x:.1}, {y:.1}) has no ground point within {ground_within} m",
                n.name
            );
        }
    }
    eprintln!(
        "{bag_rel}: {} regions, {} edges; {inside} with obstacle points within {radius} m, {off_ground} without ground points within {ground_within} m",
        map.regions().count(),
        map.region_connections().count()
    );
    assert_eq!(inside, 0, "{bag_rel}: regions inside obstacles");
    assert_eq!(off_ground, 0, "{bag_rel}: regions off the observed ground");
}

#[test]
fn kitti_regions_on_ground_clear_of_obstacles() {
    check_outdoor("bags/kitti_00_000000-000005.mcap", "/velodyne_points", 1.0);
}

#[test]
fn nuscenes_regions_on_ground_clear_of_obstacles() {
    // 32 beams: the rings are up to 2 m apart within 10 m.
    check_outdoor(
        "bags/nuscenes_one_sweep_six_cameras.mcap",
        "/lidar_top",
        2.0,
    );
}

#[test]
fn kitti_ground_fraction_near_patchwork() {
    // Patchwork++ (pypatchworkpp 1.4.1) splits 000000.bin into 72,665 ground and 52,003
    // non-ground points (data README); the per-point comparison is bench/ugv_bench.sh.
    let Some(p) = common::shared("lidar/kitti/000000.bin") else {
        return;
    };
    let bytes = std::fs::read(p).unwrap();
    let pts: Vec<[f32; 3]> = bytes
        .chunks_exact(16)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect();
    let mut seg = GroundSegmenter::new(RobotProfile::default().ground);
    let mut out = GroundLabels::default();
    seg.segment(&pts, Some(1.73), &mut out);
    let g = out.ground_count() as f64;
    eprintln!(
        "KITTI 000000: {g} ground of {} (Patchwork++ 72665)",
        pts.len()
    );
    assert!((g - 72665.0).abs() < 0.05 * 72665.0, "{g}");
    // Unknown sensor height: estimated, same answer within 2 %.
    seg.segment(&pts, None, &mut out);
    assert!((out.ground_count() as f64 - g).abs() < 0.02 * g);
}

fn mapping_bin() -> &'static str {
    env!("CARGO_BIN_EXE_mapping")
}

#[test]
fn map_bag_writes_every_output() {
    let Some(bag) = common::shared("bags/aces.mcap") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("ugv_map_bag_{}", std::process::id()));
    let out = Command::new(mapping_bin())
        .args([
            "map-bag",
            bag.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--max-scans",
            "300",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("regions"), "{stdout}");
    // map.json is a prior map that map-info reads.
    let info = Command::new(mapping_bin())
        .args(["map-info", dir.join("map.json").to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(info.status.success());
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    let map = semantic_map::read_prior_map_file(&dir.join("map.json")).unwrap();
    assert_eq!(
        v["regions"].as_u64().unwrap() as usize,
        map.regions().count()
    );
    assert!(map.regions().count() > 3);
    // deltas.jsonl: one batch a line, rebuilding the same regions and edges.
    let mut rebuilt = SemanticMap::new();
    for line in std::fs::read_to_string(dir.join("deltas.jsonl"))
        .unwrap()
        .lines()
    {
        let b: DeltaBatch = serde_json::from_str(line).unwrap();
        rebuilt.apply(&b).unwrap();
    }
    assert_eq!(rebuilt.regions().count(), map.regions().count());
    assert_eq!(
        rebuilt.region_connections().count(),
        map.region_connections().count()
    );
    // map.png decodes; map.mcap has the marker snapshots.
    let img = image::open(dir.join("map.png")).unwrap();
    assert!(img.width() > 50 && img.height() > 50);
    let mcap = Bag::open(dir.join("map.mcap")).unwrap();
    assert!(mcap.errors().is_empty(), "{:?}", mcap.errors());
    assert!(mcap.topic(mapping::viz::MAP_MARKERS_TOPIC).unwrap().count >= 2);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scans_integrated"], 300);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn map_bag_warns_on_bad_frames_and_time_and_keeps_the_map() {
    use bags::{Header, McapWriter, Odometry, Time};
    let dir = std::env::temp_dir().join(format!("ugv_bad_bag_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("bad.mcap");
    let mut w = McapWriter::create(&bag).unwrap();
    let scan = |frame: &str, t: u64, r: f32| LaserScan {
        header: Header {
            stamp: Time::from_nanos(t),
            frame_id: frame.into(),
        },
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 0.1,
        range_min: 0.1,
        range_max: 20.0,
        ranges: (0..31).map(|k| if k == 5 { f32::NAN } else { r }).collect(),
        ..Default::default()
    };
    for k in 0..40u64 {
        let t = 1_000_000_000 + k * 100_000_000;
        let mut o = Odometry {
            header: Header {
                stamp: Time::from_nanos(t),
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        o.pose.orientation.w = 1.0;
        o.pose.position.x = k as f64 * 0.05;
        w.write("/odom", t, &o).unwrap();
        // Frame "ghost" is unknown; scan 20 is stamped 0.35 s in the past.
        let frame = if k == 10 { "ghost" } else { "base_link" };
        let stamp = if k == 20 { t - 350_000_000 } else { t };
        w.write("/scan", t, &scan(frame, stamp, 3.0)).unwrap();
    }
    w.finish().unwrap();
    let out_dir = dir.join("out");
    let out = Command::new(mapping_bin())
        .args([
            "map-bag",
            bag.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("ghost"), "{stderr}");
    assert!(stderr.contains("time went backwards"), "{stderr}");
    assert!(stderr.contains("NaN"), "{stderr}");
    let map = semantic_map::read_prior_map_file(&out_dir.join("map.json")).unwrap();
    assert!(map.regions().count() >= 1);
    for n in map.regions() {
        assert!(n.position.is_finite());
    }
    // A bag without scans: a clear error naming the bag.
    let empty = dir.join("empty.mcap");
    let mut w = McapWriter::create(&empty).unwrap();
    w.write("/odom", 1, &Odometry::default()).unwrap();
    w.finish().unwrap();
    let out = Command::new(mapping_bin())
        .args([
            "map-bag",
            empty.to_str().unwrap(),
            "--out",
            dir.join("o2").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no LaserScan or PointCloud2 topic"));
    std::fs::remove_dir_all(&dir).ok();
}
