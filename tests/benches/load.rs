//! Load: N simulated agents (default 50) stream map deltas over zenoh on
//! loopback to one real `basestation run` process for S seconds of sim time (default 600).
//! The basestation runs a mission ("Map the area.", offline planner) with all N robots as its
//! team and applies every batch to its common map exactly as in a mission (event log with
//! fsync, `MapReplica`, acks, map publication to the robots, planning rounds). Its
//! `--lag-log` gives, per applied batch, the lag from creation
//! (`DeltaEnvelope::created_unix_ns`, stamped by the agent before its outbox fsync) to
//! application in the basestation's replica. The bench reports it per minute of sim time
//! (p50 / p99 / max).
//!
//! Each agent is the real `agent::Agent` (outbox with fsync, LiDAR free-space mapper
//! `mapping::ugv`) on its own `agent::SimRobot` in its own copy of the triage park world, with
//! its own zenoh session; all agents run in this process. The basestation's mission is over
//! after a few minutes (each robot maps one region), so `--linger` keeps it applying until the
//! end, and the bench keeps the robots driving: an agent idle for 5 s of sim time gets a
//! `ugv_navigate` to a region of the prior map (a different walk per robot) handed to it
//! directly, with ids from 1,000,000 (the basestation ignores their outcomes).
//!
//! Sim time is paced at `LOAD_RATIO` sim seconds per wall second (default 2) by the driver
//! threads, and the basestation runs with `--time-scale LOAD_RATIO`; when the machine cannot
//! keep up, sim time runs slower (the achieved ratio is printed). Set `LOAD_SECURE=1` to run
//! over the secure deployment (TLS, mTLS, usrpwd, access control: `security::Deployment`).
//!
//! Run: `bench/load.sh` (env: LOAD_AGENTS, LOAD_SIM_SECONDS, LOAD_RATIO, LOAD_THREADS,
//! LOAD_SECURE, LOAD_JSON=path for the figures as JSON). Under `cargo test` a smoke run
//! (2 agents, 20 sim s) checks the harness.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use agent::link::{ZenohLink, default_config};
use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use protocol::to_agent::{self, Mode, Subtask};

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// User + system CPU seconds of a process (`/proc/self` or `/proc/PID`).
fn proc_cpu_seconds(proc: &str) -> f64 {
    let stat = std::fs::read_to_string(format!("{proc}/stat")).unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

/// Peak resident memory of a process, MiB.
fn proc_hwm_mib(proc: &str) -> f64 {
    std::fs::read_to_string(format!("{proc}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0.0)
        / 1024.0
}

/// Subtasks: navigate to the prior map's region nodes, a different walk for each robot.
struct Plan {
    regions: Vec<String>,
}

impl Plan {
    fn call(&self, robot_index: usize, n: u64) -> String {
        // A fixed pseudo-random walk over the regions (deterministic per robot).
        let k = (robot_index as u64 * 7919 + n * 104_729) % self.regions.len() as u64;
        format!("ugv_navigate(region_node='{}')", self.regions[k as usize])
    }
}

struct Rig {
    agent: Agent,
    robot: SimRobot,
    link: ZenohLink,
    name: String,
    index: usize,
    /// Bench subtasks handed to this agent so far, and the sim time of the last one.
    fed: u64,
    fed_at: f64,
}

fn profile(root: &Path, name: &str) -> AgentProfile {
    let platform = name.rsplit_once('_').map_or(name, |(p, _)| p);
    let mut p = AgentProfile::load(&root.join(format!("profiles/agents/{platform}_1.json")))
        .expect("profile");
    p.name = name.to_string();
    p.sim_start = None;
    p
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[(((sorted.len() - 1) as f64) * p).round() as usize]
}

/// The `basestation` binary of this target folder (release for `cargo bench`), built first.
fn basestation_binary(release: bool) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "-p", "basestation", "--bin", "basestation"]);
    if release {
        cmd.arg("--release");
    }
    let status = cmd
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("running cargo build");
    assert!(status.success(), "building basestation failed");
    dir.join(format!("basestation{}", std::env::consts::EXE_SUFFIX))
}

/// Kills the basestation when the bench ends or panics.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The team specification of `agents` robots, platforms cycling jackal / husky / spot, and
/// the names `basestation::team` gives them (`jackal_1`, … per platform).
fn team(agents: usize) -> (String, Vec<String>) {
    let platforms = [("Jackal", "jackal"), ("Husky", "husky"), ("Spot", "spot")];
    let mut parts = Vec::new();
    let mut names = Vec::new();
    for (k, (title, key)) in platforms.iter().enumerate() {
        let count = (0..agents).filter(|i| i % 3 == k).count();
        match count {
            0 => {}
            1 => parts.push(title.to_string()),
            c => parts.push(format!("{title} (x{c})")),
        }
        names.extend((1..=count).map(|i| format!("{key}_{i}")));
    }
    (parts.join(", "), names)
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    // `cargo test --all-targets` runs bench targets without `--bench`: then a smoke run (2
    // agents, 20 sim s) checks the harness instead of the 10-minute, 50-agent load.
    let full = std::env::args().any(|a| a == "--bench");
    let agents: usize = env("LOAD_AGENTS", if full { 50 } else { 2 });
    let sim_seconds: f64 = env("LOAD_SIM_SECONDS", if full { 600.0 } else { 20.0 });
    let ratio: f64 = env("LOAD_RATIO", 2.0);
    let threads: usize = env("LOAD_THREADS", 2).max(1);
    let secure: bool = env("LOAD_SECURE", 0u8) == 1;
    let json_out: Option<PathBuf> = std::env::var("LOAD_JSON").ok().map(PathBuf::from);
    // Wall seconds between the basestation's pushes of the common map to each robot.
    let map_every: f64 = env("LOAD_MAP_EVERY", 30.0);
    let dt = 0.05;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let world_name = root.join("sim/worlds/triage_park.json");
    let spec = sim::WorldSpec::load(world_name.to_str().unwrap()).expect("world");
    let dir = tempfile::tempdir().unwrap();
    // The prior (the world's ground-truth map), as the basestation reads it.
    let prior_path = dir.path().join("prior.json");
    std::fs::write(
        &prior_path,
        semantic_map::write_prior_map(&sim::truth_map(&spec).expect("truth map")),
    )
    .unwrap();
    let prior = semantic_map::read_prior_map_file(&prior_path).expect("prior");
    let plan = Arc::new(Plan {
        regions: prior
            .nodes()
            .filter(|n| n.kind == semantic_map::NodeKind::Region)
            .map(|n| n.name.clone())
            .collect(),
    });
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (team_text, names) = team(agents);
    let bin = basestation_binary(full);

    // Zenoh: open loopback (the basestation listens), or the secure deployment (the
    // basestation's config is the TLS router's).
    let (bs_args, agent_configs): (Vec<String>, Vec<zenoh::Config>) = if secure {
        let d = security::Deployment::generate(&security::DeploymentSpec {
            robots: names.clone(),
            listen: vec![format!("tls/127.0.0.1:{port}")],
            connect: vec![format!("tls/127.0.0.1:{port}")],
            hosts: vec![],
            days: 2,
        })
        .unwrap();
        let w = d.write(&dir.path().join("deployment"), None).unwrap();
        let ag = names
            .iter()
            .map(|n| {
                let (_, path) = w
                    .agent_configs
                    .iter()
                    .find(|(r, _)| r == n)
                    .unwrap_or_else(|| panic!("no agent config for {n}"));
                zenoh::Config::from_file(path).unwrap()
            })
            .collect();
        (
            vec![
                "--zenoh-config".into(),
                w.basestation_config.display().to_string(),
            ],
            ag,
        )
    } else {
        let ep = format!("tcp/127.0.0.1:{port}");
        let ag = (0..agents)
            .map(|_| default_config(std::slice::from_ref(&ep), &[]).unwrap())
            .collect();
        (vec!["--listen".into(), ep], ag)
    };

    // The basestation: a mission for the whole team; applied batches go to the lag log.
    let lag_path = dir.path().join("lag.jsonl");
    let bs_log_path = dir.path().join("basestation.log");
    let bs_log = std::fs::File::create(&bs_log_path).unwrap();
    let child = Command::new(&bin)
        .args(["run", "--mission", "Map the area.", "--team", &team_text])
        .arg("--prior")
        .arg(&prior_path)
        .args(&bs_args)
        .args(["--time-scale", &ratio.to_string()])
        .args(["--silence", "120", "--wait-for-team", "120", "--no-mcap"])
        .args(["--linger", "1000000000"])
        .args(["--map-every", &map_every.to_string()])
        .arg("--out")
        .arg(dir.path().join("bs"))
        .arg("--lag-log")
        .arg(&lag_path)
        .stdout(Stdio::from(bs_log.try_clone().unwrap()))
        .stderr(Stdio::from(bs_log))
        .spawn()
        .expect("starting basestation run");
    let bs_pid = child.id();
    let mut guard = Guard(child);
    let bs_proc = format!("/proc/{bs_pid}");
    // Its first line names the team: the agents must be those robots.
    let started = Instant::now();
    let team_line = loop {
        let text = std::fs::read_to_string(&bs_log_path).unwrap_or_default();
        if let Some(line) = text.lines().find(|l| l.contains("basestation: team ")) {
            break line.to_string();
        }
        if let Ok(Some(status)) = guard.0.try_wait() {
            panic!("basestation run exited ({status}):\n{text}");
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "basestation run did not start:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let listed: BTreeSet<&str> = team_line
        .split("team ")
        .nth(1)
        .and_then(|r| r.split(" · ").next())
        .unwrap_or("")
        .split(", ")
        .collect();
    let expected: BTreeSet<&str> = names.iter().map(String::as_str).collect();
    assert_eq!(
        listed, expected,
        "the basestation's team ({team_text}) is not the agents"
    );

    eprintln!(
        "load: {agents} agents ({}) → basestation run (pid {bs_pid}, map pushed every {map_every} s), {sim_seconds} s of sim time at {ratio}× target, {threads} driver threads",
        if secure {
            "secure: TLS + mTLS + usrpwd + ACL"
        } else {
            "open loopback"
        }
    );
    let t_setup = Instant::now();
    let mut rigs: Vec<Vec<Rig>> = (0..threads).map(|_| Vec::new()).collect();
    for (i, (name, config)) in names.iter().zip(agent_configs).enumerate() {
        let p = profile(&root, name);
        let world = sim::World::new(spec.clone(), 7 + i as u64);
        let robot = SimRobot::new(world, &p, spec.start).expect("sim robot");
        let mut agent =
            Agent::new(p, prior.clone(), &dir.path().join(name), Timing::default()).expect("agent");
        agent
            .enable_free_space_mapper(robot.lidar_height())
            .expect("mapper");
        let link = ZenohLink::for_agent(config, name).expect("agent link");
        rigs[i % threads].push(Rig {
            agent,
            robot,
            link,
            name: name.clone(),
            index: i,
            fed: 0,
            fed_at: f64::NEG_INFINITY,
        });
    }
    eprintln!("setup: {:.1} s", t_setup.elapsed().as_secs_f64());
    let cpu0 = proc_cpu_seconds("/proc/self");
    let bs_cpu0 = proc_cpu_seconds(&bs_proc);
    let t0 = Instant::now();
    let created_total = Arc::new(AtomicU64::new(0));
    let fed_total = Arc::new(AtomicU64::new(0));
    let mut drivers = Vec::new();
    for (thread, mut group) in rigs.into_iter().enumerate() {
        let created_total = created_total.clone();
        let fed_total = fed_total.clone();
        let plan = plan.clone();
        drivers.push(std::thread::spawn(move || {
            let mut sim_t = 0.0;
            let mut last_report = 0.0;
            while sim_t < sim_seconds {
                for r in &mut group {
                    for (key, bytes) in r.link.receive(Duration::ZERO) {
                        let _ = r.agent.handle_bytes(&key, &bytes, &mut r.robot);
                    }
                    // Keep the robot driving: 5 s idle (after the basestation's first
                    // round had its chance) gets it the next leg of its walk.
                    if sim_t >= 10.0 && r.agent.idle() && sim_t - r.fed_at >= 5.0 {
                        r.fed += 1;
                        r.fed_at = sim_t;
                        let subtask = to_agent::Message::Subtask(Subtask {
                            id: 1_000_000 + r.fed,
                            call: plan.call(r.index, r.fed),
                            deadline_s: None,
                            mode: Mode::Queue,
                        });
                        let _ = r.agent.handle(subtask, &mut r.robot);
                        fed_total.fetch_add(1, Ordering::Relaxed);
                    }
                    r.robot.advance(dt);
                    let _ = r.agent.tick(&mut r.robot);
                    for (key, bytes) in r.agent.take_outgoing() {
                        let _ = r.link.publish(&key, bytes);
                    }
                    let _ = r.agent.take_log();
                }
                sim_t += dt;
                let due = t0 + Duration::from_secs_f64(sim_t / ratio);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
                if sim_t - last_report >= 60.0 {
                    last_report = sim_t;
                    if thread == 0 {
                        eprintln!(
                            "  sim {:.0} s at wall {:.1} s",
                            sim_t,
                            t0.elapsed().as_secs_f64()
                        );
                    }
                }
            }
            let batches: u64 = group.iter().map(|r| r.agent.stats().batches).sum();
            created_total.fetch_add(batches, Ordering::Relaxed);
            group
        }));
    }
    let mut groups: Vec<Vec<Rig>> = drivers.into_iter().map(|d| d.join().unwrap()).collect();
    let wall = t0.elapsed().as_secs_f64();
    let cpu = proc_cpu_seconds("/proc/self") - cpu0;
    let bs_cpu = proc_cpu_seconds(&bs_proc) - bs_cpu0;
    let bs_rss = proc_hwm_mib(&bs_proc);
    // Drain: keep the agents' links serviced (acks, resends) until every batch made shows in
    // the lag log (bounded).
    let expected: u64 = created_total.load(Ordering::Relaxed);
    let t_drain = Instant::now();
    let read_lags = || -> Vec<serde_json::Value> {
        std::fs::read_to_string(&lag_path)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    };
    let mut lags = read_lags();
    while (lags.len() as u64) < expected && t_drain.elapsed() < Duration::from_secs(20) {
        for r in groups.iter_mut().flatten() {
            for (key, bytes) in r.link.receive(Duration::ZERO) {
                let _ = r.agent.handle_bytes(&key, &bytes, &mut r.robot);
            }
            for (key, bytes) in r.agent.take_outgoing() {
                let _ = r.link.publish(&key, bytes);
            }
        }
        std::thread::sleep(Duration::from_millis(200));
        lags = read_lags();
    }
    drop(guard);
    let unacked: usize = groups
        .iter()
        .flatten()
        .map(|r| r.agent.outbox().len(protocol::Stream::Deltas))
        .sum();
    let resent: u64 = groups
        .iter()
        .flatten()
        .map(|r| r.agent.stats().resent)
        .sum();
    let robots: Vec<&str> = groups.iter().flatten().map(|r| r.name.as_str()).collect();
    let bs_text = std::fs::read_to_string(&bs_log_path).unwrap_or_default();

    // Each batch applied once; lags per sim minute of the batch's stamp.
    let mut seen = BTreeSet::new();
    let mut twice = 0u64;
    let mut per_minute: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for l in &lags {
        let key = (
            l["robot"].as_str().unwrap_or("").to_string(),
            l["seq"].as_u64().unwrap_or(0),
        );
        if !seen.insert(key) {
            twice += 1;
        }
        let minute = (l["stamp"].as_f64().unwrap_or(0.0) / 60.0).max(0.0) as u64;
        per_minute
            .entry(minute)
            .or_default()
            .push(l["lag_ms"].as_f64().unwrap_or(f64::NAN));
    }
    let rounds = bs_text.lines().filter(|l| l.contains("] round ")).count();
    let answered = bs_text.contains("mission answer:");
    let warnings = bs_text.lines().filter(|l| l.contains("warning")).count();

    println!(
        "load: {agents} agents → basestation run ({}), {sim_seconds:.0} s sim in {wall:.1} s wall = {:.2}× real time (target {ratio}×), {threads} driver threads",
        if secure {
            "zenoh TLS + mTLS + usrpwd + ACL"
        } else {
            "zenoh TCP loopback"
        },
        sim_seconds / wall
    );
    println!(
        "batches created {expected}, applied (lag log) {}, applied twice {twice}; agents' resends {resent}, unacked at the end {unacked}; bench subtasks {}; basestation: {rounds} planning round(s), answered {answered}, {warnings} warning line(s)",
        lags.len(),
        fed_total.load(Ordering::Relaxed),
    );
    println!(
        "CPU over the {wall:.1} s of sim: basestation {bs_cpu:.1} s ({:.0}% of one core, peak RSS {bs_rss:.0} MiB), agents' process {cpu:.1} s ({:.0}%, peak RSS {:.0} MiB)",
        100.0 * bs_cpu / wall,
        100.0 * cpu / wall,
        proc_hwm_mib("/proc/self")
    );
    println!("| sim minute | batches | lag p50 (ms) | lag p99 (ms) | max (ms) |");
    println!("|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (minute, l) in &mut per_minute {
        l.sort_by(f64::total_cmp);
        let (p50, p99, max) = (percentile(l, 0.5), percentile(l, 0.99), *l.last().unwrap());
        println!(
            "| {}–{} | {} | {p50:.2} | {p99:.2} | {max:.1} |",
            minute,
            minute + 1,
            l.len()
        );
        rows.push(serde_json::json!({
            "minute": minute, "batches": l.len(), "p50_ms": p50, "p99_ms": p99, "max_ms": max
        }));
    }
    if let Some(path) = json_out {
        let v = serde_json::json!({
            "agents": agents, "sim_seconds": sim_seconds, "wall_seconds": wall,
            "ratio": sim_seconds / wall, "target_ratio": ratio, "secure": secure,
            "created": expected, "applied": lags.len(), "applied_twice": twice,
            "unacked": unacked, "resent": resent, "map_every_s": map_every,
            "basestation_cpu_seconds": bs_cpu, "basestation_peak_rss_mib": bs_rss,
            "agents_cpu_seconds": cpu, "per_minute": rows, "robots": robots,
        });
        let _ = std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap());
    }
    if !full {
        // The smoke: the harness works end to end.
        assert!(!lags.is_empty(), "no batch applied:\n{bs_text}");
        assert_eq!(twice, 0, "a batch applied twice");
    }
}
