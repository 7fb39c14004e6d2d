//! Delta semantics case by case: the merge rule's documented cases, the replica's sequence
//! handling, and the paper's in-context text format.

mod common;

use semantic_map::render::render_batch;
use semantic_map::{
    Connection, DeltaBatch, DeltaOp, MapReplica, Node, NodeUpdate, Receipt, SemanticMap,
};

fn add(robot: &str, seq: u64, stamp: f64, nodes: Vec<Node>) -> DeltaBatch {
    DeltaBatch::new(robot, seq, stamp).with(DeltaOp::AddNodes(nodes))
}

#[test]
fn paper_in_context_update_text() {
    let batch = DeltaBatch::new("jackal_1", 4, 12.0)
        .with(DeltaOp::AddNodes(vec![Node::object(
            "discovered_person_0",
            -3.2,
            24.2,
        )]))
        .with(DeltaOp::AddConnections(vec![Connection::new(
            "discovered_person_0",
            "ground_2",
        )]))
        .with(DeltaOp::UpdateRobotLocation {
            robot: None,
            region: Some("ground_3".into()),
        });
    assert_eq!(
        render_batch(&batch),
        "jackal_1 updates:\n  add_nodes({name: discovered_person_0, type: object, coords: [-3.2, 24.2]}),\n  add_connections([discovered_person_0, ground_2]),\n  update_robot_location(ground_3)"
    );
    let mut uav = Node::region("road_1_from_uav", 35.4, 54.4);
    uav.description = Some("from_uav".into());
    let text = render_batch(&DeltaBatch::new("uav_1", 1, 0.0).with(DeltaOp::AddNodes(vec![uav])));
    assert!(
        text.contains(
            "{name: road_1_from_uav, type: region, coords: [35.4, 54.4], description: from_uav}"
        ),
        "{text}"
    );
    assert_eq!(
        render_batch(&DeltaBatch::new("husky_1", 1, 0.0).with(DeltaOp::NoUpdates)),
        "husky_1 updates:\n  no_updates()"
    );
    // And the batch applies to the paper's triage prior.
    let mut map = common::triage();
    map.apply(&batch).unwrap();
    assert_eq!(map.robot_location("jackal_1"), Some("ground_3"));
    assert_eq!(
        map.objects_visible_from("ground_2").unwrap()[0].name,
        "discovered_person_0"
    );
}

#[test]
fn same_name_from_two_robots_keeps_the_newest_fields_in_either_order() {
    let mut a = Node::object("barrel_0", 1.0, 1.0);
    a.description = Some("blue barrel".into());
    a.first_seen = Some(5.0);
    let mut b = Node::object("barrel_0", 1.5, 0.5);
    b.confidence = Some(0.9);
    b.first_seen = Some(7.0);
    let x = add("spot_1", 1, 5.0, vec![a]);
    let y = add("jackal_1", 1, 7.0, vec![b]);
    let mut one = common::triage();
    one.apply(&x).unwrap();
    one.apply(&y).unwrap();
    let mut two = common::triage();
    two.apply(&y).unwrap();
    two.apply(&x).unwrap();
    assert_eq!(one, two);
    let barrel = one.node("barrel_0").unwrap();
    assert_eq!(
        (barrel.position.x, barrel.position.y),
        (1.5, 0.5),
        "newer position wins"
    );
    assert_eq!(
        barrel.description.as_deref(),
        Some("blue barrel"),
        "not erased by an add without one"
    );
    assert_eq!(barrel.confidence, Some(0.9));
    assert_eq!(barrel.first_seen, Some(5.0), "first_seen is the minimum");
}

/// Robots' clocks differ: a sighting stamped before another robot's first sighting must not
/// leave `last_seen` before `first_seen` (a map no snapshot could carry), in any order.
#[test]
fn last_seen_never_precedes_first_seen_in_any_order() {
    let mut a = Node::object("barrel_0", 1.0, 1.0);
    a.first_seen = Some(4.0);
    let mut b = Node::object("barrel_0", 1.0, 1.0);
    b.first_seen = Some(2.0);
    let x = add("spot_1", 1, 4.0, vec![a]);
    let y = add("jackal_1", 1, 2.0, vec![b]);
    let z =
        DeltaBatch::new("husky_1", 1, 0.0).with(DeltaOp::UpdateNodeAttributes(vec![NodeUpdate {
            name: "barrel_0".into(),
            last_seen: Some(0.0),
            ..NodeUpdate::default()
        }]));
    let orders = [[&x, &y, &z], [&x, &z, &y], [&y, &x, &z], [&y, &z, &x]];
    let maps: Vec<SemanticMap> = orders
        .iter()
        .map(|order| {
            let mut m = common::triage();
            for b in order {
                m.apply(b).unwrap();
            }
            m
        })
        .collect();
    for m in &maps[1..] {
        assert_eq!(m, &maps[0]);
    }
    let barrel = maps[0].node("barrel_0").unwrap();
    assert_eq!(
        (barrel.first_seen, barrel.last_seen),
        (Some(2.0), Some(4.0))
    );
    // The merged map survives its own serialised form.
    let bytes = postcard::to_allocvec(&maps[0]).unwrap();
    assert_eq!(
        postcard::from_bytes::<SemanticMap>(&bytes).unwrap(),
        maps[0]
    );
}

#[test]
fn remove_versus_add_is_order_independent() {
    let person = |stamp| {
        add(
            "jackal_1",
            1,
            stamp,
            vec![Node::object("person_0", 0.0, 20.0)],
        )
    };
    let remove = |seq, stamp| {
        DeltaBatch::new("basestation", seq, stamp)
            .with(DeltaOp::RemoveNodes(vec!["person_0".into()]))
    };
    let connect = |stamp| {
        DeltaBatch::new("jackal_1", 2, stamp).with(DeltaOp::AddConnections(vec![Connection::new(
            "person_0", "ground_2",
        )]))
    };
    // Removal newer than the add and the connection: gone in every arrival order, no batch
    // lost (the replica holds what arrives before its causes).
    for order in [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ] {
        let batches = [person(1.0), connect(2.0), remove(1, 3.0)];
        let mut replica = MapReplica::new(common::triage());
        for i in order {
            replica.receive(batches[i].clone()).unwrap();
        }
        let map = replica.map();
        assert!(!map.contains("person_0"), "order {order:?}");
        assert!(map.edge("ground_2", "ground_1").is_some());
        assert!(replica.waiting_for().is_empty(), "order {order:?}");
        assert_eq!(
            replica.applied_seqs().get("basestation"),
            Some(&1),
            "order {order:?}"
        );
    }
    // An add newer than the removal brings the node back, in either order.
    let mut one = common::triage();
    one.apply(&person(1.0)).unwrap();
    one.apply(&remove(1, 3.0)).unwrap();
    one.apply(&add(
        "spot_1",
        1,
        4.0,
        vec![Node::object("person_0", 1.0, 21.0)],
    ))
    .unwrap();
    let mut two = common::triage();
    two.apply(&person(1.0)).unwrap();
    two.apply(&add(
        "spot_1",
        1,
        4.0,
        vec![Node::object("person_0", 1.0, 21.0)],
    ))
    .unwrap();
    let report = two.apply(&remove(1, 3.0)).unwrap();
    assert_eq!(report.applied, 1);
    assert_eq!(one, two);
    assert_eq!(one.node("person_0").unwrap().position.x, 1.0);
    // A stale edit of a removed node is superseded, not an error.
    let stale =
        DeltaBatch::new("husky_1", 1, 2.0).with(DeltaOp::UpdateNodeAttributes(vec![NodeUpdate {
            name: "ghost".into(),
            ..Default::default()
        }]));
    let mut map = common::triage();
    map.apply(&add(
        "jackal_1",
        1,
        1.0,
        vec![Node::object("ghost", 0.0, 0.0)],
    ))
    .unwrap();
    map.apply(
        &DeltaBatch::new("jackal_1", 2, 3.0).with(DeltaOp::RemoveNodes(vec!["ghost".into()])),
    )
    .unwrap();
    assert_eq!(map.apply(&stale).unwrap().superseded, 1);
}

#[test]
fn racing_attribute_updates_newest_wins_and_null_deletes() {
    let update = |robot: &str, stamp: f64, value: Option<serde_json::Value>| {
        let mut u = NodeUpdate {
            name: "terrain_1".into(),
            ..Default::default()
        };
        u.attributes.insert("hazard".into(), value);
        DeltaBatch::new(robot, 1, stamp).with(DeltaOp::UpdateNodeAttributes(vec![u]))
    };
    let x = update("husky_1", 4.0, Some(serde_json::json!("mud")));
    let y = update("spot_1", 4.0, None); // same stamp: the robot name breaks the tie (spot_1 > husky_1)
    let mut one = common::triage();
    one.apply(&x).unwrap();
    one.apply(&y).unwrap();
    let mut two = common::triage();
    two.apply(&y).unwrap();
    two.apply(&x).unwrap();
    assert_eq!(one, two);
    assert!(
        !one.node("terrain_1")
            .unwrap()
            .attributes
            .contains_key("hazard")
    );
}

#[test]
fn removing_a_node_drops_its_edges_and_robot_locations() {
    let mut map = common::triage();
    let batch = DeltaBatch::new("husky_1", 1, 1.0)
        .with(DeltaOp::UpdateRobotLocation {
            robot: None,
            region: Some("terrain_1".into()),
        })
        .with(DeltaOp::RemoveNodes(vec!["terrain_1".into()]));
    map.apply(&batch).unwrap();
    assert!(map.edge("ground_1", "terrain_1").is_none());
    assert_eq!(map.neighbors("terrain_2").count(), 0);
    assert_eq!(map.robot_location("husky_1"), None);
    assert_eq!(map.component_count(), 2);
}

#[test]
fn replica_handles_duplicates_gaps_deferrals_and_snapshots() {
    let mut replica = MapReplica::new(common::triage());
    let b1 = add(
        "uav_1",
        1,
        1.0,
        vec![Node::region("road_1_from_uav", 35.4, 54.4)],
    );
    let b2 = add(
        "uav_1",
        2,
        2.0,
        vec![Node::region("road_2_from_uav", 27.5, 49.9)],
    );
    let b3 = DeltaBatch::new("uav_1", 3, 3.0).with(DeltaOp::AddConnections(vec![Connection::new(
        "road_1_from_uav",
        "road_2_from_uav",
    )]));
    // seq 3 first: gap 1..=2 reported, held.
    assert_eq!(
        replica.receive(b3.clone()).unwrap(),
        Receipt::Gap {
            first_missing: 1,
            last_missing: 2
        }
    );
    assert_eq!(replica.waiting_for().get("uav_1"), Some(&1));
    assert!(matches!(
        replica.receive(b1.clone()).unwrap(),
        Receipt::Applied { .. }
    ));
    assert_eq!(replica.receive(b1.clone()).unwrap(), Receipt::Duplicate);
    let Receipt::Applied { unblocked, .. } = replica.receive(b2).unwrap() else {
        panic!()
    };
    assert_eq!(unblocked, [("uav_1".to_string(), 3)]);
    assert!(
        replica
            .map()
            .edge("road_2_from_uav", "road_1_from_uav")
            .is_some()
    );
    // A spot batch that refers to a node jackal has not sent yet is deferred, then applied.
    let spot =
        DeltaBatch::new("spot_1", 1, 5.0).with(DeltaOp::AddConnections(vec![Connection::new(
            "person_0", "ground_2",
        )]));
    assert!(matches!(
        replica.receive(spot).unwrap(),
        Receipt::Deferred(_)
    ));
    let Receipt::Applied { unblocked, .. } = replica
        .receive(add(
            "jackal_1",
            1,
            4.0,
            vec![Node::object("person_0", -3.2, 24.2)],
        ))
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(unblocked, [("spot_1".to_string(), 1)]);
    // A snapshot resynchronises a fresh replica, which then continues the streams.
    let mut fresh = MapReplica::new(SemanticMap::new());
    fresh.resync(replica.snapshot());
    assert_eq!(fresh.map(), replica.map());
    assert_eq!(fresh.receive(b1).unwrap(), Receipt::Duplicate);
    // A batch bad in itself is an error and does not stall its robot's stream.
    let bad =
        DeltaBatch::new("husky_1", 1, 1.0).with(DeltaOp::AddConnections(vec![Connection::new(
            "ground_1", "ground_1",
        )]));
    assert!(fresh.receive(bad).is_err());
    assert!(matches!(
        fresh
            .receive(DeltaBatch::new("husky_1", 2, 2.0).with(DeltaOp::NoUpdates))
            .unwrap(),
        Receipt::Applied { .. }
    ));
}

#[test]
fn clock_going_backwards_does_not_undo_a_robots_own_edits() {
    let mut map = common::triage();
    let mk = |seq, stamp, x| {
        DeltaBatch::new("spot_1", seq, stamp).with(DeltaOp::UpdateNodeAttributes(vec![
            NodeUpdate {
                name: "ground_2".into(),
                position: Some(semantic_map::Position::xy(x, 20.0)),
                ..Default::default()
            },
        ]))
    };
    map.apply(&mk(1, 100.0, 1.0)).unwrap();
    map.apply(&mk(2, 50.0, 2.0)).unwrap();
    assert_eq!(map.node("ground_2").unwrap().position.x, 2.0);
}
