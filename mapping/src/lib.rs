//! Onboard perception that builds the semantic map (the contract lives in `semantic_map`):
//! the UGV free-space pipeline from LiDAR (ground segmentation, occupancy grid, region graph;
//! [`ugv`]), the UAV road graph from segmented overhead images ([`uav`]), object tracking and
//! object nodes from detections ([`objects`]), all of them run together on a robot's sensor
//! messages by the onboard pipeline ([`pipeline`]), the semantic map as ROS 2 markers ([`viz`]),
//! and exact linear assignment ([`assignment`]). The `mapping` command (`map-bag`, `map-info`,
//! `bag-info`, `detect`, `uav-fly`) drives them on files.

pub mod assignment;
pub mod objects;
pub mod pipeline;
pub mod uav;
pub mod ugv;
pub mod viz;
