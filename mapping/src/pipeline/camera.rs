//! The camera side of the pipeline: colour frames with their calibration and TF pose, the
//! depth image (or LiDAR cloud) that localises their boxes, and free space from depth.

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3};

use bags::{CameraInfo, CompressedImage, Image, Pixels};
use models::RgbImage;
use models::localize::{
    DepthImage, Intrinsics, LocalizeOptions, Pose, Projection, localize_box_lidar,
    localize_detections,
};

use super::{
    DetectionFrame, FrameDetections, OnboardPipeline, Output, PipelineWarning, WarningKind, to_pose,
};
use crate::objects::{CameraView, Observation};
use crate::ugv::{Relocation, ScanData, UgvMapper};

/// Free space from a depth image (used while no LiDAR message has come).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthScanConfig {
    /// Every n-th pixel in x and y is used (default 4).
    pub stride: u32,
    /// Nearer returns are ignored, m (default 0.4).
    pub min_range: f64,
    /// Farther returns are ignored and "no return" clears this far, m (default 4.5, Kinect).
    pub max_range: f64,
    /// Bearing bins of the virtual scan, degrees (default 0.5).
    pub bearing_step_deg: f64,
    /// Height of the floor in the odometry frame, m. `None`: the base frame's origin is on
    /// the floor, unless the base frame is the camera itself (no height between them: a
    /// hand-held or head-mounted camera), in which case the floor is the odometry frame's
    /// z = 0.
    pub floor_z: Option<f64>,
}

impl Default for DepthScanConfig {
    fn default() -> Self {
        DepthScanConfig {
            stride: 4,
            min_range: 0.4,
            max_range: 4.5,
            bearing_step_deg: 0.5,
            floor_z: None,
        }
    }
}

impl DepthScanConfig {
    pub(super) fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.stride == 0 {
            return Err(("depth_scan.stride", "must be at least 1".into()));
        }
        if !(self.min_range.is_finite() && self.min_range >= 0.0) {
            return Err((
                "depth_scan.min_range",
                format!("{} must be ≥ 0", self.min_range),
            ));
        }
        if !(self.max_range.is_finite() && self.max_range > self.min_range) {
            return Err((
                "depth_scan.max_range",
                format!("{} must be > min_range {}", self.max_range, self.min_range),
            ));
        }
        if !(self.bearing_step_deg.is_finite() && self.bearing_step_deg > 0.0) {
            return Err(("depth_scan.bearing_step_deg", "must be > 0".into()));
        }
        if self.floor_z.is_some_and(|z| !z.is_finite()) {
            return Err(("depth_scan.floor_z", "must be finite".into()));
        }
        Ok(())
    }
}

/// A colour image as it came.
pub(super) enum ColorSource {
    Raw(Image),
    Compressed(CompressedImage),
}

impl ColorSource {
    fn decode(&self) -> Result<RgbImage, String> {
        match self {
            ColorSource::Raw(img) => {
                let d = img.decode().map_err(|e| e.to_string())?;
                let rgb = match d.pixels {
                    Pixels::Rgb8(v) => v,
                    Pixels::Mono8(v) => v.iter().flat_map(|&g| [g, g, g]).collect(),
                    _ => {
                        return Err(format!(
                            "encoding {:?} is not a colour encoding (rgb8, bgr8, rgba8, bgra8, mono8)",
                            img.encoding
                        ));
                    }
                };
                RgbImage::from_raw(d.width, d.height, rgb)
                    .ok_or_else(|| "pixel buffer does not match the image size".to_string())
            }
            ColorSource::Compressed(c) => {
                let fmt = c.format.to_ascii_lowercase();
                if !(fmt.contains("jpeg") || fmt.contains("jpg") || fmt.contains("png")) {
                    return Err(format!("format {:?} is not JPEG or PNG", c.format));
                }
                models::imaging::decode_image(&c.data, std::path::Path::new("CompressedImage"))
                    .map_err(|e| {
                        let why = match e {
                            models::ModelError::ImageDecode { message, .. } => message,
                            other => other.to_string(),
                        };
                        format!(
                            "CompressedImage ({}): {} bytes do not decode: {}",
                            c.format,
                            c.data.len(),
                            why.trim()
                        )
                    })
            }
        }
    }
}

/// A decoded depth image with its calibration and pose.
pub(super) struct DepthFrame {
    stamp_ns: u64,
    depth: Arc<DepthImage>,
    k: Intrinsics,
    odom_from_camera: Isometry3<f64>,
}

/// The last LiDAR cloud, kept for localising boxes when there is no depth camera.
pub(super) struct CloudFrame {
    pub(super) stamp_ns: u64,
    pub(super) frame: String,
    pub(super) points: Arc<Vec<[f32; 3]>>,
}

/// A decoded colour frame with its calibration and pose, waiting for its depth.
struct ColorFrame {
    stamp_ns: u64,
    topic: String,
    image: Arc<RgbImage>,
    k: Intrinsics,
    p: Projection,
    odom_from_camera: Isometry3<f64>,
}

/// The measurement σ of a localised box, per axis: the depth sensor's, growing with range
/// (`at_1m · max(1, depth)`), and in quadrature `extent_fraction` of the box's metric extent:
/// a box's back-projected point is the centre of the part in view, which moves over a large
/// object (a table, a TV) as the viewpoint changes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MeasurementNoise {
    pub(super) at_1m: f64,
    pub(super) extent_fraction: f64,
}

impl MeasurementNoise {
    fn sigma(&self, depth: f64, extent_m: f64) -> f64 {
        let range = self.at_1m * depth.max(1.0);
        let extent = self.extent_fraction * extent_m;
        range.hypot(extent)
    }
}

/// How an offered frame's boxes are localised.
enum Geometry {
    Depth(DepthFrame),
    Lidar {
        points: Arc<Vec<[f32; 3]>>,
        camera_from_lidar: Pose,
    },
}

/// A frame's tracker observations, and the captions that came with some of them.
pub(super) type FrameObservations = (Vec<Observation>, Vec<(Observation, String)>);

/// A frame offered for detection, kept until its detections come back.
pub(super) struct PendingFrame {
    stamp_ns: u64,
    pub(super) topic: String,
    size: (u32, u32),
    k: Intrinsics,
    p: Projection,
    odom_from_camera: Isometry3<f64>,
    /// The free-space mapper's `map ← odom` when the frame was offered (the SLAM's
    /// correction; identity without it): objects are placed in the map frame regions use.
    map_from_odom: Isometry3<f64>,
    geometry: Geometry,
}

impl PendingFrame {
    /// Tracker observations of `d`'s boxes, and the captions that came with some of them.
    pub(super) fn observations(
        &self,
        d: &FrameDetections,
        opts: &LocalizeOptions,
        noise: &MeasurementNoise,
    ) -> Result<FrameObservations, String> {
        let mut obs = Vec::new();
        let mut described = Vec::new();
        let located: Vec<Option<([f64; 3], f64)>> = match &self.geometry {
            Geometry::Depth(df) => {
                let pose = to_pose(&(self.map_from_odom * df.odom_from_camera));
                localize_detections(
                    &d.detections,
                    self.size,
                    &df.depth,
                    &df.k,
                    Some(&pose),
                    opts,
                )
                .map_err(|e| e.to_string())?
                .into_iter()
                .map(|l| Some((l.position_map?, l.position_camera?[2])))
                .collect()
            }
            Geometry::Lidar {
                points,
                camera_from_lidar,
            } => {
                let pose = to_pose(&(self.map_from_odom * self.odom_from_camera));
                d.detections
                    .iter()
                    .map(|det| {
                        localize_box_lidar(
                            det.box_xyxy,
                            points,
                            camera_from_lidar,
                            &self.p,
                            Some(&pose),
                            opts,
                        )
                        .map(|l| l.and_then(|l| Some((l.position_map?, l.position_camera[2]))))
                        .map_err(|e| e.to_string())
                    })
                    .collect::<Result<_, _>>()?
            }
        };
        for (i, (det, at)) in d.detections.iter().zip(located).enumerate() {
            let Some((point_in_map, depth)) = at else {
                continue;
            };
            let s = noise.sigma(depth, self.extent_m(det.box_xyxy, depth));
            let o = Observation {
                label: det.label.clone(),
                class: det.class.clone(),
                score: det.score,
                point_in_map,
                sigma: Some([s; 3]),
            };
            if let Some(Some(text)) = d.descriptions.get(i)
                && !text.trim().is_empty()
            {
                described.push((o.clone(), text.clone()));
            }
            obs.push(o);
        }
        Ok((obs, described))
    }

    /// The larger metric side of a box (colour pixels) at `depth` metres.
    fn extent_m(&self, b: [f32; 4], depth: f64) -> f64 {
        let w = (b[2] - b[0]).max(0.0) as f64 / self.k.fx;
        let h = (b[3] - b[1]).max(0.0) as f64 / self.k.fy;
        let e = w.max(h) * depth;
        if e.is_finite() { e } else { 0.0 }
    }

    /// What the camera could see from this frame (for the tracker's miss counting).
    pub(super) fn view(&self, max_range: f64) -> CameraView {
        let mut v = CameraView::new(
            to_pose(&(self.map_from_odom * self.odom_from_camera)),
            self.k,
            self.size.0,
            self.size.1,
        );
        v.max_range = max_range;
        v
    }
}

/// Calibrations, recent depth frames and frames waiting for detection.
#[derive(Default)]
pub(super) struct CameraState {
    pub(super) color_info: Option<CameraInfo>,
    pub(super) depth_info: Option<CameraInfo>,
    depth_seen: bool,
    depths: VecDeque<DepthFrame>,
    pub(super) last_cloud: Option<CloudFrame>,
    waiting: Option<ColorFrame>,
    last_offer: Option<u64>,
    pub(super) ready: Option<DetectionFrame>,
    pending: VecDeque<PendingFrame>,
}

impl CameraState {
    /// Frames are localised from LiDAR only when there is a camera and no depth image.
    pub(super) fn wants_lidar(&self) -> bool {
        self.color_info.is_some() && !self.depth_seen
    }

    /// The frames waiting for detections take the moved map frame: each is placed, when
    /// its detections come, with the correction it was offered with, moved as `r` moved the
    /// view at its stamp.
    pub(super) fn relocate(&mut self, r: &Relocation) {
        for f in &mut self.pending {
            f.map_from_odom = r.at(f.stamp_ns as f64 * 1e-9).to_isometry() * f.map_from_odom;
        }
    }

    /// Removes and returns the frame offered at `stamp_ns`.
    pub(super) fn take_pending(&mut self, stamp_ns: u64) -> Option<PendingFrame> {
        let i = self.pending.iter().position(|f| f.stamp_ns == stamp_ns)?;
        self.pending.remove(i)
    }

    fn depth_near(&mut self, stamp_ns: u64, tolerance_ns: u64) -> Option<usize> {
        self.depths
            .iter()
            .enumerate()
            .map(|(i, d)| (i, d.stamp_ns.abs_diff(stamp_ns)))
            .filter(|(_, dt)| *dt <= tolerance_ns)
            .min_by_key(|(_, dt)| *dt)
            .map(|(i, _)| i)
    }
}

/// Pinhole intrinsics and projection of a calibration; an error names what is unusable.
fn calibration(info: &CameraInfo) -> Result<(Intrinsics, Projection), String> {
    let k = Intrinsics {
        fx: info.k[0],
        fy: info.k[4],
        cx: info.k[2],
        cy: info.k[5],
    };
    if !(k.fx > 0.0
        && k.fy > 0.0
        && k.cx.is_finite()
        && k.cy.is_finite()
        && k.fx.is_finite()
        && k.fy.is_finite())
    {
        return Err(format!(
            "CameraInfo K = {:?} has no usable focal length",
            info.k
        ));
    }
    let p = if info.p[0] > 0.0 && info.p.iter().all(|v| v.is_finite()) {
        [
            [info.p[0], info.p[1], info.p[2], info.p[3]],
            [info.p[4], info.p[5], info.p[6], info.p[7]],
            [info.p[8], info.p[9], info.p[10], info.p[11]],
        ]
    } else {
        [
            [k.fx, 0.0, k.cx, 0.0],
            [0.0, k.fy, k.cy, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    };
    Ok((k, p))
}

impl OnboardPipeline {
    pub(super) fn color_message(
        &mut self,
        topic: &str,
        stamp_ns: u64,
        frame: &str,
        src: ColorSource,
        out: &mut Output,
    ) {
        self.stats.frames += 1;
        let warn = |kind, message: String| PipelineWarning {
            kind,
            topic: topic.to_string(),
            stamp_ns,
            message,
        };
        let Some(info) = &self.camera.color_info else {
            out.warnings.push(warn(
                WarningKind::CameraInfo,
                "no CameraInfo for the colour camera yet; frame not mapped".into(),
            ));
            return;
        };
        let period_ns = (self.config.detection_period * 1e9) as u64;
        if self
            .camera
            .last_offer
            .is_some_and(|last| stamp_ns < last.saturating_add(period_ns) && stamp_ns >= last)
        {
            return; // not due for detection
        }
        let (k, p) = match calibration(info) {
            Ok(c) => c,
            Err(e) => {
                out.warnings.push(warn(
                    WarningKind::CameraInfo,
                    format!("{e}; frame not mapped"),
                ));
                return;
            }
        };
        let (iw, ih) = (info.width, info.height);
        let image = match src.decode() {
            Ok(i) => i,
            Err(e) => {
                out.warnings.push(warn(
                    WarningKind::Encoding,
                    format!("{e}; frame not mapped"),
                ));
                return;
            }
        };
        if (iw, ih) != (0, 0) && image.dimensions() != (iw, ih) {
            out.warnings.push(warn(
                WarningKind::CameraInfo,
                format!(
                    "image is {}x{} but its CameraInfo says {iw}x{ih}; frame not mapped",
                    image.width(),
                    image.height()
                ),
            ));
            return;
        }
        let odom_from_camera = match self.odom_from(frame, topic, stamp_ns) {
            Ok(p) => p,
            Err(w) => {
                out.warnings.push(w);
                return;
            }
        };
        let color = ColorFrame {
            stamp_ns,
            topic: topic.to_string(),
            image: Arc::new(image),
            k,
            p,
            odom_from_camera,
        };
        if self.camera.depth_seen || self.camera.depth_info.is_some() {
            let tol = (self.config.depth_tolerance * 1e9) as u64;
            match self.camera.depth_near(stamp_ns, tol) {
                Some(i) => self.pair_with_depth(color, i, out),
                None => {
                    if self.camera.waiting.replace(color).is_some() {
                        self.stats.frames_dropped += 1;
                    }
                }
            }
        } else if self.lidar {
            self.pair_with_lidar(color, out);
        } else {
            self.warn_once(
                out,
                "no_geometry",
                topic,
                stamp_ns,
                "a colour camera with neither a depth image nor a LiDAR: its detections cannot be placed; no objects are mapped",
            );
        }
    }

    fn pair_with_depth(&mut self, color: ColorFrame, depth_index: usize, out: &mut Output) {
        let d = &self.camera.depths[depth_index];
        let (cw, ch) = color.image.dimensions();
        let (dw, dh) = (d.depth.width, d.depth.height);
        let (rc, rd) = (cw as f64 / ch.max(1) as f64, dw as f64 / dh.max(1) as f64);
        if (rc - rd).abs() > 0.02 * rc {
            out.warnings.push(PipelineWarning {
                kind: WarningKind::Depth,
                topic: color.topic.clone(),
                stamp_ns: color.stamp_ns,
                message: format!(
                    "depth image {dw}x{dh} is not registered to the {cw}x{ch} colour image (another aspect ratio); frame not mapped"
                ),
            });
            return;
        }
        let depth = DepthFrame {
            stamp_ns: d.stamp_ns,
            depth: d.depth.clone(),
            k: d.k,
            odom_from_camera: d.odom_from_camera,
        };
        self.offer(color, Geometry::Depth(depth));
    }

    fn pair_with_lidar(&mut self, color: ColorFrame, out: &mut Output) {
        let Some(cloud) = &self.camera.last_cloud else {
            return; // no cloud yet
        };
        let (points, cloud_stamp, cloud_frame) =
            (cloud.points.clone(), cloud.stamp_ns, cloud.frame.clone());
        let odom_from_lidar = match self.odom_from(&cloud_frame, &color.topic, cloud_stamp) {
            Ok(p) => p,
            Err(w) => {
                out.warnings.push(w);
                return;
            }
        };
        let camera_from_lidar = to_pose(&(color.odom_from_camera.inverse() * odom_from_lidar));
        self.offer(
            color,
            Geometry::Lidar {
                points,
                camera_from_lidar,
            },
        );
    }

    fn offer(&mut self, color: ColorFrame, geometry: Geometry) {
        let (w, h) = color.image.dimensions();
        if let Some(old) = self.camera.ready.replace(DetectionFrame {
            stamp_ns: color.stamp_ns,
            topic: color.topic.clone(),
            image: color.image,
        }) {
            self.camera.take_pending(old.stamp_ns);
            self.stats.frames_dropped += 1;
        }
        self.camera.last_offer = Some(color.stamp_ns);
        self.stats.frames_offered += 1;
        self.camera.pending.push_back(PendingFrame {
            stamp_ns: color.stamp_ns,
            topic: color.topic,
            size: (w, h),
            k: color.k,
            p: color.p,
            odom_from_camera: color.odom_from_camera,
            map_from_odom: self.ugv.map_from_odom(),
            geometry,
        });
        while self.camera.pending.len() > self.config.max_pending {
            self.camera.pending.pop_front();
            self.stats.frames_dropped += 1;
        }
    }

    pub(super) fn depth_message(
        &mut self,
        topic: &str,
        stamp_ns: u64,
        img: Image,
        out: &mut Output,
    ) {
        self.camera.depth_seen = true;
        let warn = |kind, message: String| PipelineWarning {
            kind,
            topic: topic.to_string(),
            stamp_ns,
            message,
        };
        let Some(info) = &self.camera.depth_info else {
            out.warnings.push(warn(
                WarningKind::CameraInfo,
                "no CameraInfo for the depth camera yet; depth not mapped".into(),
            ));
            return;
        };
        let k = match calibration(info) {
            Ok((k, _)) => k,
            Err(e) => {
                out.warnings.push(warn(
                    WarningKind::CameraInfo,
                    format!("{e}; depth not mapped"),
                ));
                return;
            }
        };
        let (iw, ih) = (info.width, info.height);
        if (iw, ih) != (0, 0) && (img.width, img.height) != (iw, ih) {
            out.warnings.push(warn(
                WarningKind::Depth,
                format!(
                    "depth image is {}x{} but its CameraInfo says {iw}x{ih}; depth not mapped",
                    img.width, img.height
                ),
            ));
            return;
        }
        let decoded = match img.decode() {
            Ok(d) => d,
            Err(e) => {
                out.warnings.push(warn(
                    WarningKind::Encoding,
                    format!("{e}; depth not mapped"),
                ));
                return;
            }
        };
        let Pixels::DepthM(data) = decoded.pixels else {
            out.warnings.push(warn(
                WarningKind::Encoding,
                format!(
                    "encoding {:?} is not a depth encoding (16UC1 millimetres, 32FC1 metres); depth not mapped",
                    img.encoding
                ),
            ));
            return;
        };
        let depth = match DepthImage::new(decoded.width, decoded.height, data) {
            Ok(d) => d,
            Err(e) => {
                out.warnings
                    .push(warn(WarningKind::Depth, format!("{e}; depth not mapped")));
                return;
            }
        };
        let odom_from_camera = match self.odom_from(&img.header.frame_id, topic, stamp_ns) {
            Ok(p) => p,
            Err(w) => {
                out.warnings.push(w);
                return;
            }
        };
        let frame = DepthFrame {
            stamp_ns,
            depth: Arc::new(depth),
            k,
            odom_from_camera,
        };
        if !self.lidar {
            self.depth_free_space(topic, &frame, &img.header.frame_id, out);
        }
        self.camera.depths.push_back(frame);
        while self.camera.depths.len() > 3 {
            self.camera.depths.pop_front();
        }
        let tol = (self.config.depth_tolerance * 1e9) as u64;
        if let Some(c) = self.camera.waiting.take() {
            match self.camera.depth_near(c.stamp_ns, tol) {
                Some(i) => self.pair_with_depth(c, i, out),
                None if c.stamp_ns > stamp_ns => self.camera.waiting = Some(c),
                None => self.stats.frames_dropped += 1,
            }
        }
    }

    /// The floor's height in the odometry frame at `stamp_ns` (see [`DepthScanConfig::floor_z`]).
    fn floor_z(&self, camera_frame: &str, stamp_ns: u64) -> f64 {
        if let Some(z) = self.config.depth_scan.floor_z {
            return z;
        }
        let Some(base) = self.base_frame.as_deref() else {
            return 0.0;
        };
        let camera = camera_frame.trim_start_matches('/');
        let above = self
            .tf
            .lookup(base, camera, stamp_ns)
            .map(|t| t.translation.vector.z)
            .unwrap_or(0.0);
        if above <= 0.05 {
            return 0.0;
        }
        self.tf
            .lookup(self.odom_frame(), base, stamp_ns)
            .map(|t| t.translation.vector.z)
            .unwrap_or(0.0)
    }

    /// The depth image as a gravity-aligned planar scan about the camera: per bearing, the
    /// nearest point in the obstacle height band is a hit; a bearing that saw only floor is a
    /// "no return" (free to `max_range`); a bearing that saw nothing is skipped.
    fn depth_free_space(
        &mut self,
        topic: &str,
        frame: &DepthFrame,
        camera_frame: &str,
        out: &mut Output,
    ) {
        let c = &self.config.depth_scan;
        let floor = self.floor_z(camera_frame, frame.stamp_ns);
        let (hmin, hmax) = (
            self.config.profile.obstacle_min_height,
            self.config.profile.obstacle_max_height,
        );
        let step = c.bearing_step_deg.to_radians();
        let n = (std::f64::consts::TAU / step).ceil() as usize;
        let mut hit = vec![f64::INFINITY; n];
        let mut floor_seen = vec![false; n];
        let pose = &frame.odom_from_camera;
        let o = pose.translation.vector;
        let d = &frame.depth;
        for v in (0..d.height).step_by(c.stride as usize) {
            for u in (0..d.width).step_by(c.stride as usize) {
                let Some(z) = d.at(u, v) else {
                    continue;
                };
                let z = z as f64;
                if z < c.min_range || z > c.max_range {
                    continue;
                }
                let q = frame.k.back_project(u as f64, v as f64, z);
                let p = pose * Point3::new(q[0], q[1], q[2]);
                let (dx, dy) = (p.x - o.x, p.y - o.y);
                let r = dx.hypot(dy);
                if r < c.min_range {
                    continue;
                }
                let b = (((dy.atan2(dx) + std::f64::consts::PI) / step) as usize).min(n - 1);
                let h = p.z - floor;
                if h >= hmin && h <= hmax {
                    hit[b] = hit[b].min(r);
                } else if h < hmin {
                    floor_seen[b] = true;
                }
            }
        }
        let ranges: Vec<f32> = hit
            .iter()
            .zip(&floor_seen)
            .map(|(&h, &f)| {
                if h.is_finite() {
                    h as f32
                } else if f {
                    f32::INFINITY
                } else {
                    0.0 // below range_min: skipped
                }
            })
            .collect();
        if self.stats.depth_scans == 0 && self.ugv.stats().scans + self.ugv.stats().skipped == 0 {
            // A depth camera's narrow view gives scan matching too little to hold on to.
            let mut profile = self.config.profile.clone();
            profile.scan_matching = false;
            if let Ok(m) = UgvMapper::new(profile) {
                self.ugv = m;
            }
        }
        self.stats.depth_scans += 1;
        let origin = Isometry3::translation(o.x, o.y, o.z);
        let stamp = frame.stamp_ns as f64 * 1e-9;
        let warnings = self.ugv.add_scan(
            stamp,
            &origin,
            ScanData::Planar {
                angle_min: -std::f32::consts::PI + 0.5 * step as f32,
                angle_increment: step as f32,
                range_min: 0.05,
                range_max: c.max_range as f32,
                ranges: &ranges,
            },
        );
        self.scan_done(topic, frame.stamp_ns, warnings, out);
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::{Isometry3, Point3};

    use super::{CameraState, Geometry, MeasurementNoise, PendingFrame, calibration};
    use crate::ugv::Relocation;
    use crate::ugv::slam::Pose2;

    /// A frame offered at `stamp_ns` with the correction `map_from_odom`, waiting for its
    /// detections.
    fn pending(stamp_ns: u64, map_from_odom: Isometry3<f64>) -> PendingFrame {
        let info = bags::CameraInfo {
            width: 640,
            height: 480,
            k: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
            p: [
                500.0, 0.0, 320.0, 0.0, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            ..Default::default()
        };
        let (k, p) = calibration(&info).unwrap();
        PendingFrame {
            stamp_ns,
            topic: "camera".into(),
            size: (640, 480),
            k,
            p,
            odom_from_camera: Isometry3::identity(),
            map_from_odom,
            geometry: Geometry::Lidar {
                points: Arc::new(Vec::new()),
                camera_from_lidar: models::localize::Pose::IDENTITY,
            },
        }
    }

    /// A frame waiting for its detections when the SLAM re-poses the keyframes is placed,
    /// when they come, as the keyframe newest at its stamp moved: the correction it was
    /// offered with, moved by that keyframe's shift.
    #[test]
    fn waiting_frames_take_the_moved_correction_of_their_keyframe() {
        let r = Relocation::new(
            vec![0.0, 10.0],
            vec![Pose2::new(0.0, 0.0, 0.0), Pose2::new(5.0, 0.0, 0.0)],
            vec![Pose2::new(0.0, 0.0, 0.0), Pose2::new(5.0, 1.0, 0.1)],
        );
        let offered = Isometry3::translation(0.5, -0.2, 0.0);
        let mut camera = CameraState::default();
        camera.pending.push_back(pending(5_000_000_000, offered));
        camera.pending.push_back(pending(12_000_000_000, offered));
        camera.relocate(&r);
        let p = Point3::new(7.0, 2.0, 0.4);
        let q = offered * p;
        // Offered at 5 s: keyframe 0's view, which did not move.
        let early = camera.pending[0].map_from_odom * p;
        assert!((early - q).norm() < 1e-9, "{early} vs {q}");
        // Offered at 12 s: keyframe 1's view, moved 1 m and 0.1 rad about (5, 0).
        let late = camera.pending[1].map_from_odom * p;
        let (x, y) = r.at(12.0).apply((q.x, q.y));
        assert!(
            (late.x - x).abs() < 1e-9 && (late.y - y).abs() < 1e-9 && (late.z - q.z).abs() < 1e-9,
            "{late} vs ({x}, {y}, {})",
            q.z
        );
        assert!((late - q).norm() > 1.0, "it moved: {late} vs {q}");
    }

    #[test]
    fn measurement_sigma_grows_with_range_and_extent() {
        let n = MeasurementNoise {
            at_1m: 0.1,
            extent_fraction: 0.25,
        };
        assert!((n.sigma(0.5, 0.0) - 0.1).abs() < 1e-12);
        assert!((n.sigma(3.0, 0.0) - 0.3).abs() < 1e-12);
        // A 1.2 m table seen at 1 m: the part in view may be anywhere along it.
        assert!((n.sigma(1.0, 1.2) - 0.1f64.hypot(0.3)).abs() < 1e-12);
    }
}
