//! Objects from open-vocabulary detections (paper appendix "UGV Mapping"): localised
//! detections are associated over time by a multiple-hypothesis tracker ([`tracker`]), and
//! confirmed tracks become object nodes connected to the nearest region in line of sight,
//! published as minimal delta batches ([`mapper`]).
//!
//! - [`Tracker`]: gating (kiddo k-d tree + Mahalanobis), per-cluster Murty k-best
//!   assignments, hypothesis beam with N-scan pruning, M-of-N confirmation, duplicate
//!   merging, per-label confidence, live vocabulary ([`Tracker::set_labels`]).
//! - [`ObjectMapper`]: stable names (`discovered_person_0`), region connection through a
//!   [`LineOfSight`] query (default [`AlwaysClear`]; [`OccupancyLineOfSight`] wraps any
//!   occupancy lookup, such as the UGV grid), delta batches with only what changed.
//! - [`CameraView`]: which map points a camera could see (for miss accounting), and
//!   [`observations_from_detections`] to feed localised detections from `models`.
//! - [`synth`]: a synthetic sequence with known truth and the tracking metrics (ID
//!   switches, false tracks, misses, position error).

pub mod mapper;
pub mod synth;
pub mod tracker;

pub use mapper::{
    AlwaysClear, LineOfSight, MapperConfig, MapperStats, ObjectMapper, OccupancyLineOfSight,
};
pub use tracker::{
    Observation, TrackStatus, TrackView, Tracker, TrackerConfig, UpdateReport, VocabularyChange,
};

use models::localize::{Intrinsics, LocalizedDetection, Pose};

/// Errors of the object tracker and mapper; each names the field or item at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjectsError {
    /// A configuration value out of range.
    #[error("object tracking config: {field}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A bad observation in a frame.
    #[error("observation [{index}]: {field} {reason}")]
    InvalidObservation {
        /// Index in the frame.
        index: usize,
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A frame stamp that is not finite or goes backwards.
    #[error("frame stamp {stamp}: {reason}")]
    BadStamp {
        /// The stamp given.
        stamp: f64,
        /// What is wrong.
        reason: String,
    },
    /// `set_labels` with no usable label.
    #[error("empty vocabulary: give at least one non-empty label")]
    EmptyVocabulary,
    /// A label that cannot be used.
    #[error("label \"{label}\": {reason}")]
    InvalidLabel {
        /// The label.
        label: String,
        /// What is wrong.
        reason: String,
    },
    /// A bad input to the object mapper.
    #[error("object mapper: {0}")]
    Mapper(String),
}

/// A pinhole camera's view in the map frame: which map points it could have seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// Pose of the camera optical frame in the map (`map ← camera`).
    pub map_from_camera: Pose,
    /// Intrinsics in pixels.
    pub intrinsics: Intrinsics,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Nearest depth counted as seen, metres.
    pub min_range: f64,
    /// Farthest depth counted as seen, metres (detectors miss far objects).
    pub max_range: f64,
    /// Pixels trimmed from each image side (objects at the border are often missed).
    pub margin_px: f64,
}

impl CameraView {
    /// A view with ranges 0.3..8 m and a 10 px margin.
    pub fn new(map_from_camera: Pose, intrinsics: Intrinsics, width: u32, height: u32) -> Self {
        CameraView {
            map_from_camera,
            intrinsics,
            width,
            height,
            min_range: 0.3,
            max_range: 8.0,
            margin_px: 10.0,
        }
    }

    /// `camera ← map` point transform (the inverse of the pose).
    pub fn point_in_camera(&self, point_in_map: [f64; 3]) -> [f64; 3] {
        let r = &self.map_from_camera.rotation;
        let t = &self.map_from_camera.translation;
        let d = [
            point_in_map[0] - t[0],
            point_in_map[1] - t[1],
            point_in_map[2] - t[2],
        ];
        [
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        ]
    }

    /// Whether a map point projects into the (trimmed) image within the depth range.
    /// Occlusion is not modelled.
    pub fn contains(&self, point_in_map: [f64; 3]) -> bool {
        let p = self.point_in_camera(point_in_map);
        if !(p[2] >= self.min_range && p[2] <= self.max_range) {
            return false;
        }
        match self.intrinsics.project(p) {
            Some((u, v)) => {
                let m = self.margin_px;
                u >= m && v >= m && u <= self.width as f64 - m && v <= self.height as f64 - m
            }
            None => false,
        }
    }
}

/// Tracker observations from localised detections: each detection with a camera-frame
/// position goes to the map frame through `map_from_camera`; detections without depth are
/// skipped. The measurement σ grows with range: `sigma_at_1m · max(1, depth)` on each axis.
pub fn observations_from_detections(
    detections: &[LocalizedDetection],
    map_from_camera: &Pose,
    sigma_at_1m: f64,
) -> Vec<Observation> {
    detections
        .iter()
        .filter_map(|d| {
            let point_in_camera = d.position_camera?;
            let s = sigma_at_1m * point_in_camera[2].max(1.0);
            Some(Observation {
                label: d.detection.label.clone(),
                class: d.detection.class.clone(),
                score: d.detection.score,
                point_in_map: map_from_camera.apply(point_in_camera),
                sigma: (s.is_finite() && s > 0.0).then_some([s; 3]),
            })
        })
        .collect()
}
