//! UGV mapping on synthetic data: ground segmentation on slopes, curbs and cars; the grid,
//! the distance transform, the mapper on a simulated corridor loop, delta batches, and bad
//! input (NaN/inf, empty scans, time going back, odometry jumps).

use mapping::ugv::eval::evaluate;
use mapping::ugv::grid::{CellState, OccupancyGrid, distance_transform};
use mapping::ugv::{
    GroundLabels, GroundParams, GroundSegmenter, MapWarning, RobotProfile, ScanData, UgvMapper,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use semantic_map::{DeltaOp, SemanticMap};

/// A wall: two end points.
type Wall = ((f64, f64), (f64, f64));

/// Walls of a 20 m × 12 m rectangular corridor loop (outer and inner rectangles, 2 m wide).
fn walls() -> Vec<Wall> {
    let rect = |x0: f64, y0: f64, x1: f64, y1: f64| {
        vec![
            ((x0, y0), (x1, y0)),
            ((x1, y0), (x1, y1)),
            ((x1, y1), (x0, y1)),
            ((x0, y1), (x0, y0)),
        ]
    };
    let mut w = rect(-1.0, -1.0, 21.0, 13.0);
    w.extend(rect(1.0, 1.0, 19.0, 11.0));
    w
}

fn ray(o: (f64, f64), a: f64, walls: &[Wall], max: f64) -> f64 {
    let d = (a.cos(), a.sin());
    let mut best = f64::INFINITY;
    for &((x1, y1), (x2, y2)) in walls {
        let e = (x2 - x1, y2 - y1);
        let den = d.0 * e.1 - d.1 * e.0;
        if den.abs() < 1e-12 {
            continue;
        }
        let w = (x1 - o.0, y1 - o.1);
        let t = (w.0 * e.1 - w.1 * e.0) / den;
        let u = (w.0 * d.1 - w.1 * d.0) / den;
        if t > 0.0 && (0.0..=1.0).contains(&u) {
            best = best.min(t);
        }
    }
    if best > max { f64::INFINITY } else { best }
}

fn pose(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

/// The loop's centre line, one pose every 0.1 m, driven `laps` times.
fn loop_path(laps: usize) -> Vec<(f64, f64, f64)> {
    let corners: [(f64, f64); 5] = [
        (0.0, 0.0),
        (20.0, 0.0),
        (20.0, 12.0),
        (0.0, 12.0),
        (0.0, 0.0),
    ];
    let mut out = Vec::new();
    for _ in 0..laps {
        for w in corners.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let yaw = (b.1 - a.1).atan2(b.0 - a.0);
            let n = (len / 0.1) as usize;
            // Turn on the spot first, 9° a step.
            if let Some(&(_, _, prev)) = out.last() {
                let mut d: f64 = yaw - prev;
                d = (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                for k in 1..10 {
                    out.push((a.0, a.1, prev + d * k as f64 / 10.0));
                }
            }
            for k in 0..n {
                let t = k as f64 / n as f64;
                out.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), yaw));
            }
        }
    }
    out
}

fn scan_at(x: f64, y: f64, yaw: f64) -> Vec<f32> {
    let w = walls();
    (0..181)
        .map(|k| {
            let a = -std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / 180.0;
            ray((x, y), yaw + a, &w, 30.0) as f32
        })
        .collect()
}

fn planar(ranges: &[f32]) -> ScanData<'_> {
    ScanData::Planar {
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_increment: std::f32::consts::PI / 180.0,
        range_min: 0.05,
        range_max: 30.0,
        ranges,
    }
}

/// Runs the mapper over `path` (one scan per pose, 0.05 s apart); returns the mapper and
/// the map built by applying every emitted batch to an empty map.
fn drive(path: &[(f64, f64, f64)]) -> (UgvMapper, SemanticMap, Vec<semantic_map::DeltaBatch>) {
    let mut m = UgvMapper::new(RobotProfile::default()).unwrap();
    let mut replica = SemanticMap::new();
    let mut batches = Vec::new();
    for (i, &(x, y, yaw)) in path.iter().enumerate() {
        let t = i as f64 * 0.05;
        let r = scan_at(x, y, yaw);
        let w = m.add_scan(t, &pose(x, y, yaw), planar(&r));
        assert!(w.is_empty(), "{w:?}");
        if let Some(b) = m.poll(t).unwrap() {
            replica.apply(&b).unwrap();
            batches.push(b);
        }
    }
    let end = path.len() as f64 * 0.05;
    if let Some(b) = m.finish(end).unwrap() {
        replica.apply(&b).unwrap();
        batches.push(b);
    }
    (m, replica, batches)
}

#[test]
fn corridor_loop_is_covered_connected_and_clear() {
    let path = loop_path(1);
    let (m, replica, batches) = drive(&path);
    let map = m.map();
    assert_eq!(&replica, map, "batches rebuild the mapper's map");
    let ev = evaluate(map, m.grid(), m.path(), 2.0);
    eprintln!("{ev:?}");
    assert!(ev.regions >= 20, "{ev:?}");
    assert_eq!(ev.poses_beyond_limit, 0, "{ev:?}");
    assert!(ev.max_pose_to_region <= 2.0 + 1e-9, "{ev:?}");
    assert_eq!(ev.components, 1, "{ev:?}");
    assert_eq!(ev.path_breaks, 0, "{ev:?}");
    assert_eq!(ev.edges_through_occupied, 0, "{ev:?}");
    // Regions are inside the corridor, away from the walls.
    for n in map.regions() {
        let (x, y) = (n.position.x, n.position.y);
        let in_corridor = (-1.0..=21.0).contains(&x)
            && (-1.0..=13.0).contains(&y)
            && !((1.0..=19.0).contains(&x) && (1.0..=11.0).contains(&y));
        assert!(
            in_corridor,
            "{} at ({x}, {y}) is outside the corridor",
            n.name
        );
    }
    // Sequence numbers run 1, 2, 3 …; robot location follows the robot.
    for (i, b) in batches.iter().enumerate() {
        assert_eq!(b.seq, i as u64 + 1);
        assert_eq!(b.robot, "jackal");
    }
    assert!(map.robot_location("jackal").is_some());
}

#[test]
fn driving_the_loop_again_adds_no_nodes() {
    let one = drive(&loop_path(1)).0.map().regions().count();
    let (m, _, batches) = drive(&loop_path(3));
    let three = m.map().regions().count();
    eprintln!("regions after 1 lap {one}, after 3 laps {three}");
    assert!(three <= one + 1, "1 lap {one} regions, 3 laps {three}");
    // The later laps send only robot moves.
    let lap = loop_path(1).len() as f64 * 0.05;
    let adds: usize = batches
        .iter()
        .filter(|b| b.stamp > lap + 5.0)
        .flat_map(|b| &b.ops)
        .filter(|op| matches!(op, DeltaOp::AddNodes(_)))
        .count();
    assert!(adds <= 1, "{adds} add_nodes ops on laps 2-3");
}

#[test]
fn batches_are_minimal_diffs() {
    let (_, _, batches) = drive(&loop_path(1));
    let mut map = SemanticMap::new();
    for b in &batches {
        let before = map.clone();
        map.apply(b).unwrap();
        let d = semantic_map::diff::diff(&before, &map, &b.robot, b.seq, b.stamp);
        assert_eq!(
            d.op_count(),
            b.op_count(),
            "batch {} is not minimal:\n{b:?}\n{d:?}",
            b.seq
        );
    }
}

#[test]
fn bad_input_warns_and_keeps_the_map() {
    let mut m = UgvMapper::new(RobotProfile::default()).unwrap();
    let r = scan_at(0.0, 0.0, 0.0);
    assert!(m.add_scan(1.0, &pose(0.0, 0.0, 0.0), planar(&r)).is_empty());
    m.poll(1.0).unwrap();
    let before = m.map().clone();
    // NaN and -inf ranges: dropped with a warning, the rest used.
    let mut bad = r.clone();
    bad[3] = f32::NAN;
    bad[7] = f32::NEG_INFINITY;
    let w = m.add_scan(1.1, &pose(0.0, 0.0, 0.0), planar(&bad));
    assert_eq!(w, vec![MapWarning::NonFinitePoints { count: 2 }]);
    // Empty scan.
    let w = m.add_scan(1.2, &pose(0.0, 0.0, 0.0), planar(&[]));
    assert_eq!(w, vec![MapWarning::EmptyScan]);
    // Time going backwards: skipped.
    let w = m.add_scan(0.5, &pose(0.0, 0.0, 0.0), planar(&r));
    assert!(matches!(w[..], [MapWarning::TimeBackwards { .. }]), "{w:?}");
    // NaN pose: skipped.
    let w = m.add_scan(1.3, &pose(f64::NAN, 0.0, 0.0), planar(&r));
    assert_eq!(w, vec![MapWarning::BadPose]);
    // An odometry jump of 50 m: removed, the robot continues where it was.
    let r2 = scan_at(0.1, 0.0, 0.0);
    let w = m.add_scan(1.4, &pose(50.0, 0.0, 0.0), planar(&r2));
    assert!(matches!(w[..], [MapWarning::OdometryJump { .. }]), "{w:?}");
    let p = m.robot_position().unwrap();
    assert!(p.0.abs() < 0.5 && p.1.abs() < 0.5, "{p:?}");
    // The next step continues from the corrected pose.
    let w = m.add_scan(1.5, &pose(50.1, 0.0, 0.0), planar(&r2));
    assert!(w.is_empty(), "{w:?}");
    assert!((m.robot_position().unwrap().0 - 0.1).abs() < 1e-6);
    // A 3D cloud with NaN/inf points and an empty cloud.
    let pts = vec![
        [f32::NAN, 0.0, 0.0],
        [f32::INFINITY, 1.0, 1.0],
        [5.0, 0.0, -0.3],
        [5.0, 0.5, 1.0],
    ];
    let w = m.add_scan(
        1.6,
        &pose(50.1, 0.0, 0.0),
        ScanData::Cloud {
            points: &pts,
            sensor_height: Some(0.3),
        },
    );
    assert_eq!(w, vec![MapWarning::NonFinitePoints { count: 2 }]);
    let w = m.add_scan(
        1.7,
        &pose(50.1, 0.0, 0.0),
        ScanData::Cloud {
            points: &[],
            sensor_height: None,
        },
    );
    assert_eq!(w, vec![MapWarning::EmptyScan]);
    assert_eq!(m.stats().skipped, 2);
    // The map the batches built is still valid and only grew.
    if let Some(b) = m.poll(10.0).unwrap() {
        let mut check = before.clone();
        check.apply(&b).unwrap();
    }
    for n in before.regions() {
        assert!(m.map().contains(&n.name));
    }
    for n in m.map().regions() {
        assert!(n.position.is_finite());
    }
}

#[test]
fn profile_errors_name_the_file_and_field() {
    let e = RobotProfile::from_json(r#"{"node_spacing": -1}"#, "p.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("p.json") && e.contains("node_spacing"), "{e}");
    let e = RobotProfile::from_json(r#"{"spacing": 2}"#, "q.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("q.json") && e.contains("spacing"), "{e}");
    let e = RobotProfile::from_json(r#"{"robot": "bad name"}"#, "r.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("robot"), "{e}");
    let p = RobotProfile::from_json(r#"{"footprint_radius": 0.5}"#, "s.json").unwrap();
    assert_eq!(p.footprint_radius, 0.5);
    assert_eq!(p.node_spacing, RobotProfile::default().node_spacing);
    for f in ["jackal.json", "husky_outdoor.json"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../profiles")
            .join(f);
        RobotProfile::from_json(&std::fs::read_to_string(&path).unwrap(), f).unwrap();
    }
}

/// A 60 m × 60 m scene seen from a sensor 1.7 m up: a 10 % ramp, a 12 cm curb, a car.
fn scene() -> (Vec<[f32; 3]>, Vec<bool>) {
    let mut pts = Vec::new();
    let mut truth = Vec::new();
    let ground_z = |x: f32, y: f32| -> f32 {
        let ramp = if x > 10.0 { 0.1 * (x - 10.0) } else { 0.0 };
        let curb = if y > 8.0 { 0.12 } else { 0.0 };
        -1.7 + ramp + curb
    };
    let mut s = 0.37f32;
    let mut rnd = || {
        s = (s * 9301.0 + 49297.0) % 233280.0;
        s / 233280.0 - 0.5
    };
    let mut x = -30.0;
    while x < 30.0 {
        let mut y = -30.0;
        while y < 30.0 {
            let under_car = (5.0..9.5).contains(&x) && (-4.0..-2.0).contains(&y);
            if !under_car {
                pts.push([x, y, ground_z(x, y) + 0.02 * rnd()]);
                truth.push(true);
            }
            y += 0.25;
        }
        x += 0.25;
    }
    // The car: body from 0.3 m to 1.5 m above the road.
    let mut x = 5.0;
    while x < 9.5 {
        let mut z = 0.3;
        while z < 1.5 {
            for y in [-4.0, -2.0] {
                pts.push([x, y, ground_z(x, y) + z]);
                truth.push(false);
            }
            z += 0.1;
        }
        let mut y = -4.0;
        while y < -2.0 {
            pts.push([x, y, ground_z(x, y) + 1.5]);
            truth.push(false);
            y += 0.1;
        }
        x += 0.1;
    }
    (pts, truth)
}

#[test]
fn ground_follows_ramps_and_curbs_and_skips_cars() {
    let (pts, truth) = scene();
    let mut seg = GroundSegmenter::new(GroundParams::default());
    let mut out = GroundLabels::default();
    for sh in [Some(1.7), None] {
        seg.segment(&pts, sh, &mut out);
        let r2 = |p: &[f32; 3]| p[0] * p[0] + p[1] * p[1];
        let mut wrong = 0;
        let mut n = 0;
        for (i, p) in pts.iter().enumerate() {
            if r2(p) < 2.7 * 2.7 || p[0].abs() > 29.0 || p[1].abs() > 29.0 {
                continue;
            }
            n += 1;
            if out.ground[i] != truth[i] {
                wrong += 1;
            }
        }
        let car_wrong = pts
            .iter()
            .zip(&truth)
            .zip(&out.ground)
            .filter(|((_, t), g)| !**t && **g)
            .count();
        eprintln!("sensor height {sh:?}: {wrong} of {n} wrong, {car_wrong} car points as ground");
        assert!((wrong as f64) < 0.01 * n as f64, "{wrong} of {n} wrong");
        assert_eq!(car_wrong, 0);
    }
    // NaN/inf and empty input.
    seg.segment(
        &[[f32::NAN, 0.0, 0.0], [1e30, 0.0, f32::INFINITY]],
        None,
        &mut out,
    );
    assert_eq!(out.non_finite, 2);
    assert!(!out.ground[0] && !out.ground[1]);
    seg.segment(&[], None, &mut out);
    assert!(out.ground.is_empty());
}

#[test]
fn grid_casts_rays_and_bounds_memory() {
    let mut g = OccupancyGrid::new(0.1, 16, 8);
    g.cast((0.05, 0.05), (2.05, 0.05), true);
    // One stray return is not an obstacle; two are.
    assert_eq!(g.state_at(2.05, 0.05), CellState::Unknown);
    g.cast((0.05, 0.05), (2.05, 0.05), true);
    assert_eq!(g.state_at(2.05, 0.05), CellState::Occupied);
    for _ in 0..2 {
        g.cast((0.05, 0.05), (2.05, 0.05), true);
    }
    assert_eq!(g.state_at(1.0, 0.05), CellState::Free);
    assert_eq!(g.state_at(1.0, 1.0), CellState::Unknown);
    for k in 0..40 {
        let x = k as f64 * 2.0;
        for _ in 0..3 {
            g.cast((x, 0.05), (x + 1.5, 0.05), true);
        }
        g.evict_far_from(x, 0.0);
        assert!(g.tile_count() <= 8 + 2, "{} tiles", g.tile_count());
    }
    assert!(g.evicted_tiles() > 0);
    assert_eq!(g.state_at(79.0, 0.05), CellState::Free);
}

#[test]
fn traversed_cells_stay_free_and_are_counted() {
    let mut g = OccupancyGrid::new(0.1, 16, 8);
    let wall = g.cell_of(2.05, 0.05);
    for _ in 0..3 {
        g.cast((0.05, 0.05), (2.05, 0.05), true);
    }
    assert_eq!(g.state(wall), CellState::Occupied);
    // The robot's body covered the cell: free, whatever hits say now or later.
    g.mark_traversed(wall);
    assert!(g.is_traversed(wall));
    for _ in 0..5 {
        g.cast((0.05, 0.05), (2.05, 0.05), true);
    }
    assert_eq!(g.state(wall), CellState::Free);
    assert_eq!(g.raw_state(wall), CellState::Occupied);
    assert_eq!(g.traversed_counts(), (1, 1));
    let view = g.view(g.cell_of(1.55, -0.45), 10, 10);
    assert_eq!(view.state_at(2.05, 0.05), CellState::Free);
    assert!(view.clearance_at(2.05, 0.05).is_infinite());
    assert_eq!(g.counts().1, 0);
}

#[test]
fn distance_transform_matches_brute_force() {
    let (w, h) = (37, 23);
    let mut state = vec![CellState::Free; w * h];
    let mut s = 7u32;
    for c in state.iter_mut() {
        s = s.wrapping_mul(1103515245).wrapping_add(12345);
        if (s >> 16).is_multiple_of(17) {
            *c = CellState::Occupied;
        }
    }
    let d = distance_transform(&state, w, h, 0.1);
    for y in 0..h {
        for x in 0..w {
            let mut best = f64::INFINITY;
            for j in 0..h {
                for i in 0..w {
                    if state[j * w + i] == CellState::Occupied {
                        let dd =
                            ((x as f64 - i as f64).powi(2) + (y as f64 - j as f64).powi(2)).sqrt();
                        best = best.min(dd);
                    }
                }
            }
            let expect = (best * 0.1 - 0.05).max(0.0);
            assert!(
                (d[y * w + x] as f64 - expect).abs() < 1e-4,
                "({x},{y}): {} vs {expect}",
                d[y * w + x]
            );
        }
    }
}
