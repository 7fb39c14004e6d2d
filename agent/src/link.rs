//! The zenoh link: a session from a config file, or the built-in default — a peer that
//! connects to the basestation on `tcp/127.0.0.1:7447`, listens nowhere, with multicast
//! scouting and gossip off (no traffic leaves loopback). Publishes encoded messages on
//! their keys and takes the basestation's messages from four subscribers.

use std::path::Path;
use std::time::Duration;

use protocol::Topic;
use thiserror::Error;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

/// The basestation endpoint of the built-in default.
pub const DEFAULT_CONNECT: &str = "tcp/127.0.0.1:7447";

/// Link failures, naming what was being done.
#[derive(Debug, Error)]
#[error("zenoh: {action}: {problem}")]
pub struct LinkError {
    /// What was being done.
    pub action: String,
    /// The error.
    pub problem: String,
}

fn fail(action: impl Into<String>) -> impl FnOnce(zenoh::Error) -> LinkError {
    let action = action.into();
    move |e| LinkError {
        action,
        problem: e.to_string(),
    }
}

fn quoted(list: &[String]) -> String {
    list.iter()
        .map(|e| format!("{e:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The loopback-only default: peer mode, `connect` and `listen` endpoints as given (the
/// link is retried every 0.25–1 s after a drop), multicast scouting and gossip disabled.
pub fn default_config(connect: &[String], listen: &[String]) -> Result<zenoh::Config, LinkError> {
    for e in connect.iter().chain(listen) {
        let host = e
            .strip_prefix("tcp/")
            .and_then(|r| r.rsplit_once(':'))
            .map(|(h, _)| h);
        if !matches!(host, Some(h) if h.starts_with("127.") || h == "[::1]" || h == "localhost") {
            return Err(LinkError {
                action: "default config".into(),
                problem: format!(
                    "endpoint {e:?} is not tcp/ on loopback; pass --zenoh-config for other networks"
                ),
            });
        }
    }
    let text = format!(
        r#"{{
  mode: "peer",
  connect: {{ endpoints: [{}], retry: {{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2.0 }} }},
  listen: {{ endpoints: [{}] }},
  scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},
}}"#,
        quoted(connect),
        quoted(listen)
    );
    zenoh::Config::from_json5(&text).map_err(fail("default config"))
}

/// Reads a zenoh JSON5 config file (deployments bring their own).
pub fn load_config(path: &Path) -> Result<zenoh::Config, LinkError> {
    zenoh::Config::from_file(path).map_err(fail(format!("config {}", path.display())))
}

/// An open session with the agent's subscriptions.
pub struct ZenohLink {
    session: zenoh::Session,
    subscribers: Vec<Subscriber<FifoChannelHandler<Sample>>>,
}

impl ZenohLink {
    /// Opens a session and subscribes to `subscribe` keys.
    pub fn open(config: zenoh::Config, subscribe: &[String]) -> Result<ZenohLink, LinkError> {
        let session = zenoh::open(config).wait().map_err(fail("open session"))?;
        let mut subscribers = Vec::new();
        for key in subscribe {
            let s = session
                .declare_subscriber(key.as_str())
                .wait()
                .map_err(fail(format!("subscribe {key}")))?;
            subscribers.push(s);
        }
        Ok(ZenohLink {
            session,
            subscribers,
        })
    }

    /// A session for agent `robot`: subscribed to its downward topics.
    pub fn for_agent(config: zenoh::Config, robot: &str) -> Result<ZenohLink, LinkError> {
        let keys: Result<Vec<String>, _> =
            [Topic::Subtasks, Topic::Acks, Topic::Labels, Topic::Requests]
                .iter()
                .map(|t| t.key(robot))
                .collect();
        let keys = keys.map_err(|e| LinkError {
            action: "keys".into(),
            problem: e.to_string(),
        })?;
        ZenohLink::open(config, &keys)
    }

    /// Publishes `bytes` on `key` (dropped silently by zenoh while no peer is connected:
    /// the outbox resends what matters).
    pub fn publish(&self, key: &str, bytes: Vec<u8>) -> Result<(), LinkError> {
        self.session
            .put(key, bytes)
            .wait()
            .map_err(fail(format!("put {key}")))
    }

    /// Everything received so far, `(key, bytes)`; waits up to `timeout` for the first.
    pub fn receive(&self, timeout: Duration) -> Vec<(String, Vec<u8>)> {
        let mut out = Vec::new();
        for s in &self.subscribers {
            while let Ok(Some(sample)) = s.try_recv() {
                out.push((
                    sample.key_expr().as_str().to_string(),
                    sample.payload().to_bytes().into_owned(),
                ));
            }
        }
        if out.is_empty() && !timeout.is_zero() && !self.subscribers.is_empty() {
            // Wait on the first subscriber (subtasks), then drain all.
            if let Ok(Some(sample)) = self.subscribers[0].recv_timeout(timeout) {
                out.push((
                    sample.key_expr().as_str().to_string(),
                    sample.payload().to_bytes().into_owned(),
                ));
            }
        }
        out
    }

    /// The session, for more subscriptions.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
}
