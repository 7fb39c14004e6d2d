//! The compact binary wire encoding of map messages: one version byte, then postcard
//! (serde, varint integers). Chosen by measured bytes against JSON and bincode (see
//! `cargo bench -p mapping` and the README). Decoding rejects a wrong version, truncated
//! input and trailing bytes; it never panics on arbitrary bytes.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::delta::DeltaBatch;
use crate::map::SemanticMap;

/// The wire format's version byte.
pub const WIRE_VERSION: u8 = 1;

/// A full map state that resynchronises a receiver (like Hydra's `full_update`): the map,
/// versions included, and the last sequence number applied per robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Last applied sequence number per robot.
    pub seqs: BTreeMap<String, u64>,
    /// The map.
    pub map: SemanticMap,
}

/// A message about the map, robot → basestation or back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MapMessage {
    /// A delta batch.
    Batch(DeltaBatch),
    /// A full snapshot.
    Snapshot(Box<MapSnapshot>),
}

/// Why bytes did not decode.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum WireError {
    /// No bytes at all.
    #[error("empty message")]
    Empty,
    /// A version byte this build does not speak.
    #[error("wire version {found} is not supported (expected {WIRE_VERSION})")]
    Version {
        /// The byte found.
        found: u8,
    },
    /// The body does not decode (truncated, or not a map message).
    #[error("malformed message: {0}")]
    Malformed(String),
    /// Bytes left over after a complete message.
    #[error("{0} trailing bytes after the message")]
    TrailingBytes(usize),
}

/// Encodes a message: version byte + postcard body.
pub fn encode(message: &MapMessage) -> Vec<u8> {
    let mut out = vec![WIRE_VERSION];
    postcard::to_io(message, &mut out).expect("writing to a Vec cannot fail");
    out
}

/// Decodes one message, rejecting a wrong version and trailing bytes.
pub fn decode(bytes: &[u8]) -> Result<MapMessage, WireError> {
    let (&version, body) = bytes.split_first().ok_or(WireError::Empty)?;
    if version != WIRE_VERSION {
        return Err(WireError::Version { found: version });
    }
    let (message, rest) = postcard::take_from_bytes::<MapMessage>(body)
        .map_err(|e| WireError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(WireError::TrailingBytes(rest.len()));
    }
    Ok(message)
}

/// Encodes a delta batch.
pub fn encode_batch(batch: &DeltaBatch) -> Vec<u8> {
    encode(&MapMessage::Batch(batch.clone()))
}

/// Decodes bytes that must hold a delta batch.
pub fn decode_batch(bytes: &[u8]) -> Result<DeltaBatch, WireError> {
    match decode(bytes)? {
        MapMessage::Batch(batch) => Ok(batch),
        MapMessage::Snapshot(_) => Err(WireError::Malformed(
            "expected a delta batch, found a snapshot".to_string(),
        )),
    }
}
