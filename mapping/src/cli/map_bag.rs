//! `mapping map-bag BAG --out DIR [--profile FILE] [--scan-topic T] [--odom-topic T]`: runs
//! the UGV free-space mapper over a bag's LiDAR (PointCloud2 or LaserScan) and odometry
//! (Odometry or TF) and writes `map.json` (prior-map format), `deltas.jsonl` (one batch a
//! line), `map.png` (grid, path and graph), `map.mcap` (the map growing, for Foxglove) and
//! `path.csv` (the driven path, jumps removed) and `summary.json` (counts, speed, stream size,
//! the map checks).

use std::collections::BTreeMap;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use nalgebra::Isometry3;

use bags::{
    Bag, ColorRgba, Header, LaserScan, Marker, MarkerArray, McapWriter, MessageFilter, Odometry,
    Point, PointCloud2, TfBuffer, TfMessage, Time, TransformStamped, Vector3,
};
use mapping::ugv::eval::{MapEvaluation, evaluate};
use mapping::ugv::{MapWarning, RobotProfile, ScanData, UgvMapper};
use mapping::viz::{MAP_MARKERS_TOPIC, VizStyle, map_markers};
use semantic_map::{DeltaBatch, write_prior_map};

const LASER: &str = "sensor_msgs/msg/LaserScan";
const CLOUD: &str = "sensor_msgs/msg/PointCloud2";
const ODOM: &str = "nav_msgs/msg/Odometry";
const TF: &str = "tf2_msgs/msg/TFMessage";
/// Topic of the occupied-cells marker in `map.mcap`.
pub const GRID_TOPIC: &str = "/ugv/occupied_cells";

/// Arguments of `map-bag`.
#[derive(clap::Args)]
pub struct Args {
    /// The bag: an `.mcap` file, a `.db3` file, or a rosbag2 directory.
    bag: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Robot profile (JSON: footprint_radius, node_spacing, cell_size, …); default: a Jackal.
    #[arg(long)]
    profile: Option<PathBuf>,
    /// LiDAR topic (PointCloud2 or LaserScan); default: the one with most messages.
    #[arg(long)]
    scan_topic: Option<String>,
    /// Odometry topic; default: the bag's nav_msgs/Odometry topic, else TF.
    #[arg(long)]
    odom_topic: Option<String>,
    /// Stop after this many scans.
    #[arg(long)]
    max_scans: Option<usize>,
    /// Seconds of bag time between map snapshots in `map.mcap`.
    #[arg(long, default_value_t = 10.0)]
    mcap_period: f64,
    /// Seconds of bag time between occupied-cell snapshots in `map.mcap`.
    #[arg(long, default_value_t = 60.0)]
    grid_period: f64,
}

/// Where poses come from.
struct Poses {
    tf: TfBuffer,
    /// The fixed (odometry) frame, or `None` when the bag has no odometry at all.
    odom_frame: Option<String>,
    base_frame: Option<String>,
    source: String,
}

fn transform_from_odom(o: &Odometry) -> TransformStamped {
    TransformStamped {
        header: o.header.clone(),
        child_frame_id: o.child_frame_id.clone(),
        transform: bags::Transform {
            translation: Vector3 {
                x: o.pose.position.x,
                y: o.pose.position.y,
                z: o.pose.position.z,
            },
            rotation: o.pose.orientation,
        },
    }
}

fn load_poses(bag: &Bag, odom_topic: Option<&str>, warn: &mut dyn FnMut(String)) -> Result<Poses> {
    let mut tf = TfBuffer::new(500_000_000);
    let tf_topics: Vec<&str> = bag
        .topics()
        .iter()
        .filter(|t| t.type_name == TF)
        .map(|t| t.name.as_str())
        .collect();
    let odom_topic = match odom_topic {
        Some(t) => {
            let info = bag
                .topic(t)
                .with_context(|| format!("--odom-topic {t}: not in the bag"))?;
            if info.type_name != ODOM {
                bail!("--odom-topic {t}: type is {}, not {ODOM}", info.type_name);
            }
            Some(t.to_string())
        }
        None => bag
            .topics()
            .iter()
            .filter(|t| t.type_name == ODOM)
            .max_by_key(|t| t.count)
            .map(|t| t.name.clone()),
    };
    let mut odom_frame = None;
    let mut base_frame = None;
    // Static transforms always; dynamic TF only when there is no odometry topic.
    for m in bag.messages(&MessageFilter::all().topics(tf_topics.iter().copied())) {
        let is_static = m.topic.name.ends_with("tf_static");
        if odom_topic.is_some() && !is_static {
            continue;
        }
        match m.decode_as::<TfMessage>() {
            Ok(msg) => msg.transforms.iter().for_each(|t| tf.add(t, is_static)),
            Err(e) => warn(format!(
                "{} at {} ns: {e}; skipped",
                m.topic.name, m.log_time
            )),
        }
    }
    let source;
    if let Some(topic) = &odom_topic {
        for m in bag.messages(&MessageFilter::all().topics([topic.as_str()])) {
            match m.decode_as::<Odometry>() {
                Ok(o) => {
                    let t = transform_from_odom(&o);
                    if odom_frame.is_none() {
                        odom_frame = Some(t.header.frame_id.trim_start_matches('/').to_string());
                        base_frame = Some(t.child_frame_id.trim_start_matches('/').to_string());
                    }
                    tf.add(&t, false);
                }
                Err(e) => warn(format!("{topic} at {} ns: {e}; skipped", m.log_time)),
            }
        }
        source = format!("odometry {topic}");
    } else {
        let frames = tf.frames();
        odom_frame = ["odom", "map", "world"]
            .iter()
            .find(|f| frames.iter().any(|g| g == *f))
            .map(|f| f.to_string());
        base_frame = ["base_link", "base_footprint"]
            .iter()
            .find(|f| frames.iter().any(|g| g == *f))
            .map(|f| f.to_string());
        source = match &odom_frame {
            Some(f) => format!("TF ({f})"),
            None => "none".into(),
        };
    }
    if odom_frame.is_none() {
        warn("the bag has no odometry (no nav_msgs/Odometry topic, no odom/map/world TF frame): mapping from a fixed pose".into());
    }
    Ok(Poses {
        tf,
        odom_frame,
        base_frame,
        source,
    })
}

fn pick_scan_topic(bag: &Bag, given: Option<&str>) -> Result<(String, String)> {
    if let Some(t) = given {
        let info = bag
            .topic(t)
            .with_context(|| format!("--scan-topic {t}: not in the bag"))?;
        if info.type_name != LASER && info.type_name != CLOUD {
            bail!(
                "--scan-topic {t}: type is {}, not {LASER} or {CLOUD}",
                info.type_name
            );
        }
        return Ok((t.to_string(), info.type_name.clone()));
    }
    bag.topics()
        .iter()
        .filter(|t| t.type_name == LASER || t.type_name == CLOUD)
        .max_by_key(|t| t.count)
        .map(|t| (t.name.clone(), t.type_name.clone()))
        .with_context(|| {
            format!(
                "{}: no LaserScan or PointCloud2 topic (topics: {})",
                bag.path().display(),
                bag.topics()
                    .iter()
                    .map(|t| format!("{} [{}]", t.name, t.type_name))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
}

fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn grid_marker(mapper: &UgvMapper, frame: &str, stamp_ns: u64) -> MarkerArray {
    let grid = mapper.grid();
    let c = grid.cell_size();
    let mut points = Vec::new();
    if let Some((lo, hi)) = grid.bounds() {
        for y in lo.1..=hi.1 {
            for x in lo.0..=hi.0 {
                if grid.state((x, y)) == mapping::ugv::CellState::Occupied {
                    let (px, py) = grid.center_of((x, y));
                    points.push(Point {
                        x: px,
                        y: py,
                        z: 0.0,
                    });
                }
            }
        }
    }
    MarkerArray {
        markers: vec![Marker {
            header: Header {
                stamp: Time::from_nanos(stamp_ns),
                frame_id: frame.to_string(),
            },
            ns: "occupied".into(),
            id: 0,
            marker_type: 6, // visualization_msgs/Marker CUBE_LIST
            scale: Vector3 {
                x: c,
                y: c,
                z: 0.05,
            },
            color: ColorRgba {
                r: 0.1,
                g: 0.1,
                b: 0.1,
                a: 1.0,
            },
            points,
            ..Default::default()
        }],
    }
}

/// Per-kind warning counter that prints the first few of each kind.
#[derive(Default)]
struct Warnings {
    counts: BTreeMap<&'static str, usize>,
}

impl Warnings {
    fn add(&mut self, kind: &'static str, text: &str, pb: &indicatif::ProgressBar) {
        let n = self.counts.entry(kind).or_default();
        *n += 1;
        if *n <= 3 {
            pb.suspend(|| eprintln!("warning: {text}"));
        } else if *n == 4 {
            pb.suspend(|| eprintln!("warning: more {kind} warnings; counted in the summary"));
        }
    }
}

fn kind_of(w: &MapWarning) -> &'static str {
    match w {
        MapWarning::NonFinitePoints { .. } => "non_finite_points",
        MapWarning::EmptyScan => "empty_scan",
        MapWarning::BadPose => "bad_pose",
        MapWarning::TimeBackwards { .. } => "time_backwards",
        MapWarning::OdometryJump { .. } => "odometry_jump",
    }
}

fn cloud_points(msg: &PointCloud2) -> std::result::Result<Vec<[f32; 3]>, String> {
    let table = msg.points().map_err(|e| e.to_string())?;
    let (Some(x), Some(y), Some(z)) = (table.index("x"), table.index("y"), table.index("z")) else {
        return Err(format!("fields are {:?}, without x y z", table.names));
    };
    let k = table.names.len();
    Ok(table
        .values
        .chunks_exact(k)
        .map(|r| [r[x] as f32, r[y] as f32, r[z] as f32])
        .collect())
}

/// Runs `map-bag`.
pub fn run(args: Args) -> Result<std::process::ExitCode> {
    let started = Instant::now();
    let profile = match &args.profile {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading profile {}", p.display()))?;
            RobotProfile::from_json(&text, &p.display().to_string())?
        }
        None => RobotProfile::default(),
    };
    let progress = std::io::stderr().is_terminal();
    let bag = Bag::open_with(&args.bag, &bags::OpenOptions { progress })
        .with_context(|| format!("opening {}", args.bag.display()))?;
    for e in bag.errors() {
        eprintln!("warning: {}: {e}", args.bag.display());
    }
    let hidden = indicatif::ProgressBar::hidden();
    let mut warnings = Warnings::default();
    let (scan_topic, scan_type) = pick_scan_topic(&bag, args.scan_topic.as_deref())?;
    let poses = load_poses(&bag, args.odom_topic.as_deref(), &mut |w| {
        warnings.add("input", &w, &hidden)
    })?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let out = |name: &str| args.out.join(name);
    let mut deltas = BufWriter::new(
        std::fs::File::create(out("deltas.jsonl"))
            .with_context(|| format!("creating {}", out("deltas.jsonl").display()))?,
    );
    let mut mcap = McapWriter::create(out("map.mcap"))
        .with_context(|| format!("creating {}", out("map.mcap").display()))?;
    let frame = poses.odom_frame.clone().unwrap_or_else(|| "odom".into());
    let info = bag.topic(&scan_topic).expect("picked from the bag");
    let total = args.max_scans.map_or(info.count, |m| m.min(info.count));
    eprintln!(
        "map-bag: {} scans on {scan_topic} [{scan_type}], poses from {}, robot {}",
        total, poses.source, profile.robot
    );
    let pb = if progress {
        let pb = indicatif::ProgressBar::new(total as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "mapping [{bar:40}] {pos}/{len} scans {msg} ({eta})",
        ) {
            pb.set_style(style);
        }
        pb
    } else {
        indicatif::ProgressBar::hidden()
    };
    let spacing = profile.node_spacing;
    let mut mapper = UgvMapper::new(profile)?;
    let map_started = Instant::now();
    let mut batches = 0usize;
    let mut delta_bytes = 0usize;
    let mut json_bytes = 0usize;
    let mut raw_scan_bytes = 0usize;
    let mut scans = 0usize;
    let mut first_stamp: Option<f64> = None;
    let mut last_stamp = 0.0f64;
    let mut last_mcap = f64::NEG_INFINITY;
    let mut last_grid = f64::NEG_INFINITY;
    let mut ranges_buf: Vec<f32>;
    let mut write_batch = |b: &DeltaBatch, deltas: &mut BufWriter<std::fs::File>| -> Result<()> {
        let line = serde_json::to_string(b)?;
        json_bytes += line.len() + 1;
        delta_bytes += wire_len(b);
        batches += 1;
        writeln!(deltas, "{line}")?;
        Ok(())
    };
    for m in bag.messages(&MessageFilter::all().topics([scan_topic.as_str()])) {
        if scans >= total {
            break;
        }
        scans += 1;
        pb.inc(1);
        raw_scan_bytes += m.data.len();
        let where_ = format!("{scan_topic} at {} ns", m.log_time);
        let (header, laser, cloud) = if scan_type == LASER {
            match m.decode_as::<LaserScan>() {
                Ok(s) => (s.header.clone(), Some(s), None),
                Err(e) => {
                    warnings.add("decode", &format!("{where_}: {e}; skipped"), &pb);
                    continue;
                }
            }
        } else {
            match m.decode_as::<PointCloud2>() {
                Ok(c) => match cloud_points(&c) {
                    Ok(p) => (c.header.clone(), None, Some(p)),
                    Err(e) => {
                        warnings.add("decode", &format!("{where_}: {e}; skipped"), &pb);
                        continue;
                    }
                },
                Err(e) => {
                    warnings.add("decode", &format!("{where_}: {e}; skipped"), &pb);
                    continue;
                }
            }
        };
        let stamp_ns = if header.stamp.nanos() > 0 {
            header.stamp.nanos()
        } else {
            m.log_time
        };
        let stamp = stamp_ns as f64 * 1e-9;
        let sensor = header.frame_id.trim_start_matches('/');
        let pose: Isometry3<f64> = match &poses.odom_frame {
            Some(f) => match poses.tf.lookup(f, sensor, stamp_ns) {
                Ok(p) => p,
                Err(e) => {
                    warnings.add(
                        "frame",
                        &format!("{where_}: no pose for frame {sensor:?} in {f:?}: {e}; skipped"),
                        &pb,
                    );
                    continue;
                }
            },
            None => Isometry3::identity(),
        };
        let sensor_height = poses
            .base_frame
            .as_deref()
            .and_then(|b| poses.tf.lookup(b, sensor, stamp_ns).ok())
            .map(|t| t.translation.vector.z)
            .filter(|z| *z > 0.05);
        let scan = match (&laser, &cloud) {
            (Some(s), _) => {
                ranges_buf = s.ranges.clone();
                ScanData::Planar {
                    angle_min: s.angle_min,
                    angle_increment: s.angle_increment,
                    range_min: s.range_min,
                    range_max: s.range_max,
                    ranges: &ranges_buf,
                }
            }
            (_, Some(p)) => ScanData::Cloud {
                points: p,
                sensor_height,
            },
            _ => continue,
        };
        for w in mapper.add_scan(stamp, &pose, scan) {
            warnings.add(kind_of(&w), &format!("{where_}: {w}"), &pb);
        }
        first_stamp.get_or_insert(stamp);
        last_stamp = last_stamp.max(stamp);
        match mapper.poll(stamp) {
            Ok(Some(b)) => write_batch(&b, &mut deltas)?,
            Ok(None) => {}
            Err(e) => warnings.add("batch", &format!("{where_}: {e}"), &pb),
        }
        if stamp - last_mcap >= args.mcap_period {
            last_mcap = stamp;
            mcap.write(
                MAP_MARKERS_TOPIC,
                stamp_ns,
                &map_markers(mapper.map(), &frame, stamp_ns, &VizStyle::default()),
            )?;
        }
        if stamp - last_grid >= args.grid_period {
            last_grid = stamp;
            mcap.write(
                GRID_TOPIC,
                stamp_ns,
                &grid_marker(&mapper, &frame, stamp_ns),
            )?;
        }
        if scans.is_multiple_of(64) {
            pb.set_message(format!("{} regions", mapper.graph().nodes().len()));
        }
    }
    pb.finish_and_clear();
    match mapper.finish(last_stamp) {
        Ok(Some(b)) => write_batch(&b, &mut deltas)?,
        Ok(None) => {}
        Err(e) => warnings.add("batch", &format!("final batch: {e}"), &hidden),
    }
    deltas.flush()?;
    let end_ns = (last_stamp * 1e9) as u64;
    mcap.write(
        MAP_MARKERS_TOPIC,
        end_ns,
        &map_markers(mapper.map(), &frame, end_ns, &VizStyle::default()),
    )?;
    mcap.write(GRID_TOPIC, end_ns, &grid_marker(&mapper, &frame, end_ns))?;
    mcap.finish()?;
    let mapping_s = map_started.elapsed().as_secs_f64();
    let map = mapper.map();
    std::fs::write(out("map.json"), write_prior_map(map))
        .with_context(|| format!("writing {}", out("map.json").display()))?;
    let img = mapping::ugv::render::render_map(mapper.grid(), map, mapper.path());
    img.save(out("map.png"))
        .with_context(|| format!("writing {}", out("map.png").display()))?;
    let mut csv = String::from("stamp,x,y\n");
    for p in mapper.path() {
        csv.push_str(&format!("{:.3},{:.3},{:.3}\n", p.stamp, p.pos.0, p.pos.1));
    }
    std::fs::write(out("path.csv"), csv)
        .with_context(|| format!("writing {}", out("path.csv").display()))?;
    let ev: MapEvaluation = evaluate(map, mapper.grid(), mapper.path(), spacing);
    let wall_s = started.elapsed().as_secs_f64();
    let duration = (last_stamp - first_stamp.unwrap_or(last_stamp)).max(0.0);
    let per_s = |b: usize| {
        if duration > 0.0 {
            b as f64 / duration
        } else {
            0.0
        }
    };
    let st = mapper.stats();
    let summary = serde_json::json!({
        "bag": args.bag.display().to_string(),
        "scan_topic": scan_topic,
        "scan_type": scan_type,
        "pose_source": poses.source,
        "scans_read": scans,
        "scans_integrated": st.scans,
        "scans_skipped": st.skipped,
        "warnings": warnings.counts,
        "bag_duration_s": duration,
        "batches": batches,
        "delta_wire_bytes": delta_bytes,
        "delta_json_bytes": json_bytes,
        "delta_wire_bytes_per_s": per_s(delta_bytes),
        "raw_scan_bytes_per_s": per_s(raw_scan_bytes),
        "mapping_s": mapping_s,
        "wall_s": wall_s,
        "realtime_factor": if mapping_s > 0.0 { duration / mapping_s } else { 0.0 },
        "peak_rss_mb": peak_rss_mb(),
        "grid_tiles": mapper.grid().tile_count(),
        "grid_tiles_evicted": mapper.grid().evicted_tiles(),
        "grid_bytes": mapper.grid().memory_bytes(),
        "nodes_placed": st.placed,
        "nodes_moved": st.moved,
        "nodes_removed": st.removed,
        "islands_removed": st.islands_removed,
        "graph_updates": st.updates,
        "ground_fraction": if st.cloud_points > 0 { st.ground_points as f64 / st.cloud_points as f64 } else { 0.0 },
        "evaluation": ev,
    });
    std::fs::write(
        out("summary.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;
    println!(
        "map-bag {}: {} scans ({} skipped) over {:.1} s of bag time in {:.2} s ({:.0}x real time), peak RSS {:.0} MB",
        args.bag.display(),
        st.scans,
        st.skipped,
        duration,
        mapping_s,
        summary["realtime_factor"].as_f64().unwrap_or(0.0),
        peak_rss_mb().unwrap_or(0.0)
    );
    println!(
        "  map: {} regions, {} edges, {} components; {} batches, {} wire bytes ({:.0} B/s; raw scans {:.0} B/s)",
        ev.regions,
        ev.edges,
        ev.components,
        batches,
        delta_bytes,
        per_s(delta_bytes),
        per_s(raw_scan_bytes)
    );
    println!(
        "  checks: max pose→region {:.2} m (limit {:.2}, {} beyond), {} path breaks of {} steps ({} where the path crosses an occupied cell), {} edges through occupied cells, {} nodes added on {:.0} m of revisits",
        ev.max_pose_to_region,
        ev.limit,
        ev.poses_beyond_limit,
        ev.path_breaks,
        ev.path_pairs,
        ev.path_breaks_across_occupied,
        ev.edges_through_occupied,
        ev.nodes_added_on_revisits,
        ev.revisit_length_m
    );
    println!(
        "  traversed layer: {} cells where the robot's footprint was, {} of them occupied by the hits alone (overridden: free); {} edges cross such a cell; {} island nodes removed",
        ev.traversed_cells,
        ev.traversed_overriding_occupied,
        ev.edges_through_raw_occupied,
        st.islands_removed
    );
    if !warnings.counts.is_empty() {
        println!("  warnings: {:?}", warnings.counts);
    }
    println!("  wrote {}", Path::new(&args.out).display());
    Ok(std::process::ExitCode::SUCCESS)
}

/// Bytes of the protocol message that carries `batch` to the basestation.
fn wire_len(batch: &semantic_map::DeltaBatch) -> usize {
    use protocol::to_basestation::{DeltaEnvelope, Message, encode};
    encode(&Message::Deltas(DeltaEnvelope {
        batch: batch.clone(),
        created_unix_ns: 0,
        subtask: None,
    }))
    .len()
}
