//! A gap in a robot's delta stream that resend requests do not heal is closed by the robot's
//! snapshot: the mission adopts what the snapshot adds (without removing other robots' newer
//! nodes), acknowledges the whole stream, and the adoption replays from the event log.

use basestation::event_log;
use basestation::mission::MissionConfig;
use basestation::team::parse_team;
use protocol::to_agent::{self, Ack};
use protocol::to_basestation::{self, DeltaEnvelope, SnapshotReply};
use protocol::{Stream, to_agent::Message as Down};
use semantic_map::{Connection, DeltaBatch, DeltaOp, MapSnapshot, Node, parse_prior_map};

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

fn deltas(robot: &str, seq: u64, ops: Vec<DeltaOp>) -> to_basestation::Message {
    let mut batch = DeltaBatch::new(robot, seq, seq as f64);
    batch.ops = ops;
    to_basestation::Message::Deltas(DeltaEnvelope {
        batch,
        created_unix_ns: 0,
        subtask: None,
    })
}

fn acks(replies: &[(String, to_agent::Message)]) -> Vec<u64> {
    replies
        .iter()
        .filter_map(|(_, m)| match m {
            Down::Ack(Ack {
                stream: Stream::Deltas,
                up_to,
            }) => Some(*up_to),
            _ => None,
        })
        .collect()
}

#[test]
fn snapshot_closes_an_unhealed_gap_and_replays() {
    let dir = std::env::temp_dir().join(format!("snapshot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("mission.jsonl");
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let config = MissionConfig::new("map the area");
    let mut mission = event_log::resume(config.clone(), team.clone(), prior.clone(), &log).unwrap();
    let node = |name: &str, x: f64| DeltaOp::AddNodes(vec![Node::region(name, x, 2.0)]);
    // jackal_1 batch 1 arrives, 2 is lost for good, 3 is held behind the gap.
    mission
        .receive(1.0, deltas("jackal_1", 1, vec![node("j_1", 1.0)]))
        .unwrap();
    let replies = mission
        .receive(3.0, deltas("jackal_1", 3, vec![node("j_3", 3.0)]))
        .unwrap();
    assert!(
        replies.iter().any(|(_, m)| matches!(
            m,
            Down::Resend {
                stream: Stream::Deltas,
                from: 2,
                to: 2
            }
        )),
        "{replies:?}"
    );
    assert_eq!(acks(&replies), vec![1]);
    assert_eq!(mission.delta_gaps().get("jackal_1"), Some(&2));
    // Another robot's node the jackal never saw must survive the adoption.
    mission
        .receive(4.0, deltas("husky_1", 1, vec![node("h_1", 9.0)]))
        .unwrap();
    // The jackal's snapshot: its map with batches 1..=3 (the prior, j_1, j_2, j_3, an edge).
    let mut theirs = prior.clone();
    for (seq, ops) in [
        (1, vec![node("j_1", 1.0)]),
        (
            2,
            vec![
                node("j_2", 2.0),
                DeltaOp::AddConnections(vec![Connection::new("j_1", "j_2")]),
            ],
        ),
        (3, vec![node("j_3", 3.0)]),
    ] {
        let mut b = DeltaBatch::new("jackal_1", seq, seq as f64);
        b.ops = ops;
        theirs.apply(&b).unwrap();
    }
    let snapshot = to_basestation::Message::Snapshot(Box::new(SnapshotReply {
        robot: "jackal_1".into(),
        request: 1,
        snapshot: MapSnapshot {
            seqs: [("jackal_1".to_string(), 3)].into(),
            map: theirs,
        },
    }));
    let replies = mission.receive(10.0, snapshot.clone()).unwrap();
    assert_eq!(acks(&replies), vec![3]);
    assert!(mission.delta_gaps().is_empty());
    for n in ["j_1", "j_2", "j_3", "h_1", "ground_1"] {
        assert!(mission.map().contains(n), "{n} missing");
    }
    assert!(mission.map().edge("j_1", "j_2").is_some());
    assert_eq!(mission.applied_seqs().get("jackal_1"), Some(&3));
    // An old snapshot again changes nothing; batch 4 follows on.
    assert!(acks(&mission.receive(11.0, snapshot).unwrap()).is_empty());
    let replies = mission
        .receive(12.0, deltas("jackal_1", 4, vec![node("j_4", 4.0)]))
        .unwrap();
    assert_eq!(acks(&replies), vec![4]);
    let map = mission.map().clone();
    // The restarted basestation replays to the same map.
    drop(mission);
    let resumed = event_log::resume(config, team, prior, &log).unwrap();
    assert_eq!(resumed.map(), &map);
    assert_eq!(resumed.applied_seqs().get("jackal_1"), Some(&4));
}
