//! A mission as a state machine on plain messages: the common map (delta batches from every
//! agent, acknowledged, on top of the prior), the plan's subtasks and their states,
//! assignment rounds, deadlines and silence (a subtask with no heartbeat or outcome by its
//! deadline fails with that reason — the paper's real-world failure was silence taken as
//! success), refinement rounds, and the final answer. Every input and decision is an
//! [`Event`] handed to an [`EventSink`] (the durable log) before it takes effect, so a
//! restarted basestation replays the log and resumes without dispatching any subtask twice.
//! No I/O: the caller passes the sink in, moves the messages and shows the warnings.

use std::collections::BTreeMap;

use behaviors::{BehaviorCall, FailureReason, Outcome};
use protocol::to_agent::{self, Ack, Mode};
use protocol::{Stream, to_basestation};
use semantic_map::{DeltaBatch, MapReplica, Receipt, SameObjectRule, SemanticMap};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dispatch::assign_round;
use crate::plan::{PlannerOutput, plan_from_output};
use crate::team::TeamMember;
use crate::validate::candidates;

/// Everything the mission log records, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A message from an agent, as received.
    Inbound {
        /// Mission time, seconds.
        at: f64,
        /// The message.
        message: to_basestation::Message,
    },
    /// A planning round's output.
    Planned {
        /// Mission time.
        at: f64,
        /// The planner's output.
        output: PlannerOutput,
    },
    /// A subtask sent to a robot.
    Dispatched {
        /// Mission time.
        at: f64,
        /// Subtask id.
        subtask: u64,
        /// The robot.
        robot: String,
        /// The robot's boot when it was sent (the latest heard; `None` if none was).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        boot: Option<u64>,
    },
    /// A dispatched subtask its robot no longer has: a heartbeat from another boot than
    /// the one it was sent to, idle, not showing it, with every outcome acknowledged (so it
    /// did not finish). The subtask ends as preempted and its call is queued again as the
    /// new subtask `replacement` (a new id: the lost one may have started before the
    /// restart, so it is never sent again).
    Lost {
        /// Mission time.
        at: f64,
        /// The lost subtask's id.
        subtask: u64,
        /// The boot that no longer has it.
        boot: u64,
        /// Id of the subtask that replaces it.
        replacement: u64,
    },
    /// A ready subtask that no responsive robot is capable of (every robot its selector and
    /// capabilities admit is presumed failed, or there is none): it fails, and the planner
    /// refines.
    Unassignable {
        /// Mission time.
        at: f64,
        /// Subtask id.
        subtask: u64,
        /// Why (the robots and what rules each out).
        reason: String,
    },
    /// What a robot's snapshot added to the common map (closing a gap in its delta stream
    /// that resend requests did not heal). Logged instead of the snapshot itself: a batch
    /// of the robot's stream up to `batch.seq`.
    Adopted {
        /// Mission time.
        at: f64,
        /// The robot.
        robot: String,
        /// What the snapshot adds; `seq` is the stream position it covers.
        batch: DeltaBatch,
    },
    /// A subtask declared failed for silence.
    Silent {
        /// Mission time.
        at: f64,
        /// Subtask id.
        subtask: u64,
        /// Seconds without word.
        for_s: f64,
    },
}

/// Why the mission could not take an input.
#[derive(Debug, Error)]
pub enum MissionError {
    /// The event sink refused an event, so the mission did not apply it (a restart would
    /// not replay it).
    #[error("{event} event not recorded, so not applied: {source}")]
    NotRecorded {
        /// The event's kind (`inbound`, `planned`, `dispatched`, …).
        event: &'static str,
        /// The sink's error.
        source: std::io::Error,
    },
}

impl Event {
    /// The event's kind, as its `event` tag in the log.
    pub fn kind(&self) -> &'static str {
        match self {
            Event::Inbound { .. } => "inbound",
            Event::Planned { .. } => "planned",
            Event::Dispatched { .. } => "dispatched",
            Event::Lost { .. } => "lost",
            Event::Unassignable { .. } => "unassignable",
            Event::Adopted { .. } => "adopted",
            Event::Silent { .. } => "silent",
        }
    }
}

/// Where a mission's events go before they take effect: the durable log a restarted
/// basestation replays ([`crate::event_log::EventLog`]), or anything else that keeps them.
pub trait EventSink {
    /// Records one event; an error means it was not recorded.
    fn append(&mut self, event: &Event) -> std::io::Result<()>;
}

/// Keeps events in memory (a mission that need not survive a restart, tests).
impl EventSink for Vec<Event> {
    fn append(&mut self, event: &Event) -> std::io::Result<()> {
        self.push(event.clone());
        Ok(())
    }
}

/// What one planning round needs to know.
pub struct PlanRequest<'a> {
    /// The mission text.
    pub mission: &'a str,
    /// The team.
    pub team: &'a [TeamMember],
    /// The common map now.
    pub map: &'a SemanticMap,
    /// Rendered map updates since the last round.
    pub updates: Vec<String>,
    /// Outcome lines so far.
    pub outcomes: Vec<String>,
    /// Answers gathered so far.
    pub answers: Vec<String>,
    /// All tasks planned so far (call strings).
    pub planned: Vec<String>,
    /// Robot → region.
    pub locations: &'a BTreeMap<String, String>,
    /// Round number (0 = first).
    pub round: usize,
    /// Call strings of failed subtasks.
    pub failed: Vec<String>,
    /// Subtasks still pending or running (a planner should not declare the mission complete
    /// while some are).
    pub running: usize,
    /// Robots presumed failed: their subtask failed for silence and nothing was heard from
    /// them since (plan no new work for them).
    pub unavailable: Vec<String>,
}

/// A subtask generator (the offline planner, or an LLM with validation).
pub trait Planner {
    /// One round of the paper's output.
    fn plan(&mut self, request: &PlanRequest) -> PlannerOutput;
}

impl Planner for crate::offline::OfflinePlanner {
    fn plan(&mut self, r: &PlanRequest) -> PlannerOutput {
        let state = crate::offline::PlanningState {
            planned: r.planned.clone(),
            outcomes: r.outcomes.clone(),
            answers: r.answers.clone(),
            round: r.round,
            failed: r.failed.clone(),
            running: r.running,
            unavailable: r.unavailable.clone(),
        };
        crate::offline::OfflinePlanner::plan(self, r.mission, r.team, r.map, &state)
    }
}

/// Where a subtask stands.
#[derive(Debug, Clone, PartialEq)]
pub enum SubtaskState {
    /// Waiting for its prerequisites or a robot.
    Pending,
    /// Sent to a robot at a time.
    Dispatched {
        /// The robot.
        robot: String,
        /// When.
        at: f64,
    },
    /// Finished.
    Done(Outcome),
}

/// One subtask of the mission.
#[derive(Debug, Clone, PartialEq)]
pub struct Subtask {
    /// Id (unique per mission).
    pub id: u64,
    /// The call.
    pub call: BehaviorCall,
    /// Ids of prerequisites.
    pub after: Vec<u64>,
    /// Its state.
    pub state: SubtaskState,
}

/// Settings of a mission.
#[derive(Debug, Clone)]
pub struct MissionConfig {
    /// The mission text.
    pub mission: String,
    /// Seconds a subtask may run before it is failed as silent (no outcome).
    pub deadline_s: f64,
    /// Seconds without a heartbeat from a busy robot before its subtask fails as silent.
    pub silence_s: f64,
    /// Planning rounds at most; the mission ends with a summary after them.
    pub max_rounds: usize,
    /// Seconds after a subtask was sent (or sent again) before a heartbeat that does not
    /// show it counts: the subtask is then sent again (same boot: the agent never got it)
    /// or replaced by a new one (another boot: it was lost in a restart).
    pub redeliver_after_s: f64,
    /// Seconds a ready subtask may wait while the map gives no robot a way to its target
    /// before it fails (the planner then refines, as after any failure).
    pub unreachable_s: f64,
}

impl MissionConfig {
    /// Defaults: 15 min per subtask, 60 s of silence, 10 rounds, redelivery checked 10 s
    /// after sending, 5 min of waiting for a way to an unreachable target.
    pub fn new(mission: impl Into<String>) -> Self {
        MissionConfig {
            mission: mission.into(),
            deadline_s: 900.0,
            silence_s: 60.0,
            max_rounds: 10,
            redeliver_after_s: 10.0,
            unreachable_s: 300.0,
        }
    }
}

/// What the latest heartbeat of a robot said about its work.
#[derive(Debug, Clone, Copy)]
struct Beat {
    /// Mission time of receipt.
    at: f64,
    boot: u64,
    idle: bool,
    subtask: Option<u64>,
    queued: u32,
    unacked_outcomes: u64,
}

/// A running mission.
pub struct Mission {
    config: MissionConfig,
    team: Vec<TeamMember>,
    replica: MapReplica,
    subtasks: Vec<Subtask>,
    next_id: u64,
    round: usize,
    last_heard: BTreeMap<String, f64>,
    /// Robots whose subtask failed for silence and that have not been heard from since.
    silent_robots: std::collections::BTreeSet<String>,
    /// Latest boot heard per robot.
    boots: BTreeMap<String, u64>,
    /// Latest heartbeat per robot received by this process (not from the log's replay).
    beats: BTreeMap<String, Beat>,
    /// When each dispatched subtask was last sent (this process).
    sent_at: BTreeMap<u64, f64>,
    /// The boot each dispatched subtask was sent to.
    sent_to_boot: BTreeMap<u64, Option<u64>>,
    /// Subtasks lost in a restart (and replaced): not failures for the planner.
    lost: std::collections::BTreeSet<u64>,
    redelivered: u64,
    locations: BTreeMap<String, String>,
    outcome_seqs: BTreeMap<String, u64>,
    updates: Vec<DeltaBatch>,
    outcomes: Vec<String>,
    answers: Vec<String>,
    answer: Option<String>,
    needs_plan: bool,
    warnings: Vec<String>,
    /// When each ready subtask was first found unreachable for every robot (not logged: a
    /// resumed mission starts the wait again).
    unreachable_since: BTreeMap<u64, f64>,
    log: Option<Box<dyn EventSink + Send>>,
}

impl Mission {
    /// A new mission on a prior map, logging to `log` if given.
    pub fn new(
        config: MissionConfig,
        team: Vec<TeamMember>,
        prior: SemanticMap,
        log: Option<Box<dyn EventSink + Send>>,
    ) -> Self {
        Mission {
            config,
            team,
            replica: MapReplica::new(prior),
            subtasks: Vec::new(),
            next_id: 1,
            round: 0,
            last_heard: BTreeMap::new(),
            silent_robots: Default::default(),
            boots: BTreeMap::new(),
            beats: BTreeMap::new(),
            sent_at: BTreeMap::new(),
            sent_to_boot: BTreeMap::new(),
            lost: Default::default(),
            redelivered: 0,
            locations: BTreeMap::new(),
            outcome_seqs: BTreeMap::new(),
            updates: Vec::new(),
            outcomes: Vec::new(),
            answers: Vec::new(),
            answer: None,
            needs_plan: true,
            warnings: Vec::new(),
            unreachable_since: BTreeMap::new(),
            log,
        }
    }

    /// Resumes from the events of its log: replays them (no messages are produced by the
    /// replay), then records to `log`. A subtask the log has out is sent again by
    /// [`Mission::step`] only after a fresh heartbeat of its robot shows it does not have it
    /// — with the same id to the boot it was sent to (which never got it), as a new subtask
    /// otherwise (`Lost`). So no subtask id ever runs in two boots, or twice in one.
    pub fn resume(
        config: MissionConfig,
        team: Vec<TeamMember>,
        prior: SemanticMap,
        events: &[Event],
        log: Box<dyn EventSink + Send>,
    ) -> Mission {
        let mut mission = Mission::new(config, team, prior, None);
        for event in events {
            mission.apply(event);
        }
        mission.log = Some(log);
        // Heartbeats of the replay are stale: redelivery waits for fresh ones.
        mission.beats.clear();
        mission
    }

    /// What the mission noticed and could not use since the last call (a delta batch or a
    /// snapshot the common map rejects), in words, for the caller to show.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Records `event`, then applies it; returns the messages it implies. An event the sink
    /// refuses is not applied: the mission stays what its log replays to.
    fn record(&mut self, event: Event) -> Result<Vec<(String, to_agent::Message)>, MissionError> {
        if let Some(log) = &mut self.log {
            log.append(&event)
                .map_err(|source| MissionError::NotRecorded {
                    event: event.kind(),
                    source,
                })?;
        }
        Ok(self.apply(&event))
    }

    /// Applies an event to the state; returns the messages it implies (acks).
    fn apply(&mut self, event: &Event) -> Vec<(String, to_agent::Message)> {
        let mut out = Vec::new();
        match event {
            Event::Inbound { at, message } => self.apply_inbound(*at, message, &mut out),
            Event::Planned { output, .. } => self.apply_plan(output),
            Event::Adopted { at, robot, batch } => self.adopt(*at, robot, batch, &mut out),
            Event::Dispatched {
                at,
                subtask,
                robot,
                boot,
            } => {
                if let Some(s) = self.subtasks.iter_mut().find(|s| s.id == *subtask) {
                    s.state = SubtaskState::Dispatched {
                        robot: robot.clone(),
                        at: *at,
                    };
                    self.sent_to_boot.insert(*subtask, *boot);
                }
            }
            Event::Lost {
                subtask,
                boot,
                replacement,
                ..
            } => self.replace_lost(*subtask, *boot, *replacement),
            Event::Unassignable {
                subtask, reason, ..
            } => {
                if let Some(s) = self.subtasks.iter().find(|s| s.id == *subtask)
                    && s.state == SubtaskState::Pending
                {
                    let outcome = Outcome::failure(
                        *subtask,
                        "",
                        &s.call.to_string(),
                        FailureReason::Other {
                            message: reason.clone(),
                        },
                    );
                    self.finish(*subtask, outcome);
                }
            }
            Event::Silent { subtask, for_s, .. } => {
                if let Some(s) = self.subtasks.iter().find(|s| s.id == *subtask)
                    && let SubtaskState::Dispatched { robot, .. } = &s.state
                {
                    self.silent_robots.insert(robot.clone());
                    let outcome = Outcome::failure(
                        *subtask,
                        robot,
                        &s.call.to_string(),
                        FailureReason::Silent { for_s: *for_s },
                    );
                    self.finish(*subtask, outcome);
                }
            }
        }
        out
    }

    /// A message from a robot: it is alive; its announce, heartbeat, deltas or outcome.
    fn apply_inbound(
        &mut self,
        at: f64,
        message: &to_basestation::Message,
        out: &mut Vec<(String, to_agent::Message)>,
    ) {
        let robot = message.robot().to_string();
        self.last_heard.insert(robot.clone(), at);
        self.silent_robots.remove(&robot);
        match message {
            to_basestation::Message::Announce(a) => {
                self.boots.insert(robot.clone(), a.boot);
            }
            // Snapshots are logged as `Adopted` (see `receive`).
            to_basestation::Message::Snapshot(_) => {}
            to_basestation::Message::Heartbeat(h) => {
                if let Some(region) = &h.region {
                    self.locations.insert(robot.clone(), region.clone());
                }
                self.boots.insert(robot.clone(), h.boot);
                self.beats.insert(
                    robot.clone(),
                    Beat {
                        at,
                        boot: h.boot,
                        idle: h.state == to_basestation::AgentState::Idle,
                        subtask: h.subtask,
                        queued: h.queued,
                        unacked_outcomes: h.unacked[1],
                    },
                );
            }
            to_basestation::Message::Deltas(envelope) => {
                let batch = envelope.batch.clone();
                match self.replica.receive(batch.clone()) {
                    Ok(Receipt::Applied { .. }) => self.updates.push(batch),
                    Ok(Receipt::Gap {
                        first_missing,
                        last_missing,
                    }) => out.push((
                        robot.clone(),
                        to_agent::Message::Resend {
                            stream: Stream::Deltas,
                            from: first_missing,
                            to: last_missing,
                        },
                    )),
                    Ok(_) => {}
                    Err(e) => self.warnings.push(format!("rejected {e}")),
                }
                if let Some(location) = self.replica.map().robot_location(&robot) {
                    self.locations.insert(robot.clone(), location.to_string());
                }
                let up_to = self.replica.applied_seq(&robot);
                out.push((
                    robot,
                    to_agent::Message::Ack(Ack {
                        stream: Stream::Deltas,
                        up_to,
                    }),
                ));
            }
            to_basestation::Message::Outcome(report) => {
                let next = self.outcome_seqs.get(&robot).copied().unwrap_or(0) + 1;
                if report.seq == next {
                    self.outcome_seqs.insert(robot.clone(), report.seq);
                    self.finish(report.subtask, report.outcome());
                }
                let up_to = self.outcome_seqs.get(&robot).copied().unwrap_or(0);
                out.push((
                    robot,
                    to_agent::Message::Ack(Ack {
                        stream: Stream::Outcomes,
                        up_to,
                    }),
                ));
            }
        }
    }

    /// A planning round's output: its subtasks join the DAG, its answer ends the mission.
    fn apply_plan(&mut self, output: &PlannerOutput) {
        self.round += 1;
        self.needs_plan = false;
        self.updates.clear();
        if !output.mission_answer.trim().is_empty() {
            self.answer = Some(output.mission_answer.trim().to_string());
        }
        if let Ok(plan) = plan_from_output(output) {
            let first = self.next_id;
            for (i, call) in plan.tasks.iter().enumerate() {
                let after = plan
                    .dependencies
                    .iter()
                    .filter(|(_, d)| *d == i)
                    .map(|(p, _)| first + *p as u64)
                    .collect();
                self.subtasks.push(Subtask {
                    id: first + i as u64,
                    call: call.clone(),
                    after,
                    state: SubtaskState::Pending,
                });
            }
            self.next_id += plan.tasks.len() as u64;
        }
        if self.round >= self.config.max_rounds && self.answer.is_none() {
            self.answer = Some(format!(
                "Stopped after {} planning rounds. {}",
                self.round,
                self.summary()
            ));
        }
    }

    /// A robot's snapshot batch merged into the common map.
    fn adopt(
        &mut self,
        at: f64,
        robot: &str,
        batch: &DeltaBatch,
        out: &mut Vec<(String, to_agent::Message)>,
    ) {
        self.last_heard.insert(robot.to_string(), at);
        self.silent_robots.remove(robot);
        let mut merged = self.replica.snapshot();
        match merged.map.apply(batch) {
            Ok(_) => {
                merged.seqs.insert(robot.to_string(), batch.seq);
                self.replica.resync(merged);
                self.updates.push(batch.clone());
                if let Some(location) = self.replica.map().robot_location(robot) {
                    self.locations
                        .insert(robot.to_string(), location.to_string());
                }
                out.push((
                    robot.to_string(),
                    to_agent::Message::Ack(Ack {
                        stream: Stream::Deltas,
                        up_to: batch.seq,
                    }),
                ));
            }
            Err(e) => self
                .warnings
                .push(format!("snapshot of {robot} not adopted: {e}")),
        }
    }

    /// A subtask lost with its robot's restart fails and a new id runs the same call.
    fn replace_lost(&mut self, subtask: u64, boot: u64, replacement: u64) {
        if let Some(i) = self.subtasks.iter().position(|s| s.id == subtask)
            && let SubtaskState::Dispatched { robot, .. } = &self.subtasks[i].state
        {
            let s = &self.subtasks[i];
            let outcome = Outcome::failure(
                s.id,
                robot,
                &s.call.to_string(),
                FailureReason::Other {
                    message: format!(
                        "lost when {robot} restarted (boot {boot}); replaced by #{replacement}"
                    ),
                },
            );
            let replaced = Subtask {
                id: replacement,
                call: s.call.clone(),
                after: s.after.clone(),
                state: SubtaskState::Pending,
            };
            self.outcomes.push(outcome.render());
            self.subtasks[i].state = SubtaskState::Done(outcome);
            self.lost.insert(subtask);
            // What waited for the lost subtask waits for its replacement.
            for other in &mut self.subtasks {
                for p in &mut other.after {
                    if *p == subtask {
                        *p = replacement;
                    }
                }
            }
            self.subtasks.push(replaced);
            self.next_id = self.next_id.max(replacement + 1);
        }
    }

    /// What a robot's snapshot adds over the common map (its nodes, edges, attributes and
    /// own location; nothing is removed, so other robots' newer edits stay), when the
    /// snapshot covers more of its delta stream than the replica has applied.
    fn snapshot_batch(
        &self,
        robot: &str,
        snapshot: &semantic_map::MapSnapshot,
    ) -> Option<DeltaBatch> {
        let theirs = snapshot.seqs.get(robot).copied()?;
        let ours = self.replica.applied_seq(robot);
        if theirs <= ours {
            return None;
        }
        let mut batch =
            semantic_map::diff::diff(self.replica.map(), &snapshot.map, robot, theirs, 0.0);
        batch.ops.retain(|op| match op {
            semantic_map::DeltaOp::RemoveNodes(_) | semantic_map::DeltaOp::RemoveConnections(_) => {
                false
            }
            semantic_map::DeltaOp::UpdateRobotLocation { robot: Some(r), .. } => r == robot,
            _ => true,
        });
        Some(batch)
    }

    fn finish(&mut self, subtask: u64, outcome: Outcome) {
        let Some(s) = self.subtasks.iter_mut().find(|s| s.id == subtask) else {
            return;
        };
        if matches!(s.state, SubtaskState::Done(_)) {
            return;
        }
        self.outcomes.push(outcome.render());
        if let Some(answer) = &outcome.answer {
            self.answers.push(format!("{}: {answer}", outcome.call));
        }
        if !outcome.success {
            self.needs_plan = true;
        }
        s.state = SubtaskState::Done(outcome);
    }

    fn subtask_message(&self, s: &Subtask) -> to_agent::Message {
        to_agent::Message::Subtask(to_agent::Subtask {
            id: s.id,
            call: s.call.to_string(),
            deadline_s: Some(self.config.deadline_s),
            mode: Mode::Queue,
        })
    }

    /// Takes one message from an agent; returns the replies (acks, resend requests). A
    /// message that cannot be recorded is not taken (no reply: the agent sends it again).
    pub fn receive(
        &mut self,
        now: f64,
        message: to_basestation::Message,
    ) -> Result<Vec<(String, to_agent::Message)>, MissionError> {
        if let to_basestation::Message::Snapshot(reply) = &message {
            let robot = reply.robot.clone();
            return match self.snapshot_batch(&robot, &reply.snapshot) {
                Some(batch) => self.record(Event::Adopted {
                    at: now,
                    robot,
                    batch,
                }),
                None => Ok(Vec::new()),
            };
        }
        self.record(Event::Inbound { at: now, message })
    }

    /// Advances the mission at time `now`: silent subtasks fail, a planning round runs when
    /// needed, ready subtasks go to free robots. Returns the messages to send. An event that
    /// cannot be recorded ends the step with the error, unapplied; what was recorded before
    /// it stands (a subtask recorded as dispatched but not sent is sent again once its
    /// robot's heartbeat shows it lacks it).
    pub fn step(
        &mut self,
        now: f64,
        planner: &mut dyn Planner,
    ) -> Result<Vec<(String, to_agent::Message)>, MissionError> {
        let mut out = Vec::new();
        if self.answer.is_some() {
            return Ok(out);
        }
        self.fail_silent(now)?;
        self.redeliver(now, &mut out)?;
        self.fail_unassignable(now)?;
        self.drop_orphans();
        self.plan_if_needed(now, planner)?;
        if self.answer.is_none() {
            self.dispatch_ready(now, &mut out)?;
        }
        Ok(out)
    }

    /// Silence: a dispatched subtask past its deadline, or whose robot stopped talking.
    fn fail_silent(&mut self, now: f64) -> Result<(), MissionError> {
        let silent: Vec<(u64, f64)> = self
            .subtasks
            .iter()
            .filter_map(|s| match &s.state {
                SubtaskState::Dispatched { robot, at } => {
                    let heard = self.last_heard.get(robot).copied().unwrap_or(*at).max(*at);
                    if now - heard > self.config.silence_s {
                        Some((s.id, now - heard))
                    } else if now - at > self.config.deadline_s + self.config.silence_s {
                        Some((s.id, now - at))
                    } else {
                        None
                    }
                }
                _ => None,
            })
            .collect();
        for (subtask, for_s) in silent {
            self.record(Event::Silent {
                at: now,
                subtask,
                for_s,
            })?;
        }
        Ok(())
    }

    /// Delivery: a dispatched subtask that a heartbeat received long enough after it was
    /// sent does not show (idle, nothing queued, every outcome acknowledged, so it did not
    /// finish either). The same boot never got it: send it again, same id (an agent
    /// ignores ids it has). Another boot may have started it before dying: replace it by
    /// a new subtask, so that no id runs twice.
    fn redeliver(
        &mut self,
        now: f64,
        out: &mut Vec<(String, to_agent::Message)>,
    ) -> Result<(), MissionError> {
        let undelivered: Vec<(u64, String, Option<u64>, u64)> = self
            .subtasks
            .iter()
            .filter_map(|s| match &s.state {
                SubtaskState::Dispatched { robot, at } => {
                    let beat = self.beats.get(robot)?;
                    let sent = self.sent_at.get(&s.id).copied().unwrap_or(*at);
                    let shows = beat.subtask == Some(s.id) || beat.queued > 0 || !beat.idle;
                    (beat.at >= sent + self.config.redeliver_after_s
                        && !shows
                        && beat.unacked_outcomes == 0)
                        .then(|| {
                            let to = self.sent_to_boot.get(&s.id).copied().flatten();
                            (s.id, robot.clone(), to, beat.boot)
                        })
                }
                _ => None,
            })
            .collect();
        for (id, robot, sent_to, boot) in undelivered {
            if sent_to == Some(boot) {
                if let Some(s) = self.subtasks.iter().find(|s| s.id == id) {
                    out.push((robot, self.subtask_message(s)));
                }
                self.sent_at.insert(id, now);
                self.redelivered += 1;
            } else {
                let replacement = self.next_id;
                self.record(Event::Lost {
                    at: now,
                    subtask: id,
                    boot,
                    replacement,
                })?;
            }
        }
        Ok(())
    }

    /// A ready subtask no responsive robot is capable of fails, so that the planner
    /// refines (instead of it waiting for a robot that is presumed failed).
    fn fail_unassignable(&mut self, now: f64) -> Result<(), MissionError> {
        let responsive: Vec<TeamMember> = self
            .team
            .iter()
            .filter(|m| !self.silent_robots.contains(&m.robot.name))
            .cloned()
            .collect();
        let unassignable: Vec<(u64, String)> = self
            .subtasks
            .iter()
            .filter(|s| {
                s.state == SubtaskState::Pending
                    && s.after.iter().all(|p| {
                        self.subtasks.iter().any(|d| {
                            d.id == *p && matches!(&d.state, SubtaskState::Done(o) if o.success)
                        })
                    })
            })
            .filter_map(|s| {
                let (able, reasons) =
                    candidates(&s.call, &responsive, &self.locations, self.replica.map());
                if !able.is_empty() {
                    self.unreachable_since.remove(&s.id);
                    return None;
                }
                // A robot ruled out only by the map (no path yet) may still take it once the
                // map grows, for `unreachable_s` at most.
                if reasons.iter().any(|r| !r.capability) {
                    let since = *self.unreachable_since.entry(s.id).or_insert(now);
                    if now - since < self.config.unreachable_s {
                        return None;
                    }
                    let why: Vec<String> = reasons.iter().map(|r| r.feedback.clone()).collect();
                    return Some((
                        s.id,
                        format!(
                            "no robot could reach it for {:.0} s ({})",
                            now - since,
                            why.join("; ")
                        ),
                    ));
                }
                let silent: Vec<&str> = self
                    .team
                    .iter()
                    .filter(|m| self.silent_robots.contains(&m.robot.name))
                    .map(|m| m.robot.name.as_str())
                    .collect();
                let why: Vec<String> = reasons.iter().map(|r| r.feedback.clone()).collect();
                Some((
                    s.id,
                    format!(
                        "no responsive robot can run it ({}{})",
                        if silent.is_empty() {
                            String::new()
                        } else {
                            format!("presumed failed: {}; ", silent.join(", "))
                        },
                        if why.is_empty() {
                            "no other robot".to_string()
                        } else {
                            why.join("; ")
                        }
                    ),
                ))
            })
            .collect();
        for (subtask, reason) in unassignable {
            self.record(Event::Unassignable {
                at: now,
                subtask,
                reason,
            })?;
        }
        Ok(())
    }

    /// Drop pending subtasks whose prerequisite failed.
    fn drop_orphans(&mut self) {
        let failed: Vec<u64> = self
            .subtasks
            .iter()
            .filter(|s| matches!(&s.state, SubtaskState::Done(o) if !o.success))
            .map(|s| s.id)
            .collect();
        for s in &mut self.subtasks {
            if s.state == SubtaskState::Pending && s.after.iter().any(|p| failed.contains(p)) {
                let outcome = Outcome::failure(
                    s.id,
                    "",
                    &s.call.to_string(),
                    FailureReason::Other {
                        message: "a prerequisite failed".into(),
                    },
                );
                s.state = SubtaskState::Done(outcome);
            }
        }
    }

    /// A planning round when the planner asked for one or nothing is left to run.
    fn plan_if_needed(&mut self, now: f64, planner: &mut dyn Planner) -> Result<(), MissionError> {
        let active = self
            .subtasks
            .iter()
            .any(|s| !matches!(s.state, SubtaskState::Done(_)));
        if self.needs_plan || !active {
            // The planner sees each physical object once: object nodes of one label that
            // different robots (or a robot and the prior) mapped within the same-object gate
            // are one node, named after its canonical member, which the map also holds.
            let map = self
                .replica
                .map()
                .with_same_objects_merged(&SameObjectRule::default())
                .map;
            let request = PlanRequest {
                mission: &self.config.mission,
                team: &self.team,
                map: &map,
                updates: self
                    .updates
                    .iter()
                    .map(semantic_map::render::render_batch)
                    .collect(),
                outcomes: self.outcomes.clone(),
                answers: self.answers.clone(),
                planned: self.subtasks.iter().map(|s| s.call.to_string()).collect(),
                locations: &self.locations,
                round: self.round,
                // Lost subtasks are not failures: their replacement runs the same call.
                failed: self
                    .subtasks
                    .iter()
                    .filter(|s| {
                        !self.lost.contains(&s.id)
                            && matches!(&s.state, SubtaskState::Done(o) if !o.success)
                    })
                    .map(|s| s.call.to_string())
                    .collect(),
                running: self
                    .subtasks
                    .iter()
                    .filter(|s| !matches!(s.state, SubtaskState::Done(_)))
                    .count(),
                unavailable: self.silent_robots.iter().cloned().collect(),
            };
            let output = planner.plan(&request);
            self.record(Event::Planned { at: now, output })?;
        }
        Ok(())
    }

    /// Dispatch ready subtasks to free robots.
    fn dispatch_ready(
        &mut self,
        now: f64,
        out: &mut Vec<(String, to_agent::Message)>,
    ) -> Result<(), MissionError> {
        let done_ok = |id: &u64, subtasks: &[Subtask]| {
            subtasks
                .iter()
                .any(|s| s.id == *id && matches!(&s.state, SubtaskState::Done(o) if o.success))
        };
        let ready: Vec<usize> = (0..self.subtasks.len())
            .filter(|&i| {
                self.subtasks[i].state == SubtaskState::Pending
                    && self.subtasks[i]
                        .after
                        .iter()
                        .all(|p| done_ok(p, &self.subtasks))
            })
            .collect();
        if ready.is_empty() {
            return Ok(());
        }
        let busy: Vec<&str> = self
            .subtasks
            .iter()
            .filter_map(|s| match &s.state {
                SubtaskState::Dispatched { robot, .. } => Some(robot.as_str()),
                _ => None,
            })
            .collect();
        let free: Vec<String> = self
            .team
            .iter()
            .map(|m| m.robot.name.clone())
            .filter(|n| !busy.contains(&n.as_str()) && !self.silent_robots.contains(n))
            .collect();
        let calls: Vec<BehaviorCall> = self.subtasks.iter().map(|s| s.call.clone()).collect();
        let Ok(round) = assign_round(
            &calls,
            &ready,
            &self.team,
            &free,
            &self.locations,
            self.replica.map(),
            None,
        ) else {
            return Ok(());
        };
        for d in round.dispatched {
            let id = self.subtasks[d.task].id;
            let boot = self.boots.get(&d.robot).copied();
            self.record(Event::Dispatched {
                at: now,
                subtask: id,
                robot: d.robot.clone(),
                boot,
            })?;
            self.sent_at.insert(id, now);
            out.push((d.robot, self.subtask_message(&self.subtasks[d.task])));
        }
        Ok(())
    }

    /// Robots whose delta stream has a gap, with the first sequence number missing.
    pub fn delta_gaps(&self) -> BTreeMap<String, u64> {
        self.replica
            .waiting_for()
            .into_iter()
            .map(|(r, s)| (r.to_string(), s))
            .collect()
    }

    /// The common map with the applied sequence numbers (what agents plan on).
    pub fn map_snapshot(&self) -> semantic_map::MapSnapshot {
        self.replica.snapshot()
    }

    /// Last applied delta sequence number per robot.
    pub fn applied_seqs(&self) -> &BTreeMap<String, u64> {
        self.replica.applied_seqs()
    }

    /// Last applied delta sequence number of `robot` (0 before its first batch).
    pub fn applied_seq(&self, robot: &str) -> u64 {
        self.replica.applied_seq(robot)
    }

    /// Robot → region, as last reported.
    pub fn locations(&self) -> &BTreeMap<String, String> {
        &self.locations
    }

    /// Planning rounds so far.
    pub fn round(&self) -> usize {
        self.round
    }

    /// The team.
    pub fn team(&self) -> &[TeamMember] {
        &self.team
    }

    /// The final answer, once the mission is over.
    pub fn answer(&self) -> Option<&str> {
        self.answer.as_deref()
    }

    /// The subtasks so far.
    pub fn subtasks(&self) -> &[Subtask] {
        &self.subtasks
    }

    /// The common map.
    pub fn map(&self) -> &SemanticMap {
        self.replica.map()
    }

    /// Times a dispatched subtask was sent again, same id, to the boot that never got it.
    pub fn redelivered(&self) -> u64 {
        self.redelivered
    }

    /// Outcome lines so far.
    pub fn outcome_lines(&self) -> &[String] {
        &self.outcomes
    }

    fn summary(&self) -> String {
        if self.answers.is_empty() {
            self.outcomes.join("; ")
        } else {
            self.answers.join(" ")
        }
    }
}
