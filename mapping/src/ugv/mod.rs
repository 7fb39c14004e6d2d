//! UGV free-space mapping (paper §III-C, appendix "UGV Mapping"): LiDAR scans and odometry
//! become region nodes in free space and traversable region–region edges.
//!
//! - [`ground`]: elevation-grid ground segmentation of 3D clouds (2D laser scans need none).
//! - [`grid`]: the tiled log-odds occupancy grid in the odometry frame (ray casting, bounded
//!   memory) and clearance windows.
//! - [`regions`]: incremental region placement on the clearance ridge and along the driven
//!   path, edges that keep the footprint clear.
//! - [`mapper`]: the online mapper that checks inputs and emits minimal delta batches.
//! - [`eval`]: the checks the issue asks for (coverage, connectivity, edges in obstacles,
//!   growth with area); [`render`]: the grid and graph as an RGB image.
//! - [`profile`]: the robot profile (footprint, spacing, grid, sensor).

pub mod eval;
pub mod grid;
pub mod ground;
pub mod lidar_odometry;
pub mod mapper;
pub mod profile;
pub mod regions;
pub mod render;
pub mod slam;

pub use grid::{CellState, OccupancyGrid};
pub use ground::{GroundLabels, GroundSegmenter};
pub use mapper::{MapWarning, MapperStats, PathSample, Relocation, ScanData, UgvMapper};
pub use profile::{GroundParams, RobotProfile};
pub use regions::{Region, RegionGraph};

/// Errors of the UGV mapper.
#[derive(Debug, thiserror::Error)]
pub enum UgvError {
    /// A robot profile that does not parse or has out-of-range values.
    #[error("robot profile {origin}: {problem}")]
    Profile {
        /// Where it came from (a path).
        origin: String,
        /// What is wrong.
        problem: String,
    },
    /// A batch the mapper built did not apply to its own map (a bug; the map is unchanged).
    #[error("delta batch rejected by the map: {0}")]
    Batch(String),
}
