//! Messages from the basestation to one agent (the key names the robot), and their one
//! encode/decode entry point.
//!
//! | message | key |
//! |---|---|
//! | [`Message::Subtask`], [`Message::Cancel`] | `spine/<robot>/subtasks` |
//! | [`Message::Ack`] | `spine/<robot>/acks` |
//! | [`Message::Labels`] | `spine/<robot>/labels` |
//! | [`Message::SnapshotRequest`], [`Message::Resend`], [`Message::Map`] | `spine/<robot>/requests` |

use semantic_map::MapSnapshot;
use serde::{Deserialize, Serialize};

use crate::Stream;
use crate::keys::Topic;
use crate::wire::{self, DIRECTION_TO_AGENT, DecodeError, finite};

const DIRECTION: &str = "to-agent";

/// How a new subtask relates to the one running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Run after the queued ones.
    Queue,
    /// Stop the running subtask (its outcome: pre-empted), drop the queue, run this now.
    Preempt,
}

/// One behavior call for the robot to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subtask {
    /// Id assigned by the basestation, unique per mission; a repeated id is ignored.
    pub id: u64,
    /// The call string (`ugv_navigate(region_node='road_3')`), parsed by the agent, which
    /// answers a bad one with a failure outcome.
    pub call: String,
    /// Seconds of robot time allowed from when it starts; `None`: no deadline.
    pub deadline_s: Option<f64>,
    /// Queue or pre-empt.
    pub mode: Mode,
}

/// Cumulative acknowledgement: every entry of `stream` with a sequence number `≤ up_to`
/// was received (deltas: applied or held by the replica) and may leave the outbox.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ack {
    /// Which stream.
    pub stream: Stream,
    /// Highest sequence number received without a gap.
    pub up_to: u64,
}

/// A message from the basestation to an agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Run a subtask.
    Subtask(Subtask),
    /// Cancel a subtask, queued or running (outcome: cancelled).
    Cancel {
        /// Its id.
        subtask: u64,
    },
    /// Acknowledge a reliable stream.
    Ack(Ack),
    /// Replace the open-vocabulary labels the detectors look for.
    Labels {
        /// The labels.
        labels: Vec<String>,
    },
    /// Ask for the agent's local map.
    SnapshotRequest {
        /// Request id, echoed in the reply.
        request: u64,
    },
    /// Ask to resend a range of a stream now (after a gap), inclusive.
    Resend {
        /// Which stream.
        stream: Stream,
        /// First sequence number.
        from: u64,
        /// Last sequence number.
        to: u64,
    },
    /// The basestation's merged map, which the agent plans on.
    Map(Box<MapSnapshot>),
}

impl Message {
    /// The topic it travels on.
    pub fn topic(&self) -> Topic {
        match self {
            Message::Subtask(_) | Message::Cancel { .. } => Topic::Subtasks,
            Message::Ack(_) => Topic::Acks,
            Message::Labels { .. } => Topic::Labels,
            Message::SnapshotRequest { .. } | Message::Resend { .. } | Message::Map(_) => {
                Topic::Requests
            }
        }
    }

    fn validate(&self) -> Result<(), DecodeError> {
        let invalid = |problem: String| DecodeError::Invalid {
            direction: DIRECTION,
            problem,
        };
        match self {
            Message::Subtask(s) => {
                if s.call.trim().is_empty() {
                    return Err(invalid(format!("subtask {}: empty call string", s.id)));
                }
                if let Some(d) = s.deadline_s {
                    finite(DIRECTION, "subtask deadline_s", d)?;
                    if d <= 0.0 {
                        return Err(invalid(format!(
                            "subtask {}: deadline_s {d} is not positive",
                            s.id
                        )));
                    }
                }
            }
            Message::Labels { labels } => {
                if let Some(i) = labels.iter().position(|l| l.trim().is_empty()) {
                    return Err(invalid(format!("label {i} is empty")));
                }
            }
            Message::Resend { from, to, .. } if *from == 0 || from > to => {
                return Err(invalid(format!(
                    "resend range {from}..={to} is empty or starts at 0"
                )));
            }
            _ => {}
        }
        Ok(())
    }
}

/// Encodes a message to an agent: `[version, 'A', postcard body]`.
pub fn encode(message: &Message) -> Vec<u8> {
    wire::encode(DIRECTION_TO_AGENT, message)
}

/// Decodes one message to an agent; rejects another version, the other direction, garbage,
/// trailing bytes and out-of-range fields (empty call, non-positive deadline, empty label).
pub fn decode(bytes: &[u8]) -> Result<Message, DecodeError> {
    let message: Message = wire::decode(DIRECTION_TO_AGENT, DIRECTION, bytes)?;
    message.validate()?;
    Ok(message)
}
