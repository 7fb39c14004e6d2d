//! The onboard mapping pipeline: time-stamped sensor messages in, one stream of
//! [`DeltaBatch`]es out. The agent (live, ROS 2 or the simulator) and `mapping map-bag`
//! (offline) drive the same [`OnboardPipeline`].
//!
//! - Poses: [`SensorMessage::Odometry`] and [`SensorMessage::Tf`] / [`SensorMessage::TfStatic`]
//!   fill one TF buffer; every extrinsic (`odom_from_base`, `base_from_camera`,
//!   `odom_from_lidar`) is looked up there at the message's stamp.
//! - Free space: LiDAR ([`SensorMessage::LaserScan`], [`SensorMessage::PointCloud`]) goes
//!   through [`UgvMapper`] (ground segmentation, occupancy grid, regions). Without a LiDAR,
//!   the depth image does: its points are moved into the gravity-aligned odometry frame,
//!   those in the obstacle height band above the floor become the nearest hit per bearing,
//!   and the bearings are cast into the grid as a planar scan (`depthimage_to_laserscan`, but
//!   levelled by the camera's TF pose).
//! - Objects: a colour frame (raw or compressed, with its `CameraInfo`) that is due for
//!   detection is decoded, paired with the depth image of the same stamp (or the last LiDAR
//!   cloud, projected through TF into the camera) and offered as a [`DetectionFrame`]
//!   ([`OnboardPipeline::take_detection_frame`]). Its detections come back later
//!   ([`OnboardPipeline::add_detections`]), from any thread or backend; they are localised
//!   ([`models::localize`]), tracked ([`Tracker`]) and published as object nodes with
//!   confidence, first/last seen, the observing robot and a visibility edge to the nearest
//!   region in line of sight through the occupancy grid ([`ObjectMapper`],
//!   [`OccupancyLineOfSight`]). [`DetectorWorker`] runs a [`models::Detector`] in its own
//!   thread with a one-frame queue (a newer frame replaces one still waiting), so the
//!   caller's loop never waits for inference; [`OnboardPipeline::detect_now`] does the same
//!   on the caller's thread (offline).
//! - Bad input never stops the pipeline: each message that cannot be used gives a
//!   [`PipelineWarning`] naming the topic and stamp, and nothing is mapped from it.
//!
//! One robot's batches carry consecutive sequence numbers; each is applied to the
//! pipeline's own map ([`OnboardPipeline::map`]) before it is returned.

mod camera;
mod located;
mod worker;

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use nalgebra::Isometry3;

use bags::{
    CameraInfo, CompressedImage, Image, LaserScan, Odometry, PointCloud2, TfBuffer, TfMessage,
    TransformStamped, Vector3,
};
use models::localize::LocalizeOptions;
use models::{Detection, Detections, Detector, RgbImage};
use semantic_map::{DeltaBatch, SemanticMap};

use crate::objects::{
    MapperConfig, ObjectMapper, ObjectsError, OccupancyLineOfSight, Tracker, TrackerConfig,
    VocabularyChange,
};
use crate::ugv::{CellState, MapWarning, RobotProfile, ScanData, UgvError, UgvMapper};

pub use camera::DepthScanConfig;
pub use located::{LocatedDetection, LocatedFrame};
pub use worker::{DetectorWorker, WorkerResult};

/// One time-stamped sensor message, tagged with the role it plays. The caller maps its
/// topics to roles (the profile or the bag names them); the topic travels along for warnings.
#[derive(Debug, Clone)]
#[allow(
    clippy::large_enum_variant,
    reason = "each message is moved once, into `push`; boxing the odometry's covariances would allocate for every message"
)]
pub enum SensorMessage {
    /// `nav_msgs/Odometry`: `header.frame_id ← child_frame_id` (odom ← base).
    Odometry(Odometry),
    /// `/tf`.
    Tf(TfMessage),
    /// `/tf_static` (transient local).
    TfStatic(TfMessage),
    /// A planar LiDAR.
    LaserScan(LaserScan),
    /// A 3D LiDAR (fields `x`, `y`, `z` needed).
    PointCloud(PointCloud2),
    /// The colour camera, raw (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`).
    ColorImage(Image),
    /// The colour camera, compressed (JPEG or PNG).
    ColorCompressed(CompressedImage),
    /// The colour camera's calibration.
    ColorInfo(CameraInfo),
    /// The depth camera (`16UC1` millimetres or `32FC1` metres), registered to colour.
    DepthImage(Image),
    /// The depth camera's calibration.
    DepthInfo(CameraInfo),
}

impl SensorMessage {
    /// The message's stamp: its header stamp, else `log_time_ns`; `None` for TF messages
    /// (each transform has its own).
    pub fn stamp_ns(&self, log_time_ns: u64) -> Option<u64> {
        let h = match self {
            SensorMessage::Odometry(m) => &m.header,
            SensorMessage::Tf(_) | SensorMessage::TfStatic(_) => return None,
            SensorMessage::LaserScan(m) => &m.header,
            SensorMessage::PointCloud(m) => &m.header,
            SensorMessage::ColorImage(m) | SensorMessage::DepthImage(m) => &m.header,
            SensorMessage::ColorCompressed(m) => &m.header,
            SensorMessage::ColorInfo(m) | SensorMessage::DepthInfo(m) => &m.header,
        };
        Some(header_stamp(h.stamp, log_time_ns))
    }
}

/// What kind of problem a [`PipelineWarning`] reports (stable names: summary keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum WarningKind {
    /// The message did not decode (or a cloud lacks x/y/z).
    Decode,
    /// No transform for the message's frame at its stamp.
    Frame,
    /// An image arrived before its `CameraInfo`, or the info is unusable.
    CameraInfo,
    /// An image encoding or format the pipeline cannot read.
    Encoding,
    /// A depth image that does not fit its calibration or the colour image.
    Depth,
    /// Detections that could not be used (unknown frame, backend error, stale).
    Detection,
    /// A mapper warning about a scan ([`MapWarning`]): points dropped, time backwards, …
    Scan(&'static str),
    /// A batch the pipeline built did not apply to its own map.
    Batch,
}

impl WarningKind {
    /// The name used in counts (`decode`, `frame`, `camera_info`, …).
    pub fn as_str(&self) -> &'static str {
        match self {
            WarningKind::Decode => "decode",
            WarningKind::Frame => "frame",
            WarningKind::CameraInfo => "camera_info",
            WarningKind::Encoding => "encoding",
            WarningKind::Depth => "depth",
            WarningKind::Detection => "detection",
            WarningKind::Scan(k) => k,
            WarningKind::Batch => "batch",
        }
    }
}

/// A message the pipeline could not (fully) use; the pipeline went on.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineWarning {
    /// The kind.
    pub kind: WarningKind,
    /// The topic the message came on.
    pub topic: String,
    /// Its stamp (header stamp, else log time), ns.
    pub stamp_ns: u64,
    /// What was wrong and what happened to the message.
    pub message: String,
}

impl std::fmt::Display for PipelineWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} at {} ns: {}",
            self.topic, self.stamp_ns, self.message
        )
    }
}

/// What one call produced: batches to send (in order) and warnings.
#[derive(Debug, Clone, Default)]
pub struct Output {
    /// Delta batches, consecutive `seq`, already applied to [`OnboardPipeline::map`].
    pub batches: Vec<DeltaBatch>,
    /// Problems with the input.
    pub warnings: Vec<PipelineWarning>,
    /// The detections this call localised, in the odometry frame (what the tracker got).
    pub observations: Vec<(u64, crate::objects::Observation)>,
}

/// A colour frame waiting for detections: hand `image` to a detector, then give the result
/// to [`OnboardPipeline::add_detections`] with the same `stamp_ns`.
#[derive(Debug, Clone)]
pub struct DetectionFrame {
    /// The frame's stamp, ns (its key).
    pub stamp_ns: u64,
    /// The colour topic.
    pub topic: String,
    /// The decoded image (8-bit RGB).
    pub image: Arc<RgbImage>,
}

/// A detector's answer for one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameDetections {
    /// The frame's stamp, ns.
    pub stamp_ns: u64,
    /// Boxes in colour-image pixels.
    pub detections: Vec<Detection>,
    /// A caption per detection (a VLM's or the detector's), same order; may be shorter.
    pub descriptions: Vec<Option<String>>,
    /// Requested labels this backend cannot detect.
    pub not_detectable: Vec<String>,
}

impl FrameDetections {
    /// From a [`Detector`]'s result (no captions).
    pub fn from_detections(stamp_ns: u64, d: Detections) -> Self {
        FrameDetections {
            stamp_ns,
            detections: d.detections,
            descriptions: Vec::new(),
            not_detectable: d.not_detectable,
        }
    }
}

/// Pipeline settings. Every extrinsic comes from TF; nothing here is a sensor pose.
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    /// Robot profile (name, grid, footprint, obstacle height band, publish period).
    pub profile: RobotProfile,
    /// The open vocabulary (changed live with [`OnboardPipeline::set_labels`]).
    pub labels: Vec<String>,
    /// The tracker's settings.
    pub tracker: TrackerConfig,
    /// The object mapper's settings (names, connection distance, thresholds).
    pub objects: MapperConfig,
    /// The odometry (map) frame; `None`: the first Odometry message's `frame_id`, else `odom`.
    pub odom_frame: Option<String>,
    /// The robot's base frame; `None`: the first Odometry message's `child_frame_id`.
    pub base_frame: Option<String>,
    /// Seconds of sensor time between frames offered for detection (0: every frame).
    pub detection_period: f64,
    /// Largest stamp difference between a colour frame and its depth image, s.
    pub depth_tolerance: f64,
    /// Free space from the depth image when no LiDAR message has come.
    pub depth_scan: DepthScanConfig,
    /// The depth statistic behind each box's position.
    pub localize: LocalizeOptions,
    /// Measurement σ of a localised detection at 1 m, growing with depth (m).
    pub sigma_at_1m: f64,
    /// Share of a box's metric extent (its larger side at its depth) added in quadrature to
    /// the measurement σ: the back-projected point of a box is the centre of the part in
    /// view, which moves over a large object as the view changes (default 0.25, about the
    /// σ of a uniform spread over the extent, 1/√12).
    pub extent_sigma: f64,
    /// Frames offered for detection and not answered yet, at most (oldest dropped).
    pub max_pending: usize,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            profile: RobotProfile::default(),
            labels: DEFAULT_LABELS.iter().map(|s| s.to_string()).collect(),
            tracker: TrackerConfig::default(),
            objects: MapperConfig::default(),
            odom_frame: None,
            base_frame: None,
            detection_period: 0.2,
            depth_tolerance: 0.02,
            depth_scan: DepthScanConfig::default(),
            localize: LocalizeOptions {
                stride: 2,
                ..LocalizeOptions::default()
            },
            sigma_at_1m: 0.1,
            extent_sigma: 0.25,
            max_pending: 4,
        }
    }
}

/// The vocabulary used when none is given.
pub const DEFAULT_LABELS: &[&str] = &[
    "person", "chair", "table", "mug", "tv", "bottle", "laptop", "car", "bicycle", "truck",
];

/// Errors building or reconfiguring a pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A bad robot profile.
    #[error(transparent)]
    Profile(#[from] UgvError),
    /// A bad tracker/mapper configuration or vocabulary.
    #[error(transparent)]
    Objects(#[from] ObjectsError),
    /// A bad pipeline setting.
    #[error("pipeline config: {field}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Counters of what the pipeline saw and did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PipelineStats {
    /// Colour frames received.
    pub frames: usize,
    /// Colour frames offered for detection.
    pub frames_offered: usize,
    /// Offered frames whose detections came back and were used.
    pub frames_detected: usize,
    /// Frames dropped before detection (a newer frame replaced them).
    pub frames_dropped: usize,
    /// Detections received.
    pub detections: usize,
    /// Detections localised in 3D (tracker observations).
    pub observations: usize,
    /// Depth images integrated as free space.
    pub depth_scans: usize,
    /// LiDAR messages received.
    pub lidar_scans: usize,
    /// Batches emitted.
    pub batches: usize,
}

/// Converts an odometry message to the transform it states (`frame_id ← child_frame_id`).
pub fn transform_from_odometry(o: &Odometry) -> TransformStamped {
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

/// The onboard mapping pipeline of one robot. See the module documentation.
pub struct OnboardPipeline {
    config: PipelineConfig,
    tf: TfBuffer,
    odom_frame: Option<String>,
    base_frame: Option<String>,
    ugv: UgvMapper,
    /// Free space comes from LiDAR (a LiDAR message arrived) or from depth.
    lidar: bool,
    tracker: Tracker,
    objects: ObjectMapper,
    map: SemanticMap,
    seq: u64,
    camera: camera::CameraState,
    last_track_stamp: Option<f64>,
    last_scan_stamp: f64,
    /// LiDAR messages waiting for odometry past their stamp, oldest first.
    waiting_lidar: VecDeque<LidarInput>,
    stats: PipelineStats,
    warned_once: BTreeMap<String, ()>,
}

fn header_stamp(stamp: bags::Time, log_time_ns: u64) -> u64 {
    if stamp.nanos() > 0 {
        stamp.nanos()
    } else {
        log_time_ns
    }
}

impl OnboardPipeline {
    /// A pipeline with `config` (validated here).
    pub fn new(config: PipelineConfig) -> Result<Self, PipelineError> {
        let bad = |field: &'static str, reason: String| PipelineError::Config { field, reason };
        for (field, v) in [
            ("detection_period", config.detection_period),
            ("depth_tolerance", config.depth_tolerance),
            ("sigma_at_1m", config.sigma_at_1m),
            ("extent_sigma", config.extent_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, format!("{v} must be a finite number ≥ 0")));
            }
        }
        if config.sigma_at_1m <= 0.0 {
            return Err(bad("sigma_at_1m", "must be > 0".into()));
        }
        if config.max_pending == 0 {
            return Err(bad("max_pending", "must be at least 1".into()));
        }
        config
            .depth_scan
            .validate()
            .map_err(|(field, reason)| bad(field, reason))?;
        let ugv = UgvMapper::new(config.profile.clone())?;
        let tracker = Tracker::new(config.tracker.clone(), &config.labels)?;
        let objects = ObjectMapper::new(&config.profile.robot, 1, config.objects.clone())?;
        Ok(OnboardPipeline {
            tf: TfBuffer::new(500_000_000),
            odom_frame: config.odom_frame.clone(),
            base_frame: config.base_frame.clone(),
            ugv,
            lidar: false,
            tracker,
            objects,
            map: SemanticMap::new(),
            seq: 0,
            camera: camera::CameraState::default(),
            last_track_stamp: None,
            last_scan_stamp: f64::NEG_INFINITY,
            stats: PipelineStats::default(),
            waiting_lidar: VecDeque::new(),
            warned_once: BTreeMap::new(),
            config,
        })
    }

    /// The settings.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }
    /// The map as published (every returned batch applied).
    pub fn map(&self) -> &SemanticMap {
        &self.map
    }
    /// The free-space mapper (grid, region graph, driven path).
    pub fn ugv(&self) -> &UgvMapper {
        &self.ugv
    }
    /// `map ← odom`, the free-space mapper's correction of the odometry
    /// ([`UgvMapper::map_from_odom`]): regions and objects are in the map frame, poses from TF
    /// and odometry in the odometry frame.
    pub fn map_from_odom(&self) -> Isometry3<f64> {
        self.ugv.map_from_odom()
    }

    /// Maps planar scans with 2D SLAM ([`UgvMapper::enable_slam`]); call it before the
    /// first scan.
    pub fn enable_slam(&mut self, params: crate::ugv::slam::SlamParams) -> Result<(), UgvError> {
        self.ugv.enable_slam(params)
    }
    /// The object tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }
    /// The object mapper (names of published tracks).
    pub fn objects(&self) -> &ObjectMapper {
        &self.objects
    }
    /// Counters.
    pub fn stats(&self) -> &PipelineStats {
        &self.stats
    }
    /// The TF buffer (poses and extrinsics received so far).
    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }
    /// The odometry frame in use (`odom` until an Odometry message names one).
    pub fn odom_frame(&self) -> &str {
        self.odom_frame.as_deref().unwrap_or("odom")
    }
    /// The vocabulary.
    pub fn labels(&self) -> &[String] {
        self.tracker.labels()
    }
    /// `true` once free space comes from a LiDAR (else from the depth image).
    pub fn uses_lidar(&self) -> bool {
        self.lidar
    }

    /// Changes the open vocabulary live; give the same labels to the detector.
    pub fn set_labels(&mut self, labels: &[String]) -> Result<VocabularyChange, PipelineError> {
        let change = self.tracker.set_labels(labels)?;
        self.config.labels = self.tracker.labels().to_vec();
        Ok(change)
    }

    /// Takes one sensor message (`log_time_ns`: receive time, used when the header has no
    /// stamp). Returns the batches it completed and its warnings.
    pub fn push(&mut self, topic: &str, log_time_ns: u64, msg: SensorMessage) -> Output {
        let mut out = Output::default();
        match msg {
            SensorMessage::Odometry(o) => {
                let t = transform_from_odometry(&o);
                if self.odom_frame.is_none() {
                    self.odom_frame = Some(t.header.frame_id.trim_start_matches('/').into());
                }
                if self.base_frame.is_none() {
                    self.base_frame = Some(t.child_frame_id.trim_start_matches('/').into());
                }
                self.tf.add(&t, false);
                self.place_waiting_lidar(false, &mut out);
            }
            SensorMessage::Tf(m) => {
                m.transforms.iter().for_each(|t| self.tf.add(t, false));
                self.place_waiting_lidar(false, &mut out);
            }
            SensorMessage::TfStatic(m) => {
                m.transforms.iter().for_each(|t| self.tf.add(t, true));
                self.place_waiting_lidar(false, &mut out);
            }
            SensorMessage::LaserScan(s) => {
                let stamp = header_stamp(s.header.stamp, log_time_ns);
                self.lidar_message(topic, stamp, &s.header.frame_id, &mut out, |_| {
                    Ok(ScanInput::Planar(s.clone()))
                });
            }
            SensorMessage::PointCloud(c) => {
                let stamp = header_stamp(c.header.stamp, log_time_ns);
                let frame = c.header.frame_id.clone();
                self.lidar_message(topic, stamp, &frame, &mut out, |_| {
                    cloud_points(&c).map(ScanInput::Cloud)
                });
            }
            SensorMessage::ColorInfo(i) => self.camera.color_info = Some(i),
            SensorMessage::DepthInfo(i) => self.camera.depth_info = Some(i),
            SensorMessage::ColorImage(img) => {
                let stamp = header_stamp(img.header.stamp, log_time_ns);
                let frame = img.header.frame_id.clone();
                self.color_message(
                    topic,
                    stamp,
                    &frame,
                    camera::ColorSource::Raw(img),
                    &mut out,
                );
            }
            SensorMessage::ColorCompressed(img) => {
                let stamp = header_stamp(img.header.stamp, log_time_ns);
                let frame = img.header.frame_id.clone();
                self.color_message(
                    topic,
                    stamp,
                    &frame,
                    camera::ColorSource::Compressed(img),
                    &mut out,
                );
            }
            SensorMessage::DepthImage(img) => {
                let stamp = header_stamp(img.header.stamp, log_time_ns);
                self.depth_message(topic, stamp, img, &mut out);
            }
        }
        out
    }

    /// The next frame due for detection, if any (each frame is offered once).
    pub fn take_detection_frame(&mut self) -> Option<DetectionFrame> {
        self.camera.ready.take()
    }

    /// Detections for the frame offered at `d.stamp_ns`: localised, tracked, published.
    pub fn add_detections(&mut self, d: FrameDetections) -> Output {
        let mut out = Output::default();
        let Some(frame) = self.camera.take_pending(d.stamp_ns) else {
            out.warnings.push(PipelineWarning {
                kind: WarningKind::Detection,
                topic: "detections".into(),
                stamp_ns: d.stamp_ns,
                message: "no frame waits for detections at this stamp (never offered, or dropped as stale); ignored".into(),
            });
            return out;
        };
        for l in &d.not_detectable {
            if self
                .warned_once
                .insert(format!("not_detectable {l}"), ())
                .is_none()
            {
                out.warnings.push(PipelineWarning {
                    kind: WarningKind::Detection,
                    topic: frame.topic.clone(),
                    stamp_ns: d.stamp_ns,
                    message: format!("label {l:?} is not detectable by this detector"),
                });
            }
        }
        self.stats.detections += d.detections.len();
        let stamp = d.stamp_ns as f64 * 1e-9;
        if self.last_track_stamp.is_some_and(|s| stamp < s) {
            out.warnings.push(PipelineWarning {
                kind: WarningKind::Detection,
                topic: frame.topic.clone(),
                stamp_ns: d.stamp_ns,
                message: "detections older than the last frame tracked; ignored".into(),
            });
            return out;
        }
        let (observations, described) =
            match frame.observations(&d, &self.config.localize, &self.measurement_noise()) {
                Ok(o) => o,
                Err(e) => {
                    out.warnings.push(PipelineWarning {
                        kind: WarningKind::Detection,
                        topic: frame.topic.clone(),
                        stamp_ns: d.stamp_ns,
                        message: format!("{e}; frame not mapped"),
                    });
                    return out;
                }
            };
        self.stats.observations += observations.len();
        out.observations = observations
            .iter()
            .map(|o| (d.stamp_ns, o.clone()))
            .collect();
        let view = frame.view(self.config.depth_scan.max_range);
        if let Err(e) = self
            .tracker
            .update_in_view(stamp, &observations, &|p: [f64; 3]| view.contains(p))
        {
            out.warnings.push(PipelineWarning {
                kind: WarningKind::Detection,
                topic: frame.topic.clone(),
                stamp_ns: d.stamp_ns,
                message: format!("tracker: {e}; frame not mapped"),
            });
            return out;
        }
        self.last_track_stamp = Some(stamp);
        self.stats.frames_detected += 1;
        self.describe(&described);
        self.publish_objects(stamp, &frame.topic, d.stamp_ns, &mut out);
        out
    }

    fn measurement_noise(&self) -> camera::MeasurementNoise {
        camera::MeasurementNoise {
            at_1m: self.config.sigma_at_1m,
            extent_fraction: self.config.extent_sigma,
        }
    }

    /// Runs `detector` on the waiting frame (if any) on this thread and adds its result.
    pub fn detect_now(
        &mut self,
        detector: &mut dyn Detector,
        opts: &models::DetectOptions,
    ) -> Output {
        let Some(frame) = self.take_detection_frame() else {
            return Output::default();
        };
        let labels = self.labels().to_vec();
        match detector.detect(&frame.image, &labels, opts) {
            Ok(d) => self.add_detections(FrameDetections::from_detections(frame.stamp_ns, d)),
            Err(e) => {
                self.camera.take_pending(frame.stamp_ns);
                let mut out = Output::default();
                out.warnings.push(PipelineWarning {
                    kind: WarningKind::Detection,
                    topic: frame.topic,
                    stamp_ns: frame.stamp_ns,
                    message: format!("detector {}: {e}; frame not mapped", detector.name()),
                });
                out
            }
        }
    }

    /// Adds what a [`DetectorWorker`] returned (its error becomes a warning).
    pub fn add_worker_result(&mut self, r: WorkerResult) -> Output {
        match r.result {
            Ok(d) => self.add_detections(FrameDetections::from_detections(r.stamp_ns, d)),
            Err(e) => {
                self.camera.take_pending(r.stamp_ns);
                let mut out = Output::default();
                out.warnings.push(PipelineWarning {
                    kind: WarningKind::Detection,
                    topic: r.topic,
                    stamp_ns: r.stamp_ns,
                    message: format!("detector: {e}; frame not mapped"),
                });
                out
            }
        }
    }

    /// The end of the input: LiDAR messages still waiting for their pose are placed with
    /// the newest one there is, then [`OnboardPipeline::settle`].
    pub fn finish(&mut self, stamp_ns: u64) -> Output {
        let mut out = Output::default();
        self.place_waiting_lidar(true, &mut out);
        self.settle_into(stamp_ns, &mut out);
        out
    }

    /// The last graph update, the whole-grid checks, and every change not sent yet, from the
    /// LiDAR messages placed so far (those waiting for their pose go on waiting).
    pub fn settle(&mut self, stamp_ns: u64) -> Output {
        let mut out = Output::default();
        self.settle_into(stamp_ns, &mut out);
        out
    }

    fn settle_into(&mut self, stamp_ns: u64, out: &mut Output) {
        let stamp = (stamp_ns as f64 * 1e-9).max(self.last_scan_stamp);
        let stamp = if stamp.is_finite() { stamp } else { 0.0 };
        let b = self.ugv.finish(stamp);
        self.follow_relocation();
        self.take_region_batch(b, "final batch", stamp_ns, out);
        self.publish_objects(stamp, "final batch", stamp_ns, out);
    }

    fn lidar_message(
        &mut self,
        topic: &str,
        stamp_ns: u64,
        frame: &str,
        out: &mut Output,
        decode: impl FnOnce(&mut Self) -> Result<ScanInput, String>,
    ) {
        self.stats.lidar_scans += 1;
        if !self.lidar {
            self.lidar = true;
            if self.stats.depth_scans > 0 {
                self.warn_once(
                    out,
                    "lidar_after_depth",
                    topic,
                    stamp_ns,
                    "a LiDAR started after depth-image free space; free space comes from the LiDAR from now on",
                );
            }
        }
        let scan = match decode(self) {
            Ok(s) => s,
            Err(e) => {
                out.warnings.push(self.warning(
                    WarningKind::Decode,
                    topic,
                    stamp_ns,
                    format!("{e}; skipped"),
                ));
                return;
            }
        };
        self.waiting_lidar.push_back(LidarInput {
            topic: topic.to_string(),
            stamp_ns,
            sensor: frame.trim_start_matches('/').to_string(),
            scan,
        });
        self.place_waiting_lidar(false, out);
    }

    /// Places the waiting LiDAR messages, oldest first, that odometry (and every other
    /// dynamic transform to the sensor) has reached, so that a message's pose is
    /// interpolated between samples, never the newest sample held past its stamp: the pose
    /// of a scan does not depend on whether its odometry arrived just before or just after
    /// it, or whether it came before the first odometry. A message waits at most
    /// [`LIDAR_WAIT_NS`] of LiDAR time (and at most [`LIDAR_WAITING_MAX`] wait) before it is
    /// placed with what there is (and skipped with a warning when that is no pose); `all`
    /// places every one.
    fn place_waiting_lidar(&mut self, all: bool, out: &mut Output) {
        if self.waiting_lidar.is_empty() {
            return; // the common case, on every odometry and TF message
        }
        let odom = self.odom_frame().to_string();
        while let Some(first) = self.waiting_lidar.front() {
            let newest_lidar = self.waiting_lidar.back().map_or(0, |l| l.stamp_ns);
            // A frame not known yet (no odometry, or no mount, has come) waits as well.
            let reached = self
                .tf
                .newest_common_ns(&odom, &first.sensor)
                .is_some_and(|t| t >= first.stamp_ns);
            let waited_enough = newest_lidar.saturating_sub(first.stamp_ns) > LIDAR_WAIT_NS
                || self.waiting_lidar.len() > LIDAR_WAITING_MAX;
            if !(all || reached || waited_enough) {
                break;
            }
            let input = self.waiting_lidar.pop_front().expect("front exists");
            self.place_lidar(input, out);
        }
    }

    /// Integrates one LiDAR message at its sensor's pose in the odometry frame.
    fn place_lidar(&mut self, input: LidarInput, out: &mut Output) {
        let LidarInput {
            topic,
            stamp_ns,
            sensor,
            scan,
        } = input;
        let topic = topic.as_str();
        let odom = self.odom_frame().to_string();
        let pose = match self.tf.lookup(&odom, &sensor, stamp_ns) {
            Ok(p) => p,
            Err(e) => {
                out.warnings.push(self.warning(
                    WarningKind::Frame,
                    topic,
                    stamp_ns,
                    format!("no pose for frame {sensor:?} in {odom:?}: {e}; skipped"),
                ));
                return;
            }
        };
        let sensor_height = self
            .base_frame
            .as_deref()
            .and_then(|b| self.tf.lookup(b, &sensor, stamp_ns).ok())
            .map(|t| t.translation.vector.z)
            .filter(|z| *z > 0.05);
        let stamp = stamp_ns as f64 * 1e-9;
        let warnings = match &scan {
            ScanInput::Planar(s) => self.ugv.add_scan(
                stamp,
                &pose,
                ScanData::Planar {
                    angle_min: s.angle_min,
                    angle_increment: s.angle_increment,
                    range_min: s.range_min,
                    range_max: s.range_max,
                    ranges: &s.ranges,
                },
            ),
            ScanInput::Cloud(p) => self.ugv.add_scan(
                stamp,
                &pose,
                ScanData::Cloud {
                    points: p,
                    sensor_height,
                },
            ),
        };
        // Moved objects go out at once.
        if self.follow_relocation() && self.objects.stats().added > 0 {
            self.publish_objects(stamp, topic, stamp_ns, out);
        }
        self.scan_done(topic, stamp_ns, warnings, out);
        if let ScanInput::Cloud(p) = scan
            && self.camera.wants_lidar()
        {
            self.camera.last_cloud = Some(camera::CloudFrame {
                stamp_ns,
                frame: sensor,
                points: Arc::new(p),
            });
        }
    }

    /// Moves what was placed in the map frame from the robot's view with the optimisations
    /// of the SLAM graph since the last scan: the tracker's objects (each anchored at its
    /// last detection, whose near view weighs most in its estimate) and the frames waiting
    /// for detections. Returns whether anything moved.
    fn follow_relocation(&mut self) -> bool {
        let Some(r) = self.ugv.take_relocation() else {
            return false;
        };
        self.tracker.relocate(|anchor, p| {
            let (x, y) = r.at(anchor).apply((p[0], p[1]));
            [x, y, p[2]]
        });
        self.camera.relocate(&r);
        true
    }

    fn scan_done(
        &mut self,
        topic: &str,
        stamp_ns: u64,
        warnings: Vec<MapWarning>,
        out: &mut Output,
    ) {
        for w in warnings {
            out.warnings.push(self.warning(
                WarningKind::Scan(scan_kind(&w)),
                topic,
                stamp_ns,
                w.to_string(),
            ));
        }
        let stamp = stamp_ns as f64 * 1e-9;
        self.last_scan_stamp = self.last_scan_stamp.max(stamp);
        let b = self.ugv.poll(stamp);
        self.take_region_batch(b, topic, stamp_ns, out);
    }

    /// Applies a region batch to the map and, when regions changed, lets the objects follow
    /// (connections to removed or nearer regions).
    fn take_region_batch(
        &mut self,
        b: Result<Option<DeltaBatch>, UgvError>,
        topic: &str,
        stamp_ns: u64,
        out: &mut Output,
    ) {
        match b {
            Ok(Some(b)) => {
                let stamp = b.stamp;
                if self.emit(b, topic, stamp_ns, out) && self.objects.stats().added > 0 {
                    self.publish_objects(stamp, topic, stamp_ns, out);
                }
            }
            Ok(None) => {}
            Err(e) => {
                out.warnings
                    .push(self.warning(WarningKind::Batch, topic, stamp_ns, e.to_string()))
            }
        }
    }

    /// Numbers `b` in this pipeline's sequence and applies it; `false` when it did not apply.
    fn emit(&mut self, mut b: DeltaBatch, topic: &str, stamp_ns: u64, out: &mut Output) -> bool {
        b.seq = self.seq + 1;
        if let Err(e) = self.map.apply(&b) {
            out.warnings.push(self.warning(
                WarningKind::Batch,
                topic,
                stamp_ns,
                format!("batch not applied to the pipeline's map: {e}; dropped"),
            ));
            return false;
        }
        self.seq += 1;
        self.stats.batches += 1;
        out.batches.push(b);
        true
    }

    fn publish_objects(&mut self, stamp: f64, topic: &str, stamp_ns: u64, out: &mut Output) {
        let tracks = self.tracker.tracks();
        let grid = self.ugv.grid();
        let los = OccupancyLineOfSight::new(
            |x: f64, y: f64| grid.state_at(x, y) == CellState::Occupied,
            grid.cell_size(),
        );
        match self.objects.update(&self.map, &tracks, stamp, &los) {
            Ok(Some(b)) => {
                self.emit(b, topic, stamp_ns, out);
            }
            Ok(None) => {}
            Err(e) => {
                out.warnings
                    .push(self.warning(WarningKind::Batch, topic, stamp_ns, e.to_string()))
            }
        }
    }

    /// Captions go to the confirmed track of the same label nearest the observation.
    fn describe(&mut self, described: &[(crate::objects::Observation, String)]) {
        if described.is_empty() {
            return;
        }
        let tracks = self.tracker.tracks();
        for (o, text) in described {
            let best = tracks
                .iter()
                .filter(|t| t.label == o.label)
                .map(|t| {
                    let d: f64 = (0..3)
                        .map(|k| (t.point_in_map[k] - o.point_in_map[k]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    (t.id, d)
                })
                .filter(|(_, d)| *d < 1.0)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((id, _)) = best {
                let _ = self.objects.describe(id, text);
            }
        }
    }

    fn warning(
        &self,
        kind: WarningKind,
        topic: &str,
        stamp_ns: u64,
        message: String,
    ) -> PipelineWarning {
        PipelineWarning {
            kind,
            topic: topic.to_string(),
            stamp_ns,
            message,
        }
    }

    fn warn_once(
        &mut self,
        out: &mut Output,
        key: &str,
        topic: &str,
        stamp_ns: u64,
        message: &str,
    ) {
        if self.warned_once.insert(key.to_string(), ()).is_none() {
            out.warnings.push(PipelineWarning {
                kind: WarningKind::Detection,
                topic: topic.to_string(),
                stamp_ns,
                message: message.to_string(),
            });
        }
    }

    /// `odom ← frame` at `stamp_ns`, as a warning naming both frames when TF has no answer.
    fn odom_from(
        &self,
        frame: &str,
        topic: &str,
        stamp_ns: u64,
    ) -> Result<Isometry3<f64>, PipelineWarning> {
        let frame = frame.trim_start_matches('/');
        let odom = self.odom_frame();
        self.tf.lookup(odom, frame, stamp_ns).map_err(|e| {
            self.warning(
                WarningKind::Frame,
                topic,
                stamp_ns,
                format!("no pose for frame {frame:?} in {odom:?}: {e}; not mapped"),
            )
        })
    }
}

enum ScanInput {
    Planar(LaserScan),
    Cloud(Vec<[f32; 3]>),
}

/// A decoded LiDAR message and where it came from.
struct LidarInput {
    topic: String,
    stamp_ns: u64,
    /// Its frame (no leading `/`).
    sensor: String,
    scan: ScanInput,
}

/// The longest a LiDAR message waits for odometry past its stamp, in LiDAR stamps: when a
/// message this much newer has come, it is placed with the newest odometry there is, ns.
pub const LIDAR_WAIT_NS: u64 = 500_000_000;

/// At most this many LiDAR messages wait for odometry (a bound on the memory held).
pub const LIDAR_WAITING_MAX: usize = 16;

/// `x y z` of every point of a cloud (non-finite ones kept: the mapper counts them).
pub fn cloud_points(msg: &PointCloud2) -> Result<Vec<[f32; 3]>, String> {
    if let Some(points) = float32_xyz(msg) {
        return Ok(points);
    }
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

/// `x y z` read straight from the bytes when they are little-endian `FLOAT32` fields of one
/// element that fit the point and the data holds every row (what LiDAR drivers publish);
/// `None` for any other layout, which the general field decoder then reads or rejects.
fn float32_xyz(msg: &PointCloud2) -> Option<Vec<[f32; 3]>> {
    const FLOAT32: u8 = 7;
    let step = msg.point_step as usize;
    let offset = |name: &str| {
        let f = msg.fields.iter().find(|f| f.name == name)?;
        let off = f.offset as usize;
        (f.datatype == FLOAT32 && f.count <= 1 && off + 4 <= step).then_some(off)
    };
    let (x, y, z) = (offset("x")?, offset("y")?, offset("z")?);
    let (h, w) = (msg.height as usize, msg.width as usize);
    let row_step = msg.row_step as usize;
    if msg.is_bigendian || step == 0 || (h > 1 && row_step < w * step) {
        return None;
    }
    if h * w == 0 {
        return Some(Vec::new());
    }
    if msg.data.len() < (h - 1) * row_step + w * step {
        return None;
    }
    let read = |p: &[u8], o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
    let mut out = Vec::with_capacity(h * w);
    for r in 0..h {
        let row = &msg.data[r * row_step..r * row_step + w * step];
        out.extend(
            row.chunks_exact(step)
                .map(|p| [read(p, x), read(p, y), read(p, z)]),
        );
    }
    Some(out)
}

/// The summary name of a mapper warning.
pub fn scan_kind(w: &MapWarning) -> &'static str {
    match w {
        MapWarning::NonFinitePoints { .. } => "non_finite_points",
        MapWarning::EmptyScan => "empty_scan",
        MapWarning::BadPose => "bad_pose",
        MapWarning::TimeBackwards { .. } => "time_backwards",
        MapWarning::OdometryJump { .. } => "odometry_jump",
    }
}

/// `models` pose from a TF isometry.
pub(crate) fn to_pose(iso: &Isometry3<f64>) -> models::localize::Pose {
    let m = iso.rotation.to_rotation_matrix();
    let m = m.matrix();
    let t = iso.translation.vector;
    models::localize::Pose {
        rotation: [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ],
        translation: [t.x, t.y, t.z],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bags::PointField;

    /// A 2-row cloud of `fields` (name, offset, datatype) with padded points and rows.
    fn cloud(fields: &[(&str, u32, u8)], point_step: u32, big: bool) -> PointCloud2 {
        let (h, w) = (2u32, 3u32);
        let row_step = w * point_step + 5;
        let mut data = vec![0u8; (h * row_step) as usize];
        for r in 0..h {
            for i in 0..w {
                for (k, &(_, off, dt)) in fields.iter().enumerate() {
                    let v = (r * 10 + i) as f64 + 0.25 * k as f64 - 3.0;
                    let at = (r * row_step + i * point_step + off) as usize;
                    let bytes: Vec<u8> = match (dt, big) {
                        (7, false) => (v as f32).to_le_bytes().into(),
                        (7, true) => (v as f32).to_be_bytes().into(),
                        (8, false) => v.to_le_bytes().into(),
                        _ => v.to_be_bytes().into(),
                    };
                    data[at..at + bytes.len()].copy_from_slice(&bytes);
                }
            }
        }
        PointCloud2 {
            height: h,
            width: w,
            fields: fields
                .iter()
                .map(|&(name, offset, datatype)| PointField {
                    name: name.into(),
                    offset,
                    datatype,
                    count: 1,
                })
                .collect(),
            is_bigendian: big,
            point_step,
            row_step,
            data: data.into(),
            ..Default::default()
        }
    }

    /// What the general field decoder gives.
    fn decoded(c: &PointCloud2) -> Vec<[f32; 3]> {
        let t = c.points().unwrap();
        let (x, y, z) = (
            t.index("x").unwrap(),
            t.index("y").unwrap(),
            t.index("z").unwrap(),
        );
        t.values
            .chunks_exact(t.names.len())
            .map(|r| [r[x] as f32, r[y] as f32, r[z] as f32])
            .collect()
    }

    #[test]
    fn float32_clouds_read_directly_equal_the_general_decoder() {
        let lidar = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 16, 7)];
        let c = cloud(&lidar, 32, false);
        assert!(float32_xyz(&c).is_some());
        assert_eq!(cloud_points(&c).unwrap(), decoded(&c));
        let shuffled = [("z", 0, 7), ("intensity", 4, 7), ("x", 8, 7), ("y", 12, 7)];
        let c = cloud(&shuffled, 16, false);
        assert_eq!(cloud_points(&c).unwrap(), decoded(&c));
        // Other layouts take the general decoder.
        for c in [
            cloud(&lidar, 32, true),
            cloud(&[("x", 0, 8), ("y", 8, 8), ("z", 16, 8)], 24, false),
        ] {
            assert!(float32_xyz(&c).is_none());
            assert_eq!(cloud_points(&c).unwrap(), decoded(&c));
        }
        // Short data is the decoder's error, not a panic.
        let mut c = cloud(&lidar, 32, false);
        c.data = c.data.slice(..40);
        assert!(float32_xyz(&c).is_none());
        assert!(cloud_points(&c).is_err());
    }
}
