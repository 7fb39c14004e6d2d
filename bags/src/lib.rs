//! ROS 2 bags for SPINE-HT: the front door for real data.
//!
//! - [`Bag::open`] reads a `.mcap` file, a rosbag2 sqlite3 `.db3` file, or a rosbag2 directory
//!   (`metadata.yaml` with one or several splits), and iterates messages in log-time order with
//!   a topic filter and time range ([`MessageFilter`]). A damaged bag still opens: what could be
//!   read is returned and the damage is listed in [`Bag::errors`], naming file and offset.
//! - Decoding is driven by the `ros2msg` schema text the bag stores ([`schema`], [`cdr`]), so
//!   definition variants decode too; little and big endian CDR.
//! - Typed plain structs ([`msgs`]) for PointCloud2 (with [`PointCloud2::points`]), LaserScan,
//!   Image / CompressedImage (with pixel decoding), CameraInfo, Odometry, TFMessage, NavSatFix,
//!   Imu, PoseStamped, Marker / MarkerArray.
//! - [`TfBuffer`]: static and dynamic transforms, `target_from_source` lookups with slerp.
//! - [`McapWriter`], [`Db3Writer`], [`Rosbag2Writer`]: record ROS 2 messages that ROS 2 tools
//!   and Foxglove open.

#![warn(missing_docs)]

pub mod bag;
pub mod cdr;
pub mod defs;
pub mod error;
pub mod info;
pub mod msgs;
pub mod schema;
pub mod sensor;
pub mod tf;
pub mod writer;

pub use bag::{Bag, BagFormat, MessageFilter, MessageRef, OpenOptions, TopicInfo};
pub use cdr::{Struct, Value};
pub use error::{BagError, DecodeError, SchemaError, TfError};
pub use info::{BagReport, TopicReport};
pub use msgs::{
    CameraInfo, ColorRgba, CompressedImage, Header, Image, Imu, LaserScan, Marker, MarkerArray,
    NavSatFix, Odometry, Point, PointCloud2, PointField, Pose, PoseStamped, Quaternion,
    RegionOfInterest, RosMessage, TfMessage, Time, Transform, TransformStamped, Twist, Vector3,
};
pub use schema::Schema;
pub use sensor::{DecodedImage, Pixels, PointTable};
pub use tf::TfBuffer;
pub use writer::{Db3Writer, McapWriter, Rosbag2Writer, Storage};
