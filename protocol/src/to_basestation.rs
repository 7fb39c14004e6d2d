//! Messages from an agent to the basestation, and their one encode/decode entry point.
//!
//! | message | key | delivery |
//! |---|---|---|
//! | [`Message::Announce`] | `spine/<robot>/heartbeat` | on start and every 10 heartbeats |
//! | [`Message::Heartbeat`] | `spine/<robot>/heartbeat` | periodic, latest wins |
//! | [`Message::Deltas`] | `spine/<robot>/deltas` | reliable: outbox until [`crate::to_agent::Ack`] |
//! | [`Message::Outcome`] | `spine/<robot>/outcomes` | reliable: outbox until acknowledged |
//! | [`Message::Snapshot`] | `spine/<robot>/snapshot` | answers a snapshot request |

use behaviors::{Capability, FailureReason, Outcome, Platform};
use semantic_map::{DeltaBatch, MapSnapshot};
use serde::{Deserialize, Serialize};

use crate::Stream;
use crate::keys::{Topic, validate_robot};
use crate::wire::{self, DIRECTION_TO_BASESTATION, DecodeError, finite};

const DIRECTION: &str = "to-basestation";

/// A planar pose in the map frame: metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from east.
    pub yaw: f64,
}

/// Who the robot is: sent when the agent starts (and repeated), so the basestation learns
/// the team without a team file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Announce {
    /// Robot name (`jackal_1`).
    pub robot: String,
    /// Platform.
    pub platform: Platform,
    /// What it can do.
    pub capabilities: Vec<Capability>,
    /// Sensor names from the robot profile (`lidar`, `rgbd`).
    pub sensors: Vec<String>,
    /// Boot counter of the agent (one more after every restart; kept in its state folder).
    pub boot: u64,
}

/// What the agent is doing now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AgentState {
    /// No subtask.
    Idle,
    /// Running a subtask.
    Busy,
}

/// Periodic liveness and progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    /// Robot name.
    pub robot: String,
    /// Boot counter (see [`Announce::boot`]).
    pub boot: u64,
    /// Robot time, seconds (sim time in simulation).
    pub stamp: f64,
    /// Pose in the map frame.
    pub pose: Pose2,
    /// The region the robot is at, when it is at one.
    pub region: Option<String>,
    /// Idle or busy.
    pub state: AgentState,
    /// Id of the subtask being run.
    pub subtask: Option<u64>,
    /// Its call string.
    pub call: Option<String>,
    /// Progress of the current subtask, 0 to 1.
    pub progress: f64,
    /// Subtasks waiting behind the current one.
    pub queued: u32,
    /// Highest delta sequence number created so far.
    pub last_delta_seq: u64,
    /// Entries in the outbox not yet acknowledged, per stream (`[deltas, outcomes]`).
    pub unacked: [u64; 2],
}

/// A delta batch with the wall-clock time it was created (for latency measurement).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeltaEnvelope {
    /// The batch; `batch.seq` is the stream's sequence number.
    pub batch: DeltaBatch,
    /// Creation time, Unix nanoseconds (wall clock of the robot computer).
    pub created_unix_ns: u64,
    /// The subtask it was produced for, if any.
    pub subtask: Option<u64>,
}

/// Why a subtask failed: the wire form of [`behaviors::FailureReason`] (postcard cannot
/// carry internally tagged enums), convertible both ways.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum Reason {
    Blocked { from: String, to: String },
    Unreachable { target: String },
    NotReached { distance_m: f64 },
    Timeout { after_s: f64 },
    Silent { for_s: f64 },
    Cancelled,
    Preempted,
    Capability { missing: String },
    NoVlm,
    Other { message: String },
}

impl From<FailureReason> for Reason {
    fn from(r: FailureReason) -> Self {
        match r {
            FailureReason::Blocked { from, to } => Reason::Blocked { from, to },
            FailureReason::Unreachable { target } => Reason::Unreachable { target },
            FailureReason::NotReached { distance_m } => Reason::NotReached { distance_m },
            FailureReason::Timeout { after_s } => Reason::Timeout { after_s },
            FailureReason::Silent { for_s } => Reason::Silent { for_s },
            FailureReason::Cancelled => Reason::Cancelled,
            FailureReason::Preempted => Reason::Preempted,
            FailureReason::Capability { missing } => Reason::Capability { missing },
            FailureReason::NoVlm => Reason::NoVlm,
            FailureReason::Other { message } => Reason::Other { message },
        }
    }
}

impl From<Reason> for FailureReason {
    fn from(r: Reason) -> Self {
        match r {
            Reason::Blocked { from, to } => FailureReason::Blocked { from, to },
            Reason::Unreachable { target } => FailureReason::Unreachable { target },
            Reason::NotReached { distance_m } => FailureReason::NotReached { distance_m },
            Reason::Timeout { after_s } => FailureReason::Timeout { after_s },
            Reason::Silent { for_s } => FailureReason::Silent { for_s },
            Reason::Cancelled => FailureReason::Cancelled,
            Reason::Preempted => FailureReason::Preempted,
            Reason::Capability { missing } => FailureReason::Capability { missing },
            Reason::NoVlm => FailureReason::NoVlm,
            Reason::Other { message } => FailureReason::Other { message },
        }
    }
}

/// The outcome of one subtask, with its sequence number on the outcomes stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutcomeReport {
    /// Per-robot sequence number of the outcomes stream (from 1).
    pub seq: u64,
    /// Robot time it finished, seconds.
    pub stamp: f64,
    /// Subtask id.
    pub subtask: u64,
    /// Robot name.
    pub robot: String,
    /// Call string.
    pub call: String,
    /// Whether it succeeded.
    pub success: bool,
    /// Why not.
    pub reason: Option<Reason>,
    /// Answer text (VLM answer, region description, refusal feedback).
    pub answer: Option<String>,
    /// Delta sequence numbers produced while running it.
    pub map_batches: Vec<u64>,
}

impl OutcomeReport {
    /// Wraps a behaviors outcome.
    pub fn new(seq: u64, stamp: f64, outcome: Outcome) -> Self {
        OutcomeReport {
            seq,
            stamp,
            subtask: outcome.subtask,
            robot: outcome.robot,
            call: outcome.call,
            success: outcome.success,
            reason: outcome.reason.map(Reason::from),
            answer: outcome.answer,
            map_batches: outcome.map_batches,
        }
    }

    /// The behaviors outcome it carries.
    pub fn outcome(&self) -> Outcome {
        Outcome {
            subtask: self.subtask,
            robot: self.robot.clone(),
            call: self.call.clone(),
            success: self.success,
            reason: self.reason.clone().map(FailureReason::from),
            answer: self.answer.clone(),
            map_batches: self.map_batches.clone(),
        }
    }
}

/// The agent's local map, answering [`crate::to_agent::Message::SnapshotRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotReply {
    /// Robot name.
    pub robot: String,
    /// The request's id.
    pub request: u64,
    /// The map and the sequence numbers it includes.
    pub snapshot: MapSnapshot,
}

/// A message from an agent to the basestation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Who the robot is.
    Announce(Announce),
    /// Liveness and progress.
    Heartbeat(Heartbeat),
    /// A delta batch.
    Deltas(DeltaEnvelope),
    /// A subtask's outcome.
    Outcome(OutcomeReport),
    /// The local map.
    Snapshot(Box<SnapshotReply>),
}

impl Message {
    /// The robot that sent it.
    pub fn robot(&self) -> &str {
        match self {
            Message::Announce(a) => &a.robot,
            Message::Heartbeat(h) => &h.robot,
            Message::Deltas(d) => &d.batch.robot,
            Message::Outcome(o) => &o.robot,
            Message::Snapshot(s) => &s.robot,
        }
    }

    /// The topic it travels on.
    pub fn topic(&self) -> Topic {
        match self {
            Message::Announce(_) | Message::Heartbeat(_) => Topic::Heartbeat,
            Message::Deltas(_) => Topic::Deltas,
            Message::Outcome(_) => Topic::Outcomes,
            Message::Snapshot(_) => Topic::Snapshot,
        }
    }

    /// The reliable stream and sequence number, for messages kept in the outbox.
    pub fn stream_seq(&self) -> Option<(Stream, u64)> {
        match self {
            Message::Deltas(d) => Some((Stream::Deltas, d.batch.seq)),
            Message::Outcome(o) => Some((Stream::Outcomes, o.seq)),
            _ => None,
        }
    }

    /// The full key (`spine/<robot>/<topic>`).
    pub fn key(&self) -> Result<String, crate::KeyError> {
        self.topic().key(self.robot())
    }

    fn validate(&self) -> Result<(), DecodeError> {
        let invalid = |problem: String| DecodeError::Invalid {
            direction: DIRECTION,
            problem,
        };
        validate_robot(self.robot()).map_err(|e| invalid(e.to_string()))?;
        match self {
            Message::Heartbeat(h) => {
                finite(DIRECTION, "heartbeat stamp", h.stamp)?;
                finite(DIRECTION, "heartbeat pose.x", h.pose.x)?;
                finite(DIRECTION, "heartbeat pose.y", h.pose.y)?;
                finite(DIRECTION, "heartbeat pose.yaw", h.pose.yaw)?;
                if !(0.0..=1.0).contains(&h.progress) {
                    return Err(invalid(format!(
                        "heartbeat progress {} is outside 0..1",
                        h.progress
                    )));
                }
            }
            Message::Deltas(d) => {
                finite(DIRECTION, "delta batch stamp", d.batch.stamp)?;
                if d.batch.seq == 0 {
                    return Err(invalid(
                        "delta batch seq 0 (sequence numbers start at 1)".into(),
                    ));
                }
            }
            Message::Outcome(o) => {
                finite(DIRECTION, "outcome stamp", o.stamp)?;
                if o.seq == 0 {
                    return Err(invalid(
                        "outcome seq 0 (sequence numbers start at 1)".into(),
                    ));
                }
                if o.success == o.reason.is_some() {
                    return Err(invalid(format!(
                        "outcome of subtask {}: success={} but reason {}",
                        o.subtask,
                        o.success,
                        if o.reason.is_some() {
                            "given"
                        } else {
                            "missing"
                        }
                    )));
                }
            }
            Message::Announce(_) | Message::Snapshot(_) => {}
        }
        Ok(())
    }
}

/// Encodes a message to the basestation: `[version, 'B', postcard body]`.
pub fn encode(message: &Message) -> Vec<u8> {
    wire::encode(DIRECTION_TO_BASESTATION, message)
}

/// Decodes one message to the basestation; rejects another version, the other direction,
/// garbage, trailing bytes and out-of-range fields (non-finite pose, progress outside 0..1,
/// sequence number 0, bad robot names).
pub fn decode(bytes: &[u8]) -> Result<Message, DecodeError> {
    let message: Message = wire::decode(DIRECTION_TO_BASESTATION, DIRECTION, bytes)?;
    message.validate()?;
    Ok(message)
}
