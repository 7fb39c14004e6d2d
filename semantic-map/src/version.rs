//! Versions order concurrent edits: the merge rule is last-writer-wins by (stamp, robot).

use std::cmp::Ordering;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

/// When and by whom a value was written. Ordered by stamp (seconds, total order on floats),
/// then by robot name, so two robots never tie.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Version {
    /// The writing batch's stamp, seconds (clamped to be non-decreasing per robot).
    pub stamp: f64,
    /// The writing robot (`""` for the prior map).
    pub robot: Arc<str>,
}

impl Version {
    /// The version of prior-map content: older than any robot's edit.
    pub fn prior() -> Self {
        Version {
            stamp: f64::NEG_INFINITY,
            robot: Arc::from(""),
        }
    }
}

impl PartialEq for Version {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Version {}

impl PartialOrd for Version {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Version {
    fn cmp(&self, other: &Self) -> Ordering {
        self.stamp
            .total_cmp(&other.stamp)
            .then_with(|| self.robot.cmp(&other.robot))
    }
}
