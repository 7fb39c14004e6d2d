//! One module per `mapping` subcommand.

pub mod map_info;
