//! Error types of the crate: one per concern, each naming what went wrong and where.

use std::path::PathBuf;

/// A problem in `ros2msg` schema text.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum SchemaError {
    /// A line that is not a field, constant, separator or `MSG:` line.
    #[error("schema line {line} ({text:?}): {problem}")]
    Syntax {
        /// 1-based line number in the schema text.
        line: usize,
        /// The offending text.
        text: String,
        /// What is wrong.
        problem: String,
    },
    /// A nested type used but not defined in the text.
    #[error("schema has no definition for {type_name} (used by {needed_by})")]
    MissingDefinition {
        /// The missing type.
        type_name: String,
        /// The type whose field uses it.
        needed_by: String,
    },
    /// A type that contains itself.
    #[error("schema type {type_name} contains itself")]
    Recursive {
        /// The recursive type.
        type_name: String,
    },
}

/// A problem decoding one CDR message or converting it to a typed struct.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum DecodeError {
    /// The message ended before a field could be read.
    #[error(
        "CDR data ends at byte {len} but field `{field}` needs {need} bytes at offset {offset}"
    )]
    Truncated {
        /// The field path being read.
        field: String,
        /// Offset in the message (including the 4-byte encapsulation header).
        offset: usize,
        /// Bytes needed.
        need: usize,
        /// Message length.
        len: usize,
    },
    /// An unsupported or malformed encapsulation header.
    #[error("CDR encapsulation header {0:02x?} is not CDR_LE/CDR_BE")]
    Encapsulation([u8; 4]),
    /// A field value that is not valid (bad UTF-8, bool not 0/1, count over a bound…).
    #[error("field `{field}` at offset {offset}: {problem}")]
    Invalid {
        /// The field path.
        field: String,
        /// Offset in the message.
        offset: usize,
        /// What is wrong.
        problem: String,
    },
    /// A typed conversion found a field missing or of the wrong type.
    #[error("message type {type_name}: field `{field}`: {problem}")]
    Field {
        /// The message type being converted.
        type_name: String,
        /// The field path.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// Sensor payload (point cloud layout, image encoding, compressed bytes) is not usable.
    #[error("{what}: {problem}")]
    Payload {
        /// Which payload (e.g. `PointCloud2 data`).
        what: String,
        /// What is wrong.
        problem: String,
    },
}

/// Errors opening, reading or writing a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A filesystem error on `path`.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A zero-length file.
    #[error("{path}: file is empty (0 bytes), not a bag")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Neither MCAP magic, SQLite header, nor a rosbag2 directory.
    #[error("{path}: not a bag (no MCAP magic, no SQLite header, no metadata.yaml): {detail}")]
    UnknownFormat {
        /// The path.
        path: PathBuf,
        /// What was found.
        detail: String,
    },
    /// The SQLite storage failed.
    #[error("{path}: sqlite3: {detail}")]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// The SQLite message.
        detail: String,
    },
    /// `metadata.yaml` could not be parsed.
    #[error("{path}: metadata.yaml: {detail}")]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// The parse error.
        detail: String,
    },
    /// The MCAP library refused a write or record.
    #[error("{path}: mcap: {detail}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The library's message.
        detail: String,
    },
    /// A topic used in a write was never added, or was added twice with different types.
    #[error("topic {topic}: {problem}")]
    Topic {
        /// The topic.
        topic: String,
        /// What is wrong.
        problem: String,
    },
    /// A message type has no built-in definition (writer) or no usable schema (reader).
    #[error("message type {type_name}: {problem}")]
    Type {
        /// The type.
        type_name: String,
        /// What is wrong.
        problem: String,
    },
    /// Decoding one message failed.
    #[error("topic {topic} message at log time {log_time} ns: {source}")]
    Message {
        /// Its topic.
        topic: String,
        /// Its log time.
        log_time: u64,
        /// The decode error.
        source: DecodeError,
    },
}

/// TF lookup failures.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum TfError {
    /// A frame that no transform mentions.
    #[error("unknown frame {frame:?} (known frames: {known})")]
    UnknownFrame {
        /// The frame asked for.
        frame: String,
        /// Comma-separated known frames.
        known: String,
    },
    /// Both frames are known but not connected.
    #[error("frames {target:?} and {source_frame:?} are not connected in the TF tree")]
    NotConnected {
        /// Target frame.
        target: String,
        /// Source frame.
        source_frame: String,
    },
    /// The time is further outside an edge's data than the extrapolation limit.
    #[error(
        "lookup of {parent:?}<-{child:?} at {time} ns: extrapolation of {by_ns} ns beyond the data ({first}..{last} ns) exceeds the limit of {limit_ns} ns"
    )]
    Extrapolation {
        /// Parent frame of the edge.
        parent: String,
        /// Child frame of the edge.
        child: String,
        /// Requested time.
        time: u64,
        /// First stamp of the edge.
        first: u64,
        /// Last stamp of the edge.
        last: u64,
        /// How far outside.
        by_ns: u64,
        /// The allowed limit.
        limit_ns: u64,
    },
}
