//! Helpers shared by the basestation's integration tests.
#![allow(dead_code)]

use basestation::offline::{EmbeddingSimilarity, minilm_dir};
use protocol::to_basestation::{self, AgentState, Heartbeat, Pose2};

/// MiniLM from the folder every command loads it from, or `None` with a loud SKIP line; a
/// missing model fails the test under `SPINE_REQUIRE_DATA=1`.
pub fn minilm() -> Option<EmbeddingSimilarity> {
    let dir = minilm_dir();
    match EmbeddingSimilarity::load(&dir) {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("SKIP: MiniLM unavailable ({}): {e}", dir.display());
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            None
        }
    }
}

/// The heartbeat of a stand-in robot working down `queue` (subtask id, call, due time):
/// busy on the first entry while there is one.
pub fn queue_heartbeat(
    robot: &str,
    now: f64,
    queue: &[(u64, String, f64)],
) -> to_basestation::Message {
    to_basestation::Message::Heartbeat(Heartbeat {
        robot: robot.into(),
        boot: 1,
        stamp: now,
        pose: Pose2::default(),
        region: None,
        state: if queue.is_empty() {
            AgentState::Idle
        } else {
            AgentState::Busy
        },
        subtask: queue.first().map(|q| q.0),
        call: None,
        progress: 0.5,
        queued: queue.len() as u32,
        last_delta_seq: 0,
        unacked: [0, 0],
    })
}
