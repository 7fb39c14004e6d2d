//! The `sim` command: list worlds, record a robot's sensors to an MCAP bag, write the
//! ground-truth map, check a map built from a bag against the truth.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use behaviors::team::Platform;
use clap::{Parser, Subcommand};
use sim::{Profile, RecordOptions, WorldSpec};

#[derive(Parser)]
#[command(
    name = "sim",
    about = "SPINE-HT simulator: worlds, robots, sensors, ground truth, bags"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Lists the built-in worlds (name, then a short description).
    Worlds,
    /// Drives a robot on an automatic route and records its sensors as a ROS 2 MCAP bag.
    Record {
        /// A built-in world name or a world file.
        #[arg(long)]
        world: String,
        /// jackal, husky, spot or uav.
        #[arg(long)]
        robot: String,
        /// Simulated seconds.
        #[arg(long)]
        duration: f64,
        /// Output bag.
        #[arg(long)]
        out: PathBuf,
        /// Run seed (all noise derives from it).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Multiplier of the platform's odometry drift (0: perfect odometry).
        #[arg(long, default_value_t = 1.0)]
        odom_drift: f64,
    },
    /// Writes the ground-truth semantic map (paper prior-map JSON).
    Truth {
        /// A built-in world name or a world file.
        #[arg(long)]
        world: String,
        /// Output JSON.
        #[arg(long)]
        out: PathBuf,
    },
    /// Checks a map (e.g. `mapping map-bag`'s map.json) against the truth of a world: region
    /// nodes on untraversable terrain, and coverage of the bag's true route. Prints JSON.
    CheckMap {
        /// A built-in world name or a world file.
        #[arg(long)]
        world: String,
        /// The map JSON.
        #[arg(long)]
        map: PathBuf,
        /// The bag the map was built from (its /ground_truth/pose is the route).
        #[arg(long)]
        bag: PathBuf,
        /// The platform whose traversability applies.
        #[arg(long)]
        robot: String,
        /// Coverage radius, metres (a route sample needs a region this close).
        #[arg(long, default_value_t = 4.0)]
        radius: f64,
    },
}

fn platform(name: &str) -> Result<Platform> {
    match Platform::parse(name) {
        Some(p @ (Platform::Jackal | Platform::Husky | Platform::Spot | Platform::Uav)) => Ok(p),
        _ => bail!("unknown robot \"{name}\" (jackal, husky, spot or uav)"),
    }
}

/// Prints a line to stdout; a closed pipe (`sim worlds | head -1`) is not an error.
fn print_out(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}");
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Worlds => {
            for (name, desc) in sim::builtin_worlds() {
                print_out(&format!("{name}\t{desc}"));
            }
        }
        Cmd::Record {
            world,
            robot,
            duration,
            out,
            seed,
            odom_drift,
        } => {
            let platform = platform(&robot)?;
            if !(duration.is_finite() && duration > 0.0 && duration <= 86_400.0) {
                bail!("--duration must be in (0, 86400] seconds, got {duration}");
            }
            if !(odom_drift.is_finite() && odom_drift >= 0.0) {
                bail!("--odom-drift must be ≥ 0, got {odom_drift}");
            }
            let spec = WorldSpec::load(&world)?;
            let opts = RecordOptions {
                platform,
                duration,
                seed,
                drift: odom_drift,
            };
            let summary = sim::record(spec, &opts, &out)
                .with_context(|| format!("recording {}", out.display()))?;
            eprintln!(
                "recorded {:.1} s of {} in {} to {} in {:.2} s wall ({:.0}× real time), {:.1} m driven",
                summary.duration,
                summary.robot,
                summary.world,
                out.display(),
                summary.wall_seconds,
                summary.realtime_factor,
                summary.distance
            );
            print_out(&serde_json::to_string(&summary)?);
        }
        Cmd::Truth { world, out } => {
            let spec = WorldSpec::load(&world)?;
            let map = sim::truth_map(&spec)?;
            std::fs::write(&out, semantic_map::write_prior_map(&map))
                .with_context(|| format!("writing {}", out.display()))?;
            eprintln!(
                "{}: {} regions, {} objects, {} region connections, {} object connections",
                out.display(),
                map.regions().count(),
                map.objects().count(),
                map.region_connections().count(),
                map.object_connections().count()
            );
        }
        Cmd::CheckMap {
            world,
            map,
            bag,
            robot,
            radius,
        } => {
            let spec = WorldSpec::load(&world)?;
            let m = semantic_map::read_prior_map_file(&map)
                .with_context(|| format!("reading {}", map.display()))?;
            let traj = sim::truth_trajectory(&bag)?;
            let profile = Profile::of(platform(&robot)?);
            let report = sim::check_map(&spec, &m, &profile, &traj, radius);
            print_out(&serde_json::to_string_pretty(&report)?);
        }
    }
    Ok(())
}
