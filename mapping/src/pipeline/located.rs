//! Detections that a backend placed in 3D itself (a simulated camera, a detector that
//! reports positions): they skip the depth pairing and go straight to the same tracker and
//! object mapper as the pipeline's own detections.

use bags::CameraInfo;
use models::Detection;
use models::localize::Intrinsics;

use super::{OnboardPipeline, Output, PipelineWarning, WarningKind, to_pose};
use crate::objects::{CameraView, LineOfSight, Observation, OccupancyLineOfSight};
use crate::ugv::CellState;

/// One detection with its position in the camera's optical frame (x right, y down, z
/// forward).
#[derive(Debug, Clone, PartialEq)]
pub struct LocatedDetection {
    /// Label, class, score and box.
    pub detection: Detection,
    /// Position in the camera optical frame, metres.
    pub position_camera: [f64; 3],
    /// Standard deviation of the position on each axis, metres; `None`: the pipeline's
    /// model (`sigma_at_1m` growing with depth).
    pub sigma: Option<f64>,
    /// A caption (a VLM's or the backend's), if any.
    pub description: Option<String>,
}

/// One camera frame of located detections.
#[derive(Debug, Clone, PartialEq)]
pub struct LocatedFrame {
    /// The camera's calibration at this frame: `header.frame_id` is the optical frame
    /// (looked up in TF), `header.stamp` the frame's stamp; `width`, `height` and `k` give
    /// what the camera could see.
    pub camera: CameraInfo,
    /// The detections.
    pub detections: Vec<LocatedDetection>,
    /// The farthest depth the backend detects at, metres: tracks beyond it, or behind an
    /// occupied grid cell, are not counted as missed.
    pub max_range: f64,
}

impl OnboardPipeline {
    /// Tracks and publishes a frame of detections a backend already placed in 3D (from
    /// `topic`); the camera pose comes from TF at the frame's stamp. Bad frames give a
    /// warning and map nothing.
    pub fn add_located(&mut self, topic: &str, log_time_ns: u64, f: LocatedFrame) -> Output {
        let mut out = Output::default();
        let stamp_ns = super::header_stamp(f.camera.header.stamp, log_time_ns);
        let warn = |message: String| PipelineWarning {
            kind: WarningKind::Detection,
            topic: topic.to_string(),
            stamp_ns,
            message,
        };
        let k = Intrinsics {
            fx: f.camera.k[0],
            fy: f.camera.k[4],
            cx: f.camera.k[2],
            cy: f.camera.k[5],
        };
        let usable = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite())
            && k.fx > 0.0
            && k.fy > 0.0
            && f.camera.width > 0
            && f.camera.height > 0;
        if !usable {
            out.warnings.push(warn(format!(
                "CameraInfo {}x{} K = {:?} is not a usable pinhole calibration; frame not mapped",
                f.camera.width, f.camera.height, f.camera.k
            )));
            return out;
        }
        if !(f.max_range.is_finite() && f.max_range > 0.0) {
            out.warnings.push(warn(format!(
                "max_range {} must be a positive number of metres; frame not mapped",
                f.max_range
            )));
            return out;
        }
        let stamp = stamp_ns as f64 * 1e-9;
        if self.last_track_stamp.is_some_and(|s| stamp < s) {
            out.warnings.push(warn(
                "detections older than the last frame tracked; ignored".into(),
            ));
            return out;
        }
        let odom_from_camera = match self.odom_from(&f.camera.header.frame_id, topic, stamp_ns) {
            Ok(p) => p,
            Err(w) => {
                out.warnings.push(w);
                return out;
            }
        };
        let pose = to_pose(&(self.ugv.map_from_odom() * odom_from_camera));
        self.stats.detections += f.detections.len();
        let mut observations = Vec::new();
        let mut described = Vec::new();
        for (i, d) in f.detections.iter().enumerate() {
            let p = d.position_camera;
            let s = d.sigma.unwrap_or(self.config.sigma_at_1m * p[2].max(1.0));
            if !(p.iter().all(|v| v.is_finite()) && p[2] > 0.0 && s.is_finite() && s > 0.0) {
                out.warnings.push(warn(format!(
                    "detection [{i}] ({:?}) at {p:?} with σ {s} is not in front of the camera; skipped",
                    d.detection.label
                )));
                continue;
            }
            let o = Observation {
                label: d.detection.label.clone(),
                class: d.detection.class.clone(),
                score: d.detection.score,
                point_in_map: pose.apply(p),
                sigma: Some([s; 3]),
            };
            if let Some(text) = d.description.as_ref().filter(|t| !t.trim().is_empty()) {
                described.push((o.clone(), text.clone()));
            }
            observations.push(o);
        }
        self.stats.observations += observations.len();
        out.observations = observations.iter().map(|o| (stamp_ns, o.clone())).collect();
        let mut view = CameraView::new(pose, k, f.camera.width, f.camera.height);
        view.max_range = f.max_range;
        let eye = [pose.translation[0], pose.translation[1]];
        let grid = self.ugv.grid();
        let los = OccupancyLineOfSight::new(
            |x: f64, y: f64| grid.state_at(x, y) == CellState::Occupied,
            grid.cell_size(),
        );
        let in_view = |p: [f64; 3]| view.contains(p) && los.clear([p[0], p[1]], eye);
        if let Err(e) = self.tracker.update_in_view(stamp, &observations, &in_view) {
            out.warnings
                .push(warn(format!("tracker: {e}; frame not mapped")));
            return out;
        }
        self.last_track_stamp = Some(stamp);
        self.stats.frames_detected += 1;
        self.describe(&described);
        self.publish_objects(stamp, topic, stamp_ns, &mut out);
        out
    }
}
