//! `mapping map-bag BAG --out DIR [--profile FILE] [--scan-topic T] [--odom-topic T]
//! [--labels a,b,c]`: runs the onboard pipeline ([`mapping::pipeline::OnboardPipeline`]) over
//! a bag: free space from its LiDAR (PointCloud2 or LaserScan) or, without one, from its depth
//! image; object nodes from its camera (colour + depth, or colour + LiDAR through TF) with the
//! YOLOX open-vocabulary detector; poses from odometry or TF. Writes `map.json` (prior-map
//! format), `deltas.jsonl` (one batch a line), `map.png` (grid, path, graph and objects),
//! `map.mcap` (the map growing, for Foxglove), `path.csv` (the driven path, jumps removed:
//! `stamp,x,y,yaw`, heading in radians), `trajectory.csv` (the sensor's pose at every scan,
//! `stamp,x,y,yaw`, with the SLAM's last optimisation; the path's samples under
//! `--no-slam`)
//! `observations.jsonl` (every localised detection: stamp, label, score, odometry-frame
//! position) and `summary.json` (counts, speed, stream size, the map checks, frames, detections,
//! tracks and objects; `loop_closures` found and accepted, and `slam` with the SLAM's counters
//! and closures). Planar scans are posed by the 2D SLAM (`mapping::ugv::slam`) unless
//! `--no-slam` asks for the grid scan matching.

use std::collections::BTreeMap;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use bags::{
    Bag, CameraInfo, ColorRgba, CompressedImage, Header, Image, LaserScan, Marker, MarkerArray,
    McapWriter, MessageFilter, MessageRef, Odometry, Point, PointCloud2, TfMessage, Time,
    TransformStamped, Vector3,
};
use mapping::pipeline::{OnboardPipeline, Output, PipelineConfig, PipelineWarning, SensorMessage};
use mapping::ugv::eval::{MapEvaluation, evaluate};
use mapping::ugv::slam::SlamParams;
use mapping::ugv::{RobotProfile, UgvMapper};
use mapping::viz::{MAP_MARKERS_TOPIC, VizStyle, map_markers};
use models::{DetectOptions, Detector};
use semantic_map::{DeltaBatch, NodeKind, write_prior_map};

const LASER: &str = "sensor_msgs/msg/LaserScan";
const CLOUD: &str = "sensor_msgs/msg/PointCloud2";
const ODOM: &str = "nav_msgs/msg/Odometry";
const TF: &str = "tf2_msgs/msg/TFMessage";
const IMAGE: &str = "sensor_msgs/msg/Image";
const COMPRESSED: &str = "sensor_msgs/msg/CompressedImage";
const INFO: &str = "sensor_msgs/msg/CameraInfo";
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
    /// Stop after this many scans (LiDAR messages, or depth images without a LiDAR).
    #[arg(long)]
    max_scans: Option<usize>,
    /// Seconds of bag time between map snapshots in `map.mcap`.
    #[arg(long, default_value_t = 10.0)]
    mcap_period: f64,
    /// Seconds of bag time between occupied-cell snapshots in `map.mcap`.
    #[arg(long, default_value_t = 60.0)]
    grid_period: f64,
    /// Comma-separated object labels (open vocabulary); default: a general indoor/outdoor set.
    #[arg(long)]
    labels: Option<String>,
    /// Colour camera topic (Image or CompressedImage); default: the bag's non-depth image topic.
    #[arg(long)]
    camera_topic: Option<String>,
    /// Depth image topic; default: the bag's Image topic with "depth" in its name.
    #[arg(long)]
    depth_topic: Option<String>,
    /// Map free space and regions only (no detector).
    #[arg(long)]
    no_objects: bool,
    /// Seconds of bag time between frames given to the detector (0: every frame).
    #[arg(long, default_value_t = 0.0)]
    detection_period: f64,
    /// Minimum detection score.
    #[arg(long, default_value_t = 0.35)]
    min_score: f32,
    /// Height of the floor in the odometry frame, for free space from depth (default: the
    /// base frame's origin, or z = 0 when the base frame is the camera itself).
    #[arg(long)]
    floor_z: Option<f64>,
    /// Folder holding `yolox/` and `minilm/` (default: $SPINE_MODELS_DIR, else
    /// ../shared/data/models).
    #[arg(long)]
    models_dir: Option<PathBuf>,
    /// Poses of planar scans from 2D SLAM (scan-to-submap matching, loop closure, pose
    /// graph; the default), its loop closures in summary.json.
    #[arg(long, conflicts_with = "no_slam")]
    slam: bool,
    /// Poses of planar scans from the grid scan matching instead of the SLAM (no loop
    /// closure).
    #[arg(long)]
    no_slam: bool,
    /// SLAM settings: a JSON object of `SlamParams` fields (the rest default).
    #[arg(long, conflicts_with = "no_slam")]
    slam_params: Option<PathBuf>,
    /// Poses of PointCloud2 scans from the 3D LiDAR odometry (KISS-ICP style) instead of the
    /// bag's odometry or TF; a cloud bag without odometry uses it anyway.
    #[arg(long, conflicts_with = "odom_topic")]
    lidar_odometry: bool,
}

/// The bag's topics in their pipeline roles.
#[derive(Debug, Default)]
struct Topics {
    /// LiDAR `(name, type)`.
    scan: Option<(String, String)>,
    odom: Option<String>,
    tf: Vec<String>,
    /// Colour camera `(name, type)`.
    color: Option<(String, String)>,
    color_info: Option<String>,
    depth: Option<String>,
    depth_info: Option<String>,
}

impl Topics {
    fn sensors(&self) -> Vec<&str> {
        let mut v: Vec<&str> = Vec::new();
        v.extend(self.scan.as_ref().map(|s| s.0.as_str()));
        v.extend(self.color.as_ref().map(|s| s.0.as_str()));
        v.extend(self.color_info.as_deref());
        v.extend(self.depth.as_deref());
        v.extend(self.depth_info.as_deref());
        v
    }
    fn has_camera(&self) -> bool {
        self.color.is_some() && (self.depth.is_some() || self.scan.is_some())
    }
}

fn typed_topic(bag: &Bag, flag: &str, t: &str, types: &[&str]) -> Result<String> {
    let info = bag
        .topic(t)
        .with_context(|| format!("{flag} {t}: not in the bag"))?;
    if !types.contains(&info.type_name.as_str()) {
        bail!(
            "{flag} {t}: type is {}, not {}",
            info.type_name,
            types.join(" or ")
        );
    }
    Ok(info.type_name.clone())
}

fn most_messages(bag: &Bag, pred: impl Fn(&bags::TopicInfo) -> bool) -> Option<&bags::TopicInfo> {
    bag.topics()
        .iter()
        .filter(|t| pred(t))
        .max_by_key(|t| t.count)
}

/// The CameraInfo topic sharing the longest name prefix with `image`.
fn info_for(bag: &Bag, image: &str) -> Option<String> {
    let common = |a: &str| {
        a.chars()
            .zip(image.chars())
            .take_while(|(x, y)| x == y)
            .count()
    };
    bag.topics()
        .iter()
        .filter(|t| t.type_name == INFO)
        .max_by_key(|t| common(&t.name))
        .map(|t| t.name.clone())
}

fn pick_topics(bag: &Bag, args: &Args) -> Result<Topics> {
    let mut t = Topics::default();
    t.scan = match &args.scan_topic {
        Some(s) => Some((
            s.clone(),
            typed_topic(bag, "--scan-topic", s, &[LASER, CLOUD])?,
        )),
        None => most_messages(bag, |t| t.type_name == LASER || t.type_name == CLOUD)
            .map(|t| (t.name.clone(), t.type_name.clone())),
    };
    t.odom = match &args.odom_topic {
        Some(o) => {
            typed_topic(bag, "--odom-topic", o, &[ODOM])?;
            Some(o.clone())
        }
        None => most_messages(bag, |t| t.type_name == ODOM).map(|t| t.name.clone()),
    };
    t.tf = bag
        .topics()
        .iter()
        .filter(|t| t.type_name == TF)
        .map(|t| t.name.clone())
        .collect();
    let is_depth = |name: &str| name.to_ascii_lowercase().contains("depth");
    t.depth = match &args.depth_topic {
        Some(d) => {
            typed_topic(bag, "--depth-topic", d, &[IMAGE])?;
            Some(d.clone())
        }
        None => most_messages(bag, |t| t.type_name == IMAGE && is_depth(&t.name))
            .map(|t| t.name.clone()),
    };
    t.color = match &args.camera_topic {
        Some(c) => Some((
            c.clone(),
            typed_topic(bag, "--camera-topic", c, &[IMAGE, COMPRESSED])?,
        )),
        None => most_messages(bag, |t| t.type_name == COMPRESSED && !is_depth(&t.name))
            .or_else(|| most_messages(bag, |t| t.type_name == IMAGE && !is_depth(&t.name)))
            .map(|t| (t.name.clone(), t.type_name.clone())),
    };
    t.color_info = t.color.as_ref().and_then(|c| info_for(bag, &c.0));
    t.depth_info = t.depth.as_deref().and_then(|d| info_for(bag, d));
    if t.scan.is_none() && !(t.depth.is_some() && t.depth_info.is_some()) {
        bail!(
            "{}: no LaserScan or PointCloud2 topic, and no depth image with a CameraInfo (topics: {})",
            bag.path().display(),
            bag.topics()
                .iter()
                .map(|t| format!("{} [{}]", t.name, t.type_name))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(t)
}

/// Feeds every pose of the bag to the pipeline first (offline, the whole TF history is known
/// before the sensors are read): static TF always, odometry when there is an odometry topic,
/// else dynamic TF; the LiDAR odometry over the PointCloud2 scans instead with
/// `--lidar-odometry`, or when neither gives an odometry frame. Returns where poses come from.
fn feed_poses(
    bag: &Bag,
    topics: &Topics,
    args: &Args,
    pipeline: &mut OnboardPipeline,
    warnings: &mut Warnings,
) -> Result<String> {
    let cloud_topic = topics
        .scan
        .as_ref()
        .filter(|(_, t)| t == CLOUD)
        .map(|(n, _)| n.clone());
    if args.lidar_odometry && cloud_topic.is_none() {
        bail!(
            "--lidar-odometry needs a PointCloud2 LiDAR topic; the scans are {}",
            topics
                .scan
                .as_ref()
                .map_or("absent".to_string(), |(n, t)| format!("{n} [{t}]"))
        );
    }
    let odom_frame = pipeline.odom_frame().to_string();
    for m in bag.messages(&MessageFilter::all().topics(topics.tf.iter().map(String::as_str))) {
        let is_static = m.topic.name.ends_with("tf_static");
        if topics.odom.is_some() && !is_static && !args.lidar_odometry {
            continue;
        }
        match m.decode_as::<TfMessage>() {
            Ok(mut msg) => {
                if args.lidar_odometry && !is_static {
                    // The LiDAR odometry replaces the bag's own odometry transforms.
                    msg.transforms
                        .retain(|t| t.header.frame_id.trim_start_matches('/') != odom_frame);
                }
                let msg = if is_static {
                    SensorMessage::TfStatic(msg)
                } else {
                    SensorMessage::Tf(msg)
                };
                pipeline.push(&m.topic.name, m.log_time, msg);
            }
            Err(e) => warnings.note(
                "input",
                &format!("{} at {} ns: {e}; skipped", m.topic.name, m.log_time),
            ),
        }
    }
    if let Some(cloud) = cloud_topic.as_deref().filter(|_| args.lidar_odometry) {
        return lidar_odometry_poses(bag, cloud, args.max_scans, pipeline, warnings);
    }
    if let Some(topic) = &topics.odom {
        for m in bag.messages(&MessageFilter::all().topics([topic.as_str()])) {
            match m.decode_as::<Odometry>() {
                Ok(o) => {
                    pipeline.push(topic, m.log_time, SensorMessage::Odometry(o));
                }
                Err(e) => warnings.note(
                    "input",
                    &format!("{topic} at {} ns: {e}; skipped", m.log_time),
                ),
            }
        }
        return Ok(format!("odometry {topic}"));
    }
    let frames = pipeline.tf().frames();
    if let Some(f) = ["odom", "map", "world"]
        .iter()
        .find(|f| frames.iter().any(|g| g == *f))
    {
        return Ok(format!("TF ({f})"));
    }
    if let Some(cloud) = &cloud_topic {
        return lidar_odometry_poses(bag, cloud, args.max_scans, pipeline, warnings);
    }
    warnings.note(
        "input",
        "the bag has no odometry (no nav_msgs/Odometry topic, no odom/map/world TF frame): mapping from a fixed pose",
    );
    // A fixed pose: the sensors' frames are the odometry frame.
    let mut frames_seen = Vec::new();
    for topic in topics.sensors() {
        if let Some(m) = bag.messages(&MessageFilter::all().topics([topic])).next()
            && let Some(f) = frame_of(&m)
            && !frames_seen.contains(&f)
        {
            frames_seen.push(f);
        }
    }
    let tf = TfMessage {
        transforms: frames_seen
            .into_iter()
            .filter(|f| f != "odom")
            .map(|f| {
                let mut t = TransformStamped {
                    header: Header {
                        stamp: Time::from_nanos(0),
                        frame_id: "odom".into(),
                    },
                    child_frame_id: f,
                    ..Default::default()
                };
                t.transform.rotation.w = 1.0;
                t
            })
            .collect(),
    };
    pipeline.push("(fixed pose)", 0, SensorMessage::TfStatic(tf));
    Ok("none".into())
}

/// Poses from the 3D LiDAR odometry over the first `max_scans` clouds of `topic`, fed as TF:
/// `odom -> base` when the static TF names a base frame above the cloud's frame (the odometry
/// frame is then the base at the first scan), else `odom -> <cloud frame>`. Clouds that do not
/// register are skipped with a warning; NaN points (no return) are dropped first.
fn lidar_odometry_poses(
    bag: &Bag,
    topic: &str,
    max_scans: Option<usize>,
    pipeline: &mut OnboardPipeline,
    warnings: &mut Warnings,
) -> Result<String> {
    use mapping::ugv::lidar_odometry::{LidarOdometry, LidarOdometryConfig, points_from_table};
    let mut odometry = LidarOdometry::new(LidarOdometryConfig::default())?;
    let odom = pipeline.odom_frame().to_string();
    let mut registered = 0usize;
    let filter = MessageFilter::all().topics([topic]);
    for m in bag.messages(&filter).take(max_scans.unwrap_or(usize::MAX)) {
        let skip = |e: &dyn std::fmt::Display, w: &mut Warnings| {
            w.note(
                "input",
                &format!(
                    "{topic} at {} ns: {e}; skipped by the LiDAR odometry",
                    m.log_time
                ),
            );
        };
        let cloud = match m.decode_as::<PointCloud2>() {
            Ok(c) => c,
            Err(e) => {
                skip(&e, warnings);
                continue;
            }
        };
        let scan = odometry.poses().len();
        let points = match cloud
            .points()
            .map_err(|e| e.to_string())
            .and_then(|t| points_from_table(&t, scan).map_err(|e| e.to_string()))
        {
            Ok(p) => p,
            Err(e) => {
                skip(&e, warnings);
                continue;
            }
        };
        let finite: Vec<_> = points
            .into_iter()
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .collect();
        let odom_from_sensor = match odometry.register(&finite) {
            Ok((pose, _)) => pose,
            Err(e) => {
                skip(&e, warnings);
                continue;
            }
        };
        let sensor = cloud.header.frame_id.trim_start_matches('/').to_string();
        let base = ["base_link", "base_footprint"]
            .into_iter()
            .filter(|b| *b != sensor)
            .find_map(|b| Some((b, pipeline.tf().lookup(b, &sensor, 0).ok()?)));
        let (child, pose) = match base {
            Some((b, base_from_sensor)) => (
                b.to_string(),
                base_from_sensor * odom_from_sensor * base_from_sensor.inverse(),
            ),
            None => (sensor, odom_from_sensor),
        };
        let stamp = match cloud.header.stamp.nanos() {
            0 => m.log_time,
            t => t,
        };
        let mut t = TransformStamped {
            header: Header {
                stamp: Time::from_nanos(stamp),
                frame_id: odom.clone(),
            },
            child_frame_id: child,
            ..Default::default()
        };
        let (tr, q) = (pose.translation.vector, pose.rotation.into_inner());
        t.transform.translation = Vector3 {
            x: tr.x,
            y: tr.y,
            z: tr.z,
        };
        t.transform.rotation.x = q.i;
        t.transform.rotation.y = q.j;
        t.transform.rotation.z = q.k;
        t.transform.rotation.w = q.w;
        pipeline.push(
            "(lidar odometry)",
            m.log_time,
            SensorMessage::Tf(TfMessage {
                transforms: vec![t],
            }),
        );
        registered += 1;
    }
    if registered == 0 {
        bail!("the LiDAR odometry registered none of the clouds on {topic} (the warnings say why)");
    }
    Ok(format!("LiDAR odometry on {topic} ({registered} clouds)"))
}

fn frame_of(m: &MessageRef<'_>) -> Option<String> {
    let h = match m.topic.type_name.as_str() {
        LASER => m.decode_as::<LaserScan>().ok()?.header,
        CLOUD => m.decode_as::<PointCloud2>().ok()?.header,
        IMAGE => m.decode_as::<Image>().ok()?.header,
        COMPRESSED => m.decode_as::<CompressedImage>().ok()?.header,
        _ => return None,
    };
    Some(h.frame_id.trim_start_matches('/').to_string())
}

/// Decodes a sensor message into its pipeline role.
fn sensor_message(m: &MessageRef<'_>, topics: &Topics) -> Result<SensorMessage, String> {
    let name = m.topic.name.as_str();
    let e = |e: bags::BagError| e.to_string();
    if topics.scan.as_ref().is_some_and(|s| s.0 == name) {
        return if m.topic.type_name == LASER {
            m.decode_as::<LaserScan>()
                .map(SensorMessage::LaserScan)
                .map_err(e)
        } else {
            m.decode_as::<PointCloud2>()
                .map(SensorMessage::PointCloud)
                .map_err(e)
        };
    }
    if topics.color.as_ref().is_some_and(|s| s.0 == name) {
        return if m.topic.type_name == COMPRESSED {
            m.decode_as::<CompressedImage>()
                .map(SensorMessage::ColorCompressed)
                .map_err(e)
        } else {
            m.decode_as::<Image>()
                .map(SensorMessage::ColorImage)
                .map_err(e)
        };
    }
    if topics.depth.as_deref() == Some(name) {
        return m
            .decode_as::<Image>()
            .map(SensorMessage::DepthImage)
            .map_err(e);
    }
    let info = m.decode_as::<CameraInfo>().map_err(e)?;
    Ok(if topics.depth_info.as_deref() == Some(name) {
        SensorMessage::DepthInfo(info)
    } else {
        SensorMessage::ColorInfo(info)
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
    pb: Option<indicatif::ProgressBar>,
}

impl Warnings {
    fn note(&mut self, kind: &'static str, text: &str) {
        let n = self.counts.entry(kind).or_default();
        *n += 1;
        let print = |s: &str| match &self.pb {
            Some(pb) => pb.suspend(|| eprintln!("warning: {s}")),
            None => eprintln!("warning: {s}"),
        };
        if *n <= 3 {
            print(text);
        } else if *n == 4 {
            print(&format!("more {kind} warnings; counted in the summary"));
        }
    }
    fn add(&mut self, w: &PipelineWarning) {
        self.note(w.kind.as_str(), &w.to_string());
    }
}

/// Where the outputs go while the bag is read.
struct Sinks {
    deltas: BufWriter<std::fs::File>,
    observations: BufWriter<std::fs::File>,
    mcap: McapWriter<BufWriter<std::fs::File>>,
    frame: String,
    batches: usize,
    delta_bytes: usize,
    json_bytes: usize,
    last_mcap: f64,
    last_grid: f64,
}

impl Sinks {
    fn create(out: &Path, frame: &str) -> Result<Self> {
        let p = out.join("deltas.jsonl");
        let deltas = BufWriter::new(
            std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        );
        let p = out.join("observations.jsonl");
        let observations = BufWriter::new(
            std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        );
        let p = out.join("map.mcap");
        let mcap = McapWriter::create(&p).with_context(|| format!("creating {}", p.display()))?;
        Ok(Sinks {
            deltas,
            observations,
            mcap,
            frame: frame.to_string(),
            batches: 0,
            delta_bytes: 0,
            json_bytes: 0,
            last_mcap: f64::NEG_INFINITY,
            last_grid: f64::NEG_INFINITY,
        })
    }

    fn take(&mut self, out: Output, warnings: &mut Warnings) -> Result<()> {
        for w in &out.warnings {
            warnings.add(w);
        }
        for b in &out.batches {
            self.write_batch(b)?;
        }
        for (stamp_ns, o) in &out.observations {
            let line = serde_json::json!({"stamp_ns": stamp_ns, "label": o.label, "class": o.class, "score": o.score, "point_in_map": o.point_in_map});
            writeln!(self.observations, "{line}")?;
        }
        Ok(())
    }

    fn write_batch(&mut self, b: &DeltaBatch) -> Result<()> {
        let line = serde_json::to_string(b)?;
        self.json_bytes += line.len() + 1;
        self.delta_bytes += wire_len(b);
        self.batches += 1;
        writeln!(self.deltas, "{line}")?;
        Ok(())
    }

    /// Map and occupied-cell snapshots every `mcap_period` / `grid_period` of bag time.
    fn snapshot(&mut self, p: &OnboardPipeline, stamp_ns: u64, args: &Args) -> Result<()> {
        let stamp = stamp_ns as f64 * 1e-9;
        if stamp - self.last_mcap >= args.mcap_period {
            self.last_mcap = stamp;
            self.mcap.write(
                MAP_MARKERS_TOPIC,
                stamp_ns,
                &map_markers(p.map(), &self.frame, stamp_ns, &VizStyle::default()),
            )?;
        }
        if stamp - self.last_grid >= args.grid_period {
            self.last_grid = stamp;
            self.mcap.write(
                GRID_TOPIC,
                stamp_ns,
                &grid_marker(p.ugv(), &self.frame, stamp_ns),
            )?;
        }
        Ok(())
    }

    fn finish(mut self, p: &OnboardPipeline, end_ns: u64) -> Result<(usize, usize, usize)> {
        self.deltas.flush()?;
        self.observations.flush()?;
        self.mcap.write(
            MAP_MARKERS_TOPIC,
            end_ns,
            &map_markers(p.map(), &self.frame, end_ns, &VizStyle::default()),
        )?;
        self.mcap.write(
            GRID_TOPIC,
            end_ns,
            &grid_marker(p.ugv(), &self.frame, end_ns),
        )?;
        self.mcap.finish()?;
        Ok((self.batches, self.delta_bytes, self.json_bytes))
    }
}

fn load_profile(args: &Args) -> Result<RobotProfile> {
    Ok(match &args.profile {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading profile {}", p.display()))?;
            RobotProfile::from_json(&text, &p.display().to_string())?
        }
        None => RobotProfile::default(),
    })
}

/// The detector for `labels`: YOLOX alone when every label is a COCO class, else YOLOX with
/// MiniLM label matching.
fn load_detector(dir: &Path, labels: &[String]) -> Result<Box<dyn Detector + Send>> {
    Ok(models::folder::camera_detector(dir, Some(labels))?)
}

/// What the sensor pass measured.
#[derive(Default)]
struct Pass {
    scans: usize,
    raw_scan_bytes: usize,
    first_stamp: Option<f64>,
    last_stamp: f64,
    last_stamp_ns: u64,
    detect_s: f64,
}

/// Reads the sensor topics in log order through the pipeline (and the detector, on this
/// thread, whenever a frame is due).
#[allow(clippy::too_many_arguments)]
fn sensor_pass(
    bag: &Bag,
    topics: &Topics,
    args: &Args,
    pipeline: &mut OnboardPipeline,
    detector: &mut Option<Box<dyn Detector + Send>>,
    sinks: &mut Sinks,
    warnings: &mut Warnings,
    pb: &indicatif::ProgressBar,
    total: usize,
) -> Result<Pass> {
    let mut pass = Pass::default();
    let opts = DetectOptions {
        min_score: args.min_score,
        ..DetectOptions::default()
    };
    let free_space_topic = topics
        .scan
        .as_ref()
        .map(|s| s.0.clone())
        .or_else(|| topics.depth.clone())
        .unwrap_or_default();
    for m in bag.messages(&MessageFilter::all().topics(topics.sensors())) {
        let is_scan = m.topic.name == free_space_topic;
        if is_scan {
            if pass.scans >= total {
                break;
            }
            pass.scans += 1;
            pass.raw_scan_bytes += m.data.len();
            pb.inc(1);
        }
        let msg = match sensor_message(&m, topics) {
            Ok(msg) => msg,
            Err(e) => {
                warnings.note(
                    "decode",
                    &format!("{} at {} ns: {e}; skipped", m.topic.name, m.log_time),
                );
                continue;
            }
        };
        let stamp_ns = msg.stamp_ns(m.log_time);
        let out = pipeline.push(&m.topic.name, m.log_time, msg);
        sinks.take(out, warnings)?;
        if let Some(d) = detector.as_deref_mut() {
            let started = Instant::now();
            let out = pipeline.detect_now(d, &opts);
            pass.detect_s += started.elapsed().as_secs_f64();
            sinks.take(out, warnings)?;
        }
        if is_scan && let Some(stamp_ns) = stamp_ns {
            let stamp = stamp_ns as f64 * 1e-9;
            pass.first_stamp.get_or_insert(stamp);
            if stamp >= pass.last_stamp {
                pass.last_stamp = stamp;
                pass.last_stamp_ns = stamp_ns;
            }
            sinks.snapshot(pipeline, pass.last_stamp_ns, args)?;
            if pass.scans.is_multiple_of(64) {
                pb.set_message(format!("{} regions", pipeline.ugv().graph().nodes().len()));
            }
        }
    }
    Ok(pass)
}

/// The SLAM settings (`--slam-params`, else the profile's `slam`, else the defaults); `None`
/// under `--no-slam`.
fn slam_params(args: &Args, profile: &RobotProfile) -> Result<Option<SlamParams>> {
    match &args.slam_params {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let params: SlamParams = serde_json::from_str(&text)
                .with_context(|| format!("{}: SLAM parameters", p.display()))?;
            Ok(Some(params))
        }
        None if args.no_slam => Ok(None),
        None => Ok(Some(profile.slam.clone().unwrap_or_default())),
    }
}

/// The `slam` object of summary.json: whether it ran, its counters and every closure that
/// passed the scan checks.
fn slam_summary(mapper: &UgvMapper) -> serde_json::Value {
    match mapper.slam_stats() {
        Some(stats) => serde_json::json!({
            "enabled": true,
            "stats": stats,
            "closures": mapper.loop_closures(),
        }),
        None => serde_json::json!({ "enabled": false }),
    }
}

/// Writes `map.json`, `map.png`, `path.csv` and `trajectory.csv`.
fn write_maps(out: &Path, pipeline: &OnboardPipeline) -> Result<()> {
    let path = |name: &str| out.join(name);
    std::fs::write(path("map.json"), write_prior_map(pipeline.map()))
        .with_context(|| format!("writing {}", path("map.json").display()))?;
    let img = mapping::viz::map_image(pipeline.ugv().grid(), pipeline.map(), pipeline.ugv().path());
    img.save(path("map.png"))
        .with_context(|| format!("writing {}", path("map.png").display()))?;
    let mut csv = String::from("stamp,x,y,yaw\n");
    for p in pipeline.ugv().path() {
        csv.push_str(&format!(
            "{:.3},{:.3},{:.3},{:.5}\n",
            p.stamp, p.pos.0, p.pos.1, p.yaw
        ));
    }
    std::fs::write(path("path.csv"), csv)
        .with_context(|| format!("writing {}", path("path.csv").display()))?;
    let mut csv = String::from("stamp,x,y,yaw\n");
    for (stamp, p) in pipeline.ugv().trajectory() {
        csv.push_str(&format!("{stamp:.6},{:.4},{:.4},{:.6}\n", p.x, p.y, p.th));
    }
    std::fs::write(path("trajectory.csv"), csv)
        .with_context(|| format!("writing {}", path("trajectory.csv").display()))?;
    Ok(())
}

fn objects_by_label(pipeline: &OnboardPipeline) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for n in pipeline
        .map()
        .nodes()
        .filter(|n| n.kind == NodeKind::Object)
    {
        *m.entry(n.label.clone()).or_default() += 1;
    }
    m
}

/// Runs `map-bag`.
pub fn run(args: Args) -> Result<std::process::ExitCode> {
    let started = Instant::now();
    let profile = load_profile(&args)?;
    let progress = std::io::stderr().is_terminal();
    let bag = Bag::open_with(&args.bag, &bags::OpenOptions { progress })
        .with_context(|| format!("opening {}", args.bag.display()))?;
    for e in bag.errors() {
        eprintln!("warning: {}: {e}", args.bag.display());
    }
    let mut warnings = Warnings::default();
    let topics = pick_topics(&bag, &args)?;
    let labels = match &args.labels {
        Some(l) => super::detect::parse_labels(l)?,
        None => mapping::pipeline::DEFAULT_LABELS
            .iter()
            .map(|s| s.to_string())
            .collect(),
    };
    let config = PipelineConfig {
        detection_period: args.detection_period,
        labels: labels.clone(),
        depth_scan: mapping::pipeline::DepthScanConfig {
            floor_z: args.floor_z,
            ..Default::default()
        },
        // The SLAM is enabled below, as the flags say.
        profile: RobotProfile {
            slam: None,
            ..profile.clone()
        },
        ..PipelineConfig::default()
    };
    let mut pipeline = OnboardPipeline::new(config)?;
    if let Some(params) = slam_params(&args, &profile)? {
        pipeline
            .enable_slam(params)
            .context("enabling the 2D SLAM")?;
    }
    let pose_source = feed_poses(&bag, &topics, &args, &mut pipeline, &mut warnings)?;
    let mut detector = if topics.has_camera() && !args.no_objects {
        let dir = super::detect::models_dir(args.models_dir.clone());
        Some(load_detector(&dir, &labels).with_context(|| {
            format!(
                "loading the detector from {} (give --no-objects to map free space only)",
                dir.display()
            )
        })?)
    } else {
        None
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut sinks = Sinks::create(&args.out, pipeline.odom_frame())?;
    let (free_topic, free_type) = match &topics.scan {
        Some((n, t)) => (n.clone(), t.clone()),
        None => (topics.depth.clone().unwrap_or_default(), IMAGE.to_string()),
    };
    let count = bag.topic(&free_topic).map_or(0, |t| t.count);
    let total = args.max_scans.map_or(count, |m| m.min(count));
    eprintln!(
        "map-bag: {total} scans on {free_topic} [{free_type}], poses from {pose_source}, robot {}{}",
        profile.robot,
        match (&detector, &topics.color) {
            (Some(d), Some((c, _))) =>
                format!(", objects from {c} ({}: {})", d.name(), labels.join(", ")),
            _ => String::new(),
        }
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
    warnings.pb = Some(pb.clone());
    let map_started = Instant::now();
    let pass = sensor_pass(
        &bag,
        &topics,
        &args,
        &mut pipeline,
        &mut detector,
        &mut sinks,
        &mut warnings,
        &pb,
        total,
    )?;
    pb.finish_and_clear();
    warnings.pb = None;
    let out = pipeline.finish(pass.last_stamp_ns);
    sinks.take(out, &mut warnings)?;
    let (batches, delta_bytes, json_bytes) = sinks.finish(&pipeline, pass.last_stamp_ns)?;
    let mapping_s = map_started.elapsed().as_secs_f64();
    write_maps(&args.out, &pipeline)?;
    let summary = summarise(
        &args,
        &topics,
        &pose_source,
        &pipeline,
        &pass,
        &warnings,
        started,
        mapping_s,
        (batches, delta_bytes, json_bytes),
    );
    std::fs::write(
        args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;
    print_summary(&args, &pipeline, &summary, &warnings);
    Ok(std::process::ExitCode::SUCCESS)
}

#[allow(clippy::too_many_arguments)]
fn summarise(
    args: &Args,
    topics: &Topics,
    pose_source: &str,
    pipeline: &OnboardPipeline,
    pass: &Pass,
    warnings: &Warnings,
    started: Instant,
    mapping_s: f64,
    (batches, delta_bytes, json_bytes): (usize, usize, usize),
) -> serde_json::Value {
    let mapper = pipeline.ugv();
    let map = pipeline.map();
    let ev: MapEvaluation = evaluate(
        map,
        mapper.grid(),
        mapper.path(),
        mapper.profile().node_spacing,
    );
    let duration = (pass.last_stamp - pass.first_stamp.unwrap_or(pass.last_stamp)).max(0.0);
    let per_s = |b: usize| {
        if duration > 0.0 {
            b as f64 / duration
        } else {
            0.0
        }
    };
    let st = mapper.stats();
    let ps = pipeline.stats();
    let (scan_topic, scan_type) = match &topics.scan {
        Some((n, t)) => (n.clone(), t.clone()),
        None => (topics.depth.clone().unwrap_or_default(), IMAGE.to_string()),
    };
    let mut summary = serde_json::json!({
        "bag": args.bag.display().to_string(),
        "scan_topic": scan_topic,
        "scan_type": scan_type,
        "free_space_from": if topics.scan.is_some() { "lidar" } else { "depth" },
        "pose_source": pose_source,
        "scans_read": pass.scans,
        "scans_integrated": st.scans,
        "scans_skipped": st.skipped,
        "warnings": warnings.counts,
        "bag_duration_s": duration,
        "batches": batches,
        "delta_wire_bytes": delta_bytes,
        "delta_json_bytes": json_bytes,
        "delta_wire_bytes_per_s": per_s(delta_bytes),
        "raw_scan_bytes_per_s": per_s(pass.raw_scan_bytes),
        "mapping_s": mapping_s,
        "wall_s": started.elapsed().as_secs_f64(),
        "realtime_factor": if mapping_s > 0.0 { duration / mapping_s } else { 0.0 },
        "peak_rss_mb": peak_rss_mb(),
        "grid_tiles": mapper.grid().tile_count(),
        "grid_tiles_evicted": mapper.grid().evicted_tiles(),
        "grid_bytes": mapper.grid().memory_bytes(),
        "nodes_placed": st.placed,
        "nodes_moved": st.moved,
        "nodes_removed": st.removed,
        "islands_removed": st.islands_removed,
        "regions_merged": st.merged,
        "relocations": st.relocations,
        "graph_updates": st.updates,
        "ground_fraction": if st.cloud_points > 0 { st.ground_points as f64 / st.cloud_points as f64 } else { 0.0 },
        "evaluation": ev,
        "loop_closures": {
            "found": mapper.loop_closures().len(),
            "accepted": mapper.loop_closures().iter().filter(|c| c.accepted).count(),
            "by_outcome": closure_outcomes(mapper.loop_closures()),
        },
        "slam": slam_summary(mapper),
    });
    let objects = serde_json::json!({
        "camera_topic": topics.color.as_ref().map(|c| c.0.clone()),
        "depth_topic": topics.depth.clone(),
        "labels": pipeline.labels(),
        "frames": ps.frames,
        "frames_detected": ps.frames_detected,
        "frames_dropped": ps.frames_dropped,
        "detections": ps.detections,
        "observations": ps.observations,
        "tracks": pipeline.tracker().tracks().len(),
        "objects": map.objects().count(),
        "objects_by_label": objects_by_label(pipeline),
        "object_connections": map.object_connections().count(),
        "detect_s": pass.detect_s,
    });
    if let (Some(s), Some(o)) = (summary.as_object_mut(), objects.as_object()) {
        s.extend(o.clone());
    }
    summary
}

fn print_summary(
    args: &Args,
    pipeline: &OnboardPipeline,
    s: &serde_json::Value,
    warnings: &Warnings,
) {
    let st = pipeline.ugv().stats();
    let f = |k: &str| s[k].as_f64().unwrap_or(0.0);
    let ev = &s["evaluation"];
    let e = |k: &str| ev[k].as_f64().unwrap_or(0.0);
    println!(
        "map-bag {}: {} scans ({} skipped) over {:.1} s of bag time in {:.2} s ({:.0}x real time), peak RSS {:.0} MB",
        args.bag.display(),
        st.scans,
        st.skipped,
        f("bag_duration_s"),
        f("mapping_s"),
        f("realtime_factor"),
        peak_rss_mb().unwrap_or(0.0)
    );
    println!(
        "  map: {} regions, {} edges, {} components; {} batches, {} wire bytes ({:.0} B/s; raw scans {:.0} B/s)",
        e("regions"),
        e("edges"),
        e("components"),
        f("batches"),
        f("delta_wire_bytes"),
        f("delta_wire_bytes_per_s"),
        f("raw_scan_bytes_per_s")
    );
    println!(
        "  checks: max pose→region {:.2} m (limit {:.2}, {} beyond), {} path breaks of {} steps ({} where the path crosses an occupied cell), {} edges through occupied cells, {} nodes added on {:.0} m of revisits",
        e("max_pose_to_region"),
        e("limit"),
        e("poses_beyond_limit"),
        e("path_breaks"),
        e("path_pairs"),
        e("path_breaks_across_occupied"),
        e("edges_through_occupied"),
        e("nodes_added_on_revisits"),
        e("revisit_length_m")
    );
    println!(
        "  traversed layer: {} cells where the robot's footprint was, {} of them occupied by the hits alone (overridden: free); {} edges cross such a cell; {} island nodes removed",
        e("traversed_cells"),
        e("traversed_overriding_occupied"),
        e("edges_through_raw_occupied"),
        st.islands_removed
    );
    if s["camera_topic"].is_string() {
        println!(
            "  objects: {} frames, {} detected ({:.1} s in the detector), {} detections, {} localised, {} tracks, {} object nodes {}, {} object–region edges",
            f("frames"),
            f("frames_detected"),
            f("detect_s"),
            f("detections"),
            f("observations"),
            f("tracks"),
            f("objects"),
            s["objects_by_label"],
            f("object_connections")
        );
    }
    if let Some(st) = pipeline.ugv().slam_stats() {
        println!(
            "  slam: {} keyframes, {} submaps; loop closures: {} searches, {} found, {} accepted ({} inconsistent with the graph, {} unconfirmed), {} optimisations",
            st.keyframes,
            st.submaps,
            st.searches,
            s["loop_closures"]["found"],
            s["loop_closures"]["accepted"],
            st.rejected_inconsistent,
            st.unconfirmed,
            st.optimizations
        );
    }
    if !warnings.counts.is_empty() {
        println!("  warnings: {:?}", warnings.counts);
    }
    println!("  wrote {}", Path::new(&args.out).display());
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

/// How many closures ended each way (`accepted`, `inconsistent`, `unconfirmed`, `ambiguous`).
fn closure_outcomes(closures: &[mapping::ugv::slam::LoopClosure]) -> serde_json::Value {
    let mut counts = serde_json::Map::new();
    for c in closures {
        let key = c.outcome.name();
        let n = counts.get(key).and_then(|v| v.as_u64()).unwrap_or(0);
        counts.insert(key.to_owned(), (n + 1).into());
    }
    counts.into()
}
