//! The ROS 2 messages the agent exchanges. Sensor and geometry messages are `bags`' typed
//! messages (the crate that owns ROS 2 messages; they derive serde in CDR field order);
//! only the Nav2 `NavigateToPose` action types, which no bag holds, are defined here, as
//! plain serde structs in the field order of their `.action` definition (CDR is positional).
//! Distribution: Jazzy (result with `error_code` and `error_msg`).

pub use bags::msgs::{
    CameraInfo, CompressedImage, Header, Image, LaserScan, Odometry, Point, PointCloud2,
    PointField, Pose, PoseStamped, Quaternion, TfMessage, Time, Transform, TransformStamped, Twist,
    Vector3,
};
use ros2_client::Message;
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/Duration` (same layout as `Time`).
pub type RosDuration = Time;

/// A rotation about z.
pub fn quaternion_from_yaw(yaw: f64) -> Quaternion {
    let (s, c) = (yaw / 2.0).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// The heading (rotation about z) of an orientation.
pub fn yaw_of(q: &Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// A stamp from seconds (negative and non-finite values give zero).
pub fn time_from_secs(s: f64) -> Time {
    if !(s.is_finite() && s > 0.0) {
        return Time::default();
    }
    Time::from_nanos((s * 1e9).min(i32::MAX as f64 * 1e9) as u64)
}

/// Forward speed `v` and yaw rate `w` as a `geometry_msgs/Twist`.
pub fn planar_twist(v: f64, w: f64) -> Twist {
    Twist {
        linear: Vector3 {
            x: v,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: w,
        },
    }
}

/// `nav2_msgs/action/NavigateToPose` goal.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseGoal {
    /// Where to go.
    pub pose: PoseStamped,
    /// Behavior tree file (empty: the default).
    pub behavior_tree: String,
}
impl Message for NavigateToPoseGoal {}

/// `nav2_msgs/action/NavigateToPose` result (Jazzy).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseResult {
    /// Nav2 error code (0: none).
    pub error_code: u16,
    /// Error text.
    pub error_msg: String,
}
impl Message for NavigateToPoseResult {}

/// `nav2_msgs/action/NavigateToPose` feedback.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseFeedback {
    /// Pose now.
    pub current_pose: PoseStamped,
    /// Time navigating.
    pub navigation_time: RosDuration,
    /// Estimate of the time left.
    pub estimated_time_remaining: RosDuration,
    /// Recoveries so far.
    pub number_of_recoveries: i16,
    /// Distance left, m.
    pub distance_remaining: f32,
}
impl Message for NavigateToPoseFeedback {}
