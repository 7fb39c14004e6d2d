//! `basestation demo [MISSION] [--short]`: the whole system on one machine — four agent
//! processes (spot, husky, jackal, uav), each simulating its robot in the office park of the
//! paper's real triage mission (`sim` world `triage_park`), and this basestation, talking
//! zenoh on 127.0.0.1 — running the paper's triage mission (appendix "Real-World Multi-Robot
//! Triage Mission": its mission and team specifications and its prior map) with the offline
//! planner, or an OpenAI-compatible endpoint when one is configured. It prints progress and
//! ends with the mission answer, a map PNG and a Foxglove MCAP of the run.
//!
//! The agents are the `agent` binary next to this one (same target folder). Profiles and
//! the prior map are built in and written to the output folder, so the demo runs from any
//! working directory.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{Context, Result, bail};

use crate::live::{Live, LiveOptions, PlannerChoice, default_listen_config};
use crate::report::MissionReport;

/// The paper's triage mission specification.
pub const TRIAGE_MISSION: &str = "I got reports of a chemical barrel near people around (45, 100) and terrain 1. Establish comms in a central northern location, map the area, and report findings. Use the Spot to map UAV-discovered regions.";
/// The paper's triage team specification.
pub const TRIAGE_TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";
/// The paper's triage prior map (`maps/triage_prior.json`).
pub const TRIAGE_PRIOR: &str = include_str!("../../maps/triage_prior.json");
/// The simulator world of the demo.
pub const WORLD: &str = "triage_park";

/// The robots' profiles (`profiles/agents/`).
pub const PROFILES: [(&str, &str); 4] = [
    ("spot_1", include_str!("../../profiles/agents/spot_1.json")),
    (
        "husky_1",
        include_str!("../../profiles/agents/husky_1.json"),
    ),
    (
        "jackal_1",
        include_str!("../../profiles/agents/jackal_1.json"),
    ),
    ("uav_1", include_str!("../../profiles/agents/uav_1.json")),
];

/// Settings of a demo run.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// The mission (default: the paper's triage mission).
    pub mission: Option<String>,
    /// The short variant: faster simulation, no LiDAR mapper, fewer rounds, a wall-time cap.
    pub short: bool,
    /// Output folder.
    pub out: PathBuf,
    /// Loopback port the basestation listens on.
    pub port: u16,
    /// Simulated seconds per wall second (default 5; short: 20).
    pub speed: Option<f64>,
    /// The planner.
    pub planner: PlannerChoice,
    /// The agent binary (default: next to this executable).
    pub agent_bin: Option<PathBuf>,
    /// Give up after this many wall seconds (default: 15 min; short: 8 min).
    pub max_wall_s: Option<f64>,
}

/// The `agent` binary next to the running executable, or a clear error.
pub fn agent_binary() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the basestation executable")?;
    let dir = exe
        .parent()
        .context("the basestation executable has no folder")?;
    let bin = dir.join(format!("agent{}", std::env::consts::EXE_SUFFIX));
    if !bin.is_file() {
        bail!(
            "the agent binary is not built: expected it at {} (next to the basestation); build it with `cargo build -p agent` (scripts/run.sh builds both)",
            bin.display()
        );
    }
    Ok(bin)
}

/// Where the robots start: together at the prior's `init_location` (`ground_1`, the origin),
/// as in the paper ("All robots start at the same location"), facing north, each within
/// 1.2 m of it so every agent places itself in `ground_1`.
pub const STARTS: [(&str, [f64; 3]); 4] = [
    ("spot_1", [0.8, 0.8, std::f64::consts::FRAC_PI_2]),
    ("husky_1", [-0.8, -0.8, std::f64::consts::FRAC_PI_2]),
    ("jackal_1", [-0.8, 0.8, std::f64::consts::FRAC_PI_2]),
    ("uav_1", [0.8, -0.8, std::f64::consts::FRAC_PI_2]),
];

/// A built-in profile with the demo's start pose.
fn demo_profile(name: &str, profile: &str) -> Result<String> {
    let mut v: serde_json::Value =
        serde_json::from_str(profile).with_context(|| format!("built-in profile {name}"))?;
    if let Some((_, start)) = STARTS.iter().find(|(n, _)| *n == name) {
        v["sim_start"] = serde_json::json!(start);
    }
    Ok(serde_json::to_string_pretty(&v)? + "\n")
}

/// Child processes that are killed when dropped.
struct Agents(Vec<(String, Child)>);

impl Drop for Agents {
    fn drop(&mut self) {
        for (_, child) in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Runs the demo: writes the profiles and prior into `out`, opens the basestation session,
/// starts the four agents, runs the mission to its answer and stops the agents.
pub fn run_demo(options: &DemoOptions) -> Result<MissionReport> {
    let agent_bin = match &options.agent_bin {
        Some(p) => p.clone(),
        None => agent_binary()?,
    };
    let out = &options.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // A demo starts fresh: the state of an earlier run (outboxes, event log) goes.
    let state = out.join("state");
    if state.exists() {
        std::fs::remove_dir_all(&state).with_context(|| format!("clearing {}", state.display()))?;
    }
    for dir in ["profiles", "logs", "state"] {
        std::fs::create_dir_all(out.join(dir))
            .with_context(|| format!("creating {}", out.join(dir).display()))?;
    }
    let prior_path = out.join("triage_prior.json");
    write(&prior_path, TRIAGE_PRIOR)?;
    let prior = semantic_map::parse_prior_map(TRIAGE_PRIOR).context("the built-in triage prior")?;
    let mission = match &options.mission {
        Some(m) => crate::live::text_or_file(m)?,
        None => TRIAGE_MISSION.to_string(),
    };
    let speed = options
        .speed
        .unwrap_or(if options.short { 20.0 } else { 5.0 });
    if !(speed.is_finite() && speed > 0.0) {
        bail!("--speed {speed} must be > 0");
    }
    let endpoint = format!("tcp/127.0.0.1:{}", options.port);
    let mut live = LiveOptions::new(
        mission.clone(),
        TRIAGE_TEAM.to_string(),
        prior,
        out.clone(),
        state.join("basestation"),
    )?;
    live.zenoh = default_listen_config(std::slice::from_ref(&endpoint))?;
    live.planner = options.planner.clone();
    live.time_scale = speed;
    live.wait_for_team_s = 60.0;
    live.status_every_s = if options.short { 10.0 } else { 5.0 };
    live.max_wall_s = Some(
        options
            .max_wall_s
            .unwrap_or(if options.short { 480.0 } else { 900.0 }),
    );
    if options.short {
        live.config.max_rounds = 4;
    }
    // Silence is judged on the basestation's clock: keep at least 10 wall seconds of it, so
    // agents slowed down by a busy machine are not taken for silent.
    live.config.silence_s = (10.0 * speed).max(live.config.silence_s);
    println!(
        "demo: world {WORLD}, prior {}, robots {}, simulation ×{speed}, basestation on {endpoint}",
        prior_path.display(),
        PROFILES.map(|p| p.0).join(", ")
    );
    println!("demo: mission: {mission}");
    println!("demo: team: {TRIAGE_TEAM}");
    let session = Live::open(live)?;
    // Robot time between heartbeats: about 5 a wall second at any speed.
    let heartbeat = (speed / 5.0).clamp(1.0, 5.0);
    let mut agents = Agents(Vec::new());
    for (name, profile) in PROFILES {
        let profile_path = out.join("profiles").join(format!("{name}.json"));
        write(&profile_path, &demo_profile(name, profile)?)?;
        let log_path = out.join("logs").join(format!("{name}.log"));
        let log =
            File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
        let mut cmd = Command::new(&agent_bin);
        cmd.arg("--profile")
            .arg(&profile_path)
            .args(["--sim", WORLD, "--map"])
            .arg(&prior_path)
            .arg("--state")
            .arg(state.join("agents").join(name))
            .args(["--connect", &endpoint])
            .args(["--speed", &speed.to_string()])
            .args(["--heartbeat", &heartbeat.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log);
        if options.short {
            // The UAV road-graph mapper runs (the barrel is found from the air); the LiDAR
            // free-space mapper is the slow one.
            cmd.arg("--no-lidar-mapper");
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {} for {name}", agent_bin.display()))?;
        println!(
            "demo: started agent {name} (pid {}), log {}",
            child.id(),
            log_path.display()
        );
        agents.0.push((name.to_string(), child));
    }
    // An agent that dies at once (bad binary, bad profile) is named, not waited for.
    std::thread::sleep(std::time::Duration::from_millis(300));
    for (name, child) in &mut agents.0 {
        if let Ok(Some(status)) = child.try_wait() {
            bail!(
                "agent {name} exited at once ({status}); see {}",
                out.join("logs").join(format!("{name}.log")).display()
            );
        }
    }
    let report = session.run()?;
    drop(agents);
    Ok(report)
}
