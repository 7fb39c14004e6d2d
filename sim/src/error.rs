//! Errors of the simulator library.

use std::path::PathBuf;

/// Everything that can go wrong loading a world or driving the simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A world file that could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A world file that is not valid JSON for the world format.
    #[error("{origin}: not a world file: {detail}")]
    Parse {
        /// Where it came from (path or built-in name).
        origin: String,
        /// The parser's message (with line and column).
        detail: String,
    },
    /// A world entry that breaks a rule: the entry is named (`terrain[3] "pond"`).
    #[error("{origin}: {entry}: {problem}")]
    Invalid {
        /// Where the world came from.
        origin: String,
        /// The offending entry, e.g. `objects[2] "barrel_1"`.
        entry: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A world name that is neither built in nor an existing file.
    #[error("unknown world \"{0}\" (built-in worlds: {1}; or give a path to a .json file)")]
    UnknownWorld(String, String),
    /// A robot that cannot be added or commanded.
    #[error("robot {robot}: {problem}")]
    Robot {
        /// The robot's name.
        robot: String,
        /// What is wrong.
        problem: String,
    },
    /// A bag that could not be written.
    #[error("recording: {0}")]
    Bag(#[from] bags::BagError),
    /// The ground-truth map could not be built (a bug in the world-to-map conversion).
    #[error("truth map: {0}")]
    Truth(String),
}
