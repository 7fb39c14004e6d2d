//! UAV mapping (paper appendix "UAV Mapping"): a road graph from segmented, georegistered
//! overhead images.
//!
//! - [`geo`]: local ENU frame about a geodetic origin, camera poses from NavSatFix + Imu,
//!   intrinsics from CameraInfo, pixel → ground point on flat ground (nadir or oblique).
//! - [`geotiff`]: GeoTIFF decoding (uint8/uint16 grey) and its georeferencing tags.
//! - [`mask_backend`]: [`MaskSegmenter`], a `models::Segmenter` that returns masks read from
//!   files or a bag topic (evaluation and simulation).
//! - [`raster`]: binary masks, largest component, distance transform, thinning.
//! - [`paper`]: the paper's incremental graph (one region node per image).
//! - [`skeleton`]: the full road skeleton per image and its merge across images.
//! - [`objects`]: objects placed at the mask point closest to the road, joined to the closest
//!   region.
//! - [`frames`]: the per-frame step — a segmented, georegistered frame into the road graph and
//!   its objects, one delta batch out (the virtual flight and a UAV's on-board mapper).
//! - [`flight`]: a virtual lawnmower flight over an orthoimage, producing delta batches.
//! - [`overlay`]: a picture of the graph on the image.
//! - [`eval`]: comparison with ground-truth centre lines.
//!
//! Everything here is pure: images, masks and poses in, graphs and delta batches out.

pub mod eval;
pub mod flight;
pub mod frames;
pub mod geo;
pub mod geotiff;
pub mod graph;
pub mod mask_backend;
pub mod objects;
pub mod overlay;
pub mod paper;
pub mod raster;
pub mod skeleton;

pub use flight::{FlightConfig, FlightResult, fly};
pub use frames::{FrameMapper, FrameMapperConfig, SegmentedFrame, Variant};
pub use geo::{CameraPose, EnuOrigin, Georegistration, Intrinsics};
pub use geotiff::{GeoImage, GeoPixels, GeoReference};
pub use graph::RoadGraph;
pub use mask_backend::{MaskEncoding, MaskSegmenter};
pub use raster::BinaryMask;

/// Everything that can go wrong in UAV mapping; each variant names what and where.
#[derive(Debug, thiserror::Error)]
pub enum UavError {
    /// No usable GPS fix for a pose.
    #[error("missing GPS for {what}: {problem}")]
    MissingGps {
        /// Which image or stamp.
        what: String,
        /// Why no fix could be used.
        problem: String,
    },
    /// A pose lies too far from the ENU origin for the local flat-ground frame.
    #[error(
        "{what} is {distance_m:.0} m from the ENU origin (limit {limit_m:.0} m): the local \
         flat-ground frame does not hold there; pick an origin near the flight"
    )]
    FarFromOrigin {
        /// Which pose.
        what: String,
        /// Horizontal distance from the origin, metres.
        distance_m: f64,
        /// The configured limit, metres.
        limit_m: f64,
    },
    /// A mask has no pixel of the class needed.
    #[error("empty mask: {what} has no {class} pixels")]
    EmptyMask {
        /// Which mask.
        what: String,
        /// The class looked for.
        class: String,
    },
    /// An image or mask does not have the size it must have.
    #[error("{what} is {found_w}×{found_h} pixels, expected {expected_w}×{expected_h}")]
    WrongSize {
        /// Which image or mask.
        what: String,
        /// Expected width.
        expected_w: u32,
        /// Expected height.
        expected_h: u32,
        /// Actual width.
        found_w: u32,
        /// Actual height.
        found_h: u32,
    },
    /// A pixel's viewing ray does not reach the ground (above the horizon).
    #[error(
        "pixel ({u:.1}, {v:.1}) of {what} looks above the horizon: its ray never meets the ground"
    )]
    NoGroundIntersection {
        /// Which image.
        what: String,
        /// Column.
        u: f64,
        /// Row.
        v: f64,
    },
    /// Any other bad input, with what and why.
    #[error("bad input ({what}): {problem}")]
    BadInput {
        /// What was bad.
        what: String,
        /// Why.
        problem: String,
    },
    /// The segmenter failed.
    #[error("segmenter failed on {what}: {source}")]
    Segmenter {
        /// Which image.
        what: String,
        /// The backend's error.
        source: Box<models::ModelError>,
    },
    /// Building the semantic map failed (a bug if it happens).
    #[error("map update for {what} failed: {message}")]
    Map {
        /// Which step.
        what: String,
        /// The map's error.
        message: String,
    },
}

/// Result alias of this module.
pub type Result<T, E = UavError> = std::result::Result<T, E>;

pub(crate) fn bad(what: impl Into<String>, problem: impl Into<String>) -> UavError {
    UavError::BadInput {
        what: what.into(),
        problem: problem.into(),
    }
}
