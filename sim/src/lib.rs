//! A closed-loop simulator for SPINE-HT (paper §IV): worlds with terrain classes, buildings,
//! objects and dynamic hazards; robots of the paper's team (Jackal, Husky, Spot, UAV) with
//! platform profiles; sensors that produce the ROS 2 messages the real pipelines read; the
//! ground-truth semantic map; MCAP recording.
//!
//! ```no_run
//! use sim::{Profile, World, WorldSpec};
//! use behaviors::team::Platform;
//!
//! let spec = WorldSpec::builtin("yard").unwrap();
//! let start = spec.start;
//! let mut world = World::new(spec, 7);
//! let id = world.add_robot("jackal_1", Profile::of(Platform::Jackal), start).unwrap();
//! world.robot_mut(id).set_goal(10.0, 5.0);
//! for _ in 0..100 {
//!     for out in world.step(0.1) {
//!         let _ = (out.topic, out.msg); // lidar/points, odom, camera/detections, …
//!     }
//! }
//! let answer = world.vlm(id, "chemical_barrel_1", "is it leaking?").unwrap();
//! println!("{}", answer.answer);
//! ```
//!
//! Everything is deterministic from the run seed: each robot and sensor draws from its own
//! ChaCha8 stream, and outputs come in a fixed order.

#![warn(missing_docs)]

pub mod check;
pub mod error;
pub mod geom;
pub mod plan;
pub mod platform;
pub mod raycast;
pub mod record;
pub mod sensors;
pub mod sim;
pub mod truth;
pub mod vlm;
pub mod world;

pub use check::{MapCheck, check_map, truth_trajectory};
pub use error::SimError;
pub use platform::{CameraSpec, LidarSpec, OdomDrift, OverheadSpec, Profile};
pub use record::{BagSink, RecordOptions, RecordSummary, auto_route, record};
pub use sensors::{Detection, Detections, Pose};
pub use sim::{MotionStatus, Msg, Output, Robot, RobotId, VlmAnswer, World};
pub use truth::truth_map;
pub use world::{TerrainClass, WorldSpec, builtin_worlds};
