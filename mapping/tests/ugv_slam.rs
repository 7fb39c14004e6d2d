//! 2D SLAM (`mapping::ugv::slam`) on a simulated corridor loop driven with biased odometry
//! (deterministic, no data needed): the loop closes, closures from scans that were not
//! taken where the robot is are not added (an alias that several scans agree on included,
//! while the revisit's wide-window closure is), and the mapper's regions follow the closure
//! (the second lap adds none, and the batches rebuild the map); and on the real aces.mcap
//! against the Freiburg benchmark's relations (the whole bag, in release with `--ignored`).

mod common;

use bags::{Bag, LaserScan, MessageFilter, TfBuffer};
use mapping::ugv::slam::relations::{Relation, TimedPose, parse_relations, score};
use mapping::ugv::slam::{Pose2, Slam2d, SlamParams};
use mapping::ugv::{RobotProfile, ScanData, UgvMapper};

/// Walls of a 2 m corridor around a 16 × 8 m block, with boxes along the walls (so the
/// corridor is not the same everywhere).
/// A wall: its two end points.
type Wall = ((f64, f64), (f64, f64));

fn world() -> Vec<Wall> {
    let mut w = Vec::new();
    let mut rect = |x0: f64, y0: f64, x1: f64, y1: f64| {
        w.push(((x0, y0), (x1, y0)));
        w.push(((x1, y0), (x1, y1)));
        w.push(((x1, y1), (x0, y1)));
        w.push(((x0, y1), (x0, y0)));
    };
    rect(-10.0, -6.0, 10.0, 6.0);
    rect(-8.0, -4.0, 8.0, 4.0);
    // Boxes against the outer wall, at irregular places.
    for (k, &(x, y)) in [
        (-6.3, -5.7),
        (-1.1, -5.7),
        (4.6, -5.7),
        (9.7, -2.2),
        (9.7, 3.1),
        (2.9, 5.7),
        (-3.8, 5.7),
        (-9.7, 1.4),
        (-9.7, -3.3),
    ]
    .iter()
    .enumerate()
    {
        let s = 0.25 + 0.05 * (k % 3) as f64;
        rect(x - s, y - s, x + s, y + s);
    }
    w
}

/// The range along a beam from `o` at bearing `a` (none beyond 30 m).
fn cast(walls: &[Wall], o: (f64, f64), a: f64) -> f32 {
    let d = (a.cos(), a.sin());
    let mut best = f64::INFINITY;
    for &((x0, y0), (x1, y1)) in walls {
        let e = (x1 - x0, y1 - y0);
        let den = d.0 * e.1 - d.1 * e.0;
        if den.abs() < 1e-12 {
            continue;
        }
        let w = (x0 - o.0, y0 - o.1);
        let t = (w.0 * e.1 - w.1 * e.0) / den;
        let u = (w.0 * d.1 - w.1 * d.0) / den;
        if t > 0.0 && (0.0..=1.0).contains(&u) {
            best = best.min(t);
        }
    }
    if best > 30.0 {
        f32::INFINITY
    } else {
        best as f32
    }
}

/// The true poses of two laps of the corridor at 0.1 m (and 9° in the corners) a scan.
fn drive() -> Vec<Pose2> {
    let corners: [(f64, f64); 4] = [(-9.0, -5.0), (9.0, -5.0), (9.0, 5.0), (-9.0, 5.0)];
    let mut out = Vec::new();
    for lap in 0..2 {
        for side in 0..4 {
            let (a, b) = (corners[side], corners[(side + 1) % 4]);
            let th = (b.1 - a.1).atan2(b.0 - a.0);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let n = (len / 0.1).round() as usize;
            for k in 0..n {
                let s = k as f64 / n as f64;
                out.push(Pose2::new(a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1), th));
            }
            for k in 0..10 {
                out.push(Pose2::new(
                    b.0,
                    b.1,
                    th + (k as f64 + 1.0) * 9f64.to_radians(),
                ));
            }
        }
        let _ = lap;
    }
    out
}

/// Wheel odometry with a scale error and a heading bias, from the true poses.
fn odometry(truth: &[Pose2]) -> Vec<Pose2> {
    let mut odom = vec![truth[0]];
    for k in 1..truth.len() {
        let mut d = truth[k - 1].between(&truth[k]);
        let len = d.x.hypot(d.y);
        d.x *= 1.02;
        d.th = d.th * 1.02 + 0.01 * len;
        let last = *odom.last().unwrap();
        odom.push(last.compose(&d));
    }
    odom
}

/// The ranges seen from `p` (180 beams over 180°, a few mm of deterministic noise).
fn scan(walls: &[Wall], p: &Pose2, k: usize) -> Vec<f32> {
    (0..180)
        .map(|b| {
            let a = -std::f64::consts::FRAC_PI_2 + b as f64 * 1f64.to_radians();
            let noise = (((k * 181 + b * 37) % 17) as f32 - 8.0) * 0.0008;
            cast(walls, (p.x, p.y), p.th + a) + noise
        })
        .collect()
}

fn points(ranges: &[f32]) -> Vec<(f64, f64)> {
    ranges
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite())
        .map(|(b, &r)| {
            let a = -std::f64::consts::FRAC_PI_2 + b as f64 * 1f64.to_radians();
            (r as f64 * a.cos(), r as f64 * a.sin())
        })
        .collect()
}

fn relations(truth: &[Pose2]) -> (Vec<TimedPose>, Vec<Relation>) {
    let timed = |p: &[Pose2]| -> Vec<TimedPose> {
        p.iter()
            .enumerate()
            .map(|(k, q)| TimedPose {
                stamp: k as f64 * 0.2,
                x: q.x,
                y: q.y,
                yaw: Some(q.th),
            })
            .collect()
    };
    let rel = (0..truth.len() - 25)
        .step_by(5)
        .map(|k| Relation {
            t1: k as f64 * 0.2,
            t2: (k + 25) as f64 * 0.2,
            delta: truth[k].between(&truth[k + 25]),
        })
        .collect();
    (timed(truth), rel)
}

/// The loop-closure searches run on a thread of their own and are taken a few keyframes
/// later; what they add must not depend on the thread. A clone of the SLAM has no thread (it
/// runs a search in flight itself when it takes it): cloned at the first keyframe after
/// three quarters and after seven eighths of the loop (a search is in flight from the first
/// search on), each clone driven on to the end ends with the same poses and closures as the
/// original, to the last bit.
#[test]
fn the_slam_ends_the_same_whether_its_searches_ran_on_their_thread_or_not() {
    let walls = world();
    let truth = drive();
    let odom = odometry(&truth);
    let scans: Vec<Vec<(f64, f64)>> = truth
        .iter()
        .enumerate()
        .map(|(k, t)| points(&scan(&walls, t, k)))
        .collect();
    let mut slam = Slam2d::new(SlamParams::default()).unwrap();
    let mut clones: Vec<(usize, Slam2d)> = Vec::new();
    for (k, (o, pts)) in odom.iter().zip(&scans).enumerate() {
        for (_, c) in &mut clones {
            c.add_scan(k as f64 * 0.2, Some(*o), pts).unwrap();
        }
        let u = slam.add_scan(k as f64 * 0.2, Some(*o), pts).unwrap();
        let due = [3 * scans.len() / 4, 7 * scans.len() / 8];
        if u.keyframe.is_some() && due.get(clones.len()).is_some_and(|d| k >= *d) {
            clones.push((k, slam.clone()));
        }
    }
    slam.flush().unwrap();
    assert!(slam.stats().accepted >= 1, "{:?}", slam.stats());
    assert_eq!(clones.len(), 2);
    for (k, mut c) in clones {
        c.flush().unwrap();
        assert_eq!(c.stats(), slam.stats(), "cloned at scan {k}");
        assert_eq!(
            c.keyframe_poses(),
            slam.keyframe_poses(),
            "cloned at scan {k}"
        );
    }
}

#[test]
fn slam_closes_the_corridor_loop_that_biased_odometry_leaves_open() {
    let walls = world();
    let truth = drive();
    let odom = odometry(&truth);
    let mut slam = Slam2d::new(SlamParams::default()).unwrap();
    let mut locals = Vec::new();
    for (k, (t, o)) in truth.iter().zip(&odom).enumerate() {
        let u = slam
            .add_scan(k as f64 * 0.2, Some(*o), &points(&scan(&walls, t, k)))
            .unwrap();
        locals.push((k as f64 * 0.2, u.local));
    }
    slam.flush().unwrap();
    let est: Vec<Pose2> = locals
        .iter()
        .map(|(t, l)| slam.optimized_pose(*t, l))
        .collect();
    let last = truth.len() - 1;
    let odom_err = odom[last].dist(&truth[last]);
    let slam_err = est[last].dist(&truth[last]);
    let st = slam.stats();
    let front = locals[last].1.dist(&truth[last]);
    eprintln!(
        "odometry end error {odom_err:.2} m, front end {front:.2} m, SLAM {slam_err:.3} m; {st:?}"
    );
    assert!(odom_err > 2.0, "the odometry is biased: {odom_err}");
    assert!(st.accepted >= 1, "{st:?}");
    assert!(slam_err < 0.15, "{slam_err}");
    let (_, rel) = relations(&truth);
    let timed: Vec<TimedPose> = est
        .iter()
        .enumerate()
        .map(|(k, q)| TimedPose {
            stamp: k as f64 * 0.2,
            x: q.x,
            y: q.y,
            yaw: Some(q.th),
        })
        .collect();
    let s = score(&timed, &rel, &Pose2::default());
    let (t, r) = (s.translation.unwrap(), s.rotation_deg.unwrap());
    eprintln!("relations: {:.3} m, {:.2}°", t.mean, r.mean);
    // 5 s relations; the corners turn in place with a 2 % turn bias.
    assert!(t.mean < 0.1 && r.mean < 1.0, "{t:?} {r:?}");
    for c in slam.closures() {
        assert!(c.agreement >= SlamParams::default().loop_min_agreement);
    }
}

#[test]
fn closures_from_scans_taken_elsewhere_are_not_added() {
    // As the second lap starts, eight scans come from poses 1.6–2.6 m along the corridor
    // from where the robot is (each a different offset; the corridor's end wall makes the
    // offset visible): their closures disagree with the motion and with each other, so none
    // is added; the true ones after them close the loop.
    let walls = world();
    let truth = drive();
    let odom = odometry(&truth);
    let lap = truth.len() / 2;
    let shifts = [2.0, -1.6, 2.6, -2.2, 1.8, -2.4, 2.2, -1.8];
    // The start of the second lap, where the loop first closes with a wide window.
    let kidnapped = lap..lap + shifts.len();
    let mut slam = Slam2d::new(SlamParams::default()).unwrap();
    let mut wrong = Vec::new();
    let mut locals = Vec::new();
    for (k, (t, o)) in truth.iter().zip(&odom).enumerate() {
        let seen = if kidnapped.contains(&k) {
            t.compose(&Pose2::new(shifts[k - kidnapped.start], 0.0, 0.0))
        } else {
            *t
        };
        let u = slam
            .add_scan(k as f64 * 0.2, Some(*o), &points(&scan(&walls, &seen, k)))
            .unwrap();
        if kidnapped.contains(&k)
            && let Some(id) = u.keyframe
        {
            wrong.push(id);
        }
        locals.push((k as f64 * 0.2, u.local));
    }
    slam.flush().unwrap();
    let st = *slam.stats();
    let last = truth.len() - 1;
    let end = slam.optimized_pose(locals[last].0, &locals[last].1);
    let err = end.dist(&truth[last]);
    eprintln!("kidnapped keyframes {wrong:?}; end error {err:.3} m; {st:?}");
    assert!(wrong.len() >= 3, "{wrong:?}");
    assert!(st.accepted >= 1, "the true closures close the loop: {st:?}");
    for c in slam.closures().iter().filter(|c| c.accepted) {
        assert!(
            !wrong.contains(&c.keyframe),
            "a closure of a scan taken elsewhere was added: {c:?}"
        );
    }
    assert!(st.unconfirmed >= 1, "{st:?}");
    assert!(err < 0.15, "{err}");
}

fn jackal(scan_matching: bool) -> RobotProfile {
    // Scan matching against the grid; `with_slam` replaces it with the SLAM's.
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../profiles/jackal.json");
    let mut p =
        RobotProfile::from_json(&std::fs::read_to_string(&p).unwrap(), "jackal.json").unwrap();
    p.scan_matching = scan_matching;
    p
}

/// The laser poses SLAM gives every scan of `bag` through the mapper, with the relations'
/// frame offset (base_link → laser).
fn map_aces(max_scans: usize) -> Option<(Vec<TimedPose>, Pose2, UgvMapper)> {
    let path = common::shared("bags/aces.mcap")?;
    let bag = Bag::open(&path).unwrap();
    let tf = TfBuffer::from_bag(&bag).unwrap();
    let mut m = UgvMapper::new(jackal(true))
        .unwrap()
        .with_slam(SlamParams::default())
        .unwrap();
    let mut last = 0.0;
    for msg in bag
        .messages(&MessageFilter::all().topics(["/scan"]))
        .take(max_scans)
    {
        let s: LaserScan = msg.decode_as().unwrap();
        let t = s.header.stamp.nanos();
        let pose = tf.lookup("odom", &s.header.frame_id, t).unwrap();
        last = t as f64 * 1e-9;
        m.add_scan(
            last,
            &pose,
            ScanData::Planar {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                range_min: s.range_min,
                range_max: s.range_max,
                ranges: &s.ranges,
            },
        );
        m.poll(last).unwrap();
    }
    m.finish(last).unwrap();
    let laser = Pose2::from_isometry(&tf.lookup("base_link", "laser", 0).unwrap());
    let traj = m
        .trajectory()
        .iter()
        .map(|(t, p)| TimedPose {
            stamp: *t,
            x: p.x,
            y: p.y,
            yaw: Some(p.th),
        })
        .collect();
    Some((traj, laser, m))
}

fn aces_relations() -> Option<Vec<Relation>> {
    let p = common::shared("bags/aces.relations.txt")?;
    Some(parse_relations(&std::fs::read_to_string(&p).unwrap(), "aces.relations.txt").unwrap())
}

/// The benchmark's goal is published 2D SLAM's 0.06 m and 1°; this SLAM reaches about
/// 0.047 m and 0.38°.
#[test]
#[ignore = "whole bag: run in release with --ignored"]
fn aces_relations_through_the_mapper() {
    let (Some(rel), Some((traj, laser, m))) = (aces_relations(), map_aces(usize::MAX)) else {
        return;
    };
    let s = score(&traj, &rel, &laser);
    let (t, r) = (s.translation.unwrap(), s.rotation_deg.unwrap());
    eprintln!(
        "aces: {} relations, translation {:.3} ± {:.3} m, rotation {:.2} ± {:.2}°; {:?}",
        s.used,
        t.mean,
        t.std,
        r.mean,
        r.std,
        m.slam_stats()
    );
    assert!(s.used > 1200);
    assert!(t.mean <= 0.06, "{t:?}");
    assert!(r.mean <= 1.0, "{r:?}");
}

#[test]
fn an_alias_among_the_revisit_is_outvoted_and_the_wide_closure_is_kept() {
    // As the second lap starts (where the loop first closes with a wide window), eight
    // consecutive scans come from 2.2 m further along the corridor: their closures agree
    // with each other (one alias over 0.8 m of driving) but not with the revisit's other
    // closures, which agree over more than a metre: those are added, the alias is not.
    let walls = world();
    let truth = drive();
    let odom = odometry(&truth);
    let lap = truth.len() / 2;
    let kidnapped = lap + 6..lap + 14;
    let mut slam = Slam2d::new(SlamParams::default()).unwrap();
    let mut wrong = Vec::new();
    let mut locals = Vec::new();
    for (k, (t, o)) in truth.iter().zip(&odom).enumerate() {
        let seen = if kidnapped.contains(&k) {
            t.compose(&Pose2::new(2.2, 0.0, 0.0))
        } else {
            *t
        };
        let u = slam
            .add_scan(k as f64 * 0.2, Some(*o), &points(&scan(&walls, &seen, k)))
            .unwrap();
        if kidnapped.contains(&k)
            && let Some(id) = u.keyframe
        {
            wrong.push(id);
        }
        locals.push((k as f64 * 0.2, u.local));
    }
    slam.flush().unwrap();
    let st = *slam.stats();
    let last = truth.len() - 1;
    let end = slam.optimized_pose(locals[last].0, &locals[last].1);
    let err = end.dist(&truth[last]);
    for c in slam.closures() {
        eprintln!(
            "closure kf {} sm {} window {:.2} correction {:.2} alternative {:.2} {:?}",
            c.keyframe, c.submap, c.window_m, c.correction_m, c.alternative, c.outcome
        );
    }
    eprintln!("kidnapped keyframes {wrong:?}; end error {err:.3} m; {st:?}");
    let trust = SlamParams::default().loop_trust_window;
    assert!(!wrong.is_empty(), "{wrong:?}");
    // The alias was searched and matched: the checks had something to reject.
    assert!(
        slam.closures().iter().any(|c| wrong.contains(&c.keyframe)),
        "no closure of a kidnapped keyframe passed the scan checks: {wrong:?}"
    );
    for c in slam.closures().iter().filter(|c| c.accepted) {
        assert!(
            !wrong.contains(&c.keyframe),
            "a closure of a scan taken elsewhere was added: {c:?}"
        );
    }
    assert!(
        slam.closures()
            .iter()
            .any(|c| c.accepted && c.window_m > trust),
        "no wide-window closure was accepted: {st:?}"
    );
    assert!(err < 0.15, "{err}");
}

/// Runs the mapper (with SLAM, or with neither SLAM nor scan matching) over the corridor's
/// two laps with the biased odometry; returns it, the map the emitted batches build on an
/// empty map, and the stamp where the second lap starts.
fn map_corridor(slam: bool) -> (UgvMapper, semantic_map::SemanticMap, f64) {
    let walls = world();
    let truth = drive();
    let odom = odometry(&truth);
    let mut m = UgvMapper::new(jackal(false)).unwrap();
    if slam {
        m.enable_slam(SlamParams::default()).unwrap();
    }
    let mut replica = semantic_map::SemanticMap::new();
    let mut last = 0.0;
    for (k, (t, o)) in truth.iter().zip(&odom).enumerate() {
        last = k as f64 * 0.2;
        let ranges = scan(&walls, t, k);
        let w = m.add_scan(
            last,
            &o.to_isometry(),
            ScanData::Planar {
                angle_min: -std::f32::consts::FRAC_PI_2,
                angle_increment: 1f32.to_radians(),
                range_min: 0.05,
                range_max: 30.0,
                ranges: &ranges,
            },
        );
        assert!(w.is_empty(), "scan {k}: {w:?}");
        if let Some(b) = m.poll(last).unwrap() {
            replica.apply(&b).unwrap();
        }
    }
    if let Some(b) = m.finish(last + 0.2).unwrap() {
        replica.apply(&b).unwrap();
    }
    (m, replica, (truth.len() / 2) as f64 * 0.2)
}

#[test]
fn regions_follow_the_loop_closure_and_the_second_lap_does_not_double_them() {
    let (m, replica, lap) = map_corridor(true);
    assert_eq!(&replica, m.map(), "the batches rebuild the mapper's map");
    let regions: Vec<(f64, f64, f64)> = m
        .map()
        .regions()
        .map(|n| (n.position.x, n.position.y, n.first_seen.unwrap_or(0.0)))
        .collect();
    let second = regions.iter().filter(|r| r.2 > lap + 5.0).count();
    let (plain, _, _) = map_corridor(false);
    let path = |m: &UgvMapper| m.path().iter().map(|s| s.pos).collect::<Vec<_>>();
    let pos = |rs: &[(f64, f64, f64)]| rs.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>();
    let plain_regions: Vec<(f64, f64, f64)> = plain
        .map()
        .regions()
        .map(|n| (n.position.x, n.position.y, n.first_seen.unwrap_or(0.0)))
        .collect();
    let (n, cells, per) =
        mapping::ugv::regions::regions_per_visited_cell(&pos(&regions), &path(&m), 5.0);
    let (pn, pcells, pper) =
        mapping::ugv::regions::regions_per_visited_cell(&pos(&plain_regions), &path(&plain), 5.0);
    eprintln!(
        "SLAM: {n} regions ({second} placed on the second lap), {cells} cells, {per:.2} per cell, \
         {} merged; odometry alone: {pn} regions, {pcells} cells, {pper:.2} per cell",
        m.stats().merged
    );
    // The first lap's chain serves the second: at most a couple of regions are new.
    assert!(second <= 2, "{second} regions placed on the second lap");
    // No two regions of different laps stand within 0.9 spacing of each other.
    let spacing = m.profile().node_spacing;
    for a in &regions {
        for b in &regions {
            let d = (a.0 - b.0).hypot(a.1 - b.1);
            assert!(
                (a.2 - b.2).abs() < 30.0 || d >= 0.9 * spacing,
                "regions at {a:?} and {b:?} ({d:.2} m apart) double each other"
            );
        }
    }
    assert!(per < pper, "{per} vs odometry alone {pper}");
}

#[test]
fn a_profile_with_slam_settings_maps_with_the_slam_and_bad_ones_name_the_field() {
    let on = RobotProfile::from_json(r#"{"robot": "jackal", "slam": {}}"#, "p.json").unwrap();
    let m = UgvMapper::new(on).unwrap();
    assert!(
        m.slam_stats().is_some(),
        "the profile's slam turns the SLAM on"
    );
    let off = RobotProfile::from_json(r#"{"robot": "jackal"}"#, "p.json").unwrap();
    assert!(UgvMapper::new(off).unwrap().slam_stats().is_none());
    let bad = RobotProfile::from_json(r#"{"slam": {"sigma": -1.0}}"#, "p.json").unwrap_err();
    let text = bad.to_string();
    assert!(
        text.contains("p.json") && text.contains("slam") && text.contains("sigma"),
        "{text}"
    );
    let unknown = RobotProfile::from_json(r#"{"slam": {"sigmaa": 0.1}}"#, "p.json").unwrap_err();
    assert!(unknown.to_string().contains("sigmaa"), "{unknown}");
}
