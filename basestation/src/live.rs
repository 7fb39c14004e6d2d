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
//! event log (`STATE/mission.jsonl`, [`crate::event_log`]) replays into the same mission.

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

use crate::event_log::EventLog;
use crate::mission::{Mission, MissionConfig, SubtaskState};
use crate::offline::OfflinePlanner;
use crate::planner::MissionPlanner;
use crate::report::{
    AssignmentReport, MissionReport, RobotReport, RunRecorder, SubtaskReport, map_counts,
    render_png,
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

impl RobotView {
    /// Takes a heartbeat: pose, track (a point every 0.5 m), region, state and progress;
    /// returns the pose.
    fn heartbeat(&mut self, h: &to_basestation::Heartbeat) -> [f64; 3] {
        let p = [h.pose.x, h.pose.y, h.pose.yaw];
        if let Some(last) = self.track.last() {
            let d = (last[0] - p[0]).hypot(last[1] - p[1]);
            self.travelled += d;
            if d >= 0.5 {
                self.track.push([p[0], p[1]]);
            }
        } else {
            self.track.push([p[0], p[1]]);
        }
        self.pose = Some(p);
        self.region = h.region.clone();
        self.state = Some(h.state);
        self.subtask = h.subtask;
        self.progress = h.progress;
        self.queued = h.queued;
        self.heartbeats += 1;
        if self.boot == 0 {
            self.boot = h.boot;
        }
        p
    }

    /// What the robot is doing: `#id N%` when busy with a subtask, else `idle`.
    fn doing(&self) -> String {
        match (self.state, self.subtask) {
            (Some(AgentState::Busy), Some(id)) => format!("#{id} {:.0}%", self.progress * 100.0),
            _ => "idle".into(),
        }
    }

    /// The robot's part of the status line.
    fn status(&self, name: &str) -> String {
        let Some(heard) = self.heard_wall else {
            return format!("{name}: not heard");
        };
        let at = self
            .region
            .clone()
            .or_else(|| self.pose.map(|p| format!("({:.0}, {:.0})", p[0], p[1])))
            .unwrap_or_default();
        let age = heard.elapsed().as_secs_f64();
        if age > 3.0 {
            format!("{name}: {} at {at}, silent {age:.0} s", self.doing())
        } else {
            format!("{name}: {} at {at}", self.doing())
        }
    }

    /// The robot as the report lists it.
    fn report(&self) -> RobotReport {
        RobotReport {
            platform: self.platform.clone(),
            boot: self.boot,
            pose: self.pose.unwrap_or_default(),
            region: self.region.clone(),
            heartbeats: self.heartbeats,
            travelled_m: self.travelled,
        }
    }

    /// Its track up to its last pose.
    fn full_track(&self) -> Vec<[f64; 2]> {
        let mut track = self.track.clone();
        if let Some(p) = self.pose {
            track.push([p[0], p[1]]);
        }
        track
    }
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
        let mut run = Run::start(&options, &session)?;
        loop {
            let inbox = next_inbox(&rx);
            run.take_inbox(inbox)?;
            if run.pass()? == Pass::Over {
                break;
            }
        }
        let report = run.finish();
        let _ = session.close().wait();
        report
    }
}

/// Whether the mission loop goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    Again,
    Over,
}

/// Everything that arrived: waits up to 50 ms for a first message, then takes what is
/// queued (4096 at most, so that a flood does not starve the rest of the loop).
fn next_inbox(rx: &mpsc::Receiver<(String, Vec<u8>)>) -> Vec<(String, Vec<u8>)> {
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
    inbox
}

/// A live mission between its start and its report: the mission state machine, the planner,
/// what the terminal and the report show of each robot, and the loop's timers.
struct Run<'a> {
    o: &'a LiveOptions,
    session: &'a zenoh::Session,
    mission: Mission,
    planner: MissionPlanner,
    names: BTreeSet<String>,
    log_path: PathBuf,
    resuming: bool,
    origin: f64,
    started: Instant,
    wait_until: Instant,
    recorder: Option<RunRecorder>,
    lag_log: Option<LagLog>,
    robots: BTreeMap<String, RobotView>,
    warnings: BTreeMap<String, u64>,
    warned_strangers: BTreeSet<String>,
    assignments: Vec<AssignmentReport>,
    /// Version of the common map (the sum of the applied delta sequence numbers).
    map_version: u64,
    last_recorded_map: Option<u64>,
    last_map_record: Instant,
    last_robot_record: Instant,
    last_status: Instant,
    gap_since: BTreeMap<String, Instant>,
    snapshot_asked: BTreeMap<String, Instant>,
    request_id: u64,
    /// Each subtask's state as last printed.
    states: BTreeMap<u64, String>,
    planning: bool,
    warned_waiting: BTreeSet<u64>,
    answered: bool,
}

impl<'a> Run<'a> {
    /// Creates the folders, resumes the mission from its event log, opens the recorders and
    /// says what runs.
    fn start(o: &'a LiveOptions, session: &'a zenoh::Session) -> Result<Run<'a>> {
        std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
        std::fs::create_dir_all(&o.state)
            .with_context(|| format!("creating {}", o.state.display()))?;
        let team = parse_team(&o.team)?;
        let names: BTreeSet<String> = team.iter().map(|m| m.robot.name.clone()).collect();
        let log_path = o.state.join("mission.jsonl");
        let resuming = log_path.exists() && std::fs::metadata(&log_path)?.len() > 0;
        let (log, events) = EventLog::open(&log_path)?;
        let mut mission = Mission::resume(
            o.config.clone(),
            team.clone(),
            o.prior.clone(),
            &events,
            Box::new(log),
        );
        // What the replay noticed (batches the map rejected) is shown once.
        for w in mission.take_warnings() {
            eprintln!("warning: {w}");
        }
        let origin = clock_origin(&o.state)?;
        // MiniLM grounding, as every command plans (names only, warned, without the model).
        let mut planner = MissionPlanner::from_choice(&o.planner, OfflinePlanner::grounded());
        planner.begin(&o.team);
        let recorder = if o.record_mcap {
            Some(RunRecorder::create(&o.out.join("run.mcap"))?)
        } else {
            None
        };
        let lag_log = match &o.lag_log {
            Some(path) => Some(LagLog::open(path)?),
            None => None,
        };
        let started = Instant::now();
        let run = Run {
            o,
            session,
            robots: names
                .iter()
                .map(|n| (n.clone(), RobotView::default()))
                .collect(),
            names,
            mission,
            planner,
            log_path,
            resuming,
            origin,
            started,
            wait_until: started + Duration::from_secs_f64(o.wait_for_team_s.max(0.0)),
            recorder,
            lag_log,
            warnings: BTreeMap::new(),
            warned_strangers: BTreeSet::new(),
            assignments: Vec::new(),
            map_version: 0,
            last_recorded_map: None,
            last_map_record: Instant::now() - Duration::from_secs(10),
            last_robot_record: Instant::now() - Duration::from_secs(10),
            last_status: Instant::now(),
            gap_since: BTreeMap::new(),
            snapshot_asked: BTreeMap::new(),
            request_id: 0,
            states: BTreeMap::new(),
            planning: false,
            warned_waiting: BTreeSet::new(),
            answered: false,
        };
        // Subtasks the log says are out are not sent at once: `Mission::step` sends them
        // again once a fresh heartbeat shows the robot lacks them.
        run.say_start();
        if !run.resuming {
            run.say(format!(
                "waiting for the team to report in (up to {:.0} s)",
                o.wait_for_team_s
            ));
        }
        Ok(run)
    }

    /// Mission time: wall time since the clock's origin × the time scale.
    fn now(&self) -> f64 {
        (unix_s() - self.origin) * self.o.time_scale
    }

    /// A status line for the terminal, stamped with the mission time.
    fn say(&self, line: String) {
        println!("[t={:>6.1}s] {line}", self.now());
    }

    fn publish(&self, robot: &str, message: &to_agent::Message) -> Result<()> {
        let key = message.topic().key(robot)?;
        self.session
            .put(key.as_str(), to_agent::encode(message))
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh: put {key}: {e}"))
    }

    fn say_start(&self) {
        let resumed = if self.resuming {
            format!(
                " · resumed from the event log: round {}, {} subtasks, {} out on robots \
                 (sent again only to a robot whose next heartbeat lacks one: same id to \
                 the same boot, a new subtask after a restart)",
                self.mission.round(),
                self.mission.subtasks().len(),
                self.mission
                    .subtasks()
                    .iter()
                    .filter(|s| matches!(s.state, SubtaskState::Dispatched { .. }))
                    .count()
            )
        } else {
            String::new()
        };
        self.say(format!(
            "basestation: team {} · planner {} · state {}{resumed}",
            self.names.iter().cloned().collect::<Vec<_>>().join(", "),
            self.o.planner.name(),
            self.o.state.display(),
        ));
    }

    /// What the mission could not use (a batch or snapshot the map rejects), on stderr.
    fn say_mission_warnings(&mut self) {
        for w in self.mission.take_warnings() {
            eprintln!("warning: {w}");
        }
    }

    fn warn(&mut self, kind: &str) {
        *self.warnings.entry(kind.into()).or_default() += 1;
    }

    /// Hands every message of `inbox` that is well-formed, keyed by its own robot and from a
    /// team member to the mission, and publishes the replies.
    fn take_inbox(&mut self, inbox: Vec<(String, Vec<u8>)>) -> Result<()> {
        for (key, bytes) in inbox {
            if let Some(message) = self.admit(&key, &bytes) {
                self.take(message)?;
            }
        }
        if let Some(lags) = &mut self.lag_log {
            lags.flush()?;
        }
        // Every applied batch (or adopted snapshot) raises a robot's applied seq.
        self.map_version = self.mission.applied_seqs().values().sum();
        Ok(())
    }

    /// The message on `key`, if it decodes, its key names its robot and the robot is in the
    /// team (each rejection is counted and printed).
    fn admit(&mut self, key: &str, bytes: &[u8]) -> Option<to_basestation::Message> {
        let message = match to_basestation::decode(bytes) {
            Ok(m) => m,
            Err(e) => {
                self.warn("bad_message");
                eprintln!("warning: message on {key}: {e}");
                return None;
            }
        };
        let robot = message.robot().to_string();
        let key_robot = Topic::parse(key).map(|(r, _)| r).unwrap_or_default();
        if key_robot != robot {
            self.warn("wrong_robot_key");
            eprintln!("warning: {key} carries a message of robot {robot}; dropped");
            return None;
        }
        if !self.names.contains(&robot) {
            self.warn("not_in_team");
            if self.warned_strangers.insert(robot.clone()) {
                eprintln!(
                    "warning: robot {robot} is not in the team specification; its messages are ignored"
                );
            }
            return None;
        }
        Some(message)
    }

    /// One admitted message: what it says of its robot, then the mission's take on it.
    fn take(&mut self, message: to_basestation::Message) -> Result<()> {
        let robot = message.robot().to_string();
        let first_contact = self.observe(&robot, &message);
        if first_contact {
            self.say(format!("{robot}: reported in"));
        }
        let before = self.mission.applied_seq(&robot);
        if let (Some(lags), to_basestation::Message::Deltas(d)) = (&mut self.lag_log, &message)
            && d.batch.seq > before
        {
            lags.pending.insert(
                (robot.clone(), d.batch.seq),
                (d.created_unix_ns, d.batch.stamp),
            );
        }
        let replies = self.mission.receive(self.now(), message)?;
        self.say_mission_warnings();
        if let Some(lags) = &mut self.lag_log {
            // Everything newly applied (a batch and any it unblocked).
            let applied_ns = unix_ns();
            for (r, &up_to) in self.mission.applied_seqs() {
                lags.applied(r, up_to, applied_ns)?;
            }
        }
        for (to, reply) in replies {
            self.publish(&to, &reply)?;
        }
        Ok(())
    }

    /// Updates the robot's view from an announcement or heartbeat (and records its pose);
    /// returns whether this is the first message heard from it.
    fn observe(&mut self, robot: &str, message: &to_basestation::Message) -> bool {
        let now = self.now();
        let view = self.robots.entry(robot.to_string()).or_default();
        let first_contact = view.heard_wall.is_none();
        view.heard_wall = Some(Instant::now());
        match message {
            to_basestation::Message::Announce(a) => {
                if view.boot != 0 && a.boot != view.boot {
                    println!("[t={now:>6.1}s] {robot}: restarted (boot {})", a.boot);
                }
                view.platform = a.platform.to_string();
                view.boot = a.boot;
            }
            to_basestation::Message::Heartbeat(h) => {
                let p = view.heartbeat(h);
                if let Some(rec) = &mut self.recorder
                    && let Err(e) = rec.pose(robot, p, unix_ns())
                {
                    eprintln!("warning: recording: {e}");
                }
            }
            _ => {}
        }
        first_contact
    }

    /// One pass of the loop after the inbox: planning and dispatch once the team is in, the
    /// terminal lines, the maps and snapshot requests to robots, recording and status.
    fn pass(&mut self) -> Result<Pass> {
        self.start_when_team_in();
        if self.planning {
            self.plan_and_dispatch()?;
        }
        self.say_state_changes();
        self.say_waiting();
        if self.answer_reached() {
            return Ok(Pass::Over);
        }
        // Delivery (a dispatched subtask the robot's heartbeats do not show) is
        // `Mission::step`'s: sent again to the same boot, replaced after a restart.
        self.push_changed_map()?;
        self.ask_for_snapshots()?;
        self.record();
        self.say_status();
        if let Some(limit) = self.o.max_wall_s
            && self.started.elapsed().as_secs_f64() > limit
        {
            self.say(format!(
                "giving up after {limit:.0} s of wall time without an answer"
            ));
            return Ok(Pass::Over);
        }
        Ok(Pass::Again)
    }

    /// Planning starts once the whole team reported in, at once when resuming, or when the
    /// wait for the team is over.
    fn start_when_team_in(&mut self) {
        if self.planning {
            return;
        }
        let all_in = self.robots.values().all(|v| v.heard_wall.is_some());
        if !(all_in || self.resuming || Instant::now() >= self.wait_until) {
            return;
        }
        if !all_in && !self.resuming {
            let missing: Vec<&String> = self
                .robots
                .iter()
                .filter(|(_, v)| v.heard_wall.is_none())
                .map(|(n, _)| n)
                .collect();
            self.say(format!(
                "not heard from {missing:?}; planning with the team anyway"
            ));
        }
        self.planning = true;
    }

    /// A mission step (silence, redelivery, a planning round when due, dispatch), the
    /// planner's warnings, the new round's subtasks, and what the step sends.
    fn plan_and_dispatch(&mut self) -> Result<()> {
        let round_before = self.mission.round();
        let sent = self.mission.step(self.now(), &mut self.planner)?;
        self.say_mission_warnings();
        for w in self.planner.take_warnings() {
            self.warn("planner");
            self.say(format!("warning: {w}"));
        }
        if self.mission.round() != round_before {
            let fresh: Vec<String> = self
                .mission
                .subtasks()
                .iter()
                .filter(|s| !self.states.contains_key(&s.id))
                .map(|s| format!("#{} {}", s.id, s.call))
                .collect();
            self.say(format!(
                "round {}: {} new subtask(s){}",
                self.mission.round(),
                fresh.len(),
                if fresh.is_empty() {
                    String::new()
                } else {
                    format!(": {}", fresh.join(", "))
                }
            ));
        }
        self.send(sent)
    }

    /// Sends what a mission step produced. The robot plans on the common map: it goes first
    /// to each robot that gets a subtask and lacks this version (one snapshot for all), then,
    /// after one pause for the maps to land (an agent drains subtasks before requests), the
    /// subtasks. (One pause per robot stalled this loop 5 s for 50 robots.)
    fn send(&mut self, sent: Vec<(String, to_agent::Message)>) -> Result<()> {
        let mut snapshot: Option<to_agent::Message> = None;
        for (robot, message) in &sent {
            if !matches!(message, to_agent::Message::Subtask(_)) {
                continue;
            }
            let sent_version = self.robots.entry(robot.clone()).or_default().map_sent;
            if sent_version != Some(self.map_version) {
                let map = snapshot.get_or_insert_with(|| {
                    to_agent::Message::Map(Box::new(self.mission.map_snapshot()))
                });
                self.publish(robot, map)?;
                let view = self.robots.entry(robot.clone()).or_default();
                view.map_sent = Some(self.map_version);
                view.map_sent_wall = Some(Instant::now());
            }
        }
        if snapshot.is_some() {
            std::thread::sleep(Duration::from_millis(100));
        }
        for (robot, message) in sent {
            if let to_agent::Message::Subtask(s) = &message {
                if self.assignments.iter().any(|a| a.subtask == s.id) {
                    // Sent again, same id, to the boot that never got it.
                    self.warn("subtask_resent");
                } else {
                    self.assignments.push(AssignmentReport {
                        round: self.mission.round(),
                        at_s: self.now(),
                        subtask: s.id,
                        robot: robot.clone(),
                        call: s.call.clone(),
                    });
                }
            }
            self.publish(&robot, &message)?;
        }
        Ok(())
    }

    /// Prints each subtask whose state changed since it was last printed.
    fn say_state_changes(&mut self) {
        let mut lines = Vec::new();
        for s in self.mission.subtasks() {
            let state = subtask_state_words(&s.state);
            if self.states.get(&s.id) != Some(&state) {
                if self.states.contains_key(&s.id) || state != "pending" {
                    lines.push(format!("#{} {} — {state}", s.id, s.call));
                }
                self.states.insert(s.id, state);
            }
        }
        for line in lines {
            self.say(line);
        }
    }

    /// A ready subtask no free robot can take waits for the map to change: says why, once.
    fn say_waiting(&mut self) {
        let mission = &self.mission;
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
        let mut lines = Vec::new();
        for s in mission.subtasks() {
            if s.state != SubtaskState::Pending
                || !s.after.iter().all(done_ok)
                || self.warned_waiting.contains(&s.id)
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
                lines.push((
                    s.id,
                    format!(
                        "#{} {} waits: no free robot can run it now ({})",
                        s.id,
                        s.call,
                        why.join("; ")
                    ),
                ));
            }
        }
        for (id, line) in lines {
            self.warned_waiting.insert(id);
            self.say(line);
        }
    }

    /// Prints the answer once it is there; whether the loop ends (at once, or after
    /// lingering until `linger_s`).
    fn answer_reached(&mut self) -> bool {
        let Some(answer) = self.mission.answer() else {
            return false;
        };
        if !self.answered {
            self.say(format!("mission answer: {answer}"));
            self.answered = true;
        }
        match self.o.linger_s {
            Some(until) if self.now() < until => false,
            Some(_) => {
                self.say("linger over".into());
                true
            }
            None => true,
        }
    }

    /// The common map to each robot heard from when it changed, at most every `map_every_s`
    /// wall seconds each (one snapshot for all the robots it goes to in this pass).
    fn push_changed_map(&mut self) -> Result<()> {
        let mut snapshot: Option<to_agent::Message> = None;
        let due: Vec<String> = self
            .robots
            .iter()
            .filter(|(_, v)| v.heard_wall.is_some() && v.map_sent != Some(self.map_version))
            .filter(|(_, v)| {
                v.map_sent_wall
                    .is_none_or(|t| t.elapsed().as_secs_f64() >= self.o.map_every_s)
            })
            .map(|(n, _)| n.clone())
            .collect();
        for name in due {
            let map = snapshot.get_or_insert_with(|| {
                to_agent::Message::Map(Box::new(self.mission.map_snapshot()))
            });
            self.publish(&name, map)?;
            let view = self.robots.entry(name).or_default();
            view.map_sent = Some(self.map_version);
            view.map_sent_wall = Some(Instant::now());
        }
        Ok(())
    }

    /// A gap in a robot's delta stream that does not heal within 5 s: asks the robot for a
    /// snapshot (again every 5 s while it lasts).
    fn ask_for_snapshots(&mut self) -> Result<()> {
        let gaps = self.mission.delta_gaps();
        self.gap_since.retain(|r, _| gaps.contains_key(r));
        for (robot, first_missing) in &gaps {
            let since = *self
                .gap_since
                .entry(robot.clone())
                .or_insert_with(Instant::now);
            let asked = self.snapshot_asked.get(robot);
            if since.elapsed() >= Duration::from_secs(5)
                && asked.is_none_or(|t| t.elapsed() >= Duration::from_secs(5))
            {
                self.request_id += 1;
                self.say(format!(
                    "{robot}: gap in its delta stream at #{first_missing} did not heal; asking for a snapshot"
                ));
                self.publish(
                    robot,
                    &to_agent::Message::SnapshotRequest {
                        request: self.request_id,
                    },
                )?;
                self.snapshot_asked.insert(robot.clone(), Instant::now());
            }
        }
        Ok(())
    }

    /// The MCAP: the common map when it changed and the robots' poses, each at most every
    /// 0.5 s.
    fn record(&mut self) {
        let Some(rec) = &mut self.recorder else {
            return;
        };
        if self.last_recorded_map != Some(self.map_version)
            && self.last_map_record.elapsed() >= Duration::from_millis(500)
        {
            if let Err(e) = rec.map(self.mission.map(), unix_ns()) {
                eprintln!("warning: recording: {e}");
            }
            self.last_recorded_map = Some(self.map_version);
            self.last_map_record = Instant::now();
        }
        if self.last_robot_record.elapsed() >= Duration::from_millis(500) {
            let poses: BTreeMap<String, ([f64; 3], String)> = self
                .robots
                .iter()
                .filter_map(|(n, v)| v.pose.map(|p| (n.clone(), (p, v.doing()))))
                .collect();
            if !poses.is_empty()
                && let Err(e) = rec.robots(&poses, unix_ns())
            {
                eprintln!("warning: recording: {e}");
            }
            self.last_robot_record = Instant::now();
        }
    }

    /// Every `status_every_s` wall seconds: each robot's work, place and silence, and the
    /// common map's size.
    fn say_status(&mut self) {
        if self.last_status.elapsed() < Duration::from_secs_f64(self.o.status_every_s.max(0.5)) {
            return;
        }
        self.last_status = Instant::now();
        let line: Vec<String> = self.robots.iter().map(|(n, v)| v.status(n)).collect();
        let counts = map_counts(self.mission.map());
        self.say(format!(
            "robots: {} | map {} regions, {} objects",
            line.join(" · "),
            counts["regions"],
            counts["objects"]
        ));
    }

    /// The report, with the map PNG, the final map, the MCAP and the report JSON written to
    /// the output folder.
    fn finish(self) -> Result<MissionReport> {
        let o = self.o;
        let mut report = MissionReport {
            mission: o.mission.clone(),
            team: o.team.clone(),
            answer: self.mission.answer().map(str::to_string),
            completed: self.mission.answer().is_some(),
            rounds: self.mission.round(),
            assignments: self.assignments,
            tokens: self.planner.tokens().clone(),
            map: map_counts(self.mission.map()),
            mission_s: (unix_s() - self.origin) * o.time_scale,
            wall_s: self.started.elapsed().as_secs_f64(),
            warnings: self.warnings,
            ..MissionReport::default()
        };
        report.subtasks = self.mission.subtasks().iter().map(subtask_report).collect();
        let mut tracks = BTreeMap::new();
        for (name, v) in &self.robots {
            report.robots.insert(name.clone(), v.report());
            tracks.insert(name.clone(), v.full_track());
        }
        report.describe(self.mission.map(), &o.prior);
        let png = o.out.join("map.png");
        render_png(self.mission.map(), &o.prior, &tracks, &report.notes(), 1000)
            .save(&png)
            .with_context(|| format!("writing {}", png.display()))?;
        report.files.insert("png".into(), png.display().to_string());
        let map_json = o.out.join("map.json");
        std::fs::write(&map_json, semantic_map::write_prior_map(self.mission.map()))
            .with_context(|| format!("writing {}", map_json.display()))?;
        report
            .files
            .insert("map_json".into(), map_json.display().to_string());
        if let Some(mut rec) = self.recorder {
            rec.map(self.mission.map(), unix_ns())?;
            rec.finish()?;
            report
                .files
                .insert("mcap".into(), o.out.join("run.mcap").display().to_string());
        }
        report
            .files
            .insert("event_log".into(), self.log_path.display().to_string());
        let report_json = o.out.join("report.json");
        report
            .files
            .insert("report_json".into(), report_json.display().to_string());
        std::fs::write(
            &report_json,
            serde_json::to_string_pretty(&report).context("report JSON")? + "\n",
        )
        .with_context(|| format!("writing {}", report_json.display()))?;
        Ok(report)
    }
}

/// A subtask's state in words, for the terminal.
fn subtask_state_words(state: &SubtaskState) -> String {
    match state {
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
    }
}

/// A subtask as the report lists it.
fn subtask_report(s: &crate::mission::Subtask) -> SubtaskReport {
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
    SubtaskReport {
        id: s.id,
        call: s.call.to_string(),
        robot,
        state: state.into(),
        reason,
        answer,
        after: s.after.clone(),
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
