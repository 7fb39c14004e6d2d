//! The whole onboard pipeline on one stream, side by side with the stream's real time:
//! KITTI-size LiDAR clouds (the six real 124k-point KITTI scans, cycled) at 10 Hz plus a
//! 640x480 RGB-D camera (the real 7-Scenes frames, cycled) at 5 Hz, poses from the 7-Scenes
//! odometry. Everything runs on the calling thread (run it under `taskset -c 0`: one core):
//! decoding, ground segmentation, grid, regions, YOLOX, localisation, tracking, object nodes.
//!
//! Reports: × real time, peak RSS, image-to-object-delta latency (from the colour message
//! entering the pipeline to the batch its detections produced), YOLOX frame time. The
//! Python onnxruntime reference (models/tests/fixtures/yolox_reference.py --bench) runs on
//! the same frame in the same process tree right after, for the side-by-side ratio.
//!
//! A planar-LiDAR robot's 2D SLAM is timed after, on the same thread: the whole ACES bag
//! (wheel odometry and laser scans, 1,365 s, loops closed) through a pipeline with the
//! agent's free-space settings and SLAM, and the two together against real time (a robot
//! with a planar LiDAR and an RGB-D camera spends both).
//!
//! `SECONDS=20 cargo bench -p mapping --bench onboard` (bench/onboard.sh pins it to core 0).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use bags::LaserScan;
use bags::{
    Bag, CameraInfo, CompressedImage, Image, MessageFilter, MessageRef, Odometry, PointCloud2,
    TfMessage, Time,
};
use mapping::pipeline::{OnboardPipeline, PipelineConfig, SensorMessage};
use mapping::ugv::RobotProfile;
use mapping::ugv::slam::SlamParams;
use models::{DetectOptions, Detector, SessionOptions, Yolox};

fn shared(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(rel);
    assert!(p.exists(), "bench input missing: {}", p.display());
    p
}

fn all<T: bags::RosMessage>(bag: &Bag, topic: &str) -> Vec<T> {
    bag.messages(&MessageFilter::all().topics([topic]))
        .map(|m| m.decode_as::<T>().expect("bench input decodes"))
        .collect()
}

/// One topic of a bag read as the bench goes, one message at a time (the bag is memory
/// mapped; at most a few decompressed chunks are held), starting over at the end.
struct Stream<'a> {
    bag: &'a Bag,
    topic: &'static str,
    messages: Box<dyn Iterator<Item = MessageRef<'a>> + 'a>,
}

impl<'a> Stream<'a> {
    fn new(bag: &'a Bag, topic: &'static str) -> Self {
        assert!(bag.topic(topic).is_some(), "bench input lacks {topic}");
        Stream {
            bag,
            topic,
            messages: Box::new(bag.messages(&MessageFilter::all().topics([topic]))),
        }
    }

    /// The next message decoded, the first one again after the last.
    fn next<T: bags::RosMessage>(&mut self) -> T {
        let m = match self.messages.next() {
            Some(m) => m,
            None => {
                *self = Stream::new(self.bag, self.topic);
                self.messages.next().expect("bench topic has messages")
            }
        };
        m.decode_as::<T>().expect("bench input decodes")
    }

    /// Passes over the next message without decoding it.
    fn skip(&mut self) {
        if self.messages.next().is_none() {
            *self = Stream::new(self.bag, self.topic);
            self.messages.next();
        }
    }
}

/// Where the bench's wall time went.
#[derive(Default)]
struct Stages {
    /// Reading and decoding the bags' messages (a robot's DDS does this).
    read: Duration,
    /// Odometry and the cloud: ground segmentation, grid, regions.
    lidar: Duration,
    /// Camera infos, depth and colour into the pipeline (depth free space is off: a LiDAR maps).
    camera: Duration,
    /// Decoding the colour frame, YOLOX, localisation, tracking, object nodes.
    detect: Duration,
}

fn set_stamp(h: &mut bags::Header, t: u64) {
    h.stamp = Time::from_nanos(t);
}

/// A `/proc/self/status` memory line (`VmHWM:` peak, `VmRSS:` now), MB.
fn status_mb(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let l = s.lines().find(|l| l.starts_with(key))?.to_string();
            l.split_whitespace().nth(1)?.parse::<f64>().ok()
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// The CPU time this thread has run, from `/proc/thread-self/schedstat` (its first field, ns):
/// on a core shared with other processes, the wall time overstates what the pipeline needs.
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// User + system CPU time of the whole process (every thread, ONNX Runtime's included), from
/// `/proc/self/stat` (clock ticks of 1/100 s).
fn process_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            // Fields after the parenthesised command name; utime and stime are 14th and 15th.
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            Some(f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?)
        })
        .map_or(f64::NAN, |ticks| ticks / 100.0)
}

fn peak_rss_mb() -> f64 {
    status_mb("VmHWM:")
}

/// `/proc/loadavg`'s three load averages.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    // `cargo bench` (and bench/onboard.sh) pass `--bench`; under `cargo test` the bench runs
    // a smoke pass of the same code on a little data.
    let full = std::env::args().any(|a| a == "--bench");
    let seconds: u64 = std::env::var("SECONDS_OF_DATA")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if full { 20 } else { 2 });
    if !full {
        println!("smoke pass (no --bench): {seconds} s of data, the SLAM on 30 s of ACES");
    }
    let kitti = Bag::open(shared("bags/kitti_00_000000-000005.mcap")).unwrap();
    let scenes = Bag::open(shared("bags/7scenes_redkitchen_200.mcap")).unwrap();
    let kitti_static: Vec<TfMessage> = all(&kitti, "/tf_static");
    // Every sensor message is read from its bag when the bench's clock reaches it, as a
    // robot's messages arrive: nothing but the static transforms is held ahead.
    let mut clouds = Stream::new(&kitti, "/velodyne_points");
    let mut colors = Stream::new(&scenes, "/camera/color/image_raw/compressed");
    let mut depths = Stream::new(&scenes, "/camera/depth/image_raw");
    let mut color_info = Stream::new(&scenes, "/camera/color/camera_info");
    let mut depth_info = Stream::new(&scenes, "/camera/depth/camera_info");
    let mut odom = Stream::new(&scenes, "/odom");
    let scene_static: Vec<TfMessage> = all(&scenes, "/tf_static");
    // KITTI's sensor tree hangs under its own base frame; the camera bag's robot is base_link.
    let mut tf_static = kitti_static[0].clone();
    for t in &mut tf_static.transforms {
        if t.header.frame_id.trim_start_matches('/') != "base_link" {
            t.header.frame_id = "base_link".into();
        }
    }
    tf_static
        .transforms
        .extend(scene_static[0].transforms.iter().cloned());
    let first_jpeg: Vec<u8> = Stream::new(&scenes, "/camera/color/image_raw/compressed")
        .next::<CompressedImage>()
        .data
        .to_vec();
    let mut points = 0;

    let dir = shared("models/yolox");
    let mut yolox = Yolox::from_dir(
        &dir,
        &SessionOptions {
            intra_threads: Some(1),
        },
    )
    .unwrap();
    let labels: Vec<String> = ["chair", "diningtable", "cup", "tvmonitor"]
        .map(String::from)
        .into();
    let mut pipeline = OnboardPipeline::new(PipelineConfig {
        labels: labels.clone(),
        detection_period: 0.19,
        ..PipelineConfig::default()
    })
    .unwrap();
    let opts = DetectOptions::default();

    let t0 = 1_700_000_000_000_000_000u64;
    let tick = 100_000_000u64; // 10 Hz
    let ticks = seconds * 10;
    // Poses first for every tick (as TF arrives ahead of the sensors on a robot).
    pipeline.push("/tf_static", t0, SensorMessage::TfStatic(tf_static));
    // What the bench itself holds before the first message: the detector's session, the
    // ONNX Runtime library, the two bags' maps (pages are resident once read).
    let held_mb = status_mb("VmRSS:");
    let started = Instant::now();
    let cpu0 = thread_cpu_s();
    let process0 = process_cpu_s();
    let mut latencies = Vec::new();
    let mut detect_ms = Vec::new();
    let mut stage = Stages::default();
    let mut object_batches = 0usize;
    for k in 0..ticks {
        let t = t0 + k * tick;
        // The bag is 10 Hz like the LiDAR; the 5 Hz camera takes every other frame of it.
        let s0 = Instant::now();
        let mut o: Odometry = odom.next();
        set_stamp(&mut o.header, t);
        let mut c: PointCloud2 = clouds.next();
        set_stamp(&mut c.header, t);
        points = c.point_count();
        let camera = if k % 2 == 0 {
            let mut ci: CameraInfo = color_info.next();
            set_stamp(&mut ci.header, t);
            let mut di: CameraInfo = depth_info.next();
            set_stamp(&mut di.header, t);
            let mut d: Image = depths.next();
            set_stamp(&mut d.header, t);
            let mut col: CompressedImage = colors.next();
            set_stamp(&mut col.header, t);
            Some((ci, di, d, col))
        } else {
            for s in [&mut color_info, &mut depth_info, &mut depths, &mut colors] {
                s.skip();
            }
            None
        };
        let s1 = Instant::now();
        stage.read += s1 - s0;
        pipeline.push("/odom", t, SensorMessage::Odometry(o));
        pipeline.push("/velodyne_points", t, SensorMessage::PointCloud(c));
        let s2 = Instant::now();
        stage.lidar += s2 - s1;
        if let Some((ci, di, d, col)) = camera {
            let arrived = Instant::now();
            pipeline.push("/camera/color/camera_info", t, SensorMessage::ColorInfo(ci));
            pipeline.push("/camera/depth/camera_info", t, SensorMessage::DepthInfo(di));
            pipeline.push("/camera/depth/image_raw", t, SensorMessage::DepthImage(d));
            pipeline.push(
                "/camera/color/image_raw/compressed",
                t,
                SensorMessage::ColorCompressed(col),
            );
            let d0 = Instant::now();
            stage.camera += d0 - arrived;
            let out = pipeline.detect_now(&mut yolox as &mut dyn Detector, &opts);
            stage.detect += d0.elapsed();
            detect_ms.push(d0.elapsed().as_secs_f64() * 1e3);
            if !out.batches.is_empty() {
                object_batches += 1;
            }
            latencies.push(arrived.elapsed().as_secs_f64() * 1e3);
        }
    }
    let out = pipeline.finish(t0 + ticks * tick);
    let wall = started.elapsed().as_secs_f64();
    let cpu = thread_cpu_s() - cpu0;
    let process_cpu = process_cpu_s() - process0;
    let rss = peak_rss_mb();
    let bag_s = ticks as f64 * 0.1;
    let p95 = percentile(&mut latencies.clone(), 0.95);
    let p50 = percentile(&mut latencies, 0.5);
    let frame_ms = percentile(&mut detect_ms.clone(), 0.5);

    // YOLOX alone on one frame, Rust and Python, same process tree and core.
    let jpeg = std::env::temp_dir().join("onboard_bench_frame.jpg");
    std::fs::write(&jpeg, &first_jpeg).unwrap();
    let img = models::imaging::load_image(&jpeg).unwrap();
    let n = 30;
    let idx: Vec<usize> = labels
        .iter()
        .map(|l| yolox.class_index(l).unwrap())
        .collect();
    for _ in 0..3 {
        yolox.detect_classes(&img, &idx, &opts).unwrap();
    }
    let s = Instant::now();
    for _ in 0..n {
        yolox.detect_classes(&img, &idx, &opts).unwrap();
    }
    let rust_ms = s.elapsed().as_secs_f64() * 1e3 / n as f64;
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/tests/fixtures/yolox_reference.py");
    let py = Command::new("python3")
        .arg(&script)
        .args([
            dir.join("yolox_nano.onnx"),
            jpeg.clone(),
            dir.join("coco_classes.txt"),
        ])
        .arg(labels.join(","))
        .args(["--bench", &n.to_string(), "--threads", "1"])
        .env("OMP_NUM_THREADS", "1")
        .output();
    let py_ms = py.ok().filter(|o| o.status.success()).and_then(|o| {
        let s = String::from_utf8_lossy(&o.stdout).to_string();
        s.split(|c: char| !(c.is_ascii_digit() || c == '.'))
            .filter_map(|t| t.parse::<f64>().ok())
            .next_back()
    });

    println!(
        "onboard pipeline, one thread: {points}-point clouds at 10 Hz + 640x480 RGB-D at 5 Hz, {bag_s:.0} s of data"
    );
    println!(
        "  wall {wall:.2} s → {:.2}× real time (goal ≥ 3×)",
        bag_s / wall
    );
    println!(
        "  cpu {cpu:.2} s on this thread ({process_cpu:.2} s in the whole process) → {:.2}× real time per CPU second (the core is shared: load {})",
        bag_s / cpu.max(process_cpu),
        load_average()
    );
    println!(
        "  peak RSS {rss:.0} MB (goal ≤ 300); {held_mb:.0} MB of it before the first message (the detector's session, ONNX Runtime, the bags' maps), the pipeline's growth {:.0} MB",
        rss - held_mb
    );
    println!(
        "  image → object delta latency p50 {p50:.0} ms, p95 {p95:.0} ms (goal ≤ 250); {object_batches} frames produced object batches"
    );
    println!("  detector step (decode + YOLOX + localise + track) median {frame_ms:.1} ms");
    println!(
        "  wall by stage: reading the bags {:.2} s, odometry + cloud {:.2} s, camera messages {:.2} s, detection {:.2} s",
        stage.read.as_secs_f64(),
        stage.lidar.as_secs_f64(),
        stage.camera.as_secs_f64(),
        stage.detect.as_secs_f64()
    );
    match py_ms {
        Some(p) => println!(
            "  YOLOX frame (640x480, pre + inference + post): rust {rust_ms:.1} ms, python onnxruntime {p:.1} ms, ratio {:.2} (goal ≤ 1.1)",
            rust_ms / p
        ),
        None => println!(
            "  YOLOX frame: rust {rust_ms:.1} ms; the Python reference did not run (scripts/setup.sh)"
        ),
    }
    let objects = pipeline.map().objects().count();
    println!(
        "  map: {} regions, {objects} objects, {} batches; {} final-batch warnings",
        pipeline.map().regions().count(),
        pipeline.stats().batches,
        out.warnings.len()
    );
    drop(pipeline);
    let slam = planar_slam(if full { f64::INFINITY } else { 30.0 });
    println!(
        "planar 2D SLAM, same process (its loop-closure searches on a second thread, same core): aces.mcap, {} scans + wheel odometry, {:.0} s of data",
        slam.scans, slam.bag_s
    );
    println!(
        "  cpu {:.2} s (both threads) → {:.0}× real time; per scan (wall, the bag read as fast as it goes) median {:.2} ms, p99 {:.1} ms, max {:.0} ms; {} loop closures accepted, {} optimisations, {} map rebuilds",
        slam.cpu,
        slam.bag_s / slam.cpu,
        slam.median_ms,
        slam.p99_ms,
        slam.max_ms,
        slam.accepted,
        slam.optimizations,
        slam.relocations
    );
    println!(
        "  loop-closure searches: {}, the longest {:.0} ms on its thread; at the bag's own pace the front end would wait {:.0} ms at most for one (each is taken 3 keyframes after its own)",
        slam.search.searches,
        slam.search.longest_s * 1e3,
        slam.search.longest_wait_at_pace_s.max(0.0) * 1e3,
    );
    let both = 1.0 / (cpu.max(process_cpu) / bag_s + slam.cpu / slam.bag_s);
    println!(
        "  perception + SLAM on one core: {both:.2}× real time (CPU per second of data added; goal ≥ 3×); the process's peak RSS after both {:.0} MB",
        peak_rss_mb()
    );
}

/// What the SLAM stage measured.
struct SlamRun {
    scans: usize,
    bag_s: f64,
    cpu: f64,
    median_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    accepted: usize,
    optimizations: usize,
    relocations: usize,
    search: mapping::ugv::slam::SearchTiming,
}

/// The ACES bag's first `seconds` through an onboard pipeline with the agent's free-space
/// settings (20 cm cells, 10 m of scan, 4 m region spacing, `agent::agent::pipeline_config`)
/// and the default SLAM, every message read as it comes.
fn planar_slam(seconds: f64) -> SlamRun {
    let bag = Bag::open(shared("bags/aces.mcap")).unwrap();
    let tf_static: Vec<TfMessage> = all(&bag, "/tf_static");
    let mut pipeline = OnboardPipeline::new(PipelineConfig {
        profile: RobotProfile {
            robot: "bench".into(),
            node_spacing: 4.0,
            max_speed: 4.0,
            publish_period: 2.0,
            cell_size: 0.2,
            max_range: 10.0,
            place_range: 5.0,
            update_period: 1.0,
            slam: Some(SlamParams::default()),
            ..RobotProfile::default()
        },
        labels: vec!["chair".into()],
        ..PipelineConfig::default()
    })
    .unwrap();
    let filter = MessageFilter::all().topics(["/odom", "/scan"]);
    let (mut first, mut last) = (None, 0u64);
    if let Some(t) = tf_static.into_iter().next() {
        pipeline.push("/tf_static", 0, SensorMessage::TfStatic(t));
    }
    let mut per_scan = Vec::new();
    // The process's CPU: the loop-closure searches run on a thread of their own.
    let cpu0 = process_cpu_s();
    for m in bag.messages(&filter) {
        let t = m.log_time;
        if (t - *first.get_or_insert(t)) as f64 * 1e-9 > seconds {
            break;
        }
        last = t;
        if m.topic.name == "/odom" {
            let o: Odometry = m.decode_as().expect("bench input decodes");
            pipeline.push("/odom", t, SensorMessage::Odometry(o));
        } else {
            let s: LaserScan = m.decode_as().expect("bench input decodes");
            // Wall time per scan (the thread's CPU counter only advances at scheduler ticks;
            // the bench runs pinned to one core, where the two agree).
            let c = Instant::now();
            pipeline.push("/scan", t, SensorMessage::LaserScan(s));
            per_scan.push(c.elapsed().as_secs_f64() * 1e3);
        }
    }
    pipeline.finish(last);
    let cpu = process_cpu_s() - cpu0;
    let stats = pipeline.ugv().slam_stats().cloned().unwrap_or_default();
    let search = pipeline.ugv().slam_search_timing().unwrap_or_default();
    SlamRun {
        scans: per_scan.len(),
        bag_s: (last - first.unwrap_or(last)) as f64 * 1e-9,
        cpu,
        median_ms: percentile(&mut per_scan.clone(), 0.5),
        p99_ms: percentile(&mut per_scan.clone(), 0.99),
        max_ms: per_scan.iter().copied().fold(0.0, f64::max),
        accepted: stats.accepted,
        optimizations: stats.optimizations,
        relocations: pipeline.ugv().stats().relocations,
        search,
    }
}
