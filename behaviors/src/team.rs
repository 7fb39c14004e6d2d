//! Robots as the catalog sees them: platform, capabilities, and where they are.

use std::fmt;

use serde::{Deserialize, Serialize};

/// A robot platform of the team.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Platform {
    /// Clearpath Jackal: medium speed, LiDAR + RGB-D.
    Jackal,
    /// Clearpath Husky: slow, rugged terrain, LiDAR only.
    Husky,
    /// Boston Dynamics Spot: fast, RGB-D, no LiDAR.
    Spot,
    /// Clearpath Warthog (the paper's simulated team).
    Warthog,
    /// The high-altitude UAV with an overhead camera.
    Uav,
}

impl Platform {
    /// All platforms, in the order prompts list them.
    pub const ALL: [Platform; 5] = [
        Platform::Jackal,
        Platform::Husky,
        Platform::Spot,
        Platform::Warthog,
        Platform::Uav,
    ];

    /// The lowercase name used in call strings (`ugv_type='husky'`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Platform::Jackal => "jackal",
            Platform::Husky => "husky",
            Platform::Spot => "spot",
            Platform::Warthog => "warthog",
            Platform::Uav => "uav",
        }
    }

    /// Parses a platform name, case-insensitively (`Jackal`, `husky`, `UAV`).
    pub fn parse(text: &str) -> Option<Platform> {
        Platform::ALL
            .into_iter()
            .find(|p| p.as_str().eq_ignore_ascii_case(text.trim()))
    }

    /// `true` for ground robots (UGVs).
    pub fn is_ground(&self) -> bool {
        *self != Platform::Uav
    }

    /// The capabilities the platform has by default (a robot profile may add or remove).
    pub fn default_capabilities(&self) -> Vec<Capability> {
        use Capability::*;
        match self {
            Platform::Jackal => vec![Drive, Lidar, Camera],
            Platform::Husky => vec![Drive, Lidar, RoughTerrain],
            Platform::Spot => vec![Drive, Camera],
            Platform::Warthog => vec![Drive, Lidar, Camera, RoughTerrain],
            Platform::Uav => vec![Fly, OverheadCamera],
        }
    }

    /// Nominal speed on good terrain, m/s (assignment costs use it).
    pub fn nominal_speed(&self) -> f64 {
        match self {
            Platform::Jackal => 1.5,
            Platform::Husky => 0.8,
            Platform::Spot => 1.8,
            Platform::Warthog => 2.0,
            Platform::Uav => 8.0,
        }
    }
}

impl fmt::Display for Platform {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Something a robot can do or carries, which behaviors may require.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Capability {
    /// Drives on the ground.
    Drive,
    /// Flies.
    Fly,
    /// Has a 3D or 2D LiDAR.
    Lidar,
    /// Has a forward RGB-D camera (detection, inspection).
    Camera,
    /// Has a downward camera for overhead mapping.
    OverheadCamera,
    /// Can traverse rugged terrain.
    RoughTerrain,
    /// Carries a communication radio / relay.
    Radio,
    /// Has a larger payload capacity or carries a package.
    Payload,
    /// Has a speaker system to sound an alarm.
    Speaker,
    /// Any other named capability from a team specification.
    Other(String),
}

impl fmt::Display for Capability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Capability::Drive => "drive",
            Capability::Fly => "fly",
            Capability::Lidar => "lidar",
            Capability::Camera => "camera",
            Capability::OverheadCamera => "overhead camera",
            Capability::RoughTerrain => "rough terrain",
            Capability::Radio => "radio",
            Capability::Payload => "payload",
            Capability::Speaker => "speaker",
            Capability::Other(s) => s,
        };
        f.write_str(text)
    }
}

/// A robot of the team, as planner and validator see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    /// Unique name (`jackal_1`).
    pub name: String,
    /// Its platform.
    pub platform: Platform,
    /// What it can do.
    pub capabilities: Vec<Capability>,
}

impl Robot {
    /// A robot with its platform's default capabilities.
    pub fn new(name: impl Into<String>, platform: Platform) -> Self {
        Robot {
            name: name.into(),
            capabilities: platform.default_capabilities(),
            platform,
        }
    }

    /// `true` when the robot has `capability`.
    pub fn has(&self, capability: &Capability) -> bool {
        self.capabilities.contains(capability)
    }
}
