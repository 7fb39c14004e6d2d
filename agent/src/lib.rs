//! The per-robot SPINE-HT agent (paper §III-A, §IV): it receives subtasks from the
//! basestation, runs the behaviors on a robot interface, and streams map deltas, outcomes
//! and heartbeats back over a link that drops in and out.
//!
//! - [`profile`]: the robot profile (name, platform, capabilities, sensors, speeds, topics);
//! - [`robot`]: the robot-interface trait and the simulator implementation;
//! - [`frame`]: the map frame over a drifting odometry (the SLAM's `map ← odom`, goals
//!   sent again when a loop closure moves it);
//! - [`exec`]: behavior execution (paths on the region graph, blocked edges, inspect,
//!   map_region, explore);
//! - [`outbox`]: the durable store-and-forward outbox (write-ahead, fsync, survives kill -9);
//! - [`agent`]: the core tying them together, plain data in and out, with the onboard
//!   perception pipeline (`mapping::pipeline`: free space and objects);
//! - [`detector`]: the camera detector of a real robot (YOLOX + MiniLM) and its models folder;
//! - [`link`]: the zenoh session (loopback peer default, multicast scouting off);
//! - `ros2` (feature `ros2`, on by default): the ROS 2 robot interface over `ros2-client`.

#![warn(missing_docs)]

pub mod agent;
pub mod detector;
pub mod exec;
pub mod frame;
pub mod link;
pub mod outbox;
pub mod profile;
pub mod robot;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod uav_map;

pub use agent::{Agent, AgentError, Timing};
pub use outbox::Outbox;
pub use profile::AgentProfile;
pub use robot::{Motion, OverheadFrame, RobotInterface, Sensed, SimOdometry, SimRobot};
pub use uav_map::{UavMapper, UavMapperConfig};
