//! Versions order concurrent edits: the merge rule is last-writer-wins by (stamp, robot).

use std::cmp::Ordering;
use std::sync::Arc;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// When and by whom a value was written. Ordered by stamp (seconds, total order on floats),
/// then by robot name, so two robots never tie.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Version {
    /// The writing batch's stamp, seconds (clamped to be non-decreasing per robot). The
    /// prior's stamp, minus infinity, is `null` in text formats (JSON has no infinities).
    #[serde(serialize_with = "write_stamp", deserialize_with = "read_stamp")]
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

fn write_stamp<S: Serializer>(stamp: &f64, s: S) -> Result<S::Ok, S::Error> {
    if s.is_human_readable() {
        stamp.is_finite().then_some(*stamp).serialize(s)
    } else {
        stamp.serialize(s)
    }
}

fn read_stamp<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    if d.is_human_readable() {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NEG_INFINITY))
    } else {
        f64::deserialize(d)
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
