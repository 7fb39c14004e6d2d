//! The robot profile the UGV mapper reads: footprint, node spacing, grid and sensor settings.
//! Stored as JSON (`profiles/*.json`); every field has a default, so a file names only what
//! differs.

use serde::{Deserialize, Serialize};

use super::UgvError;

/// Robot and mapping parameters (metres, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotProfile {
    /// Robot name: the `robot` of delta batches and the prefix of region names.
    pub robot: String,
    /// Footprint radius: an edge needs this much clearance from obstacles along its segment.
    pub footprint_radius: f64,
    /// Distance between region nodes.
    pub node_spacing: f64,
    /// Occupancy grid cell size.
    pub cell_size: f64,
    /// Grid tile side, cells.
    pub tile_cells: usize,
    /// Most grid tiles kept in memory; the tiles farthest from the robot go first.
    pub max_tiles: usize,
    /// Free space is cast at most this far, and hits beyond it are ignored.
    pub max_range: f64,
    /// Regions are placed at most this far from the robot.
    pub place_range: f64,
    /// Seconds of bag time between delta batches.
    pub publish_period: f64,
    /// Seconds between region-graph updates (placement, checks).
    pub update_period: f64,
    /// Sensor height above the ground, used to seed 3D ground segmentation when the
    /// base frame is not on the ground (0: take `base_from_sensor` z).
    pub sensor_height: f64,
    /// Points higher than this above the local ground are overhangs, not obstacles.
    pub obstacle_max_height: f64,
    /// Non-ground points lower than this above the local ground are ignored.
    pub obstacle_min_height: f64,
    /// Ground segmentation settings (3D clouds only).
    pub ground: GroundParams,
    /// An odometry step faster than this (m/s) is a jump, not motion.
    pub max_speed: f64,
    /// Correct odometry drift by matching each laser scan against the grid (2D scans only).
    pub scan_matching: bool,
    /// Pose laser scans (2D scans only) with the 2D SLAM and these settings (a JSON object of
    /// `SlamParams` fields, `{}` for the defaults) instead of the odometry: loop closure, and
    /// the map follows each optimisation. Absent: no SLAM (`map-bag` turns it on for laser
    /// bags unless `--no-slam`).
    pub slam: Option<super::slam::SlamParams>,
}

/// Settings of the elevation-grid ground segmentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundParams {
    /// Elevation cell size, metres.
    pub cell_size: f64,
    /// Half-width of the square elevation grid around the sensor, metres.
    pub range: f64,
    /// Largest ground slope followed from cell to cell (rise over run).
    pub max_slope: f64,
    /// Largest step (curb) accepted between neighbouring ground cells, metres.
    pub max_step: f64,
    /// A point this close above the local ground height is ground, metres.
    pub point_threshold: f64,
    /// Points closer to the sensor than this are ignored (the vehicle itself), metres.
    pub min_range: f64,
}

impl Default for GroundParams {
    fn default() -> Self {
        GroundParams {
            cell_size: 1.0,
            range: 80.0,
            max_slope: 0.1,
            max_step: 0.1,
            point_threshold: 0.15,
            min_range: 2.7,
        }
    }
}

impl Default for RobotProfile {
    /// A Clearpath Jackal-sized robot indoors.
    fn default() -> Self {
        RobotProfile {
            robot: "jackal".into(),
            footprint_radius: 0.3,
            node_spacing: 2.0,
            cell_size: 0.1,
            tile_cells: 64,
            max_tiles: 4096,
            max_range: 12.0,
            place_range: 5.0,
            publish_period: 1.0,
            update_period: 0.5,
            sensor_height: 0.0,
            obstacle_max_height: 2.0,
            obstacle_min_height: 0.3,
            ground: GroundParams::default(),
            max_speed: 5.0,
            scan_matching: true,
            slam: None,
        }
    }
}

impl RobotProfile {
    /// Reads a JSON profile; unknown keys and bad values are errors naming the file.
    pub fn from_json(text: &str, origin: &str) -> Result<Self, UgvError> {
        let p: RobotProfile = serde_json::from_str(text).map_err(|e| UgvError::Profile {
            origin: origin.to_string(),
            problem: e.to_string(),
        })?;
        p.validate().map_err(|problem| UgvError::Profile {
            origin: origin.to_string(),
            problem,
        })?;
        Ok(p)
    }

    /// Checks ranges: sizes positive and finite, spacing larger than a cell, a sane tile count.
    pub fn validate(&self) -> Result<(), String> {
        mapping_name_ok(&self.robot)?;
        if let Some(slam) = &self.slam {
            slam.validate().map_err(|e| format!("slam: {e}"))?;
        }
        let pos = [
            ("footprint_radius", self.footprint_radius),
            ("node_spacing", self.node_spacing),
            ("cell_size", self.cell_size),
            ("max_range", self.max_range),
            ("place_range", self.place_range),
            ("publish_period", self.publish_period),
            ("update_period", self.update_period),
            ("obstacle_max_height", self.obstacle_max_height),
            ("max_speed", self.max_speed),
            ("ground.cell_size", self.ground.cell_size),
            ("ground.range", self.ground.range),
            ("ground.point_threshold", self.ground.point_threshold),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        let nonneg = [
            ("sensor_height", self.sensor_height),
            ("obstacle_min_height", self.obstacle_min_height),
            ("ground.max_slope", self.ground.max_slope),
            ("ground.max_step", self.ground.max_step),
            ("ground.min_range", self.ground.min_range),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be a number ≥ 0, got {v}"));
            }
        }
        if self.node_spacing < 2.0 * self.cell_size {
            return Err(format!(
                "node_spacing {} must be at least two cells ({})",
                self.node_spacing,
                2.0 * self.cell_size
            ));
        }
        if !(8..=1024).contains(&self.tile_cells) || self.max_tiles < 4 {
            return Err("tile_cells must be in 8..=1024 and max_tiles ≥ 4".into());
        }
        if self.ground.range / self.ground.cell_size > 2048.0 {
            return Err("ground.range / ground.cell_size must be ≤ 2048".into());
        }
        Ok(())
    }
}

fn mapping_name_ok(name: &str) -> Result<(), String> {
    semantic_map::node::validate_name(name).map_err(|e| format!("robot: {e}"))
}
