//! The `mapping` command: map tools on files (`map-info`, …).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// Semantic-map tools: inspect prior maps, bags and mapping outputs.
#[derive(Parser)]
#[command(name = "mapping", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load a prior-map or map JSON file and print its counts.
    MapInfo(cli::map_info::Args),
    /// Summarise a ROS 2 bag (.mcap, .db3, rosbag2 directory): topics, counts, problems.
    BagInfo(cli::bag_info::Args),
    /// Detect objects of open-vocabulary labels in an image (YOLOX + MiniLM), optionally in 3D from depth.
    Detect(cli::detect::Args),
    /// Build a free-space region map from a bag's LiDAR and odometry (UGV mapping).
    MapBag(cli::map_bag::Args),
    /// Fly a virtual UAV over an orthoimage and build the road graph (UAV mapping).
    UavFly(cli::uav_fly::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::MapInfo(args) => cli::map_info::run(args),
        Command::BagInfo(args) => cli::bag_info::run(args),
        Command::Detect(args) => cli::detect::run(args),
        Command::MapBag(args) => cli::map_bag::run(args),
        Command::UavFly(args) => cli::uav_fly::run(args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
