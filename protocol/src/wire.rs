//! Framing shared by both directions: `[PROTOCOL_VERSION, direction, postcard body…]`.
//! Decoding never panics on arbitrary bytes and rejects an empty message, another version,
//! the other direction's messages, a malformed body and trailing bytes.

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

/// The protocol's version byte (first byte of every message).
pub const PROTOCOL_VERSION: u8 = 1;

/// Second byte of messages to the basestation (`'B'`).
pub const DIRECTION_TO_BASESTATION: u8 = b'B';
/// Second byte of messages to an agent (`'A'`).
pub const DIRECTION_TO_AGENT: u8 = b'A';

/// Largest message accepted, bytes (a full map snapshot of a large site fits).
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;

/// Why bytes did not decode; names the direction and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// Fewer than the two header bytes.
    #[error("{direction} message: {len} bytes is shorter than the 2-byte header")]
    Short {
        /// The expected direction.
        direction: &'static str,
        /// Bytes received.
        len: usize,
    },
    /// Another protocol version.
    #[error(
        "{direction} message: protocol version {found} is not supported (expected {PROTOCOL_VERSION})"
    )]
    Version {
        /// The expected direction.
        direction: &'static str,
        /// The byte found.
        found: u8,
    },
    /// A message of the other direction, or not a protocol message.
    #[error("{direction} message: direction byte {found:#04x} is not {expected:#04x}")]
    Direction {
        /// The expected direction.
        direction: &'static str,
        /// The byte found.
        found: u8,
        /// The byte expected.
        expected: u8,
    },
    /// More than [`MAX_MESSAGE_BYTES`].
    #[error("{direction} message: {len} bytes exceeds the {MAX_MESSAGE_BYTES}-byte limit")]
    TooLarge {
        /// The expected direction.
        direction: &'static str,
        /// Bytes received.
        len: usize,
    },
    /// The body does not decode (truncated, garbage, unknown variant).
    #[error("{direction} message: malformed body: {problem}")]
    Malformed {
        /// The expected direction.
        direction: &'static str,
        /// The decoder's complaint.
        problem: String,
    },
    /// Bytes left after a complete message.
    #[error("{direction} message: {count} trailing bytes after the message")]
    TrailingBytes {
        /// The expected direction.
        direction: &'static str,
        /// How many.
        count: usize,
    },
    /// The body decoded but a field is out of range.
    #[error("{direction} message: {problem}")]
    Invalid {
        /// The expected direction.
        direction: &'static str,
        /// What is wrong.
        problem: String,
    },
}

pub(crate) fn encode<T: Serialize>(direction: u8, message: &T) -> Vec<u8> {
    let mut out = vec![PROTOCOL_VERSION, direction];
    postcard::to_io(message, &mut out).expect("writing to a Vec cannot fail");
    out
}

pub(crate) fn decode<T: DeserializeOwned>(
    direction: u8,
    name: &'static str,
    bytes: &[u8],
) -> Result<T, DecodeError> {
    if bytes.len() < 2 {
        return Err(DecodeError::Short {
            direction: name,
            len: bytes.len(),
        });
    }
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(DecodeError::TooLarge {
            direction: name,
            len: bytes.len(),
        });
    }
    if bytes[0] != PROTOCOL_VERSION {
        return Err(DecodeError::Version {
            direction: name,
            found: bytes[0],
        });
    }
    if bytes[1] != direction {
        return Err(DecodeError::Direction {
            direction: name,
            found: bytes[1],
            expected: direction,
        });
    }
    let (message, rest) =
        postcard::take_from_bytes::<T>(&bytes[2..]).map_err(|e| DecodeError::Malformed {
            direction: name,
            problem: e.to_string(),
        })?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes {
            direction: name,
            count: rest.len(),
        });
    }
    Ok(message)
}

pub(crate) fn finite(direction: &'static str, what: &str, value: f64) -> Result<(), DecodeError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(DecodeError::Invalid {
            direction,
            problem: format!("{what} is {value}, not a finite number"),
        })
    }
}
