//! The messages between a robot's agent and the basestation (paper §III, intermittent
//! communication: only the basestation keeps connectivity), one module per direction:
//!
//! - [`to_basestation`]: delta batches, heartbeats (pose, current subtask, progress),
//!   outcomes and map snapshots, sent by the agent;
//! - [`to_agent`]: subtasks with ids and deadlines, cancel/pre-empt, label sets,
//!   acknowledgements and snapshot requests, sent by the basestation;
//! - [`keys`]: the zenoh key expressions (`spine/<robot>/deltas`, …);
//! - [`wire`]: the framing both directions share (version byte, direction byte, postcard body;
//!   rejects wrong versions, the wrong direction, garbage and trailing bytes).
//!
//! Reliable streams (delta batches, outcomes) carry per-robot sequence numbers; the
//! basestation acknowledges them cumulatively ([`to_agent::Ack`]) and the agent keeps each
//! one in its durable outbox until then. See `docs/protocol.md` for the whole picture.

#![warn(missing_docs)]

pub mod keys;
pub mod to_agent;
pub mod to_basestation;
pub mod wire;

pub use keys::{KeyError, Topic};
pub use wire::{DecodeError, PROTOCOL_VERSION};

use serde::{Deserialize, Serialize};

/// The reliable streams an agent sends; each has its own per-robot sequence numbers that
/// start at 1 and grow by one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Stream {
    /// Map delta batches (`DeltaBatch::seq` is the stream's sequence number).
    Deltas,
    /// Subtask outcomes (`to_basestation::OutcomeReport::seq`).
    Outcomes,
}

impl Stream {
    /// Both streams.
    pub const ALL: [Stream; 2] = [Stream::Deltas, Stream::Outcomes];

    /// Lowercase name (`deltas`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Stream::Deltas => "deltas",
            Stream::Outcomes => "outcomes",
        }
    }
}

impl std::fmt::Display for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
