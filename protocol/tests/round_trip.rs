//! Round trips and rejection of bad bytes, both directions.

use behaviors::{Capability, FailureReason, Outcome, Platform};
use proptest::prelude::*;
use protocol::to_agent::{self, Ack, Mode, Subtask};
use protocol::to_basestation::{
    self, AgentState, Announce, DeltaEnvelope, Heartbeat, OutcomeReport, Pose2, SnapshotReply,
};
use protocol::{DecodeError, Stream, Topic};
use semantic_map::{DeltaBatch, DeltaOp, MapSnapshot, Node, SemanticMap};

fn up_messages() -> Vec<to_basestation::Message> {
    let batch = DeltaBatch::new("jackal_1", 3, 12.5)
        .with(DeltaOp::AddNodes(vec![Node::region(
            "jackal_1_region_0",
            1.0,
            2.0,
        )]))
        .with(DeltaOp::RemoveConnections(vec![(
            "region_4".into(),
            "region_5".into(),
        )]));
    let mut map = SemanticMap::new();
    map.insert_prior_node(Node::region("road_0", 0.0, 0.0))
        .unwrap();
    vec![
        to_basestation::Message::Announce(Announce {
            robot: "jackal_1".into(),
            platform: Platform::Jackal,
            capabilities: vec![Capability::Drive, Capability::Other("winch".into())],
            sensors: vec!["lidar".into()],
            boot: 2,
        }),
        to_basestation::Message::Heartbeat(Heartbeat {
            robot: "jackal_1".into(),
            boot: 2,
            stamp: 3.5,
            pose: Pose2 {
                x: 1.0,
                y: -2.0,
                yaw: 0.3,
            },
            region: Some("road_0".into()),
            state: AgentState::Busy,
            subtask: Some(7),
            call: Some("ugv_navigate(region_node='road_0')".into()),
            progress: 0.5,
            queued: 1,
            last_delta_seq: 3,
            unacked: [2, 0],
        }),
        to_basestation::Message::Deltas(DeltaEnvelope {
            batch,
            created_unix_ns: 1_700_000_000_000_000_000,
            subtask: Some(7),
        }),
        to_basestation::Message::Outcome(OutcomeReport::new(
            1,
            9.0,
            Outcome::failure(
                7,
                "jackal_1",
                "ugv_navigate(region_node='region_5')",
                FailureReason::Blocked {
                    from: "region_4".into(),
                    to: "region_5".into(),
                },
            ),
        )),
        to_basestation::Message::Snapshot(Box::new(SnapshotReply {
            robot: "jackal_1".into(),
            request: 4,
            snapshot: MapSnapshot {
                seqs: [("jackal_1".to_string(), 3)].into(),
                map,
            },
        })),
    ]
}

fn down_messages() -> Vec<to_agent::Message> {
    vec![
        to_agent::Message::Subtask(Subtask {
            id: 7,
            call: "ugv_inspect(object_node='barrel_1', query='leaking?')".into(),
            deadline_s: Some(120.0),
            mode: Mode::Preempt,
        }),
        to_agent::Message::Cancel { subtask: 7 },
        to_agent::Message::Ack(Ack {
            stream: Stream::Deltas,
            up_to: 12,
        }),
        to_agent::Message::Labels {
            labels: vec!["person".into(), "barrel".into()],
        },
        to_agent::Message::SnapshotRequest { request: 1 },
        to_agent::Message::Resend {
            stream: Stream::Outcomes,
            from: 2,
            to: 5,
        },
        to_agent::Message::Map(Box::new(MapSnapshot {
            seqs: Default::default(),
            map: SemanticMap::new(),
        })),
    ]
}

#[test]
fn every_message_round_trips() {
    for m in up_messages() {
        let bytes = to_basestation::encode(&m);
        assert_eq!(to_basestation::decode(&bytes).unwrap(), m);
        assert!(m.key().unwrap().starts_with("spine/jackal_1/"));
    }
    for m in down_messages() {
        let bytes = to_agent::encode(&m);
        assert_eq!(to_agent::decode(&bytes).unwrap(), m);
    }
}

#[test]
fn outcome_reason_survives_and_renders() {
    let to_basestation::Message::Outcome(report) = &up_messages()[3] else {
        unreachable!()
    };
    let back = to_basestation::decode(&to_basestation::encode(&up_messages()[3])).unwrap();
    let to_basestation::Message::Outcome(b) = back else {
        unreachable!()
    };
    assert_eq!(&b, report);
    assert!(
        b.outcome()
            .render()
            .contains("path between region_4 and region_5 was blocked")
    );
}

#[test]
fn topics_match_directions() {
    for m in up_messages() {
        assert_eq!(
            m.topic().direction(),
            protocol::keys::Direction::ToBasestation
        );
    }
    for m in down_messages() {
        assert_eq!(m.topic().direction(), protocol::keys::Direction::ToAgent);
    }
    assert_eq!(down_messages()[0].topic(), Topic::Subtasks);
}

#[test]
fn wrong_version_direction_trailing_and_short_are_refused() {
    let bytes = to_agent::encode(&down_messages()[1]);
    assert!(matches!(
        to_basestation::decode(&bytes),
        Err(DecodeError::Direction { .. })
    ));
    let mut v = bytes.clone();
    v[0] = 9;
    assert!(matches!(
        to_agent::decode(&v),
        Err(DecodeError::Version { found: 9, .. })
    ));
    let mut t = bytes.clone();
    t.push(0);
    assert!(matches!(
        to_agent::decode(&t),
        Err(DecodeError::TrailingBytes { count: 1, .. })
    ));
    assert!(matches!(
        to_agent::decode(&bytes[..1]),
        Err(DecodeError::Short { .. })
    ));
    let up = to_basestation::encode(&up_messages()[2]);
    let cut = &up[..up.len() - 3];
    let e = to_basestation::decode(cut).unwrap_err();
    assert!(matches!(e, DecodeError::Malformed { .. }), "{e}");
    assert!(e.to_string().contains("to-basestation"));
}

#[test]
fn out_of_range_fields_are_refused() {
    let mut hb = up_messages()[1].clone();
    if let to_basestation::Message::Heartbeat(h) = &mut hb {
        h.progress = 1.5;
    }
    let e = to_basestation::decode(&to_basestation::encode(&hb)).unwrap_err();
    assert!(e.to_string().contains("progress"), "{e}");
    let sub = to_agent::Message::Subtask(Subtask {
        id: 1,
        call: "ugv_navigate(region_node='x')".into(),
        deadline_s: Some(f64::NAN),
        mode: Mode::Queue,
    });
    let e = to_agent::decode(&to_agent::encode(&sub)).unwrap_err();
    assert!(e.to_string().contains("deadline_s"), "{e}");
    let bad = to_agent::Message::Resend {
        stream: Stream::Deltas,
        from: 5,
        to: 2,
    };
    assert!(to_agent::decode(&to_agent::encode(&bad)).is_err());
}

proptest! {
    #[test]
    fn garbage_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = to_basestation::decode(&bytes);
        let _ = to_agent::decode(&bytes);
    }

    #[test]
    fn garbage_after_a_valid_header_never_panics(body in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut up = vec![protocol::PROTOCOL_VERSION, b'B'];
        up.extend_from_slice(&body);
        let _ = to_basestation::decode(&up);
        let mut down = vec![protocol::PROTOCOL_VERSION, b'A'];
        down.extend_from_slice(&body);
        let _ = to_agent::decode(&down);
    }
}
