//! Load (issue I Must-show): N simulated agents (default 50) stream map deltas over zenoh on
//! loopback to one receiver that applies them with `mapping::MapReplica` into the
//! `SemanticMap`, for S seconds of sim time (default 600). Records the lag from delta
//! creation (`DeltaEnvelope::created_unix_ns`, stamped by the agent before its outbox fsync)
//! to application in the receiver's replica, per minute of sim time (p50 / p99 / max).
//!
//! Each agent is the real `agent::Agent` (outbox with fsync, LiDAR free-space mapper
//! `mapping::ugv`) on its own `agent::SimRobot` in its own copy of the triage park world, with
//! its own zenoh session. The receiver stands in for the basestation: it acks every delta
//! batch and outcome, and gives each idle robot its next subtask (`ugv_navigate` to a
//! region of the prior map, a different walk per robot), so the robots keep driving and mapping.
//!
//! Sim time is paced at `LOAD_RATIO` sim seconds per wall second (default 2) by the driver
//! threads; when the machine cannot keep up, sim time runs slower (the achieved ratio is
//! printed). Set `LOAD_SECURE=1` to run over the secure deployment (TLS, mTLS, usrpwd, access
//! control: `security::Deployment`).
//!
//! Run: `bench/load.sh` (env: LOAD_AGENTS, LOAD_SIM_SECONDS, LOAD_RATIO, LOAD_THREADS,
//! LOAD_SECURE, LOAD_JSON=path for the figures as JSON).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agent::link::{ZenohLink, default_config};
use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use mapping::replica::{MapReplica, Receipt};
use protocol::to_agent::{self, Ack, Mode, Subtask};
use protocol::to_basestation::{self, AgentState};
use protocol::{Stream, Topic};
use zenoh::Wait;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn proc_cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

fn proc_hwm_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0.0)
        / 1024.0
}

/// What the receiver measured.
#[derive(Default)]
struct Measured {
    /// Per sim minute: lags, ms.
    lags: BTreeMap<u64, Vec<f64>>,
    applied: u64,
    duplicates: u64,
    gaps: u64,
    deferred: u64,
    rejected: u64,
    outcomes: u64,
    succeeded: u64,
    /// Failed outcomes by reason.
    failures: BTreeMap<String, u64>,
    subtasks: u64,
    heartbeats: u64,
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

enum Event {
    Sample(String, Vec<u8>),
}

#[allow(clippy::too_many_arguments)]
fn receiver(
    session: zenoh::Session,
    replica: &mut MapReplica,
    rx: mpsc::Receiver<Event>,
    names: &[String],
    plan: &Plan,
    stop: &AtomicBool,
    measured: &Mutex<Measured>,
) {
    let index: HashMap<&str, usize> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    let mut created: HashMap<(String, u64), (u64, f64)> = HashMap::new();
    let mut next_outcome: HashMap<String, u64> = HashMap::new();
    // robot → (subtask id, stamp it was sent at, finished)
    let mut tasks: HashMap<String, (u64, f64, bool)> = HashMap::new();
    let put = |key: String, msg: &to_agent::Message| {
        let _ = session.put(key, to_agent::encode(msg)).wait();
    };
    let give = |robot: &str, stamp: f64, tasks: &mut HashMap<String, (u64, f64, bool)>| {
        let Some(&i) = index.get(robot) else { return };
        let id = tasks.get(robot).map_or(1, |t| t.0 + 1);
        tasks.insert(robot.to_string(), (id, stamp, false));
        let call = plan.call(i, id);
        if let Ok(key) = Topic::Subtasks.key(robot) {
            put(
                key,
                &to_agent::Message::Subtask(Subtask {
                    id,
                    call,
                    deadline_s: None,
                    mode: Mode::Queue,
                }),
            );
        }
        measured.lock().unwrap().subtasks += 1;
    };
    loop {
        let event = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(e) => e,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                continue;
            }
            Err(_) => return,
        };
        let Event::Sample(_key, bytes) = event;
        let Ok(message) = to_basestation::decode(&bytes) else {
            continue;
        };
        match message {
            to_basestation::Message::Deltas(d) => {
                let robot = d.batch.robot.clone();
                let seq = d.batch.seq;
                let stamp = d.batch.stamp;
                created.insert((robot.clone(), seq), (d.created_unix_ns, stamp));
                let receipt = replica.receive(d.batch);
                let now = unix_ns();
                let mut m = measured.lock().unwrap();
                let mut record = |r: &str, s: u64, m: &mut Measured| {
                    if let Some((c, st)) = created.remove(&(r.to_string(), s)) {
                        let minute = (st / 60.0).max(0.0) as u64;
                        m.lags
                            .entry(minute)
                            .or_default()
                            .push(now.saturating_sub(c) as f64 / 1e6);
                        m.applied += 1;
                    }
                };
                match receipt {
                    Ok(Receipt::Applied { unblocked, .. }) => {
                        record(&robot, seq, &mut m);
                        for (r, s) in unblocked {
                            record(&r, s, &mut m);
                        }
                    }
                    Ok(Receipt::Duplicate) => {
                        m.duplicates += 1;
                        created.remove(&(robot.clone(), seq));
                    }
                    Ok(Receipt::Gap { .. }) => m.gaps += 1,
                    Ok(Receipt::Deferred(_)) => m.deferred += 1,
                    Err(_) => {
                        m.rejected += 1;
                        created.remove(&(robot.clone(), seq));
                    }
                }
                drop(m);
                let up_to = replica.applied_seqs().get(&robot).copied().unwrap_or(0);
                if up_to > 0
                    && let Ok(key) = Topic::Acks.key(&robot)
                {
                    put(
                        key,
                        &to_agent::Message::Ack(Ack {
                            stream: Stream::Deltas,
                            up_to,
                        }),
                    );
                }
            }
            to_basestation::Message::Outcome(o) => {
                let next = next_outcome.entry(o.robot.clone()).or_insert(1);
                let fresh = o.seq == *next;
                if fresh {
                    *next += 1;
                    let mut m = measured.lock().unwrap();
                    m.outcomes += 1;
                    if o.success {
                        m.succeeded += 1;
                    } else {
                        let why = format!("{:?}", o.reason);
                        let kind = why
                            .split(|c: char| !c.is_alphanumeric())
                            .nth(1)
                            .unwrap_or("none")
                            .to_string();
                        *m.failures.entry(kind).or_default() += 1;
                        if m.outcomes - m.succeeded <= 3 {
                            eprintln!("  outcome {} {}: failed: {why}", o.robot, o.call);
                        }
                    }
                }
                let up_to = *next - 1;
                if up_to > 0
                    && let Ok(key) = Topic::Acks.key(&o.robot)
                {
                    put(
                        key,
                        &to_agent::Message::Ack(Ack {
                            stream: Stream::Outcomes,
                            up_to,
                        }),
                    );
                }
                if fresh && let Some(t) = tasks.get_mut(&o.robot) {
                    if t.0 == o.subtask && o.success {
                        give(&o.robot, o.stamp, &mut tasks);
                    } else if t.0 == o.subtask {
                        // A failure: the next subtask comes with a heartbeat ≥ 5 s after
                        // this one was sent (no tight retry loop for a cut-off robot).
                        t.2 = true;
                    }
                }
            }
            to_basestation::Message::Heartbeat(h) => {
                measured.lock().unwrap().heartbeats += 1;
                let idle = h.state == AgentState::Idle && h.queued == 0;
                match tasks.get(&h.robot) {
                    None => give(&h.robot, h.stamp, &mut tasks),
                    // An idle robot whose subtask was sent a while ago: the next one.
                    Some(t) if idle && h.stamp - t.1 > 5.0 => give(&h.robot, h.stamp, &mut tasks),
                    _ => {}
                }
            }
            _ => {}
        }
    }
}

struct Rig {
    agent: Agent,
    robot: SimRobot,
    link: ZenohLink,
    name: String,
}

fn profile(root: &Path, i: usize) -> AgentProfile {
    let base = ["jackal_1", "husky_1", "spot_1"][i % 3];
    let mut p =
        AgentProfile::load(&root.join(format!("profiles/agents/{base}.json"))).expect("profile");
    p.name = format!("{}_{i:02}", base.trim_end_matches("_1"));
    p.sim_start = None;
    p
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[(((sorted.len() - 1) as f64) * p).round() as usize]
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    // `cargo test --all-targets` runs bench targets without `--bench`: then a smoke run (2
    // agents, 10 sim s) checks the harness instead of the 10-minute, 50-agent load.
    let full = std::env::args().any(|a| a == "--bench");
    let agents: usize = env("LOAD_AGENTS", if full { 50 } else { 2 });
    let sim_seconds: f64 = env("LOAD_SIM_SECONDS", if full { 600.0 } else { 10.0 });
    let ratio: f64 = env("LOAD_RATIO", 2.0);
    let threads: usize = env("LOAD_THREADS", 2).max(1);
    let secure: bool = env("LOAD_SECURE", 0u8) == 1;
    let json_out: Option<PathBuf> = std::env::var("LOAD_JSON").ok().map(PathBuf::from);
    let dt = 0.05;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let world_name = root.join("sim/worlds/triage_park.json");
    let spec = sim::WorldSpec::load(world_name.to_str().unwrap()).expect("world");
    let prior = sim::truth_map(&spec).expect("truth map");
    let plan = Plan {
        regions: prior
            .nodes()
            .filter(|n| n.kind == mapping::NodeKind::Region)
            .map(|n| n.name.clone())
            .collect(),
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let dir = tempfile::tempdir().unwrap();
    let names: Vec<String> = (0..agents).map(|i| profile(&root, i).name).collect();

    // Zenoh configs: open loopback peers, or the secure deployment.
    let (bs_config, agent_configs): (zenoh::Config, Vec<zenoh::Config>) = if secure {
        let d = security::Deployment::generate(&security::DeploymentSpec {
            robots: names.clone(),
            listen: vec![format!("tls/127.0.0.1:{port}")],
            connect: vec![format!("tls/127.0.0.1:{port}")],
            hosts: vec![],
            days: 2,
        })
        .unwrap();
        let w = d.write(&dir.path().join("deployment"), None).unwrap();
        let bs = zenoh::Config::from_file(&w.basestation_config).unwrap();
        let ag = w
            .agent_configs
            .iter()
            .map(|(_, p)| zenoh::Config::from_file(p).unwrap())
            .collect();
        (bs, ag)
    } else {
        let ep = format!("tcp/127.0.0.1:{port}");
        let bs = default_config(&[], std::slice::from_ref(&ep)).unwrap();
        let ag = (0..agents)
            .map(|_| default_config(std::slice::from_ref(&ep), &[]).unwrap())
            .collect();
        (bs, ag)
    };

    // The receiver (basestation stand-in).
    let session = zenoh::open(bs_config).wait().expect("receiver session");
    let (tx, rx) = mpsc::channel::<Event>();
    let mut subs = Vec::new();
    for t in [Topic::Deltas, Topic::Outcomes, Topic::Heartbeat] {
        let tx = tx.clone();
        subs.push(
            session
                .declare_subscriber(t.all_robots())
                .callback(move |s| {
                    let _ = tx.send(Event::Sample(
                        s.key_expr().as_str().to_string(),
                        s.payload().to_bytes().into_owned(),
                    ));
                })
                .wait()
                .unwrap(),
        );
    }
    drop(tx);
    let stop = Arc::new(AtomicBool::new(false));
    let measured = Arc::new(Mutex::new(Measured::default()));
    let receiver_thread = {
        let (stop, measured, names) = (stop.clone(), measured.clone(), names.clone());
        let session = session.clone();
        let prior = prior.clone();
        std::thread::spawn(move || {
            let mut replica = MapReplica::new(prior);
            receiver(session, &mut replica, rx, &names, &plan, &stop, &measured);
            replica
        })
    };

    // The agents.
    eprintln!(
        "load: {agents} agents ({}), {sim_seconds} s of sim time at {ratio}× target, {threads} driver threads",
        if secure {
            "secure: TLS + mTLS + usrpwd + ACL"
        } else {
            "open loopback"
        }
    );
    let t_setup = Instant::now();
    let mut rigs: Vec<Vec<Rig>> = (0..threads).map(|_| Vec::new()).collect();
    for (i, config) in agent_configs.into_iter().enumerate() {
        let p = profile(&root, i);
        let name = p.name.clone();
        let world = sim::World::new(spec.clone(), 7 + i as u64);
        let robot = SimRobot::new(world, &p, spec.start).expect("sim robot");
        let timing = Timing::default();
        let mut agent =
            Agent::new(p, prior.clone(), &dir.path().join(&name), timing).expect("agent");
        agent
            .enable_free_space_mapper(robot.lidar_height())
            .expect("mapper");
        let link = ZenohLink::for_agent(config, &name).expect("agent link");
        rigs[i % threads].push(Rig {
            agent,
            robot,
            link,
            name,
        });
    }
    eprintln!("setup: {:.1} s", t_setup.elapsed().as_secs_f64());
    let cpu0 = proc_cpu_seconds();
    let t0 = Instant::now();
    let created_total = Arc::new(AtomicU64::new(0));
    let mut drivers = Vec::new();
    for (thread, mut group) in rigs.into_iter().enumerate() {
        let created_total = created_total.clone();
        drivers.push(std::thread::spawn(move || {
            let mut sim_t = 0.0;
            let mut last_report = 0.0;
            while sim_t < sim_seconds {
                for r in &mut group {
                    for (key, bytes) in r.link.receive(Duration::ZERO) {
                        let _ = r.agent.handle_bytes(&key, &bytes, &mut r.robot);
                    }
                    let scans = r.robot.advance(dt);
                    let now = r.robot.time();
                    let _ = r.agent.map_scans(&scans, now);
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
    let groups: Vec<Vec<Rig>> = drivers.into_iter().map(|d| d.join().unwrap()).collect();
    let wall = t0.elapsed().as_secs_f64();
    let cpu = proc_cpu_seconds() - cpu0;
    // Drain: let the last batches arrive (bounded).
    let t_drain = Instant::now();
    let expected: u64 = created_total.load(Ordering::Relaxed);
    while measured.lock().unwrap().applied < expected && t_drain.elapsed() < Duration::from_secs(10)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    stop.store(true, Ordering::Relaxed);
    let replica = receiver_thread.join().unwrap();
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
    let rigs_named: Vec<&str> = groups.iter().flatten().map(|r| r.name.as_str()).collect();
    let m = measured.lock().unwrap();
    let nodes = replica.map().nodes().count();

    println!(
        "load: {agents} agents → 1 receiver ({}), {sim_seconds:.0} s sim in {wall:.1} s wall = {:.2}× real time (target {ratio}×), {threads} driver threads",
        if secure {
            "zenoh TLS + mTLS + usrpwd + ACL"
        } else {
            "zenoh TCP loopback"
        },
        sim_seconds / wall
    );
    println!(
        "batches created {expected}, applied {}, duplicates (resends) {}, gap receipts {}, deferred {}, rejected {}; agents' resends {resent}, unacked at the end {unacked}; outcomes {} ({} succeeded), subtasks sent {}, heartbeats {}; replica nodes {nodes}",
        m.applied,
        m.duplicates,
        m.gaps,
        m.deferred,
        m.rejected,
        m.outcomes,
        m.succeeded,
        m.subtasks,
        m.heartbeats
    );
    println!("failed outcomes by reason: {:?}", m.failures);
    println!(
        "process CPU {cpu:.1} s over {wall:.1} s wall ({:.0}% of one core), peak RSS {:.0} MiB",
        100.0 * cpu / wall,
        proc_hwm_mib()
    );
    println!("| sim minute | batches | lag p50 (ms) | lag p99 (ms) | max (ms) |");
    println!("|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (minute, lags) in &m.lags {
        let mut l = lags.clone();
        l.sort_by(f64::total_cmp);
        let (p50, p99, max) = (
            percentile(&l, 0.5),
            percentile(&l, 0.99),
            *l.last().unwrap(),
        );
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
            "created": expected, "applied": m.applied, "duplicates": m.duplicates,
            "unacked": unacked, "resent": resent, "outcomes": m.outcomes,
            "cpu_seconds": cpu, "peak_rss_mib": proc_hwm_mib(), "per_minute": rows,
            "robots": rigs_named,
        });
        let _ = std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap());
    }
    drop(subs);
}
