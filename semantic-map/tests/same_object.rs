//! The same-object clause of the merge rule: object nodes of one label from different robots
//! within the gate are one node. Properties over random multi-robot streams, and a UAV and a
//! ground robot seeing one car.

use std::collections::{BTreeMap, BTreeSet};

use proptest::prelude::*;
use semantic_map::{
    Connection, DeltaBatch, DeltaOp, Node, NodeKind, NodeUpdate, ObjectMerge, Position,
    SameObjectRule, SemanticMap,
};

const ROBOTS: [&str; 3] = ["jackal_1", "spot_1", "uav_1"];
const LABELS: [&str; 2] = ["car", "person"];

/// Prior map: regions r0..r3 in a row 4 m apart, and one prior car near r1.
fn base_map() -> SemanticMap {
    let mut map = SemanticMap::new();
    for i in 0..4 {
        map.insert_prior_node(Node::region(format!("r{i}"), i as f64 * 4.0, 0.0))
            .unwrap();
    }
    for i in 0..3 {
        map.insert_prior_edge(&Connection::new(format!("r{i}"), format!("r{}", i + 1)))
            .unwrap();
    }
    let mut car = Node::object("prior_car", 4.0, 2.0);
    car.label = "car".into();
    map.insert_prior_node(car).unwrap();
    map.insert_prior_edge(&Connection::new("prior_car", "r1"))
        .unwrap();
    map
}

/// One robot's stream: adds of its own objects (seen from a prior region), moves, removals.
fn stream(robot: &str, actions: &[(u8, u8, u8, u8)]) -> Vec<DeltaBatch> {
    let mut own: Vec<String> = Vec::new();
    let mut out = Vec::new();
    for (seq, &(kind, a, b, c)) in actions.iter().enumerate() {
        let stamp = seq as f64 + f64::from(c % 3);
        let mut batch = DeltaBatch::new(robot, seq as u64 + 1, stamp);
        // Positions on a 0.25 m lattice over 14 m × 4 m: near pairs are common.
        let at = |u: u8, v: u8| (f64::from(u % 56) * 0.25, f64::from(v % 16) * 0.25);
        match kind % 4 {
            0 | 1 => {
                let name = format!("{robot}_obj{}", own.len());
                let (x, y) = at(a, b);
                let mut node = Node::object(&name, x, y);
                node.label = LABELS[usize::from(c) % LABELS.len()].into();
                node.robot = Some(robot.to_string());
                node.first_seen = Some(stamp);
                node.last_seen = Some(stamp);
                node.confidence = Some(f64::from(c) / 255.0);
                // Ground robots localise in 3-D, the UAV on the ground plane.
                if !robot.starts_with("uav") {
                    node.position.z = Some(0.5);
                }
                let region = format!("r{}", usize::from(a) % 4);
                own.push(name.clone());
                batch.ops.push(DeltaOp::AddNodes(vec![node]));
                batch
                    .ops
                    .push(DeltaOp::AddConnections(vec![Connection::new(name, region)]));
            }
            2 if !own.is_empty() => {
                let name = own[usize::from(a) % own.len()].clone();
                let (x, y) = at(b, c);
                batch
                    .ops
                    .push(DeltaOp::UpdateNodeAttributes(vec![NodeUpdate {
                        name,
                        position: Some(Position::xy(x, y)),
                        last_seen: Some(stamp),
                        ..NodeUpdate::default()
                    }]));
            }
            3 if !own.is_empty() => {
                let name = own.remove(usize::from(a) % own.len());
                batch.ops.push(DeltaOp::RemoveNodes(vec![name]));
            }
            _ => batch.ops.push(DeltaOp::NoUpdates),
        }
        out.push(batch);
    }
    out
}

type Plan = Vec<Vec<(u8, u8, u8, u8)>>;

fn plan() -> impl Strategy<Value = Plan> {
    let action = (any::<u8>(), any::<u8>(), any::<u8>(), any::<u8>());
    prop::collection::vec(prop::collection::vec(action, 1..12), ROBOTS.len())
}

fn streams(plan: &Plan) -> Vec<Vec<DeltaBatch>> {
    plan.iter()
        .zip(ROBOTS)
        .map(|(actions, robot)| stream(robot, actions))
        .collect()
}

/// Interleaves per-robot streams, keeping each robot's order, choosing by `choices`.
fn interleave(streams: &[Vec<DeltaBatch>], choices: &[u8]) -> Vec<DeltaBatch> {
    let mut cursors = vec![0; streams.len()];
    let total: usize = streams.iter().map(Vec::len).sum();
    let mut out = Vec::with_capacity(total);
    let mut c = 0;
    while out.len() < total {
        let open: Vec<usize> = (0..streams.len())
            .filter(|&r| cursors[r] < streams[r].len())
            .collect();
        let r = open[choices.get(c).copied().unwrap_or(0) as usize % open.len()];
        c += 1;
        out.push(streams[r][cursors[r]].clone());
        cursors[r] += 1;
    }
    out
}

fn apply_all(order: &[DeltaBatch]) -> SemanticMap {
    let mut map = base_map();
    for batch in order {
        map.apply(batch).unwrap_or_else(|e| panic!("{e}"));
    }
    map
}

fn source(n: &Node) -> &str {
    n.robot.as_deref().unwrap_or("")
}

/// Checks the merged view against the raw map it came from; `Err` says what is wrong.
fn check(raw: &SemanticMap, merged: &ObjectMerge, rule: &SameObjectRule) -> Result<(), String> {
    let view = &merged.map;
    let group_of: BTreeMap<&str, usize> = merged
        .groups
        .iter()
        .enumerate()
        .flat_map(|(g, names)| names.iter().map(move |n| (n.as_str(), g)))
        .collect();
    // Groups: two or more nodes of one label, one per source, joined by gated pairs.
    for names in &merged.groups {
        let nodes: Vec<&Node> = names.iter().map(|n| raw.node(n).unwrap()).collect();
        if nodes.len() < 2 {
            return Err(format!("group {names:?} has one member"));
        }
        let sources: BTreeSet<&str> = nodes.iter().map(|n| source(n)).collect();
        if sources.len() != nodes.len() {
            return Err(format!("group {names:?} has two nodes of one source"));
        }
        if nodes.iter().any(|n| n.label != nodes[0].label) {
            return Err(format!("group {names:?} mixes labels"));
        }
        let mut reached = BTreeSet::from([0usize]);
        let mut frontier = vec![0usize];
        while let Some(i) = frontier.pop() {
            for j in 0..nodes.len() {
                if nodes[i].position.distance_xy(&nodes[j].position) <= rule.gate_m
                    && reached.insert(j)
                {
                    frontier.push(j);
                }
            }
        }
        if reached.len() != nodes.len() {
            return Err(format!("group {names:?} is not joined by gated pairs"));
        }
        let canonical = view
            .node(&names[0])
            .ok_or(format!("{} missing", names[0]))?;
        if canonical.attributes.get("merged_from") != Some(&serde_json::json!(names)) {
            return Err(format!("{} does not list its members", names[0]));
        }
    }
    // Maximal: a gated pair of one label and two sources is one group, or its groups share
    // a source.
    let objects: Vec<&Node> = raw.objects().collect();
    let sources_of = |n: &Node| -> BTreeSet<String> {
        match group_of.get(n.name.as_str()) {
            Some(&g) => merged.groups[g]
                .iter()
                .map(|m| source(raw.node(m).unwrap()).to_string())
                .collect(),
            None => BTreeSet::from([source(n).to_string()]),
        }
    };
    for (i, a) in objects.iter().enumerate() {
        for b in &objects[i + 1..] {
            if a.label != b.label
                || source(a) == source(b)
                || a.position.distance_xy(&b.position) > rule.gate_m
            {
                continue;
            }
            let together = group_of.contains_key(a.name.as_str())
                && group_of.get(a.name.as_str()) == group_of.get(b.name.as_str());
            if !together && sources_of(a).is_disjoint(&sources_of(b)) {
                return Err(format!("{} and {} should be one object", a.name, b.name));
            }
        }
    }
    // Every raw object resolves to a view object; only aliases are gone.
    for o in &objects {
        let to = merged.resolve(&o.name);
        if view.node(to).is_none_or(|n| n.kind != NodeKind::Object) {
            return Err(format!("{} resolves to {to}, not an object", o.name));
        }
        if view.contains(&o.name) == merged.aliases.contains_key(&o.name) {
            return Err(format!("{}: alias and node at once, or neither", o.name));
        }
    }
    if view.objects().count() + merged.aliases.len() != objects.len() {
        return Err("object count does not add up".into());
    }
    // Regions, their edges and robot locations are untouched; visibility edges follow.
    if !view.regions().eq(raw.regions()) || !view.region_connections().eq(raw.region_connections())
    {
        return Err("regions changed".into());
    }
    if view.robot_locations() != raw.robot_locations() {
        return Err("robot locations changed".into());
    }
    for ((object, region), _) in raw.object_connections() {
        if view.edge(merged.resolve(object), region).is_none() {
            return Err(format!("edge {object}--{region} lost"));
        }
    }
    for ((object, _), _) in view.object_connections() {
        if merged.aliases.contains_key(object) {
            return Err(format!("edge of merged-away {object} kept"));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn merged_objects_follow_the_rule_in_any_arrival_order(
        plan in plan(),
        first in prop::collection::vec(any::<u8>(), 40),
        second in prop::collection::vec(any::<u8>(), 40),
        gate in prop::sample::select(vec![0.0, 0.3, 1.5, 4.0]),
    ) {
        let rule = SameObjectRule { gate_m: gate };
        let streams = streams(&plan);
        let a = apply_all(&interleave(&streams, &first));
        let b = apply_all(&interleave(&streams, &second));
        let (ma, mb) = (a.with_same_objects_merged(&rule), b.with_same_objects_merged(&rule));
        prop_assert_eq!(&ma, &mb);
        if let Err(e) = check(&a, &ma, &rule) {
            return Err(TestCaseError::fail(e));
        }
    }
}

/// The ground robot's car is localised in 3-D from depth; the UAV's is on the ground plane
/// from its overhead view, 0.8 m off. A third car the UAV sees 6 m away is another car.
#[test]
fn a_uav_and_a_ground_robot_seeing_one_car_give_one_node() {
    let mut map = base_map();
    let mut ground = Node::object("jackal_1_b1_car_0", 9.0, 2.5);
    ground.label = "car".into();
    ground.position.z = Some(0.7);
    ground.robot = Some("jackal_1".into());
    ground.first_seen = Some(12.0);
    ground.last_seen = Some(20.0);
    ground.confidence = Some(0.8);
    map.apply(
        &DeltaBatch::new("jackal_1", 1, 20.0)
            .with(DeltaOp::AddNodes(vec![ground]))
            .with(DeltaOp::AddConnections(vec![Connection::new(
                "jackal_1_b1_car_0",
                "r2",
            )])),
    )
    .unwrap();
    let uav_car = |name: &str, x: f64, y: f64| {
        let mut n = Node::object(name, x, y);
        n.label = "car".into();
        n.robot = Some("uav_1".into());
        n.first_seen = Some(5.0);
        n.last_seen = Some(15.0);
        n.confidence = Some(0.6);
        n.description = Some("from_uav".into());
        n.attributes
            .insert("area_m2".into(), serde_json::json!(7.5));
        n
    };
    map.apply(
        &DeltaBatch::new("uav_1", 1, 15.0)
            .with(DeltaOp::AddNodes(vec![
                uav_car("uav_1_b1_car_0_from_uav", 9.5, 3.1),
                uav_car("uav_1_b1_car_1_from_uav", 9.0, 9.0),
            ]))
            .with(DeltaOp::AddConnections(vec![
                Connection::new("uav_1_b1_car_0_from_uav", "r3"),
                Connection::new("uav_1_b1_car_1_from_uav", "r3"),
            ])),
    )
    .unwrap();
    let rule = SameObjectRule::default();
    let merged = map.with_same_objects_merged(&rule);
    check(&map, &merged, &rule).unwrap();
    assert_eq!(
        merged.groups,
        vec![vec![
            "jackal_1_b1_car_0".to_string(),
            "uav_1_b1_car_0_from_uav".to_string()
        ]]
    );
    let cars: Vec<&Node> = merged.map.objects().filter(|n| n.label == "car").collect();
    // The prior car at (4, 2), the merged one, the UAV's far car.
    assert_eq!(cars.len(), 3, "{cars:?}");
    let car = merged.map.node("jackal_1_b1_car_0").unwrap();
    // The UAV saw it first, but the node is the ground robot's: named and placed where the
    // 3-D localisation put it, seen by both, from 5 s to 20 s, with both edges.
    assert_eq!(
        car.position,
        Position {
            x: 9.0,
            y: 2.5,
            z: Some(0.7)
        }
    );
    assert_eq!(car.robot.as_deref(), Some("jackal_1"));
    assert_eq!(car.confidence, Some(0.8));
    assert_eq!((car.first_seen, car.last_seen), (Some(5.0), Some(20.0)));
    assert_eq!(car.description.as_deref(), Some("from_uav"));
    assert_eq!(car.attributes["area_m2"], serde_json::json!(7.5));
    assert_eq!(
        car.attributes["observed_by"],
        serde_json::json!(["jackal_1", "uav_1"])
    );
    assert!(merged.map.edge("jackal_1_b1_car_0", "r2").is_some());
    assert!(merged.map.edge("jackal_1_b1_car_0", "r3").is_some());
    assert!(!merged.map.contains("uav_1_b1_car_0_from_uav"));
    assert_eq!(
        merged.resolve("uav_1_b1_car_0_from_uav"),
        "jackal_1_b1_car_0"
    );
    // The UAV keeps updating its own name in the map; the view follows.
    map.apply(
        &DeltaBatch::new("uav_1", 2, 25.0).with(DeltaOp::UpdateNodeAttributes(vec![NodeUpdate {
            name: "uav_1_b1_car_0_from_uav".into(),
            last_seen: Some(25.0),
            ..NodeUpdate::default()
        }])),
    )
    .unwrap();
    let again = map.with_same_objects_merged(&rule);
    assert_eq!(
        again.map.node("jackal_1_b1_car_0").unwrap().last_seen,
        Some(25.0)
    );
    // The same scene with the prior car under the UAV's: the prior name stands for both.
    let mut near_prior = base_map();
    near_prior
        .apply(
            &DeltaBatch::new("uav_1", 1, 15.0).with(DeltaOp::AddNodes(vec![uav_car(
                "uav_1_b1_car_0_from_uav",
                4.6,
                2.4,
            )])),
        )
        .unwrap();
    let m = near_prior.with_same_objects_merged(&rule);
    assert_eq!(m.resolve("uav_1_b1_car_0_from_uav"), "prior_car");
    assert!(m.map.edge("prior_car", "r1").is_some());
}
