//! The agent core: subtask queue, execution, region tracking along the driven path, the
//! durable outbox and what to send. Plain logic: messages in, encoded messages out
//! ([`Agent::take_outgoing`]); the binary moves bytes over zenoh.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use behaviors::{BehaviorCall, FailureReason, Outcome, Robot, RobotSelector};
use mapping::objects::MapperConfig;
use mapping::pipeline::{
    DEFAULT_LABELS, DetectorWorker, OnboardPipeline, Output, PipelineConfig, PipelineError,
    PipelineWarning,
};
use mapping::ugv::{CellState, RobotProfile};
use models::{DetectOptions, Detector};
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::{
    self, AgentState, Announce, DeltaEnvelope, Heartbeat, OutcomeReport, Pose2, SnapshotReply,
};
use protocol::{Stream, Topic};
use semantic_map::{Connection, DeltaBatch, DeltaOp, MapSnapshot, Node, NodeKind, SemanticMap};
use thiserror::Error;

use crate::exec::{
    ARRIVED_WITHIN_M, AT_REGION_M, Context, Execution, Finished, Sighting, region_at,
};
use crate::frame::{InMap, MapFrame};
use crate::outbox::{Outbox, OutboxError, Recovery, next_boot};
use crate::profile::AgentProfile;
use crate::robot::{OverheadFrame, RobotInterface, Sensed};
use crate::uav_map::{UavMapper, UavMapperConfig};

/// Agent failures.
#[derive(Debug, Error)]
pub enum AgentError {
    /// The outbox failed (disk).
    #[error(transparent)]
    Outbox(#[from] OutboxError),
    /// A message that does not decode.
    #[error("message on {key}: {source}")]
    Decode {
        /// Where it came from.
        key: String,
        /// Why.
        source: protocol::DecodeError,
    },
    /// The onboard pipeline could not be set up (profile, vocabulary).
    #[error("onboard pipeline: {0}")]
    Pipeline(#[from] PipelineError),
}

/// Timing of the agent's periodic messages, robot-time seconds.
#[derive(Debug, Clone)]
pub struct Timing {
    /// Between heartbeats.
    pub heartbeat: f64,
    /// An unacknowledged entry is sent again after this long.
    pub resend_after: f64,
    /// Most entries resent per stream at once.
    pub resend_max: usize,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            heartbeat: 1.0,
            resend_after: 2.0,
            resend_max: 256,
        }
    }
}

/// Counters for tests and benchmarks.
#[derive(Debug, Clone, Default)]
pub struct AgentStats {
    /// Delta batches created.
    pub batches: u64,
    /// Outcomes created.
    pub outcomes: u64,
    /// Entries sent again.
    pub resent: u64,
    /// Messages that did not decode.
    pub bad_messages: u64,
    /// Own batches the local map rejected (dropped, logged).
    pub rejected_batches: u64,
    /// Scans (LiDAR, or depth images without a LiDAR) the free-space mapper integrated.
    pub scans: u64,
    /// Batches of the onboard pipeline (free space and objects) forwarded.
    pub mapper_batches: u64,
    /// Detection frames the pipeline tracked (the simulator's camera, or the detector's).
    pub detection_frames: u64,
    /// Batches of the UAV road-graph mapper sent.
    pub uav_batches: u64,
}

struct Running {
    subtask: Subtask,
    exec: Execution,
    batches: Vec<u64>,
}

struct Tracker {
    location: Option<String>,
    /// The region the last succeeded subtask ended at (its target region), reported as the
    /// robot's region while the robot stays as near as a finished navigation accepts.
    arrived: Option<String>,
    last_pos: Option<[f64; 2]>,
    driven: f64,
    placed: u64,
}

/// A drive of the robot's own to the given graph may take this long plus 4 s per metre
/// at nominal speed, seconds.
pub const JOIN_DRIVE_BASE_S: f64 = 60.0;

/// A region of the given graph this far from the robot's region, over cells the free-space
/// mapper observed free all the way, is joined to it directly, metres.
pub const JOIN_FREE_RANGE_M: f64 = 10.0;

/// How the robot's own regions join the graph it was given (the prior map, or regions other
/// robots added). Until its location is connected to a region it did not add itself, the
/// agent joins it: to the region it stands on, or to one it sees through observed free
/// space; failing both, while it has no subtask, it drives to the nearest such region itself
/// (a drive of its own, reported as no subtask), and a subtask that arrives meanwhile waits
/// for that drive. Once joined it stays so.
#[derive(Default)]
struct Join {
    done: bool,
    /// The region driven to and the drive.
    drive: Option<(String, Execution)>,
    /// Regions a drive did not reach.
    failed: BTreeSet<String>,
    /// No region left to drive to (said once).
    gave_up: bool,
    /// A subtask was told to wait for the drive (said once).
    held: bool,
}

/// One robot's agent.
pub struct Agent {
    profile: AgentProfile,
    robot: Robot,
    boot: u64,
    outbox: Outbox,
    recovery: Recovery,
    map: SemanticMap,
    current: Option<Running>,
    queue: VecDeque<Subtask>,
    seen: BTreeSet<u64>,
    labels: Vec<String>,
    tracker: Tracker,
    outgoing: Vec<(String, Vec<u8>)>,
    sent_at: BTreeMap<(Stream, u64), f64>,
    next_heartbeat: f64,
    heartbeats: u64,
    timing: Timing,
    stats: AgentStats,
    log: Vec<String>,
    pipeline: OnboardPipeline,
    /// LiDAR scans go to the pipeline's free-space mapper.
    free_space: bool,
    detector: Option<DetectorWorker>,
    /// The vocabulary was set (by the planner, or from the robot's own detector backend).
    vocabulary_set: bool,
    sightings: Vec<Sighting>,
    /// Pipeline warnings by topic and kind, with how often each came.
    warned: BTreeMap<String, u64>,
    /// The newest sensor stamp given to the pipeline, ns.
    last_stamp_ns: u64,
    uav_mapper: Option<UavMapper>,
    uav_link_m: f64,
    join: Join,
    /// `map ← odom` from the SLAM and the goal being driven to (identity without SLAM:
    /// the robot's odometry is its map frame).
    frame: MapFrame,
    /// This boot's own batches, newest last, at most [`OWN_BATCHES_KEPT`]: a replacement
    /// map from the basestation gets every one it does not hold yet applied again,
    /// acknowledged or not (an acknowledgement can overtake an older map on the link).
    own_batches: VecDeque<DeltaBatch>,
}

/// Own batches kept for re-applying onto a replacement map; older ones are dropped (a
/// replacement map older than that many batches loses them from the local copy).
pub const OWN_BATCHES_KEPT: usize = 1024;

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Agent {
    /// An agent for `profile` planning on `map`, with its durable state in `state_dir`
    /// (boot counter incremented, unacknowledged outbox entries restored for resending).
    /// Its onboard pipeline maps objects from the start; free space once
    /// [`Agent::enable_free_space_mapper`] is called.
    pub fn new(
        profile: AgentProfile,
        map: SemanticMap,
        state_dir: &Path,
        timing: Timing,
    ) -> Result<Agent, AgentError> {
        let boot = next_boot(state_dir)?;
        let (outbox, recovery) = Outbox::open(state_dir)?;
        let pipeline = OnboardPipeline::new(pipeline_config(
            &profile,
            boot,
            RobotProfile::default().sensor_height,
        ))?;
        let labels = pipeline.labels().to_vec();
        let mut agent = Agent {
            robot: profile.robot(),
            profile,
            boot,
            outbox,
            recovery,
            map,
            current: None,
            queue: VecDeque::new(),
            seen: BTreeSet::new(),
            labels,
            tracker: Tracker {
                arrived: None,
                location: None,
                last_pos: None,
                driven: 0.0,
                placed: 0,
            },
            outgoing: Vec::new(),
            sent_at: BTreeMap::new(),
            next_heartbeat: f64::NEG_INFINITY,
            heartbeats: 0,
            timing,
            stats: AgentStats::default(),
            log: Vec::new(),
            pipeline,
            free_space: false,
            detector: None,
            vocabulary_set: false,
            sightings: Vec::new(),
            warned: BTreeMap::new(),
            last_stamp_ns: 0,
            uav_mapper: None,
            uav_link_m: 0.0,
            join: Join::default(),
            frame: MapFrame::default(),
            own_batches: VecDeque::new(),
        };
        // Own unacknowledged batches are part of what the robot knows.
        let own: Vec<Vec<u8>> = agent
            .outbox
            .unacked(Stream::Deltas)
            .map(|(_, b)| b.to_vec())
            .collect();
        for bytes in own {
            if let Ok(to_basestation::Message::Deltas(d)) = to_basestation::decode(&bytes) {
                let _ = agent.map.apply(&d.batch);
            }
        }
        Ok(agent)
    }

    /// Maps free space too: the robot's LiDAR scans and clouds (or, without a LiDAR, its
    /// depth images) go through the onboard pipeline's free-space mapper (`mapping::ugv`:
    /// ground segmentation, grid, regions `<robot>_b<boot>_region_<id>`). Each sensor's pose
    /// and height come from TF; `sensor_height` is the LiDAR's height when TF gives none.
    /// Call it before the first [`Agent::tick`]: it starts the pipeline afresh.
    pub fn enable_free_space_mapper(&mut self, sensor_height: f64) -> Result<(), String> {
        let mut config = pipeline_config(&self.profile, self.boot, sensor_height);
        config.labels = self.labels.clone();
        self.pipeline = OnboardPipeline::new(config).map_err(|e| e.to_string())?;
        self.free_space = true;
        Ok(())
    }

    /// Runs `detector` in its own thread on the camera frames the pipeline offers (every
    /// `ros2.detection_period_s` of sensor time; 0: every frame), the newest one whenever
    /// the thread is free, so control, heartbeats and deltas never wait for inference; its
    /// vocabulary follows `set_labels`.
    pub fn set_detector(&mut self, detector: Box<dyn Detector + Send>, opts: DetectOptions) {
        self.detector = Some(DetectorWorker::spawn(detector, self.labels.clone(), opts));
    }

    /// The onboard pipeline (its map, tracker, counters).
    pub fn pipeline(&self) -> &OnboardPipeline {
        &self.pipeline
    }

    /// The vocabulary the robot's perception looks for.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// Feeds what the robot sensed to the onboard pipeline, hands due camera frames to the
    /// detector thread and takes its results, and sends the pipeline's batches.
    fn perceive(&mut self, robot: &mut dyn RobotInterface, now: f64) -> Result<(), AgentError> {
        if !self.vocabulary_set {
            self.vocabulary_set = true;
            if let Some(labels) = robot.backend_labels().filter(|l| !l.is_empty()) {
                self.set_vocabulary(&labels, robot)?;
            }
        }
        for sensed in robot.take_sensed() {
            let out = match sensed {
                Sensed::Message {
                    topic,
                    log_time_ns,
                    msg,
                } => {
                    use mapping::pipeline::SensorMessage as M;
                    if !self.free_space && matches!(*msg, M::LaserScan(_) | M::PointCloud(_)) {
                        continue;
                    }
                    if let Some(s) = msg.stamp_ns(log_time_ns) {
                        self.last_stamp_ns = self.last_stamp_ns.max(s);
                    }
                    self.pipeline.push(&topic, log_time_ns, *msg)
                }
                Sensed::Located {
                    topic,
                    log_time_ns,
                    frame,
                } => {
                    let stamp = frame.camera.header.stamp.nanos();
                    let stamp = if stamp > 0 { stamp } else { log_time_ns };
                    let before = self.pipeline.stats().frames_detected;
                    let out = self.pipeline.add_located(&topic, log_time_ns, *frame);
                    if self.pipeline.stats().frames_detected > before {
                        self.tracked(stamp, now);
                    }
                    out
                }
            };
            self.take_output(out, now)?;
        }
        let s = self.pipeline.stats();
        self.stats.scans = (s.lidar_scans + s.depth_scans) as u64;
        self.detect(now)
    }

    /// Due camera frames to the detector thread; its finished results into the pipeline.
    fn detect(&mut self, now: f64) -> Result<(), AgentError> {
        let Some(worker) = &self.detector else {
            if self.pipeline.take_detection_frame().is_some()
                && self.warned.insert("no detector".into(), 1).is_none()
            {
                self.log.push(
                    "camera frames arrive but no detector is loaded: no objects are mapped from them"
                        .into(),
                );
            }
            return Ok(());
        };
        let results: Vec<_> = std::iter::from_fn(|| worker.try_recv()).collect();
        // The newest due frame goes to the detector once it is free; until then the pipeline
        // replaces the frame it holds with each newer one, so inference always starts on the
        // freshest frame and every frame handed over is one whose result will be used.
        if worker.idle()
            && let Some(frame) = self.pipeline.take_detection_frame()
        {
            worker.submit(frame);
        }
        for r in results {
            let stamp = r.stamp_ns;
            let before = self.pipeline.stats().frames_detected;
            let out = self.pipeline.add_worker_result(r);
            if self.pipeline.stats().frames_detected > before {
                self.tracked(stamp, now);
            }
            self.take_output(out, now)?;
        }
        Ok(())
    }

    /// After a detection frame at `stamp_ns` was tracked: every published object it detected
    /// was seen now.
    fn tracked(&mut self, stamp_ns: u64, now: f64) {
        self.stats.detection_frames += 1;
        let stamp = stamp_ns as f64 * 1e-9;
        for t in self.pipeline.tracker().tracks() {
            if (t.last_seen - stamp).abs() > 1e-6 {
                continue;
            }
            let Some(name) = self.pipeline.objects().name_of(t.id) else {
                continue;
            };
            let s = Sighting {
                name: name.to_string(),
                label: t.label.clone(),
                seen_at: now,
            };
            match self.sightings.iter_mut().find(|o| o.name == s.name) {
                Some(o) => *o = s,
                None => self.sightings.push(s),
            }
        }
    }

    /// Logs the pipeline's warnings (the first of each topic and kind, then every 100th with
    /// its count) and sends its batches as the robot's own.
    fn take_output(&mut self, out: Output, now: f64) -> Result<(), AgentError> {
        for w in out.warnings {
            self.pipeline_warning(&w);
        }
        for batch in out.batches {
            let ops = self.own_ops(batch.ops);
            let subtask = self.current.as_ref().map(|r| r.subtask.id);
            if let Some(seq) = self.emit(ops, now, subtask)? {
                self.stats.mapper_batches += 1;
                if let Some(r) = &mut self.current {
                    r.batches.push(seq);
                }
            }
        }
        Ok(())
    }

    fn pipeline_warning(&mut self, w: &PipelineWarning) {
        let n = self
            .warned
            .entry(format!("{} {}", w.topic, w.kind.as_str()))
            .or_insert(0);
        *n += 1;
        if *n == 1 {
            self.log.push(format!("perception: {w}"));
        } else if n.is_multiple_of(100) {
            self.log
                .push(format!("perception: {w} ({n} warnings like this so far)"));
        }
    }

    /// A pipeline batch's edits as the robot's own: nodes carry the robot's name, the
    /// pipeline's robot location is not sent (the agent tracks its location itself), and an
    /// object the pipeline could not connect to a region it sees is connected to the region
    /// the robot stands in (its camera saw the object from there), within 15 m.
    fn own_ops(&self, ops: Vec<DeltaOp>) -> Vec<DeltaOp> {
        let name = self.robot.name.clone();
        let connected: BTreeSet<String> = ops
            .iter()
            .filter_map(|op| match op {
                DeltaOp::AddConnections(c) => Some(c),
                _ => None,
            })
            .flatten()
            .flat_map(|c| [c.a.clone(), c.b.clone()])
            .collect();
        let here = self
            .tracker
            .location
            .as_ref()
            .and_then(|r| self.map.node(r))
            .map(|n| (n.name.clone(), [n.position.x, n.position.y]));
        let mut extra = Vec::new();
        let mut out: Vec<DeltaOp> = ops
            .into_iter()
            .filter(|op| !matches!(op, DeltaOp::UpdateRobotLocation { .. }))
            .map(|op| match op {
                DeltaOp::AddNodes(mut nodes) => {
                    for n in &mut nodes {
                        n.robot = Some(name.clone());
                        if n.kind == NodeKind::Object
                            && !connected.contains(&n.name)
                            && let Some((region, at)) = &here
                            && dist(*at, [n.position.x, n.position.y]) <= 15.0
                        {
                            extra.push(Connection::new(n.name.clone(), region.clone()));
                        }
                    }
                    DeltaOp::AddNodes(nodes)
                }
                other => other,
            })
            .collect();
        if !extra.is_empty() {
            out.push(DeltaOp::AddConnections(extra));
        }
        out
    }

    /// Sets the vocabulary of the pipeline, the detector thread and the robot's own
    /// detector backend; an empty list means the default one.
    fn set_vocabulary(
        &mut self,
        labels: &[String],
        robot: &mut dyn RobotInterface,
    ) -> Result<(), PipelineError> {
        let labels: Vec<String> = if labels.iter().all(|l| l.trim().is_empty()) {
            robot
                .backend_labels()
                .filter(|l| !l.is_empty())
                .unwrap_or_else(|| default_labels(&self.profile))
        } else {
            labels.to_vec()
        };
        self.vocabulary_set = true;
        let change = self.pipeline.set_labels(&labels)?;
        self.labels = self.pipeline.labels().to_vec();
        robot.set_labels(&self.labels);
        if let Some(w) = &self.detector {
            w.set_labels(self.labels.clone());
        }
        if !change.added.is_empty() || !change.removed.is_empty() {
            self.log.push(format!(
                "perception looks for {} (added {:?}, removed {:?})",
                self.labels.join(", "),
                change.added,
                change.removed
            ));
        }
        Ok(())
    }

    /// Runs the UAV road-graph mapper (`mapping::uav`, skeleton variant) on the robot's
    /// overhead frames whenever it flies a subtask: road regions
    /// (`<robot>_b<boot>_road_<i>_from_uav`), their edges and the objects seen near them go
    /// out as delta batches, each new road region joined to the closest other region of the
    /// map within `link_m` metres.
    pub fn enable_uav_mapper(&mut self, config: UavMapperConfig, link_m: f64) {
        let prefix = format!("{}_b{}_", self.robot.name, self.boot);
        self.uav_mapper = Some(UavMapper::new(&self.robot.name, &prefix, config));
        self.uav_link_m = link_m;
    }

    /// Footprints the UAV mapper has added (0 when it is off).
    pub fn uav_footprints(&self) -> usize {
        self.uav_mapper.as_ref().map_or(0, UavMapper::footprints)
    }

    /// Feeds one overhead frame to the UAV mapper (if enabled) and sends its batch.
    pub fn map_overhead(&mut self, frame: &OverheadFrame, now: f64) -> Result<(), AgentError> {
        let Some(mapper) = &mut self.uav_mapper else {
            return Ok(());
        };
        let mut ops = match mapper.add(frame) {
            Ok(ops) => ops,
            Err(e) => {
                self.log.push(format!("UAV mapper: {e}"));
                return Ok(());
            }
        };
        let prefix = format!("{}_b{}_", self.robot.name, self.boot);
        let mut links = Vec::new();
        for op in &ops {
            let DeltaOp::AddNodes(nodes) = op else {
                continue;
            };
            for n in nodes {
                if n.kind != NodeKind::Region || self.map.contains(&n.name) {
                    continue;
                }
                let p = [n.position.x, n.position.y];
                let best = self
                    .map
                    .regions()
                    .filter(|r| !r.name.starts_with(&prefix))
                    .map(|r| (r, dist(p, [r.position.x, r.position.y])))
                    .filter(|(_, d)| *d <= self.uav_link_m)
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((r, _)) = best {
                    links.push(Connection::new(n.name.clone(), r.name.clone()));
                }
            }
        }
        if !links.is_empty() {
            ops.push(DeltaOp::AddConnections(links));
        }
        let subtask = self.current.as_ref().map(|r| r.subtask.id);
        if let Some(seq) = self.emit(ops, now, subtask)? {
            self.stats.uav_batches += 1;
            if let Some(r) = &mut self.current {
                r.batches.push(seq);
            }
        }
        Ok(())
    }

    /// The boot counter.
    pub fn boot(&self) -> u64 {
        self.boot
    }

    /// What opening the outbox restored.
    pub fn recovery(&self) -> &Recovery {
        &self.recovery
    }

    /// The agent's map.
    pub fn map(&self) -> &SemanticMap {
        &self.map
    }

    /// Counters.
    pub fn stats(&self) -> &AgentStats {
        &self.stats
    }

    /// The outbox.
    pub fn outbox(&self) -> &Outbox {
        &self.outbox
    }

    /// `true` with no subtask running or queued.
    pub fn idle(&self) -> bool {
        self.current.is_none() && self.queue.is_empty()
    }

    /// The messages to publish, `(key, bytes)`, in order.
    pub fn take_outgoing(&mut self) -> Vec<(String, Vec<u8>)> {
        std::mem::take(&mut self.outgoing)
    }

    /// Log lines since the last call.
    pub fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }

    fn send(&mut self, message: &to_basestation::Message) {
        match message.key() {
            Ok(key) => self.outgoing.push((key, to_basestation::encode(message))),
            Err(e) => self.log.push(format!("cannot send: {e}")),
        }
    }

    /// Decodes and handles one message received on `key`.
    pub fn handle_bytes(
        &mut self,
        key: &str,
        bytes: &[u8],
        robot: &mut dyn RobotInterface,
    ) -> Result<(), AgentError> {
        match to_agent::decode(bytes) {
            Ok(message) => self.handle(message, robot),
            Err(source) => {
                self.stats.bad_messages += 1;
                Err(AgentError::Decode {
                    key: key.to_string(),
                    source,
                })
            }
        }
    }

    /// Handles one message from the basestation.
    pub fn handle(
        &mut self,
        message: to_agent::Message,
        robot: &mut dyn RobotInterface,
    ) -> Result<(), AgentError> {
        // In the map frame, as a tick: a subtask stopped here clears the goal the frame
        // would otherwise send again.
        let mut frame = std::mem::take(&mut self.frame);
        let done = self.handle_in_map(message, &mut InMap::new(robot, &mut frame));
        self.frame = frame;
        done
    }

    fn handle_in_map(
        &mut self,
        message: to_agent::Message,
        robot: &mut dyn RobotInterface,
    ) -> Result<(), AgentError> {
        let now = robot.time();
        match message {
            to_agent::Message::Subtask(subtask) => {
                if !self.seen.insert(subtask.id) {
                    return Ok(()); // a repeat
                }
                if subtask.mode == Mode::Preempt {
                    if let Some(mut running) = self.current.take() {
                        let f = running.exec.abort(robot, FailureReason::Preempted);
                        self.finish(running.subtask, f, running.batches, now)?;
                    }
                    while let Some(queued) = self.queue.pop_front() {
                        let f = Finished {
                            success: false,
                            reason: Some(FailureReason::Preempted),
                            answer: None,
                        };
                        self.finish(queued, f, Vec::new(), now)?;
                    }
                }
                self.queue.push_back(subtask);
            }
            to_agent::Message::Cancel { subtask } => {
                let cancelled = Finished {
                    success: false,
                    reason: Some(FailureReason::Cancelled),
                    answer: None,
                };
                if self
                    .current
                    .as_ref()
                    .is_some_and(|r| r.subtask.id == subtask)
                {
                    let mut running = self.current.take().expect("checked");
                    let f = running.exec.abort(robot, FailureReason::Cancelled);
                    self.finish(running.subtask, f, running.batches, now)?;
                } else if let Some(i) = self.queue.iter().position(|s| s.id == subtask) {
                    let s = self.queue.remove(i).expect("found");
                    self.finish(s, cancelled, Vec::new(), now)?;
                }
            }
            to_agent::Message::Ack(ack) => {
                self.outbox.ack(ack.stream, ack.up_to)?;
                let acked = self.outbox.acked(ack.stream);
                self.sent_at
                    .retain(|(s, q), _| *s != ack.stream || *q > acked);
            }
            to_agent::Message::Labels { labels } => {
                if let Err(e) = self.set_vocabulary(&labels, robot) {
                    self.log.push(format!(
                        "labels {labels:?} not used: {e}; vocabulary unchanged"
                    ));
                }
            }
            to_agent::Message::SnapshotRequest { request } => {
                let mut seqs = BTreeMap::new();
                seqs.insert(
                    self.robot.name.clone(),
                    self.outbox.next_seq(Stream::Deltas) - 1,
                );
                let reply = to_basestation::Message::Snapshot(Box::new(SnapshotReply {
                    robot: self.robot.name.clone(),
                    request,
                    snapshot: MapSnapshot {
                        seqs,
                        map: self.map.clone(),
                    },
                }));
                self.send(&reply);
            }
            to_agent::Message::Resend { stream, from, to } => {
                let entries: Vec<(u64, Vec<u8>)> = self
                    .outbox
                    .unacked(stream)
                    .filter(|(s, _)| (from..=to).contains(s))
                    .map(|(s, b)| (s, b.to_vec()))
                    .collect();
                for (seq, bytes) in entries {
                    self.resend(stream, seq, bytes, now);
                }
            }
            to_agent::Message::Map(snapshot) => self.replace_map(*snapshot),
        }
        Ok(())
    }

    fn resend(&mut self, stream: Stream, seq: u64, bytes: Vec<u8>, now: f64) {
        let topic = match stream {
            Stream::Deltas => Topic::Deltas,
            Stream::Outcomes => Topic::Outcomes,
        };
        if let Ok(key) = topic.key(&self.robot.name) {
            self.outgoing.push((key, bytes));
            self.sent_at.insert((stream, seq), now);
            self.stats.resent += 1;
        }
    }

    /// Takes the basestation's map and applies again, in order, every own batch it does
    /// not hold yet: this boot's (acknowledged or not) and the outbox's unacknowledged ones
    /// of earlier boots. A batch the new map refuses is logged, and the rest still applied.
    fn replace_map(&mut self, snapshot: MapSnapshot) {
        self.map = snapshot.map;
        let done = snapshot.seqs.get(&self.robot.name).copied().unwrap_or(0);
        self.own_batches.retain(|b| b.seq > done);
        let mut own: BTreeMap<u64, DeltaBatch> = self
            .own_batches
            .iter()
            .map(|b| (b.seq, b.clone()))
            .collect();
        for (seq, bytes) in self.outbox.unacked(Stream::Deltas) {
            if seq > done
                && !own.contains_key(&seq)
                && let Ok(to_basestation::Message::Deltas(d)) = to_basestation::decode(bytes)
            {
                own.insert(seq, d.batch);
            }
        }
        for batch in own.values() {
            if let Err(e) = self.map.apply(batch) {
                self.log.push(format!(
                    "own batch #{} not re-applied onto the basestation's map: {e}",
                    batch.seq
                ));
            }
        }
    }

    /// Creates, applies, stores durably and sends one delta batch; returns its seq.
    fn emit(
        &mut self,
        ops: Vec<DeltaOp>,
        now: f64,
        subtask: Option<u64>,
    ) -> Result<Option<u64>, AgentError> {
        if ops.is_empty() {
            return Ok(None);
        }
        let seq = self.outbox.next_seq(Stream::Deltas);
        let batch = DeltaBatch {
            robot: self.robot.name.clone(),
            seq,
            stamp: now,
            ops,
        };
        if let Err(e) = self.map.apply(&batch) {
            self.stats.rejected_batches += 1;
            self.log
                .push(format!("own batch rejected by the local map, dropped: {e}"));
            return Ok(None);
        }
        if self.own_batches.len() == OWN_BATCHES_KEPT {
            self.own_batches.pop_front();
        }
        self.own_batches.push_back(batch.clone());
        let message = to_basestation::Message::Deltas(DeltaEnvelope {
            batch,
            created_unix_ns: unix_ns(),
            subtask,
        });
        let bytes = to_basestation::encode(&message);
        self.outbox.push(Stream::Deltas, seq, bytes.clone())?;
        self.stats.batches += 1;
        self.sent_at.insert((Stream::Deltas, seq), now);
        self.outgoing
            .push((Topic::Deltas.key(&self.robot.name).expect("valid"), bytes));
        Ok(Some(seq))
    }

    fn finish(
        &mut self,
        subtask: Subtask,
        finished: Finished,
        batches: Vec<u64>,
        now: f64,
    ) -> Result<(), AgentError> {
        // A behavior ended: the free-space mapper's last graph update and whole-path repair
        // against its whole grid (tens of ms on a 1400 s indoor run), sent before the
        // outcome. Only while the grid's bounding box stays under 4 M cells (the pass holds
        // ~13 bytes a cell for its window); past that, the map keeps its online repair.
        let mut batches = batches;
        if self.free_space {
            let cells = self.pipeline.ugv().grid().bounds().map_or(0, |(lo, hi)| {
                (hi.0 - lo.0 + 1) as i64 * (hi.1 - lo.1 + 1) as i64
            });
            if cells <= 4 << 20 {
                let out = self.pipeline.settle(self.last_stamp_ns);
                let first = self.outbox.next_seq(Stream::Deltas);
                self.take_output(out, now)?;
                batches.extend(first..self.outbox.next_seq(Stream::Deltas));
            }
        }
        let seq = self.outbox.next_seq(Stream::Outcomes);
        let outcome = Outcome {
            subtask: subtask.id,
            robot: self.robot.name.clone(),
            call: subtask.call.clone(),
            success: finished.success,
            reason: finished.reason,
            answer: finished.answer,
            map_batches: batches,
        };
        self.log.push(outcome.render());
        let message = to_basestation::Message::Outcome(OutcomeReport::new(seq, now, outcome));
        let bytes = to_basestation::encode(&message);
        self.outbox.push(Stream::Outcomes, seq, bytes.clone())?;
        self.stats.outcomes += 1;
        self.sent_at.insert((Stream::Outcomes, seq), now);
        self.outgoing
            .push((Topic::Outcomes.key(&self.robot.name).expect("valid"), bytes));
        Ok(())
    }

    /// Regions along the driven path: the location, connections the robot drove, new
    /// regions where the map has none within the profile's spacing.
    fn track(&mut self, pose: Pose2, now: f64) -> Vec<DeltaOp> {
        let pos = [pose.x, pose.y];
        let mut ops = Vec::new();
        if let Some(last) = self.tracker.last_pos {
            self.tracker.driven += dist(last, pos);
        }
        self.tracker.last_pos = Some(pos);
        let spacing = self.profile.region_spacing;
        let here = region_at(&self.map, pos);
        let prev = self.tracker.location.clone();
        let prev_pos = prev
            .as_ref()
            .and_then(|p| self.map.node(p))
            .map(|n| [n.position.x, n.position.y]);
        let connect = |ops: &mut Vec<DeltaOp>, map: &SemanticMap, a: &str, b: &str, driven: f64| {
            if let (Some(na), Some(nb)) = (map.node(a), map.node(b)) {
                let d = dist(
                    [na.position.x, na.position.y],
                    [nb.position.x, nb.position.y],
                );
                if map.edge(a, b).is_none() && driven <= 1.5 * d + 2.0 && d <= 2.5 * spacing {
                    ops.push(DeltaOp::AddConnections(vec![Connection::new(a, b)]));
                }
            }
        };
        match here {
            Some(region) if Some(&region) != prev.as_ref() => {
                if let Some(p) = &prev {
                    connect(&mut ops, &self.map, p, &region, self.tracker.driven);
                }
                ops.push(DeltaOp::UpdateRobotLocation {
                    robot: None,
                    region: Some(region.clone()),
                });
                self.tracker.location = Some(region);
                self.tracker.driven = 0.0;
            }
            Some(_) => {}
            None if self.robot.platform.is_ground() => {
                let far = self
                    .map
                    .nearest_region(pos[0], pos[1])
                    .is_none_or(|(_, d)| d >= spacing);
                let left = prev_pos.is_none_or(|p| dist(p, pos) >= spacing);
                // With the free-space mapper on, a region only once a scan came with a pose
                // (odometry may arrive before the first scan, and before the map).
                let sensed = !self.free_space || self.stats.scans > 0;
                if far && left && sensed {
                    self.tracker.placed += 1;
                    let name = format!(
                        "{}_b{}_path_{}",
                        self.robot.name, self.boot, self.tracker.placed
                    );
                    let mut node = Node::region(
                        &name,
                        (pos[0] * 100.0).round() / 100.0,
                        (pos[1] * 100.0).round() / 100.0,
                    );
                    node.label = "region".into();
                    node.robot = Some(self.robot.name.clone());
                    node.first_seen = Some(self.map_time(now));
                    node.description = Some("added along the driven path".into());
                    ops.push(DeltaOp::AddNodes(vec![node]));
                    if let Some(p) = &prev
                        && self.tracker.driven <= 2.5 * spacing
                    {
                        ops.push(DeltaOp::AddConnections(vec![Connection::new(
                            p.clone(),
                            name.clone(),
                        )]));
                    }
                    ops.push(DeltaOp::UpdateRobotLocation {
                        robot: None,
                        region: Some(name.clone()),
                    });
                    self.tracker.location = Some(name);
                    self.tracker.driven = 0.0;
                }
            }
            None => {}
        }
        ops
    }

    /// Whether `region`'s component of the region graph holds a region this robot did not add
    /// (the given map's, or another robot's).
    fn joined(&self, region: &str) -> bool {
        let own = Some(self.robot.name.as_str());
        let mut seen = BTreeSet::new();
        let mut stack = vec![region.to_string()];
        while let Some(r) = stack.pop() {
            if !seen.insert(r.clone()) {
                continue;
            }
            match self.map.node(&r) {
                Some(n) if n.kind == NodeKind::Region => {
                    if n.robot.as_deref() != own {
                        return true;
                    }
                }
                _ => continue,
            }
            stack.extend(
                self.map
                    .neighbors(&r)
                    .filter(|m| !seen.contains(*m))
                    .map(str::to_string),
            );
        }
        false
    }

    /// Whether the free-space mapper observed every cell on the segment `a`–`b` free
    /// (`false` without the mapper).
    fn free_line(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        if !self.free_space {
            return false;
        }
        let grid = self.pipeline.ugv().grid();
        let n = (dist(a, b) / (grid.cell_size() * 0.5)).ceil().max(1.0) as usize;
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            grid.state_at(x, y) == CellState::Free
        })
    }

    /// The regions this robot did not add, nearest to `pos` first.
    fn foreign_regions(&self, pos: [f64; 2]) -> Vec<(String, [f64; 2], f64)> {
        let own = Some(self.robot.name.as_str());
        let mut out: Vec<(String, [f64; 2], f64)> = self
            .map
            .regions()
            .filter(|r| r.robot.as_deref() != own)
            .map(|r| {
                let at = [r.position.x, r.position.y];
                (r.name.clone(), at, dist(pos, at))
            })
            .collect();
        out.sort_by(|a, b| a.2.total_cmp(&b.2));
        out
    }

    /// Joins the robot's location to the given graph ([`Join`]); returns the edits to send.
    fn join_step(
        &mut self,
        robot: &mut dyn RobotInterface,
        pos: [f64; 2],
        now: f64,
    ) -> Vec<DeltaOp> {
        let Some((here, here_at)) = self.tracker.location.as_ref().and_then(|r| {
            self.map
                .node(r)
                .map(|n| (r.clone(), [n.position.x, n.position.y]))
        }) else {
            return Vec::new();
        };
        if self.joined(&here) {
            self.end_join(robot, format!("{here} is part of the map's region graph"));
            return Vec::new();
        }
        let foreign = self.foreign_regions(pos);
        let reachable = foreign.iter().find(|(_, at, d)| {
            *d <= AT_REGION_M
                || (dist(here_at, *at) <= JOIN_FREE_RANGE_M && self.free_line(here_at, *at))
        });
        if let Some((anchor, at, d)) = reachable.cloned() {
            let how = if d <= AT_REGION_M {
                format!("standing {d:.1} m from it")
            } else {
                format!("{:.1} m of observed free space", dist(here_at, at))
            };
            self.end_join(robot, format!("joined {here} to {anchor} ({how})"));
            return vec![DeltaOp::AddConnections(vec![Connection::new(here, anchor)])];
        }
        let idle = self.current.is_none() && self.queue.is_empty();
        if self.join.drive.is_some() || !idle || self.join.gave_up {
            return Vec::new();
        }
        if foreign.is_empty() {
            return Vec::new(); // nothing to join yet (no map given)
        }
        let Some((anchor, _, d)) = foreign
            .into_iter()
            .find(|(n, _, _)| !self.join.failed.contains(n))
        else {
            self.join.gave_up = true;
            self.log.push(format!(
                "{here} is not joined to the map and no region of it was reached; waiting for subtasks"
            ));
            return Vec::new();
        };
        let call = BehaviorCall::UgvExploreToNode {
            region_node: anchor.clone(),
            ugv_type: RobotSelector::Robot(self.robot.name.clone()),
        };
        let limit = JOIN_DRIVE_BASE_S + 4.0 * d / self.profile.speeds.nominal.max(0.1);
        self.log.push(format!(
            "{here} is not joined to the map: driving to its nearest region {anchor} ({d:.1} m, at most {limit:.0} s)"
        ));
        self.join.drive = Some((anchor, Execution::new(0, call, now, Some(limit))));
        Vec::new()
    }

    /// The robot is joined: any drive of its own ends.
    fn end_join(&mut self, robot: &mut dyn RobotInterface, why: String) {
        self.join.done = true;
        if self.join.drive.take().is_some() {
            let _ = robot.stop();
        }
        self.log.push(why);
    }

    /// Steps the drive to the given graph while no subtask runs; returns its edits.
    fn step_join_drive(&mut self, robot: &mut dyn RobotInterface) -> Vec<DeltaOp> {
        let Some((target, mut exec)) = self.join.drive.take() else {
            return Vec::new();
        };
        if self.current.is_some() {
            // A subtask takes over the robot.
            exec.abort(robot, FailureReason::Preempted);
            return Vec::new();
        }
        let now = robot.time();
        let step = exec.step(robot, &self.map, &self.context(now));
        match step.finished {
            Some(f) => {
                if !f.success {
                    self.log.push(format!(
                        "drive to {target} to join the map ended: {}",
                        f.reason
                            .map_or_else(|| "no reason".into(), |r| r.to_string())
                    ));
                    self.join.failed.insert(target);
                }
            }
            None => self.join.drive = Some((target, exec)),
        }
        step.ops
    }

    fn context(&self, now: f64) -> Context<'_> {
        Context {
            robot: self.robot.clone(),
            nominal_speed: self.profile.speeds.nominal,
            sightings: &self.sightings,
            map_time: self.map_time(now),
        }
    }

    /// Now on the clock of the map's times: the robot's sensor clock, the newest header
    /// stamp of its messages in seconds (ROS time on ROS 2, the world's time in the
    /// simulator), which the pipeline's regions and objects carry as their first and last
    /// seen; the robot time `now` until a stamped message arrived.
    fn map_time(&self, now: f64) -> f64 {
        if self.last_stamp_ns > 0 {
            self.last_stamp_ns as f64 * 1e-9
        } else {
            now
        }
    }

    /// One control step after the robot advanced: track regions, run the subtask, emit a
    /// batch of what changed, an outcome when it ended, heartbeats and resends when due.
    pub fn tick(&mut self, robot: &mut dyn RobotInterface) -> Result<(), AgentError> {
        let now = robot.time();
        self.perceive(robot, now)?;
        let mut frame = std::mem::take(&mut self.frame);
        if self.profile.slam.is_some() {
            let map_from_odom =
                mapping::ugv::slam::Pose2::from_isometry(&self.pipeline.map_from_odom());
            if let Some(line) = frame.follow(map_from_odom, robot) {
                self.log.push(line);
            }
        }
        let done = self.act(&mut InMap::new(robot, &mut frame), now);
        self.frame = frame;
        done
    }

    /// `map ← odom` and the goals sent again after it moved (see [`MapFrame`]).
    pub fn map_frame(&self) -> &MapFrame {
        &self.frame
    }

    /// One tick's work in the map frame: the driven path's regions, the UAV's overhead
    /// frames, joining the map, the subtask queue and its execution, heartbeats, resends.
    fn act(&mut self, robot: &mut dyn RobotInterface, now: f64) -> Result<(), AgentError> {
        let pose = robot.pose();
        let mut ops = match pose {
            Some(p) if self.robot.platform.is_ground() => self.track(p, now),
            _ => Vec::new(),
        };
        // The UAV maps while it flies a subtask (the planner's first round sees the prior
        // map only, as in the paper); frames taken while it waits are dropped.
        if self.uav_mapper.is_some()
            && let Some(frame) = robot.take_overhead()
            && self.current.is_some()
        {
            self.map_overhead(&frame, now)?;
        }
        if let Some(p) = pose
            && self.robot.platform.is_ground()
            && !self.join.done
        {
            self.emit(std::mem::take(&mut ops), now, None)?;
            ops = self.join_step(robot, [p.x, p.y], now);
        }
        // Tracked edits first, so the execution sees them.
        if !ops.is_empty() {
            let subtask = self.current.as_ref().map(|r| r.subtask.id);
            if let Some(seq) = self.emit(std::mem::take(&mut ops), now, subtask)?
                && let Some(r) = &mut self.current
            {
                r.batches.push(seq);
            }
        }
        // A subtask that comes while the robot drives to join the given graph waits for the
        // drive (bounded by its time limit): its path can only be planned from a joined
        // region.
        if let Some((anchor, _)) = &self.join.drive
            && let Some(next) = self.queue.front()
            && !self.join.held
        {
            self.join.held = true;
            self.log.push(format!(
                "subtask #{} waits until the robot has joined the map (driving to {anchor})",
                next.id
            ));
        }
        if self.current.is_none()
            && self.join.drive.is_none()
            && let Some(subtask) = self.queue.pop_front()
        {
            match BehaviorCall::parse(&subtask.call) {
                Ok(BehaviorCall::SetLabels { labels, .. }) => {
                    let f = match self.set_vocabulary(&labels, robot) {
                        Ok(()) => Finished {
                            success: true,
                            reason: None,
                            answer: Some(format!("looking for {}", self.labels.join(", "))),
                        },
                        Err(e) => Finished {
                            success: false,
                            reason: Some(FailureReason::Other {
                                message: format!("labels {labels:?}: {e}"),
                            }),
                            answer: None,
                        },
                    };
                    self.finish(subtask, f, Vec::new(), now)?;
                }
                Ok(call) => {
                    let exec = Execution::new(subtask.id, call, now, subtask.deadline_s);
                    self.tracker.arrived = None;
                    self.current = Some(Running {
                        subtask,
                        exec,
                        batches: Vec::new(),
                    });
                }
                Err(e) => {
                    let f = Finished {
                        success: false,
                        reason: Some(FailureReason::Other {
                            message: e.to_string(),
                        }),
                        answer: None,
                    };
                    self.finish(subtask, f, Vec::new(), now)?;
                }
            }
        }
        let drive = self.step_join_drive(robot);
        self.emit(drive, now, None)?;
        if let Some(mut running) = self.current.take() {
            let step = running.exec.step(robot, &self.map, &self.context(now));
            if let Some(seq) = self.emit(step.ops, now, Some(running.subtask.id))? {
                running.batches.push(seq);
            }
            match step.finished {
                Some(f) => {
                    // Where the behavior ended, reported before its outcome (same link,
                    // same order), so the basestation never closes a mission on a pose
                    // up to a heartbeat period old.
                    self.tracker.arrived = f
                        .success
                        .then(|| running.exec.call.target_node())
                        .flatten()
                        .filter(|n| self.map.node(n).is_some_and(|n| n.kind == NodeKind::Region))
                        .map(str::to_string);
                    self.next_heartbeat = now + self.timing.heartbeat;
                    self.heartbeat(now, pose.unwrap_or_default(), activity(Some(&running)));
                    self.finish(running.subtask, f, running.batches, now)?
                }
                None => self.current = Some(running),
            }
        }
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + self.timing.heartbeat;
            let doing = activity(self.current.as_ref());
            self.heartbeat(now, pose.unwrap_or_default(), doing);
        }
        for stream in Stream::ALL {
            let due: Vec<(u64, Vec<u8>)> = self
                .outbox
                .unacked(stream)
                .filter(|(seq, _)| {
                    self.sent_at
                        .get(&(stream, *seq))
                        .is_none_or(|t| now - t >= self.timing.resend_after)
                })
                .take(self.timing.resend_max)
                .map(|(s, b)| (s, b.to_vec()))
                .collect();
            for (seq, bytes) in due {
                self.resend(stream, seq, bytes, now);
            }
        }
        Ok(())
    }

    /// Sends a heartbeat (every tenth after an announce) saying what the robot is `doing`.
    fn heartbeat(&mut self, now: f64, pose: Pose2, doing: Activity) {
        if self.heartbeats.is_multiple_of(10) {
            let announce = to_basestation::Message::Announce(Announce {
                robot: self.robot.name.clone(),
                platform: self.robot.platform,
                capabilities: self.robot.capabilities.clone(),
                sensors: self.profile.sensors.clone(),
                boot: self.boot,
            });
            self.send(&announce);
        }
        self.heartbeats += 1;
        let (subtask, call, progress, state) = doing;
        // The region the robot stands at: the goal region of the subtask it last finished,
        // else the one it last entered, while it is still there; else the nearest. "There"
        // is as near as a finished navigation accepts, so a robot that arrived is reported
        // at its goal even where a region of its own lies nearer.
        let near = |r: &String| {
            self.map.node(r).is_some_and(|n| {
                dist([n.position.x, n.position.y], [pose.x, pose.y]) <= ARRIVED_WITHIN_M
            })
        };
        let at = self.tracker.arrived.clone().filter(near);
        let region = at
            .or_else(|| self.tracker.location.clone().filter(near))
            .or_else(|| {
                self.map
                    .nearest_region(pose.x, pose.y)
                    .filter(|(_, d)| *d <= ARRIVED_WITHIN_M)
                    .map(|(n, _)| n.name.clone())
            });
        let hb = to_basestation::Message::Heartbeat(Heartbeat {
            robot: self.robot.name.clone(),
            boot: self.boot,
            stamp: now,
            pose,
            region,
            state,
            subtask,
            call,
            progress,
            queued: self.queue.len() as u32,
            last_delta_seq: self.outbox.next_seq(Stream::Deltas) - 1,
            unacked: [
                self.outbox.len(Stream::Deltas) as u64,
                self.outbox.len(Stream::Outcomes) as u64,
            ],
        });
        self.send(&hb);
    }
}

/// What a heartbeat says the robot is doing: subtask id, call, progress, state.
type Activity = (Option<u64>, Option<String>, f64, AgentState);

/// The [`Activity`] of `running`, the subtask the robot runs or has just ended (idle
/// without one).
fn activity(running: Option<&Running>) -> Activity {
    match running {
        Some(r) => (
            Some(r.subtask.id),
            Some(r.subtask.call.clone()),
            r.exec.progress(),
            AgentState::Busy,
        ),
        None => (None, None, 0.0, AgentState::Idle),
    }
}

/// The robot's default vocabulary: the profile's `ros2.labels`, else the pipeline's.
fn default_labels(profile: &AgentProfile) -> Vec<String> {
    if profile.ros2.labels.is_empty() {
        DEFAULT_LABELS.iter().map(|l| l.to_string()).collect()
    } else {
        profile.ros2.labels.clone()
    }
}

/// The onboard pipeline of `profile`'s robot in boot `boot`: regions and objects named
/// `<robot>_b<boot>_…`, outdoor free-space settings (20 cm cells, 10 m of scan), the
/// profile's 2D SLAM on planar scans when it has one, camera frames offered for detection
/// every `ros2.detection_period_s`.
fn pipeline_config(profile: &AgentProfile, boot: u64, sensor_height: f64) -> PipelineConfig {
    let prefix = format!("{}_b{boot}", profile.name);
    PipelineConfig {
        profile: RobotProfile {
            robot: prefix.clone(),
            node_spacing: profile.region_spacing.max(1.0),
            max_speed: profile.speeds.max * 2.0 + 1.0,
            sensor_height,
            publish_period: 2.0,
            // Outdoor sites: 20 cm cells, 10 m of scan (a quarter of the default's work).
            cell_size: 0.2,
            max_range: 10.0,
            place_range: 5.0,
            update_period: 1.0,
            slam: profile.slam.clone(),
            ..RobotProfile::default()
        },
        labels: default_labels(profile),
        objects: MapperConfig {
            name_prefix: prefix,
            ..MapperConfig::default()
        },
        detection_period: profile.ros2.detection_period_s,
        ..PipelineConfig::default()
    }
}
