//! One module per `mapping` subcommand.

pub mod bag_info;
pub mod detect;
pub mod map_bag;
pub mod map_info;
pub mod uav_fly;
