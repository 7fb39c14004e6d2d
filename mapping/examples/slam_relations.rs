//! Scores trajectories against the Freiburg SLAM benchmark's relations and, on request,
//! runs the 2D SLAM alone over a laser bag.
//!
//! ```sh
//! slam_relations --relations ../shared/data/bags/aces.relations.txt \
//!     --bag ../shared/data/bags/aces.mcap [--odometry] [--slam OUT.csv [--params P.json]] \
//!     [NAME=path.csv ...] [--density NAME=DIR ...]
//! ```
//!
//! `--odometry` scores the bag's raw wheel odometry (`/odom`, base_link); `--slam OUT.csv`
//! runs `Slam2d` with its default settings (or those of `--params`, a JSON
//! object of `SlamParams` fields) over the bag's `/scan` and odometry, writes the
//! laser's pose per scan to OUT.csv, the loop closures to OUT.closures.csv and every other
//! hit of each keyframe in the map frame to OUT.points.csv, and scores it; each `NAME=path.csv` (e.g. `map-bag`'s)
//! is scored as given. Trajectories with a heading are taken from the laser to base_link
//! with the bag's static transform; those without one get the length metric only.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use bags::{Bag, LaserScan, MessageFilter, Odometry, TfBuffer};
use mapping::ugv::slam::relations::{
    ErrorStats, RelationScore, TimedPose, parse_path_csv, parse_relations, score,
};
use mapping::ugv::slam::{Pose2, Slam2d, SlamParams};

fn odometry(bag: &Bag) -> Result<Vec<TimedPose>> {
    let topic = bag
        .topics()
        .iter()
        .find(|t| t.type_name == "nav_msgs/msg/Odometry")
        .map(|t| t.name.clone())
        .context("the bag has no nav_msgs/msg/Odometry topic")?;
    let mut out = Vec::new();
    for m in bag.messages(&MessageFilter::all().topics([topic.as_str()])) {
        let o: Odometry = m
            .decode_as()
            .with_context(|| format!("{topic} at {} ns", m.log_time))?;
        let q = o.pose.orientation;
        let yaw = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
        out.push(TimedPose {
            stamp: o.header.stamp.nanos() as f64 * 1e-9,
            x: o.pose.position.x,
            y: o.pose.position.y,
            yaw: Some(yaw),
        });
    }
    out.sort_by(|a, b| a.stamp.total_cmp(&b.stamp));
    Ok(out)
}

fn run_slam(bag: &Bag, tf: &TfBuffer, out: &PathBuf, params: SlamParams) -> Result<Vec<TimedPose>> {
    let mut slam = Slam2d::new(params)?;
    let mut path = Vec::new();
    let started = std::time::Instant::now();
    let (mut first, mut last) = (None, 0.0);
    for m in bag.messages(&MessageFilter::all().topics(["/scan"])) {
        let s: LaserScan = m.decode_as()?;
        let t = s.header.stamp.nanos();
        let odom = tf
            .lookup("odom", &s.header.frame_id, t)
            .ok()
            .map(|p| Pose2::from_isometry(&p));
        let pts: Vec<(f64, f64)> = s
            .ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r > s.range_min && **r < s.range_max)
            .map(|(k, &r)| {
                let a = (s.angle_min + s.angle_increment * k as f32) as f64;
                (r as f64 * a.cos(), r as f64 * a.sin())
            })
            .collect();
        let stamp = t as f64 * 1e-9;
        first.get_or_insert(stamp);
        last = stamp;
        let u = slam.add_scan(stamp, odom, &pts)?;
        path.push((stamp, u.local));
    }
    slam.flush()?;
    let elapsed = started.elapsed().as_secs_f64();
    let st = slam.stats();
    eprintln!(
        "slam: {} scans, {} keyframes, {} submaps, {} matched; closures: {} searches, {} found, {} rejected by agreement, {} degenerate, {} ambiguous, {} inconsistent, {} accepted ({} wide-window ones set aside, {} confirmed, {} unconfirmed); {} optimisations; {:.1} s ({:.0}x real time), {:.1} MB held",
        st.scans,
        st.keyframes,
        st.submaps,
        st.matched,
        st.searches,
        st.found,
        st.rejected_agreement,
        st.rejected_degenerate,
        st.rejected_ambiguous,
        st.rejected_inconsistent,
        st.accepted,
        st.pending,
        st.confirmed,
        st.unconfirmed,
        st.optimizations,
        elapsed,
        (last - first.unwrap_or(last)) / elapsed,
        slam.memory_bytes() as f64 / 1e6
    );
    let mut csv = String::from("stamp,x,y,yaw\n");
    let mut out_path = Vec::new();
    for (stamp, local) in path {
        let p = slam.optimized_pose(stamp, &local);
        csv.push_str(&format!("{stamp:.6},{:.4},{:.4},{:.6}\n", p.x, p.y, p.th));
        out_path.push(TimedPose {
            stamp,
            x: p.x,
            y: p.y,
            yaw: Some(p.th),
        });
    }
    std::fs::write(out, csv).with_context(|| format!("writing {}", out.display()))?;
    let points = out.with_extension("points.csv");
    let mut text = String::from("stamp,x,y\n");
    for (k, g) in slam.keyframes().iter().zip(slam.keyframe_poses()) {
        for &q in k.points().iter().step_by(2) {
            let (x, y) = g.apply(q);
            text.push_str(&format!("{:.2},{x:.3},{y:.3}\n", k.stamp));
        }
    }
    std::fs::write(&points, text).with_context(|| format!("writing {}", points.display()))?;
    let closures = out.with_extension("closures.csv");
    let mut text = String::from(
        "stamp,anchor_stamp,keyframe,submap,score,agreement,constraint,correction_m,window_m,alternative,graph_distance_m,rel_x,rel_y,rel_yaw,accepted,outcome,error\n",
    );
    for c in slam.closures() {
        text.push_str(&format!(
            "{:.3},{:.3},{},{},{:.3},{:.3},{:.3},{:.3},{:.2},{:.3},{:.1},{:.4},{:.4},{:.5},{},{:?},{:.2}\n",
            c.stamp,
            slam.keyframes()[c.anchor].stamp,
            c.keyframe,
            c.submap,
            c.score,
            c.agreement,
            c.constraint,
            c.correction_m,
            c.window_m,
            c.alternative,
            c.graph_distance_m,
            c.relative[0],
            c.relative[1],
            c.relative[2],
            c.accepted,
            c.outcome,
            c.error
        ));
    }
    std::fs::write(&closures, text).with_context(|| format!("writing {}", closures.display()))?;
    Ok(out_path)
}

fn stats(s: &ErrorStats, unit: &str) -> String {
    format!("{:.3} ± {:.3} {unit} (max {:.2})", s.mean, s.std, s.max)
}

fn print(name: &str, s: &RelationScore) {
    let tr = s
        .translation
        .as_ref()
        .map_or("n/a (no heading)".into(), |t| stats(t, "m"));
    let rot = s
        .rotation_deg
        .as_ref()
        .map_or("n/a".into(), |t| stats(t, "°"));
    println!(
        "{name:<24} relations {:>4} (skipped {:>3})  translation {tr}  rotation {rot}",
        s.used, s.skipped
    );
    println!(
        "{:<24} length diff {}  (< 5 s: {:.3} m over {}, ≥ 5 s: {:.2} m over {}){}",
        "",
        stats(&s.length, "m"),
        s.length_short.mean,
        s.length_short.count,
        s.length_long.mean,
        s.length_long.count,
        s.translation_long
            .as_ref()
            .map_or(String::new(), |t| format!(
                "; translation ≥ 5 s: {:.3} m",
                t.mean
            ))
    );
}

/// Regions per visited 5 m cell of a `map-bag` output directory (map.json, path.csv).
fn print_density(name: &str, dir: &std::path::Path) -> Result<()> {
    let map = semantic_map::read_prior_map_file(&dir.join("map.json"))
        .with_context(|| format!("reading {}", dir.join("map.json").display()))?;
    let p = dir.join("path.csv");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let path: Vec<(f64, f64)> = parse_path_csv(&text, &p.display().to_string())?
        .iter()
        .map(|q| (q.x, q.y))
        .collect();
    let regions: Vec<(f64, f64)> = map
        .nodes()
        .filter(|n| n.kind == semantic_map::NodeKind::Region)
        .map(|n| (n.position.x, n.position.y))
        .collect();
    let (n, cells, per) = mapping::ugv::regions::regions_per_visited_cell(&regions, &path, 5.0);
    println!(
        "{name:<24} {n} regions, {cells} visited 5 m cells, {per:.2} regions per visited cell"
    );
    Ok(())
}

fn main() -> Result<()> {
    let mut relations = None;
    let mut bag_path = None;
    let mut odom = false;
    let mut slam_out = None;
    let mut params_path: Option<PathBuf> = None;
    let mut paths = Vec::new();
    let mut density = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--relations" => relations = args.next().map(PathBuf::from),
            "--bag" => bag_path = args.next().map(PathBuf::from),
            "--odometry" => odom = true,
            "--slam" => slam_out = args.next().map(PathBuf::from),
            "--params" => params_path = args.next().map(PathBuf::from),
            "--density" => density.push(args.next().context("--density NAME=DIR")?),
            other => match other.split_once('=') {
                Some((name, p)) => paths.push((name.to_string(), PathBuf::from(p))),
                None => bail!(
                    "argument {other:?}: expected --relations, --bag, --odometry, --slam, --params or NAME=path.csv"
                ),
            },
        }
    }
    for d in &density {
        let (name, dir) = d
            .split_once('=')
            .with_context(|| format!("--density {d:?}: expected NAME=DIR"))?;
        print_density(name, &PathBuf::from(dir))?;
    }
    let Some(rel_path) = relations else {
        if density.is_empty() {
            bail!("--relations FILE or --density NAME=DIR is required");
        }
        return Ok(());
    };
    let text = std::fs::read_to_string(&rel_path)
        .with_context(|| format!("reading {}", rel_path.display()))?;
    let rel = parse_relations(&text, &rel_path.display().to_string())?;
    let bag = match &bag_path {
        Some(p) => Some(Bag::open(p).with_context(|| format!("opening {}", p.display()))?),
        None => None,
    };
    let tf = match &bag {
        Some(b) => Some(TfBuffer::from_bag(b)?),
        None => None,
    };
    // base_link → laser (static): the trajectories with headings are laser poses.
    let laser_in_base = tf
        .as_ref()
        .and_then(|t| t.lookup("base_link", "laser", 0).ok())
        .map(|p| Pose2::from_isometry(&p))
        .unwrap_or_default();
    println!(
        "relations {} ({} of them); laser in base_link {:.3} {:.3} {:.2}°",
        rel_path.display(),
        rel.len(),
        laser_in_base.x,
        laser_in_base.y,
        laser_in_base.th.to_degrees()
    );
    if odom {
        let b = bag.as_ref().context("--odometry needs --bag")?;
        let o = odometry(b)?;
        print("raw odometry", &score(&o, &rel, &Pose2::default()));
    }
    if let Some(out) = &slam_out {
        let (b, t) = (
            bag.as_ref().context("--slam needs --bag")?,
            tf.as_ref().expect("with the bag"),
        );
        let params = match &params_path {
            Some(p) => serde_json::from_str(
                &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            )
            .with_context(|| format!("{}: SLAM parameters", p.display()))?,
            None => SlamParams::default(),
        };
        let p = run_slam(b, t, out, params)?;
        print("slam (Slam2d alone)", &score(&p, &rel, &laser_in_base));
    }
    for (name, p) in &paths {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let path = parse_path_csv(&text, &p.display().to_string())?;
        print(name, &score(&path, &rel, &laser_in_base));
    }
    Ok(())
}
