//! Zenoh key expressions: `spine/<robot>/<topic>`, one topic per message kind. Agents
//! publish the upward topics under their own name and subscribe to the downward ones; the
//! basestation does the reverse with `spine/*/<topic>`.

use std::fmt;

use thiserror::Error;

/// First chunk of every key expression.
pub const PREFIX: &str = "spine";

/// Which way a topic flows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Agent → basestation.
    ToBasestation,
    /// Basestation → agent.
    ToAgent,
}

/// The topics under `spine/<robot>/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Delta batches (agent → basestation, reliable).
    Deltas,
    /// Heartbeats and the robot's announcement (agent → basestation, latest wins).
    Heartbeat,
    /// Subtask outcomes (agent → basestation, reliable).
    Outcomes,
    /// Map snapshots answering a request (agent → basestation).
    Snapshot,
    /// Subtasks, cancels and pre-emptions (basestation → agent).
    Subtasks,
    /// Acknowledgements of reliable streams (basestation → agent).
    Acks,
    /// Label sets for the detectors (basestation → agent).
    Labels,
    /// Snapshot and resend requests (basestation → agent).
    Requests,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 8] = [
        Topic::Deltas,
        Topic::Heartbeat,
        Topic::Outcomes,
        Topic::Snapshot,
        Topic::Subtasks,
        Topic::Acks,
        Topic::Labels,
        Topic::Requests,
    ];

    /// The last chunk of the key (`deltas`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Topic::Deltas => "deltas",
            Topic::Heartbeat => "heartbeat",
            Topic::Outcomes => "outcomes",
            Topic::Snapshot => "snapshot",
            Topic::Subtasks => "subtasks",
            Topic::Acks => "acks",
            Topic::Labels => "labels",
            Topic::Requests => "requests",
        }
    }

    /// Which way the topic flows.
    pub fn direction(&self) -> Direction {
        match self {
            Topic::Deltas | Topic::Heartbeat | Topic::Outcomes | Topic::Snapshot => {
                Direction::ToBasestation
            }
            _ => Direction::ToAgent,
        }
    }

    /// The key of this topic for `robot` (`spine/jackal_1/deltas`).
    pub fn key(&self, robot: &str) -> Result<String, KeyError> {
        validate_robot(robot)?;
        Ok(format!("{PREFIX}/{robot}/{}", self.as_str()))
    }

    /// The key expression matching this topic of every robot (`spine/*/deltas`).
    pub fn all_robots(&self) -> String {
        format!("{PREFIX}/*/{}", self.as_str())
    }

    /// Splits a concrete key into robot and topic.
    pub fn parse(key: &str) -> Result<(String, Topic), KeyError> {
        let bad = |problem: &str| KeyError {
            key: key.to_string(),
            problem: problem.to_string(),
        };
        let mut parts = key.split('/');
        let (Some(prefix), Some(robot), Some(topic), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return Err(bad("expected three chunks spine/<robot>/<topic>"));
        };
        if prefix != PREFIX {
            return Err(bad("does not start with spine/"));
        }
        validate_robot(robot).map_err(|e| bad(&e.problem))?;
        let topic = Topic::ALL
            .into_iter()
            .find(|t| t.as_str() == topic)
            .ok_or_else(|| bad("unknown topic"))?;
        Ok((robot.to_string(), topic))
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A key or robot name that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("key expression \"{key}\": {problem}")]
pub struct KeyError {
    /// The key or name.
    pub key: String,
    /// What is wrong.
    pub problem: String,
}

/// Checks that `robot` can be one key chunk: 1–64 bytes of ASCII letters, digits, `_` and
/// `-` (no `/`, wildcards or zenoh's reserved `@ $ ? #`).
pub fn validate_robot(robot: &str) -> Result<(), KeyError> {
    let problem = if robot.is_empty() {
        Some("robot name is empty".to_string())
    } else if robot.len() > 64 {
        Some(format!(
            "robot name is {} bytes long (limit 64)",
            robot.len()
        ))
    } else {
        robot
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
            .map(|c| format!("robot name contains {c:?} (allowed: letters, digits, _ and -)"))
    };
    match problem {
        Some(problem) => Err(KeyError {
            key: robot.to_string(),
            problem,
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        for topic in Topic::ALL {
            let key = topic.key("jackal_1").unwrap();
            assert_eq!(Topic::parse(&key).unwrap(), ("jackal_1".to_string(), topic));
        }
        assert_eq!(Topic::Deltas.key("husky").unwrap(), "spine/husky/deltas");
        assert_eq!(Topic::Outcomes.all_robots(), "spine/*/outcomes");
    }

    #[test]
    fn bad_keys_and_names_are_refused() {
        for name in ["", "a/b", "*", "x$", "ü", "a b", "@x"] {
            assert!(validate_robot(name).is_err(), "{name:?}");
        }
        for key in [
            "spine/a",
            "spine/a/b/c",
            "other/a/deltas",
            "spine/a/nope",
            "spine/*/deltas",
        ] {
            let e = Topic::parse(key).unwrap_err();
            assert_eq!(e.key, key);
        }
    }
}
