//! What a behavior run returns: success or a failure with its reason, answer text, and the
//! map-delta batches it produced.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Why a behavior failed, worded for the planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FailureReason {
    /// A map edge could not be driven (the agent also removed it from the map).
    Blocked {
        /// Edge start.
        from: String,
        /// Edge end.
        to: String,
    },
    /// No path in the map from the robot to the target.
    Unreachable {
        /// The target.
        target: String,
    },
    /// Exploration ended without getting within tolerance.
    NotReached {
        /// Remaining distance, metres.
        distance_m: f64,
    },
    /// The deadline passed.
    Timeout {
        /// Seconds allowed.
        after_s: f64,
    },
    /// No heartbeat or outcome arrived by the deadline (detected by the basestation).
    Silent {
        /// Seconds without word.
        for_s: f64,
    },
    /// Cancelled by the basestation.
    Cancelled,
    /// Replaced by another subtask.
    Preempted,
    /// The robot lacks what the behavior needs.
    Capability {
        /// What is missing.
        missing: String,
    },
    /// Inspection needs a VLM and none is configured.
    NoVlm,
    /// Anything else.
    Other {
        /// Description.
        message: String,
    },
}

impl fmt::Display for FailureReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FailureReason::Blocked { from, to } => {
                write!(f, "path between {from} and {to} was blocked")
            }
            FailureReason::Unreachable { target } => write!(f, "no path to {target} in the map"),
            FailureReason::NotReached { distance_m } => {
                write!(f, "stopped {distance_m:.1} m short of the goal")
            }
            FailureReason::Timeout { after_s } => write!(f, "did not finish within {after_s:.0} s"),
            FailureReason::Silent { for_s } => {
                write!(
                    f,
                    "no heartbeat or outcome for {for_s:.0} s; presumed failed"
                )
            }
            FailureReason::Cancelled => f.write_str("cancelled"),
            FailureReason::Preempted => f.write_str("pre-empted by a newer subtask"),
            FailureReason::Capability { missing } => write!(f, "robot has no {missing}"),
            FailureReason::NoVlm => f.write_str("no VLM configured to answer the query"),
            FailureReason::Other { message } => f.write_str(message),
        }
    }
}

/// The result of one subtask on one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The subtask's id (assigned by the basestation).
    pub subtask: u64,
    /// The robot that ran it.
    pub robot: String,
    /// The call string.
    pub call: String,
    /// Whether it succeeded.
    pub success: bool,
    /// Why it failed.
    pub reason: Option<FailureReason>,
    /// Answer text (VLM answer, region description).
    pub answer: Option<String>,
    /// Sequence numbers of the robot's delta batches produced while running it.
    pub map_batches: Vec<u64>,
}

impl Outcome {
    /// A success.
    pub fn success(subtask: u64, robot: &str, call: &str) -> Self {
        Outcome {
            subtask,
            robot: robot.to_string(),
            call: call.to_string(),
            success: true,
            reason: None,
            answer: None,
            map_batches: Vec::new(),
        }
    }

    /// A failure with its reason.
    pub fn failure(subtask: u64, robot: &str, call: &str, reason: FailureReason) -> Self {
        Outcome {
            success: false,
            reason: Some(reason),
            ..Outcome::success(subtask, robot, call)
        }
    }

    /// The outcome as one line for the planner's in-context update.
    pub fn render(&self) -> String {
        let mut text = format!(
            "{} {}: {}",
            self.robot,
            self.call,
            if self.success { "succeeded" } else { "failed" }
        );
        if let Some(reason) = &self.reason {
            text.push_str(&format!(" ({reason})"));
        }
        if let Some(answer) = &self.answer {
            text.push_str(&format!("; answer: {answer}"));
        }
        text
    }
}
