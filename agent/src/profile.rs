//! The robot profile an agent starts from (`profiles/agents/*.json`): name, platform,
//! capabilities, sensors, speeds and ROS 2 topic names.

use std::path::{Path, PathBuf};

use behaviors::{Capability, Platform, Robot};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A profile that cannot be used; names the file and the field.
#[derive(Debug, Error)]
#[error("robot profile {origin}: {problem}")]
pub struct ProfileError {
    /// The file (or `<inline>`).
    pub origin: String,
    /// What is wrong.
    pub problem: String,
}

/// Speeds, m/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Speeds {
    /// Top speed the agent commands.
    pub max: f64,
    /// Typical speed on good terrain (expected leg durations).
    pub nominal: f64,
}

/// ROS 2 topic and action names (absolute or relative to the robot namespace).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Topics {
    /// `nav_msgs/Odometry` in the map frame (localisation output).
    pub odom: String,
    /// `sensor_msgs/LaserScan`.
    pub scan: String,
    /// `sensor_msgs/PointCloud2`.
    pub points: String,
    /// `sensor_msgs/Image` of the forward camera.
    pub image: String,
    /// `geometry_msgs/Twist` velocity commands (fallback).
    pub cmd_vel: String,
    /// `geometry_msgs/PoseStamped` goals (when there is no Nav2 action server).
    pub goal_pose: String,
    /// Nav2 `nav2_msgs/action/NavigateToPose` action.
    pub navigate_to_pose: String,
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            odom: "odom".into(),
            scan: "scan".into(),
            points: "lidar/points".into(),
            image: "camera/color/image_raw".into(),
            cmd_vel: "cmd_vel".into(),
            goal_pose: "goal_pose".into(),
            navigate_to_pose: "navigate_to_pose".into(),
        }
    }
}

/// One robot's profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentProfile {
    /// Robot name, also its key chunk (`jackal_1`).
    pub name: String,
    /// Platform.
    pub platform: Platform,
    /// Capabilities; the platform's defaults when left out.
    #[serde(default)]
    pub capabilities: Option<Vec<Capability>>,
    /// Sensor names (`lidar`, `rgbd`), for the basestation.
    #[serde(default)]
    pub sensors: Vec<String>,
    /// Speeds.
    pub speeds: Speeds,
    /// ROS 2 names.
    #[serde(default)]
    pub topics: Topics,
    /// ROS 2 namespace (`/jackal_1`).
    #[serde(default)]
    pub namespace: Option<String>,
    /// Distance between regions the agent places along its driven path, metres.
    #[serde(default = "default_spacing")]
    pub region_spacing: f64,
    /// Start pose `[x, y, yaw]` in simulation (default: the world's start).
    #[serde(default)]
    pub sim_start: Option<[f64; 3]>,
    /// Folder of the durable outbox and boot counter (default `state/<name>`).
    #[serde(default)]
    pub state_dir: Option<PathBuf>,
}

fn default_spacing() -> f64 {
    4.0
}

impl AgentProfile {
    /// Parses and checks a profile.
    pub fn from_json(text: &str, origin: &str) -> Result<AgentProfile, ProfileError> {
        let fail = |problem: String| ProfileError {
            origin: origin.to_string(),
            problem,
        };
        let profile: AgentProfile = serde_json::from_str(text).map_err(|e| fail(e.to_string()))?;
        protocol::keys::validate_robot(&profile.name).map_err(|e| fail(format!("name: {e}")))?;
        for (what, v) in [
            ("speeds.max", profile.speeds.max),
            ("speeds.nominal", profile.speeds.nominal),
            ("region_spacing", profile.region_spacing),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(fail(format!("{what} must be a positive number, found {v}")));
            }
        }
        if profile.speeds.nominal > profile.speeds.max {
            return Err(fail(format!(
                "speeds.nominal {} exceeds speeds.max {}",
                profile.speeds.nominal, profile.speeds.max
            )));
        }
        if let Some(s) = profile.sim_start
            && !s.iter().all(|v| v.is_finite())
        {
            return Err(fail(format!("sim_start {s:?} is not finite")));
        }
        Ok(profile)
    }

    /// Reads a profile file.
    pub fn load(path: &Path) -> Result<AgentProfile, ProfileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ProfileError {
            origin: origin.clone(),
            problem: e.to_string(),
        })?;
        AgentProfile::from_json(&text, &origin)
    }

    /// The capabilities (explicit, or the platform's defaults).
    pub fn capabilities(&self) -> Vec<Capability> {
        self.capabilities
            .clone()
            .unwrap_or_else(|| self.platform.default_capabilities())
    }

    /// The robot as the behavior catalog sees it.
    pub fn robot(&self) -> Robot {
        Robot {
            name: self.name.clone(),
            platform: self.platform,
            capabilities: self.capabilities(),
        }
    }

    /// The state folder.
    pub fn state_dir(&self) -> PathBuf {
        self.state_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("state").join(&self.name))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_parse_and_bad_ones_name_the_field() {
        let ok = r#"{"name":"husky_1","platform":"husky","speeds":{"max":1.0,"nominal":0.8}}"#;
        let p = AgentProfile::from_json(ok, "inline").unwrap();
        assert!(!p.robot().has(&Capability::Camera));
        assert_eq!(p.topics.cmd_vel, "cmd_vel");
        let bad = r#"{"name":"husky 1","platform":"husky","speeds":{"max":1.0,"nominal":0.8}}"#;
        assert!(
            AgentProfile::from_json(bad, "f.json")
                .unwrap_err()
                .to_string()
                .contains("name")
        );
        let bad = r#"{"name":"h","platform":"husky","speeds":{"max":-1.0,"nominal":0.8}}"#;
        assert!(
            AgentProfile::from_json(bad, "f.json")
                .unwrap_err()
                .to_string()
                .contains("speeds.max")
        );
        let bad = r#"{"name":"h","platform":"husky","speeds":{"max":1,"nominal":0.8},"colour":1}"#;
        assert!(
            AgentProfile::from_json(bad, "f.json")
                .unwrap_err()
                .to_string()
                .contains("colour")
        );
    }
}
