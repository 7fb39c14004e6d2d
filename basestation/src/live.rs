//! `basestation run`: a mission with live agents over zenoh. The session (default: a
//! loopback peer listening on `tcp/127.0.0.1:7447`, scouting off) subscribes to every
//! robot's deltas, outcomes, heartbeats and snapshots and feeds them to the
//! [`Mission`](crate::mission::Mission) state machine; what the mission says goes out as
//! subtasks, acks and requests. On top of the state machine this layer
//!
//! - waits for the team to report in before the first round (or a timeout);
//! - sends each robot the common map before its subtask, and when the map changed, so it
//!   plans on what the others found;
//! - re-sends a dispatched subtask the robot's heartbeats do not show (messages to agents
//!   are not reliable; a repeated id is ignored by the agent);
//! - asks a robot for a snapshot when a gap in its delta stream does not heal;
//! - prints status lines, and at the end writes the report, a map PNG and an MCAP.
//!
//! The mission clock is wall time × `time_scale` (the simulators' speed-up) from an origin
//! kept in the state folder, so a restarted basestation continues the same clock and the
//! event log (`STATE/mission.jsonl`) replays into the same mission.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use protocol::to_basestation::{self, AgentState};
use protocol::{Topic, to_agent};
use semantic_map::SemanticMap;
use zenoh::Wait;

use crate::mission::{Mission, MissionConfig, SubtaskState};
use crate::offline::OfflinePlanner;
use crate::planner::MissionPlanner;
use crate::report::{
    AssignmentReport, MissionReport, RobotReport, RunRecorder, SubtaskReport,
    map_counts, render_png,
};
use crate::team::{TeamMember, parse_team};

/// The endpoint the basestation listens on by default (agents connect there by default).
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

pub use crate::planner::PlannerChoice;

/// Everything a live mission needs.
pub struct LiveOptions {
    /// Mission text.
    pub mission: String,
    /// Team text.
    pub team: String,
    /// Prior map.
    pub prior: SemanticMap,
    /// The zenoh config.
    pub zenoh: zenoh::Config,
    /// The planner.
    pub planner: PlannerChoice,
    /// Output folder (report, PNG, MCAP, final map).
    pub out: PathBuf,
    /// State folder (event log, clock); a restart with the same folder resumes.
    pub state: PathBuf,
    /// Mission seconds per wall second (the agents' simulation speed-up).
    pub time_scale: f64,
    /// Mission settings (deadline, silence, rounds) in mission seconds.
    pub config: MissionConfig,
    /// Wall seconds to wait for every robot of the team to report in before planning.
    pub wait_for_team_s: f64,
    /// Give up (report the mission unfinished) after this many wall seconds.
    pub max_wall_s: Option<f64>,
    /// Wall seconds between robot status lines.
    pub status_every_s: f64,
    /// Record an MCAP of the run.
    pub record_mcap: bool,
    /// Append one JSON line per applied delta batch here: robot, seq, the batch's robot-time
    /// stamp, its creation and application wall clocks (Unix ns) and the lag, ms.
    pub lag_log: Option<PathBuf>,
    /// After the answer, keep receiving, applying and acknowledging until this mission
    /// time (seconds) before writing the report (the map keeps being collected).
    pub linger_s: Option<f64>,
    /// Wall seconds between pushes of the changed common map to a robot (besides the push
    /// that goes with each new subtask).
    pub map_every_s: f64,
}

impl LiveOptions {
    /// Options with the defaults: offline planner, loopback listening on
    /// [`DEFAULT_LISTEN`], real time, wait 30 s for the team, status every 5 s.
    pub fn new(
        mission: String,
        team: String,
        prior: SemanticMap,
        out: PathBuf,
        state: PathBuf,
    ) -> Result<LiveOptions> {
        let config = MissionConfig::new(mission.clone());
        Ok(LiveOptions {
            mission,
            team,
            prior,
            zenoh: default_listen_config(&[DEFAULT_LISTEN.to_string()])?,
            planner: PlannerChoice::Offline,
            out,
            state,
            time_scale: 1.0,
            config,
            wait_for_team_s: 30.0,
            max_wall_s: None,
            status_every_s: 5.0,
            record_mcap: true,
            lag_log: None,
            linger_s: None,
            map_every_s: 2.0,
        })
    }
}

/// The loopback-only default for the basestation: a peer listening on `listen` (loopback
/// endpoints only), connecting nowhere, multicast scouting and gossip off.
pub fn default_listen_config(listen: &[String]) -> Result<zenoh::Config> {
    agent::link::default_config(&[], listen).map_err(anyhow::Error::from)
}

#[derive(Default)]
struct RobotView {
    platform: String,
    boot: u64,
    pose: Option<[f64; 3]>,
    region: Option<String>,
    state: Option<AgentState>,
    subtask: Option<u64>,
    progress: f64,
    queued: u32,
    heard_wall: Option<Instant>,
    heartbeats: u64,
    track: Vec<[f64; 2]>,
    travelled: f64,
    /// Map version last sent to this robot.
    map_sent: Option<u64>,
    map_sent_wall: Option<Instant>,
}

/// A basestation session, open and listening, before the mission loop starts.
pub struct Live {
    options: LiveOptions,
    session: zenoh::Session,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    rx: mpsc::Receiver<(String, Vec<u8>)>,
}

fn unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// `--lag-log`: one JSON line per applied delta batch, from creation (the agent's
/// `created_unix_ns`, stamped before its outbox write) to application in the mission's
/// replica (after the event-log append).
struct LagLog {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    /// (robot, seq) → (created Unix ns, batch stamp) of batches received, not yet applied.
    pending: std::collections::HashMap<(String, u64), (u64, f64)>,
    /// Last applied seq already looked at, per robot.
    done: BTreeMap<String, u64>,
}

impl LagLog {
    fn open(path: &Path) -> Result<LagLog> {
        let file = std::fs::File::options()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("--lag-log {}", path.display()))?;
        Ok(LagLog {
            path: path.to_path_buf(),
            file: std::io::BufWriter::new(file),
            pending: Default::default(),
            done: BTreeMap::new(),
        })
    }

    /// Logs the batches of `robot` applied up to `up_to` that were received here.
    fn applied(&mut self, robot: &str, up_to: u64, applied_ns: u64) -> Result<()> {
        let done = self.done.entry(robot.to_string()).or_insert(0);
        if up_to <= *done {
            return Ok(());
        }
        for seq in *done + 1..=up_to {
            if let Some((created, stamp)) = self.pending.remove(&(robot.to_string(), seq)) {
                let line = serde_json::json!({
                    "robot": robot,
                    "seq": seq,
                    "stamp": stamp,
                    "created_unix_ns": created,
                    "applied_unix_ns": applied_ns,
                    "lag_ms": applied_ns.saturating_sub(created) as f64 / 1e6,
                });
                writeln!(self.file, "{line}")
                    .with_context(|| format!("writing {}", self.path.display()))?;
            }
        }
        *done = up_to;
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        self.file
            .flush()
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// The mission clock's origin (unix seconds), kept in `STATE/clock.json`.
fn clock_origin(state: &Path) -> Result<f64> {
    let path = state.join("clock.json");
    if path.exists() {
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        return v["origin_unix_s"]
            .as_f64()
            .with_context(|| format!("{}: no number origin_unix_s", path.display()));
    }
    let origin = unix_s();
    std::fs::write(
        &path,
        format!("{}\n", serde_json::json!({ "origin_unix_s": origin })),
    )
    .with_context(|| format!("writing {}", path.display()))?;
    Ok(origin)
}

impl Live {
    /// Opens the zenoh session and subscribes; agents may connect from now on.
    pub fn open(options: LiveOptions) -> Result<Live> {
        if !(options.time_scale.is_finite() && options.time_scale > 0.0) {
            bail!("time scale {} must be > 0", options.time_scale);
        }
        let session = zenoh::open(options.zenoh.clone())
            .wait()
            .map_err(|e| {
                anyhow::anyhow!(
                    "zenoh: open session: {e} (an endpoint in use? another basestation may be listening there: pick another with --listen, or --port for the demo)"
                )
            })?;
        let (tx, rx) = mpsc::channel();
        let mut subscribers = Vec::new();
        for topic in [
            Topic::Deltas,
            Topic::Outcomes,
            Topic::Heartbeat,
            Topic::Snapshot,
        ] {
            let tx = tx.clone();
            let key = topic.all_robots();
            let s = session
                .declare_subscriber(key.as_str())
                .callback(move |sample| {
                    let _ = tx.send((
                        sample.key_expr().as_str().to_string(),
                        sample.payload().to_bytes().into_owned(),
                    ));
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh: subscribe {key}: {e}"))?;
            subscribers.push(s);
        }
        Ok(Live {
            options,
            session,
            _subscribers: subscribers,
            rx,
        })
    }

    /// Runs the mission to its answer (or `max_wall_s`), printing status, and writes the
    /// report files. Returns the report.
    pub fn run(self) -> Result<MissionReport> {
        let Live {
            options,
            session,
            _subscribers,
            rx,
        } = self;
        let o = &options;
        std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
        std::fs::create_dir_all(&o.state)
            .with_context(|| format!("creating {}", o.state.display()))?;
        let team = parse_team(&o.team)?;
        let names: BTreeSet<String> = team.iter().map(|m| m.robot.name.clone()).collect();
        let log_path = o.state.join("mission.jsonl");
        let resuming = log_path.exists() && std::fs::metadata(&log_path)?.len() > 0;
        let (mut mission, resend) =
            Mission::resume(o.config.clone(), team.clone(), o.prior.clone(), &log_path)?;
        let origin = clock_origin(&o.state)?;
        let now = || (unix_s() - origin) * o.time_scale;
        let started = Instant::now();
        let say = |line: String| println!("[t={:>6.1}s] {line}", now());
        say(format!(
            "basestation: team {} · planner {} · state {}{}",
            names.iter().cloned().collect::<Vec<_>>().join(", "),
            o.planner.name(),
            o.state.display(),
            if resuming {
                format!(
                    " · resumed from the event log: round {}, {} subtasks, {} out on robots \
                     (sent again only to a robot whose next heartbeat lacks one: same id to \
                     the same boot, a new subtask after a restart)",
                    mission.round(),
                    mission.subtasks().len(),
                    mission
                        .subtasks()
                        .iter()
                        .filter(|s| matches!(s.state, SubtaskState::Dispatched { .. }))
                        .count()
                )
            } else {
                String::new()
            }
        ));
        let publish = |robot: &str, message: &to_agent::Message| -> Result<()> {
            let key = message.topic().key(robot)?;
            session
                .put(key.as_str(), to_agent::encode(message))
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh: put {key}: {e}"))
        };
        // The live layer plans with names and descriptions (no text embedder).
        let mut planner = MissionPlanner::from_choice(&o.planner, OfflinePlanner::default());
        planner.begin(&o.team);
        let mut recorder = if o.record_mcap {
            Some(RunRecorder::create(&o.out.join("run.mcap"))?)
        } else {
            None
        };
        let mut robots: BTreeMap<String, RobotView> = names
            .iter()
            .map(|n| (n.clone(), RobotView::default()))
            .collect();
        let mut warnings: BTreeMap<String, u64> = BTreeMap::new();
        let mut warned_strangers = BTreeSet::new();
        let mut assignments: Vec<AssignmentReport> = Vec::new();
        let mut map_version: u64;
        let mut last_recorded_map: Option<u64> = None;
        let mut last_map_record = Instant::now() - Duration::from_secs(10);
        let mut last_robot_record = Instant::now() - Duration::from_secs(10);
        let mut last_status = Instant::now();
        let mut gap_since: BTreeMap<String, Instant> = BTreeMap::new();
        let mut snapshot_asked: BTreeMap<String, Instant> = BTreeMap::new();
        let mut request_id: u64 = 0;
        let mut states: BTreeMap<u64, String> = BTreeMap::new();
        let mut planning = false;
        let mut warned_waiting: BTreeSet<u64> = BTreeSet::new();
        let mut lag_log = match &o.lag_log {
            Some(path) => Some(LagLog::open(path)?),
            None => None,
        };
        let mut answered = false;
        let wait_until = started + Duration::from_secs_f64(o.wait_for_team_s.max(0.0));
        let ns = |t: Instant| -> u64 {
            let wall = SystemTime::now()
                .checked_sub(t.elapsed())
                .unwrap_or(SystemTime::now());
            wall.duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64)
        };
        // Subtasks the log says are out are not sent at once: `Mission::step` sends them
        // again once a fresh heartbeat shows the robot lacks them (none here by design).
        for (robot, message) in &resend {
            publish(robot, message)?;
        }
        if !resuming {
            say(format!(
                "waiting for the team to report in (up to {:.0} s)",
                o.wait_for_team_s
            ));
        }
        loop {
            // 1. Everything that arrived.
            let mut inbox = Vec::new();
            if let Ok(first) = rx.recv_timeout(Duration::from_millis(50)) {
                inbox.push(first);
                while let Ok(more) = rx.try_recv() {
                    inbox.push(more);
                    if inbox.len() >= 4096 {
                        break;
                    }
                }
            }
            for (key, bytes) in inbox {
                let message = match to_basestation::decode(&bytes) {
                    Ok(m) => m,
                    Err(e) => {
                        *warnings.entry("bad_message".into()).or_default() += 1;
                        eprintln!("warning: message on {key}: {e}");
                        continue;
                    }
                };
                let robot = message.robot().to_string();
                let key_robot = Topic::parse(&key).map(|(r, _)| r).unwrap_or_default();
                if key_robot != robot {
                    *warnings.entry("wrong_robot_key".into()).or_default() += 1;
                    eprintln!("warning: {key} carries a message of robot {robot}; dropped");
                    continue;
                }
                if !names.contains(&robot) {
                    *warnings.entry("not_in_team".into()).or_default() += 1;
                    if warned_strangers.insert(robot.clone()) {
                        eprintln!(
                            "warning: robot {robot} is not in the team specification; its messages are ignored"
                        );
                    }
                    continue;
                }
                let view = robots.entry(robot.clone()).or_default();
                let first_contact = view.heard_wall.is_none();
                view.heard_wall = Some(Instant::now());
                match &message {
                    to_basestation::Message::Announce(a) => {
                        if view.boot != 0 && a.boot != view.boot {
                            say(format!("{robot}: restarted (boot {})", a.boot));
                        }
                        view.platform = a.platform.to_string();
                        view.boot = a.boot;
                    }
                    to_basestation::Message::Heartbeat(h) => {
                        let p = [h.pose.x, h.pose.y, h.pose.yaw];
                        if let Some(last) = view.track.last() {
                            let d = (last[0] - p[0]).hypot(last[1] - p[1]);
                            view.travelled += d;
                            if d >= 0.5 {
                                view.track.push([p[0], p[1]]);
                            }
                        } else {
                            view.track.push([p[0], p[1]]);
                        }
                        view.pose = Some(p);
                        view.region = h.region.clone();
                        view.state = Some(h.state);
                        view.subtask = h.subtask;
                        view.progress = h.progress;
                        view.queued = h.queued;
                        view.heartbeats += 1;
                        if view.boot == 0 {
                            view.boot = h.boot;
                        }
                        if let Some(rec) = &mut recorder
                            && let Err(e) = rec.pose(&robot, p, ns(Instant::now()))
                        {
                            eprintln!("warning: recording: {e}");
                        }
                    }
                    _ => {}
                }
                if first_contact {
                    say(format!("{robot}: reported in"));
                }
                let before = mission.applied_seq(&robot);
                if let (Some(lags), to_basestation::Message::Deltas(d)) = (&mut lag_log, &message)
                    && d.batch.seq > before
                {
                    lags.pending.insert(
                        (robot.clone(), d.batch.seq),
                        (d.created_unix_ns, d.batch.stamp),
                    );
                }
                let replies = mission.receive(now(), message)?;
                if let Some(lags) = &mut lag_log {
                    // Everything newly applied (a batch and any it unblocked).
                    let applied_ns = unix_ns();
                    for (r, &up_to) in mission.applied_seqs() {
                        lags.applied(r, up_to, applied_ns)?;
                    }
                }
                for (to, reply) in replies {
                    publish(&to, &reply)?;
                }
            }
            if let Some(lags) = &mut lag_log {
                lags.flush()?;
            }
            // 2. Map version (changes of the common map).
            // Every applied batch (or adopted snapshot) raises a robot's applied seq.
            map_version = mission.applied_seqs().values().sum();
            // 3. Start once the team reported in (or the wait is over).
            if !planning {
                let all_in = robots.values().all(|v| v.heard_wall.is_some());
                if all_in || resuming || Instant::now() >= wait_until {
                    if !all_in && !resuming {
                        let missing: Vec<&String> = robots
                            .iter()
                            .filter(|(_, v)| v.heard_wall.is_none())
                            .map(|(n, _)| n)
                            .collect();
                        say(format!(
                            "not heard from {missing:?}; planning with the team anyway"
                        ));
                    }
                    planning = true;
                }
            }
            if planning {
                let round_before = mission.round();
                let sent = mission.step(now(), &mut planner)?;
                for w in planner.take_warnings() {
                    *warnings.entry("planner".into()).or_default() += 1;
                    say(format!("warning: {w}"));
                }
                if mission.round() != round_before {
                    let fresh: Vec<String> = mission
                        .subtasks()
                        .iter()
                        .filter(|s| !states.contains_key(&s.id))
                        .map(|s| format!("#{} {}", s.id, s.call))
                        .collect();
                    say(format!(
                        "round {}: {} new subtask(s){}",
                        mission.round(),
                        fresh.len(),
                        if fresh.is_empty() {
                            String::new()
                        } else {
                            format!(": {}", fresh.join(", "))
                        }
                    ));
                }
                // The robot plans on the common map: it goes first to each robot that gets a
                // subtask and lacks this version (one snapshot for all), then, after one pause
                // for the maps to land (an agent drains subtasks before requests), the
                // subtasks. (One pause per robot stalled this loop 5 s for 50 robots.)
                let mut snapshot: Option<to_agent::Message> = None;
                for (robot, message) in &sent {
                    if !matches!(message, to_agent::Message::Subtask(_)) {
                        continue;
                    }
                    let view = robots.entry(robot.clone()).or_default();
                    if view.map_sent != Some(map_version) {
                        let map = snapshot.get_or_insert_with(|| {
                            to_agent::Message::Map(Box::new(mission.map_snapshot()))
                        });
                        publish(robot, map)?;
                        view.map_sent = Some(map_version);
                        view.map_sent_wall = Some(Instant::now());
                    }
                }
                if snapshot.is_some() {
                    std::thread::sleep(Duration::from_millis(100));
                }
                for (robot, message) in sent {
                    if let to_agent::Message::Subtask(s) = &message {
                        if assignments.iter().any(|a| a.subtask == s.id) {
                            // Sent again, same id, to the boot that never got it.
                            *warnings.entry("subtask_resent".into()).or_default() += 1;
                        } else {
                            assignments.push(AssignmentReport {
                                round: mission.round(),
                                at_s: now(),
                                subtask: s.id,
                                robot: robot.clone(),
                                call: s.call.clone(),
                            });
                        }
                    }
                    publish(&robot, &message)?;
                }
            }
            // 4. Subtask state changes, for the terminal.
            for s in mission.subtasks() {
                let state = match &s.state {
                    SubtaskState::Pending => "pending".to_string(),
                    SubtaskState::Dispatched { robot, .. } => format!("running on {robot}"),
                    SubtaskState::Done(o) if o.success => match &o.answer {
                        Some(a) => format!("succeeded: {a}"),
                        None => "succeeded".into(),
                    },
                    SubtaskState::Done(o) => format!(
                        "failed: {}",
                        o.reason
                            .as_ref()
                            .map(ToString::to_string)
                            .unwrap_or_default()
                    ),
                };
                if states.get(&s.id) != Some(&state) {
                    if states.contains_key(&s.id) || state != "pending" {
                        say(format!("#{} {} — {state}", s.id, s.call));
                    }
                    states.insert(s.id, state);
                }
            }
            // A ready subtask no robot can take waits for the map to change: say why, once.
            let busy: BTreeSet<&str> = mission
                .subtasks()
                .iter()
                .filter_map(|s| match &s.state {
                    SubtaskState::Dispatched { robot, .. } => Some(robot.as_str()),
                    _ => None,
                })
                .collect();
            let done_ok = |id: &u64| {
                mission
                    .subtasks()
                    .iter()
                    .any(|s| s.id == *id && matches!(&s.state, SubtaskState::Done(o) if o.success))
            };
            for s in mission.subtasks() {
                if s.state != SubtaskState::Pending
                    || !s.after.iter().all(done_ok)
                    || warned_waiting.contains(&s.id)
                {
                    continue;
                }
                let free: Vec<&TeamMember> = mission
                    .team()
                    .iter()
                    .filter(|m| !busy.contains(m.robot.name.as_str()))
                    .collect();
                if free.is_empty() {
                    continue;
                }
                let why: Vec<String> = free
                    .iter()
                    .filter_map(|m| {
                        let at = mission
                            .locations()
                            .get(&m.robot.name)
                            .map(String::as_str)
                            .or_else(|| mission.map().init_location());
                        behaviors::check(&s.call, &m.robot, at, mission.map())
                            .err()
                            .map(|e| e.feedback)
                    })
                    .collect();
                if why.len() == free.len() {
                    warned_waiting.insert(s.id);
                    say(format!(
                        "#{} {} waits: no free robot can run it now ({})",
                        s.id,
                        s.call,
                        why.join("; ")
                    ));
                }
            }
            if let Some(answer) = mission.answer() {
                if !answered {
                    say(format!("mission answer: {answer}"));
                    answered = true;
                }
                match o.linger_s {
                    Some(until) if now() < until => {}
                    Some(_) => {
                        say("linger over".into());
                        break;
                    }
                    None => break,
                }
            }
            // 5. Delivery (a dispatched subtask the robot's heartbeats do not show) is
            //    `Mission::step`'s: sent again to the same boot, replaced after a restart.
            // 6. The common map to robots when it changed (at most every `map_every_s` wall
            //    seconds each).
            //    One snapshot for all the robots it goes to in this pass.
            let mut snapshot: Option<to_agent::Message> = None;
            for (name, view) in robots.iter_mut() {
                if view.heard_wall.is_none() || view.map_sent == Some(map_version) {
                    continue;
                }
                if view
                    .map_sent_wall
                    .is_none_or(|t| t.elapsed().as_secs_f64() >= o.map_every_s)
                {
                    let map = snapshot.get_or_insert_with(|| {
                        to_agent::Message::Map(Box::new(mission.map_snapshot()))
                    });
                    publish(name, map)?;
                    view.map_sent = Some(map_version);
                    view.map_sent_wall = Some(Instant::now());
                }
            }
            // 7. Gaps that do not heal: ask for a snapshot.
            let gaps = mission.delta_gaps();
            gap_since.retain(|r, _| gaps.contains_key(r));
            for robot in gaps.keys() {
                let since = *gap_since.entry(robot.clone()).or_insert_with(Instant::now);
                let asked = snapshot_asked.get(robot);
                if since.elapsed() >= Duration::from_secs(5)
                    && asked.is_none_or(|t| t.elapsed() >= Duration::from_secs(5))
                {
                    request_id += 1;
                    say(format!(
                        "{robot}: gap in its delta stream at #{} did not heal; asking for a snapshot",
                        gaps[robot]
                    ));
                    publish(
                        robot,
                        &to_agent::Message::SnapshotRequest {
                            request: request_id,
                        },
                    )?;
                    snapshot_asked.insert(robot.clone(), Instant::now());
                }
            }
            // 8. Recording and status.
            if let Some(rec) = &mut recorder {
                if last_recorded_map != Some(map_version)
                    && last_map_record.elapsed() >= Duration::from_millis(500)
                {
                    if let Err(e) = rec.map(mission.map(), ns(Instant::now())) {
                        eprintln!("warning: recording: {e}");
                    }
                    last_recorded_map = Some(map_version);
                    last_map_record = Instant::now();
                }
                if last_robot_record.elapsed() >= Duration::from_millis(500) {
                    let poses: BTreeMap<String, ([f64; 3], String)> = robots
                        .iter()
                        .filter_map(|(n, v)| {
                            let label = match (v.state, v.subtask) {
                                (Some(AgentState::Busy), Some(id)) => {
                                    format!("#{id} {:.0}%", v.progress * 100.0)
                                }
                                _ => "idle".into(),
                            };
                            v.pose.map(|p| (n.clone(), (p, label)))
                        })
                        .collect();
                    if !poses.is_empty()
                        && let Err(e) = rec.robots(&poses, ns(Instant::now()))
                    {
                        eprintln!("warning: recording: {e}");
                    }
                    last_robot_record = Instant::now();
                }
            }
            if last_status.elapsed() >= Duration::from_secs_f64(o.status_every_s.max(0.5)) {
                last_status = Instant::now();
                let line: Vec<String> = robots
                    .iter()
                    .map(|(n, v)| match (v.heard_wall, v.pose) {
                        (None, _) => format!("{n}: not heard"),
                        (Some(h), p) => {
                            let what = match (v.state, v.subtask) {
                                (Some(AgentState::Busy), Some(id)) => {
                                    format!("#{id} {:.0}%", v.progress * 100.0)
                                }
                                _ => "idle".into(),
                            };
                            let at = v
                                .region
                                .clone()
                                .or_else(|| p.map(|p| format!("({:.0}, {:.0})", p[0], p[1])))
                                .unwrap_or_default();
                            let age = h.elapsed().as_secs_f64();
                            if age > 3.0 {
                                format!("{n}: {what} at {at}, silent {age:.0} s")
                            } else {
                                format!("{n}: {what} at {at}")
                            }
                        }
                    })
                    .collect();
                let counts = map_counts(mission.map());
                say(format!(
                    "robots: {} | map {} regions, {} objects",
                    line.join(" · "),
                    counts["regions"],
                    counts["objects"]
                ));
            }
            if let Some(limit) = o.max_wall_s
                && started.elapsed().as_secs_f64() > limit
            {
                say(format!(
                    "giving up after {limit:.0} s of wall time without an answer"
                ));
                break;
            }
        }
        // The report.
        let mut report = MissionReport {
            mission: o.mission.clone(),
            team: o.team.clone(),
            answer: mission.answer().map(str::to_string),
            completed: mission.answer().is_some(),
            rounds: mission.round(),
            assignments,
            tokens: planner.tokens().clone(),
            map: map_counts(mission.map()),
            mission_s: now(),
            wall_s: started.elapsed().as_secs_f64(),
            warnings,
            ..MissionReport::default()
        };
        for s in mission.subtasks() {
            let (robot, state, reason, answer) = match &s.state {
                SubtaskState::Pending => (String::new(), "pending", None, None),
                SubtaskState::Dispatched { robot, .. } => (robot.clone(), "dispatched", None, None),
                SubtaskState::Done(o) => (
                    o.robot.clone(),
                    if o.success { "succeeded" } else { "failed" },
                    o.reason.as_ref().map(ToString::to_string),
                    o.answer.clone(),
                ),
            };
            report.subtasks.push(SubtaskReport {
                id: s.id,
                call: s.call.to_string(),
                robot,
                state: state.into(),
                reason,
                answer,
                after: s.after.clone(),
            });
        }
        let mut tracks = BTreeMap::new();
        for (name, v) in &robots {
            let pose = v.pose.unwrap_or_default();
            report.robots.insert(
                name.clone(),
                RobotReport {
                    platform: v.platform.clone(),
                    boot: v.boot,
                    pose,
                    region: v.region.clone(),
                    heartbeats: v.heartbeats,
                    travelled_m: v.travelled,
                },
            );
            let mut track = v.track.clone();
            if let Some(p) = v.pose {
                track.push([p[0], p[1]]);
            }
            tracks.insert(name.clone(), track);
        }
        let png = o.out.join("map.png");
        render_png(mission.map(), &o.prior, &tracks, 1000)
            .save(&png)
            .with_context(|| format!("writing {}", png.display()))?;
        report.files.insert("png".into(), png.display().to_string());
        let map_json = o.out.join("map.json");
        std::fs::write(&map_json, semantic_map::write_prior_map(mission.map()))
            .with_context(|| format!("writing {}", map_json.display()))?;
        report
            .files
            .insert("map_json".into(), map_json.display().to_string());
        if let Some(mut rec) = recorder {
            rec.map(mission.map(), ns(Instant::now()))?;
            rec.finish()?;
            report
                .files
                .insert("mcap".into(), o.out.join("run.mcap").display().to_string());
        }
        report
            .files
            .insert("event_log".into(), log_path.display().to_string());
        let report_json = o.out.join("report.json");
        report
            .files
            .insert("report_json".into(), report_json.display().to_string());
        std::fs::write(
            &report_json,
            serde_json::to_string_pretty(&report).context("report JSON")? + "\n",
        )
        .with_context(|| format!("writing {}", report_json.display()))?;
        let _ = session.close().wait();
        Ok(report)
    }
}

/// The team members' names (for callers that spawn agents).
pub fn team_names(team: &[TeamMember]) -> Vec<String> {
    team.iter().map(|m| m.robot.name.clone()).collect()
}

/// A text argument, or the contents of the file it names.
pub fn text_or_file(value: &str) -> Result<String> {
    let path = Path::new(value);
    if value.len() < 4096 && path.is_file() {
        return std::fs::read_to_string(path).with_context(|| format!("reading {value}"));
    }
    Ok(value.to_string())
}
