//! `mapping bag-info BAG [--json]`: topics, types, counts, duration, frequency and decoding
//! problems of a ROS 2 bag (`.mcap`, `.db3`, or a rosbag2 directory). Exits 2 when the bag is
//! damaged or cannot be decoded, after reporting what it could read.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;

use bags::BagReport;

/// Arguments of `bag-info`.
#[derive(clap::Args)]
pub struct Args {
    /// The bag: an `.mcap` file, a `.db3` file, or a rosbag2 directory.
    bag: PathBuf,
    /// Print exactly one JSON object (`topics`, `duration_s`, `errors`, …).
    #[arg(long)]
    json: bool,
}

/// Runs `bag-info`.
pub fn run(args: Args) -> Result<ExitCode> {
    let progress = std::io::stderr().is_terminal();
    let report = BagReport::for_path(&args.bag, progress);
    if args.json {
        println!("{}", report.to_json());
    } else {
        print!("{}", report.to_text());
    }
    Ok(ExitCode::from(report.exit_code()))
}
