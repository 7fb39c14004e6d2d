//! `agent --profile FILE [--zenoh-config FILE] [--sim WORLD]`: runs one robot's agent.
//! With `--sim` the robot is simulated (`sim`) in its own copy of the world; the prior map
//! is `--map FILE` or the world's ground-truth map; the simulated camera's detections are
//! the detector. Without `--sim` the robot is reached over ROS 2 (the profile's `topics`,
//! `namespace` and `ros2` section); the prior map is `--map FILE` or empty; with a camera
//! topic, YOLOX (with MiniLM label matching) from `--models-dir` runs in its own thread.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use agent::link::{DEFAULT_CONNECT, ZenohLink, default_config, load_config};
use agent::{Agent, AgentProfile, RobotInterface, SimOdometry, SimRobot, Timing};
use anyhow::{Context, Result, bail};
use clap::Parser;
use semantic_map::SemanticMap;

#[derive(Parser, Debug)]
#[command(about = "The per-robot SPINE-HT agent")]
struct Args {
    /// Robot profile (JSON, see profiles/agents/).
    #[arg(long)]
    profile: PathBuf,
    /// Zenoh JSON5 config; default: a loopback peer connecting to --connect, no scouting.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Run in the simulator on this world (built-in name or JSON file).
    #[arg(long)]
    sim: Option<String>,
    /// Endpoints the default config connects to.
    #[arg(long, default_values_t = [DEFAULT_CONNECT.to_string()])]
    connect: Vec<String>,
    /// Endpoints the default config listens on (none by default).
    #[arg(long)]
    listen: Vec<String>,
    /// State folder (outbox, boot counter); default from the profile.
    #[arg(long)]
    state: Option<PathBuf>,
    /// Prior map JSON (default in simulation: the world's ground truth).
    #[arg(long)]
    map: Option<PathBuf>,
    /// Simulated seconds per wall-clock second (0: as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Control step, robot seconds.
    #[arg(long, default_value_t = 0.05)]
    dt: f64,
    /// Run seed of the simulation.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Stop after this many robot seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Do not run the on-board free-space mappers (neither the LiDAR free-space mapper nor
    /// the UAV road-graph mapper); camera detections still map objects.
    #[arg(long)]
    no_mapper: bool,
    /// Do not run the LiDAR free-space mapper (the UAV road-graph mapper still runs).
    #[arg(long)]
    no_lidar_mapper: bool,
    /// Folder holding `yolox/` and `minilm/` for the ROS 2 camera's detector (default:
    /// $SPINE_MODELS_DIR, else ../shared/data/models).
    #[arg(long)]
    models_dir: Option<PathBuf>,
    /// Do not load a detector: the ROS 2 robot maps free space only.
    #[arg(long)]
    no_detector: bool,
    /// Heartbeat period, robot seconds.
    #[arg(long, default_value_t = 1.0)]
    heartbeat: f64,
    /// Fault drill: once a subtask has run this many robot seconds, the agent goes silent
    /// (the paper's real-world failure: a robot that could not do its subtask and sent no
    /// update). The robot stops; no heartbeat, delta or outcome is sent any more and incoming
    /// messages are dropped, while the process and its zenoh session stay up.
    #[arg(long)]
    stall_after_s: Option<f64>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if !(args.dt.is_finite() && args.dt > 0.0 && args.dt <= 1.0) {
        bail!("--dt {} must be in (0, 1] seconds", args.dt);
    }
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bail!("--speed {} must be ≥ 0", args.speed);
    }
    if let Some(s) = args.stall_after_s
        && !(s.is_finite() && s >= 0.0)
    {
        bail!("--stall-after-s {s} must be ≥ 0 seconds");
    }
    let profile = AgentProfile::load(&args.profile)?;
    let config = match &args.zenoh_config {
        Some(path) => load_config(path)?,
        None => default_config(&args.connect, &args.listen)?,
    };
    let read_map = |path: &PathBuf| -> Result<SemanticMap> {
        semantic_map::read_prior_map_file(path).with_context(|| format!("--map {}", path.display()))
    };
    match &args.sim {
        Some(world_name) => {
            let spec =
                sim::WorldSpec::load(world_name).with_context(|| format!("--sim {world_name}"))?;
            let prior = match &args.map {
                Some(path) => read_map(path)?,
                None => sim::truth_map(&spec).context("ground-truth map of the world")?,
            };
            let start = profile.sim_start.unwrap_or(spec.start);
            let world = sim::World::new(spec, args.seed);
            // With SLAM, the simulated robot reports its platform's drifting odometry, which
            // the SLAM corrects; without, the true pose (a robot that localises itself).
            let odometry = match profile.slam {
                Some(_) => SimOdometry::Drifting { scale: 1.0 },
                None => SimOdometry::Truth,
            };
            let robot = SimRobot::with_odometry(world, &profile, start, odometry)?;
            let height = robot.lidar_height();
            run(&args, profile, prior, config, robot, height, None)
        }
        None => ros2(&args, profile, config, read_map),
    }
}

#[cfg(feature = "ros2")]
fn ros2(
    args: &Args,
    profile: AgentProfile,
    config: zenoh::Config,
    read_map: impl Fn(&PathBuf) -> Result<SemanticMap>,
) -> Result<()> {
    let prior = match &args.map {
        Some(path) => read_map(path)?,
        None => SemanticMap::new(),
    };
    let robot = agent::ros2::Ros2Robot::connect(&profile)?;
    eprintln!(
        "[{}] ROS 2 domain {} ({:?} navigation), namespace {}: {}",
        profile.name,
        profile.ros2.domain_id,
        profile.ros2.navigation,
        profile.namespace.as_deref().unwrap_or("/"),
        robot
            .topics()
            .iter()
            .map(|(f, t)| format!("{f} ({t})"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let height = profile.ros2.lidar_height;
    let t = &profile.topics;
    let camera = !(t.image.is_empty() && t.image_compressed.is_empty())
        && profile
            .capabilities()
            .contains(&behaviors::Capability::Camera);
    let detector = if camera && !args.no_detector {
        let dir = agent::detector::models_dir(args.models_dir.clone());
        if !dir.join("minilm").is_dir() {
            eprintln!(
                "[{}] no {}: labels are matched to YOLOX's COCO classes by name only",
                profile.name,
                dir.join("minilm").display()
            );
        }
        let d = agent::detector::load_detector(&dir).with_context(|| {
            format!(
                "loading the detector from {} (give --models-dir DIR, or --no-detector to map free space only)",
                dir.display()
            )
        })?;
        eprintln!(
            "[{}] detector {} from {}, every {} s of camera time",
            profile.name,
            d.name(),
            dir.display(),
            profile.ros2.detection_period_s
        );
        Some(d)
    } else {
        None
    };
    run(args, profile, prior, config, robot, height, detector)
}

#[cfg(not(feature = "ros2"))]
fn ros2(
    _args: &Args,
    _profile: AgentProfile,
    _config: zenoh::Config,
    _read_map: impl Fn(&PathBuf) -> Result<SemanticMap>,
) -> Result<()> {
    bail!("this agent was built without the `ros2` feature: pass --sim WORLD, or rebuild with it")
}

fn run<R: RobotInterface>(
    args: &Args,
    profile: AgentProfile,
    prior: SemanticMap,
    config: zenoh::Config,
    mut robot: R,
    lidar_height: f64,
    detector: Option<Box<dyn models::Detector + Send>>,
) -> Result<()> {
    let name = profile.name.clone();
    let state = args.state.clone().unwrap_or_else(|| profile.state_dir());
    let timing = Timing {
        heartbeat: args.heartbeat,
        ..Timing::default()
    };
    let lidar = profile
        .capabilities()
        .contains(&behaviors::Capability::Lidar);
    let overhead = profile
        .capabilities()
        .contains(&behaviors::Capability::OverheadCamera);
    let mut agent = Agent::new(profile, prior, &state, timing)?;
    if lidar && !args.no_mapper && !args.no_lidar_mapper {
        agent
            .enable_free_space_mapper(lidar_height)
            .map_err(|e| anyhow::anyhow!("free-space mapper: {e}"))?;
    }
    if overhead && !args.no_mapper {
        agent.enable_uav_mapper(agent::UavMapperConfig::default(), 10.0);
    }
    if let Some(d) = detector {
        agent.set_detector(d, models::DetectOptions::default());
    }
    let r = agent.recovery().clone();
    eprintln!(
        "[{name}] boot {} (state {}): restored {} delta batches and {} outcomes from the outbox{}",
        agent.boot(),
        state.display(),
        r.restored[0],
        r.restored[1],
        if r.truncated_bytes > 0 {
            format!(", cut a torn tail of {} bytes", r.truncated_bytes)
        } else {
            String::new()
        }
    );
    let link = ZenohLink::for_agent(config, &name)?;
    let t0 = Instant::now();
    let start_time = robot.time();
    let mut busy_since: Option<f64> = None;
    loop {
        if let Some(stall) = args.stall_after_s {
            if agent.idle() {
                busy_since = None;
            } else {
                let since = *busy_since.get_or_insert(robot.time());
                if robot.time() - since >= stall {
                    eprintln!(
                        "[{name}] t={:.1} fault drill: subtask stalled after {stall} s; going silent",
                        robot.time()
                    );
                    return stay_silent(&link, args);
                }
            }
        }
        for (key, bytes) in link.receive(Duration::ZERO) {
            if let Err(e) = agent.handle_bytes(&key, &bytes, &mut robot) {
                eprintln!("[{name}] {e}");
            }
        }
        robot.advance(args.dt);
        agent.tick(&mut robot)?;
        for (key, bytes) in agent.take_outgoing() {
            if let Err(e) = link.publish(&key, bytes) {
                eprintln!("[{name}] {e}");
            }
        }
        for line in agent.take_log().into_iter().chain(robot.take_log()) {
            eprintln!("[{name}] t={:.1} {line}", robot.time());
        }
        let elapsed = robot.time() - start_time;
        if args.duration.is_some_and(|d| elapsed >= d) {
            break;
        }
        if args.speed > 0.0 {
            let due = t0 + Duration::from_secs_f64(elapsed / args.speed);
            let now = Instant::now();
            if due > now {
                // Sleep by waiting for messages, so subtasks are taken promptly.
                let msgs = link.receive(due - now);
                for (key, bytes) in msgs {
                    if let Err(e) = agent.handle_bytes(&key, &bytes, &mut robot) {
                        eprintln!("[{name}] {e}");
                    }
                }
                let left = due.saturating_duration_since(Instant::now());
                std::thread::sleep(left);
            }
        }
    }
    // Last messages out before the session closes.
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}

/// The stalled agent of `--stall-after-s`: keeps its zenoh session open and drops whatever
/// arrives, sending nothing, until `--duration` (wall seconds at `--speed`) or forever.
fn stay_silent(link: &ZenohLink, args: &Args) -> Result<()> {
    let until = args
        .duration
        .filter(|_| args.speed > 0.0)
        .map(|d| Instant::now() + Duration::from_secs_f64(d / args.speed));
    loop {
        let _ = link.receive(Duration::from_millis(200));
        if until.is_some_and(|u| Instant::now() >= u) {
            return Ok(());
        }
    }
}
