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
    /// `sensor_msgs/Image` of the forward colour camera (empty: none).
    pub image: String,
    /// `sensor_msgs/CompressedImage` (JPEG or PNG) of the colour camera, used instead of
    /// `image` when set (`camera/color/image_raw/compressed`).
    pub image_compressed: String,
    /// `sensor_msgs/CameraInfo` of the colour camera.
    pub camera_info: String,
    /// `sensor_msgs/Image` depth (`16UC1` mm or `32FC1` m) registered to the colour camera
    /// (empty: none; without depth, boxes are placed with the LiDAR cloud through TF).
    pub depth: String,
    /// `sensor_msgs/CameraInfo` of the depth image.
    pub depth_info: String,
    /// `geometry_msgs/Twist` velocity commands (fallback).
    pub cmd_vel: String,
    /// `geometry_msgs/PoseStamped` goals (when there is no Nav2 action server).
    pub goal_pose: String,
    /// Nav2 `nav2_msgs/action/NavigateToPose` action.
    pub navigate_to_pose: String,
    /// `tf2_msgs/TFMessage`, the dynamic transforms.
    pub tf: String,
    /// `tf2_msgs/TFMessage`, the static transforms (transient local): the sensors' mounts.
    pub tf_static: String,
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            odom: "odom".into(),
            scan: "scan".into(),
            points: "lidar/points".into(),
            image: "camera/color/image_raw".into(),
            image_compressed: String::new(),
            camera_info: "camera/color/camera_info".into(),
            depth: "camera/depth/image_raw".into(),
            depth_info: "camera/depth/camera_info".into(),
            cmd_vel: "cmd_vel".into(),
            goal_pose: "goal_pose".into(),
            navigate_to_pose: "navigate_to_pose".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
        }
    }
}

/// How goals reach the robot's navigation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Navigation {
    /// Nav2 `NavigateToPose` action; when no server answers, the `cmd_vel` controller.
    Nav2,
    /// A `geometry_msgs/PoseStamped` on `topics.goal_pose`; arrival judged from odometry.
    GoalPose,
    /// The agent's own controller on `topics.cmd_vel` (stops for scan returns ahead).
    CmdVel,
}

/// The ROS 2 side of a profile (used when the agent runs without `--sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Settings {
    /// DDS domain id (`ROS_DOMAIN_ID`), 0 to 232.
    pub domain_id: u16,
    /// Addresses of the network interfaces DDS uses (default: loopback only; list the
    /// robot's interface address to reach other hosts).
    pub networks: Vec<String>,
    /// How goals are sent.
    pub navigation: Navigation,
    /// Service mapping of the robot's RMW: `enhanced` (Fast DDS, default), `cyclone`, `basic`.
    pub service_mapping: String,
    /// Frame of goals and odometry poses.
    pub frame_id: String,
    /// LiDAR height above the ground, metres.
    pub lidar_height: f64,
    /// Seconds to wait for the Nav2 action server to accept a goal before falling back to
    /// `cmd_vel`.
    pub action_wait_s: f64,
    /// Goal reached within this distance (goal topic and `cmd_vel` modes), metres.
    pub arrive_tolerance: f64,
    /// The `cmd_vel` controller stops for a scan return closer than this ahead, metres.
    pub stop_distance: f64,
    /// Yaw-rate limit of the `cmd_vel` controller, rad/s.
    pub max_turn_rate: f64,
    /// A camera image older than this is not inspected, seconds.
    pub image_max_age_s: f64,
    /// OpenAI-compatible VLM base URL (default: the environment, see `models::vlm`).
    pub vlm_base_url: Option<String>,
    /// VLM model name (default: the environment).
    pub vlm_model: Option<String>,
    /// Seconds of sensor time between colour frames due for detection (default 0.5, 2 Hz;
    /// 0: every frame is due, and the detector thread runs as fast as it can). The thread
    /// takes the newest due frame whenever it is free.
    pub detection_period_s: f64,
    /// The open vocabulary before the planner sets one (empty: the onboard pipeline's
    /// default, `mapping::pipeline::DEFAULT_LABELS`).
    pub labels: Vec<String>,
}

impl Default for Ros2Settings {
    fn default() -> Self {
        Ros2Settings {
            domain_id: 0,
            networks: vec!["127.0.0.1".into()],
            navigation: Navigation::Nav2,
            service_mapping: "enhanced".into(),
            frame_id: "map".into(),
            lidar_height: 0.4,
            action_wait_s: 3.0,
            arrive_tolerance: 0.5,
            stop_distance: 0.6,
            max_turn_rate: 1.0,
            image_max_age_s: 2.0,
            vlm_base_url: None,
            vlm_model: None,
            detection_period_s: 0.5,
            labels: Vec::new(),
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
    /// ROS 2 settings (domain, networks, navigation mode, ...).
    #[serde(default)]
    pub ros2: Ros2Settings,
    /// Distance between regions the agent places along its driven path, metres.
    #[serde(default = "default_spacing")]
    pub region_spacing: f64,
    /// Start pose `[x, y, yaw]` in simulation (default: the world's start).
    #[serde(default)]
    pub sim_start: Option<[f64; 3]>,
    /// Folder of the durable outbox and boot counter (default `state/<name>`).
    #[serde(default)]
    pub state_dir: Option<PathBuf>,
    /// 2D LiDAR SLAM on the robot's laser scans (`{}` for the defaults; fields of
    /// `mapping::ugv::slam::SlamParams`): the odometry (`topics.odom`, in simulation the
    /// platform's drifting odometry) is corrected by scan-to-submap matching and loop
    /// closure, regions and objects follow the optimised poses, and goals are sent in the
    /// odometry frame (`ros2.frame_id` should then name it). Left out: the odometry is taken
    /// as the map frame (the robot localises itself).
    #[serde(default)]
    pub slam: Option<mapping::ugv::slam::SlamParams>,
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
        let r = &profile.ros2;
        if r.domain_id > 232 {
            return Err(fail(format!("ros2.domain_id {} is above 232", r.domain_id)));
        }
        for n in &r.networks {
            if n.parse::<std::net::IpAddr>().is_err() {
                return Err(fail(format!(
                    "ros2.networks entry {n:?} is not an IP address"
                )));
            }
        }
        if !["enhanced", "cyclone", "basic"].contains(&r.service_mapping.as_str()) {
            return Err(fail(format!(
                "ros2.service_mapping {:?} is not enhanced, cyclone or basic",
                r.service_mapping
            )));
        }
        for (what, v) in [
            ("ros2.action_wait_s", r.action_wait_s),
            ("ros2.arrive_tolerance", r.arrive_tolerance),
            ("ros2.stop_distance", r.stop_distance),
            ("ros2.max_turn_rate", r.max_turn_rate),
            ("ros2.image_max_age_s", r.image_max_age_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(fail(format!("{what} must be a positive number, found {v}")));
            }
        }
        if !(r.detection_period_s.is_finite() && r.detection_period_s >= 0.0) {
            return Err(fail(format!(
                "ros2.detection_period_s must be ≥ 0 seconds, found {}",
                r.detection_period_s
            )));
        }
        if let Some(i) = r.labels.iter().position(|l| l.trim().is_empty()) {
            return Err(fail(format!("ros2.labels[{i}] is empty")));
        }
        if !(r.lidar_height.is_finite() && r.lidar_height >= 0.0) {
            return Err(fail(format!(
                "ros2.lidar_height must be ≥ 0, found {}",
                r.lidar_height
            )));
        }
        if let Some(ns) = &profile.namespace
            && !ns.starts_with('/')
        {
            return Err(fail(format!("namespace {ns:?} must start with '/'")));
        }
        if let Some(s) = profile.sim_start
            && !s.iter().all(|v| v.is_finite())
        {
            return Err(fail(format!("sim_start {s:?} is not finite")));
        }
        if let Some(slam) = &profile.slam {
            slam.validate().map_err(|e| fail(format!("slam: {e}")))?;
            if !profile.capabilities().contains(&Capability::Lidar) {
                return Err(fail(format!(
                    "slam needs a LiDAR, and {} ({}) has no lidar capability",
                    profile.name, profile.platform
                )));
            }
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
        let slam = r#"{"name":"h","platform":"husky","speeds":{"max":1,"nominal":0.8},"slam":{}}"#;
        assert!(
            AgentProfile::from_json(slam, "f.json")
                .unwrap()
                .slam
                .is_some()
        );
        let bad = r#"{"name":"h","platform":"husky","speeds":{"max":1,"nominal":0.8},"slam":{"resolution":-1}}"#;
        let e = AgentProfile::from_json(bad, "f.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.json") && e.contains("slam"), "{e}");
        let uav = r#"{"name":"u","platform":"uav","speeds":{"max":5,"nominal":4},"slam":{}}"#;
        let e = AgentProfile::from_json(uav, "u.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("u.json") && e.contains("no lidar"), "{e}");
        let bad = r#"{"name":"h","platform":"husky","speeds":{"max":1,"nominal":0.8},"colour":1}"#;
        assert!(
            AgentProfile::from_json(bad, "f.json")
                .unwrap_err()
                .to_string()
                .contains("colour")
        );
    }
}
