//! Confirmed tracks → object nodes: stable names, the nearest region in line of sight,
//! minimal delta batches (checked against `semantic_map::diff::diff`), reconnection, removal,
//! descriptions, the synthetic sequence end to end into the paper's triage map, bad input.

mod common;

use mapping::objects::synth::Scenario;
use mapping::objects::{
    AlwaysClear, LineOfSight, MapperConfig, ObjectMapper, OccupancyLineOfSight, TrackStatus,
    TrackView, Tracker, TrackerConfig,
};
use semantic_map::diff::diff;
use semantic_map::render::render_batch;
use semantic_map::{DeltaBatch, DeltaOp, Node, SemanticMap};

fn track(id: u32, label: &str, p: [f64; 3], confidence: f64, last_seen: f64) -> TrackView {
    TrackView {
        id,
        status: TrackStatus::Confirmed,
        label: label.into(),
        class: label.into(),
        point_in_map: p,
        sigma: [0.1; 3],
        confidence,
        label_confidence: [(label.to_string(), confidence)].into(),
        hits: 5,
        frames_in_view: 6,
        first_seen: 0.0,
        last_seen,
        frozen: false,
    }
}

/// Applies `batch` and checks it is minimal: the diff between the maps before and after
/// has exactly as many elementary edits.
fn apply_minimal(map: &mut SemanticMap, batch: &DeltaBatch) {
    let before = map.clone();
    map.apply(batch)
        .unwrap_or_else(|e| panic!("{e}: {batch:?}"));
    let d = diff(&before, map, &batch.robot, batch.seq, batch.stamp + 1.0);
    assert_eq!(
        d.op_count(),
        batch.op_count(),
        "not minimal:\n ours {batch:?}\n diff {d:?}"
    );
}

fn mapper() -> ObjectMapper {
    ObjectMapper::new("jackal_1", 1, MapperConfig::default()).unwrap()
}

#[test]
fn objects_become_nodes_connected_to_the_nearest_region() {
    let mut map = common::triage();
    let mut m = mapper();
    // A person near ground_2 (0, 20).
    let t = vec![track(0, "person", [-3.2, 24.2, 0.9], 0.8, 1.0)];
    let b = m.update(&map, &t, 1.0, &AlwaysClear).unwrap().unwrap();
    println!("{}", render_batch(&b));
    apply_minimal(&mut map, &b);
    let node = map.node("discovered_person_0").unwrap();
    assert_eq!(node.label, "person");
    assert_eq!(node.robot.as_deref(), Some("jackal_1"));
    assert_eq!(node.confidence, Some(0.8));
    assert_eq!(node.position.z, Some(0.9));
    assert!(map.edge("discovered_person_0", "ground_2").is_some());
    assert_eq!(m.region_of(0), Some("ground_2"));
    assert_eq!((b.robot.as_str(), b.seq), ("jackal_1", 1));

    // Nothing changed, or changes below the thresholds: no batch.
    assert!(m.update(&map, &t, 1.5, &AlwaysClear).unwrap().is_none());
    let small = vec![track(0, "person", [-3.15, 24.2, 0.9], 0.82, 1.5)];
    assert!(m.update(&map, &small, 2.0, &AlwaysClear).unwrap().is_none());

    // A real move: one update with only the position and last_seen.
    let moved = vec![track(0, "person", [-2.5, 24.0, 0.9], 0.82, 2.5)];
    let b = m.update(&map, &moved, 2.5, &AlwaysClear).unwrap().unwrap();
    assert_eq!(b.seq, 2);
    match &b.ops[..] {
        [DeltaOp::UpdateNodeAttributes(u)] => {
            assert_eq!(u.len(), 1);
            assert!(u[0].position.is_some() && u[0].last_seen == Some(2.5));
            assert!(u[0].confidence.is_none() && u[0].label.is_none());
        }
        ops => panic!("{ops:?}"),
    }
    apply_minimal(&mut map, &b);

    // A second person and a car; names count per label; a VLM description.
    m.describe(0, "a person waving, wearing a red jacket")
        .unwrap();
    let more = vec![
        moved[0].clone(),
        track(3, "person", [1.0, 44.0, 0.9], 0.7, 3.0),
        track(4, "parked car", [19.0, -22.0, 0.7], 0.9, 3.0),
    ];
    let b = m.update(&map, &more, 3.0, &AlwaysClear).unwrap().unwrap();
    println!("{}", render_batch(&b));
    apply_minimal(&mut map, &b);
    assert!(map.edge("discovered_person_1", "ground_3").is_some());
    assert!(map.edge("discovered_parked_car_0", "terrain_1").is_some());
    assert_eq!(
        map.node("discovered_person_0")
            .unwrap()
            .description
            .as_deref(),
        Some("a person waving, wearing a red jacket")
    );

    // Track 3 deleted by the tracker: its node goes, with its edge.
    let b = m
        .update(&map, &[more[0].clone(), more[2].clone()], 4.0, &AlwaysClear)
        .unwrap()
        .unwrap();
    assert_eq!(
        b.ops,
        vec![DeltaOp::RemoveNodes(vec!["discovered_person_1".into()])]
    );
    apply_minimal(&mut map, &b);
    // Names are never reused.
    let b = m
        .update(
            &map,
            &[track(9, "person", [0.0, 1.0, 0.9], 0.7, 5.0)],
            5.0,
            &AlwaysClear,
        )
        .unwrap()
        .unwrap();
    map.apply(&b).unwrap();
    assert!(map.contains("discovered_person_2"));
    assert_eq!(m.stats().batches, 5);
}

#[test]
fn names_skip_what_the_map_already_has() {
    let mut map = common::triage();
    let mut n = Node::object("discovered_person_0", 50.0, 50.0);
    n.robot = Some("spot_2".into());
    map.insert_prior_node(n).unwrap();
    let mut m = mapper();
    let b = m
        .update(
            &map,
            &[track(0, "person", [0.0, 1.0, 0.0], 0.7, 1.0)],
            1.0,
            &AlwaysClear,
        )
        .unwrap()
        .unwrap();
    map.apply(&b).unwrap();
    assert_eq!(m.name_of(0), Some("discovered_person_1"));
}

#[test]
fn line_of_sight_picks_the_nearest_visible_region() {
    let mut map = common::triage();
    let mut m = mapper();
    // Between ground_1 (0, 0) and ground_2 (0, 20), nearer ground_1; a wall at y = 5..6.
    let wall = OccupancyLineOfSight::new(|_x: f64, y: f64| (5.0..6.0).contains(&y), 0.1);
    let t = vec![track(0, "barrel", [0.5, 8.0, 0.5], 0.9, 1.0)];
    let b = m.update(&map, &t, 1.0, &wall).unwrap().unwrap();
    apply_minimal(&mut map, &b);
    assert_eq!(
        m.region_of(0),
        Some("ground_2"),
        "ground_1 is behind the wall"
    );
    // A closure works as well; nothing visible: added, unconnected, and connected later.
    let mut m2 = ObjectMapper::new("spot_1", 1, MapperConfig::default()).unwrap();
    let blind = |_: [f64; 2], _: [f64; 2]| false;
    let t2 = vec![track(7, "barrel", [0.5, 9.0, 0.5], 0.9, 1.0)];
    let b = m2.update(&map, &t2, 1.0, &blind).unwrap().unwrap();
    assert_eq!(b.ops.len(), 1, "only add_nodes: {b:?}");
    apply_minimal(&mut map, &b);
    assert_eq!(
        m2.unconnected(),
        vec!["discovered_barrel_1"],
        "_0 is taken by jackal_1"
    );
    let b = m2.update(&map, &t2, 2.0, &AlwaysClear).unwrap().unwrap();
    apply_minimal(&mut map, &b);
    assert_eq!(m2.region_of(7), Some("ground_1"));
    assert!(m2.unconnected().is_empty());
    assert!(!blind.clear([0.0; 2], [1.0; 2]));
}

#[test]
fn reconnects_when_regions_change() {
    let mut map = common::triage();
    let mut m = mapper();
    let t = vec![track(0, "person", [3.0, 10.0, 0.9], 0.8, 1.0)];
    let b = m.update(&map, &t, 1.0, &AlwaysClear).unwrap().unwrap();
    apply_minimal(&mut map, &b);
    let first = m.region_of(0).unwrap().to_string();
    // The region mapper adds a region next to the object: the connection moves.
    let mut add = DeltaBatch::new("jackal_1_regions", 1, 2.0);
    add.ops
        .push(DeltaOp::AddNodes(vec![Node::region("ground_9", 3.0, 11.0)]));
    add.ops.push(DeltaOp::AddConnections(vec![
        semantic_map::Connection::new("ground_9", "ground_2"),
    ]));
    map.apply(&add).unwrap();
    let b = m.update(&map, &t, 2.0, &AlwaysClear).unwrap().unwrap();
    assert_eq!(
        b.ops,
        vec![
            DeltaOp::RemoveConnections(vec![("discovered_person_0".into(), first)]),
            DeltaOp::AddConnections(vec![semantic_map::Connection::new(
                "discovered_person_0",
                "ground_9"
            )]),
        ]
    );
    apply_minimal(&mut map, &b);
    // The region disappears (regions merged): reconnected to the next nearest.
    let mut rm = DeltaBatch::new("jackal_1_regions", 2, 3.0);
    rm.ops.push(DeltaOp::RemoveNodes(vec!["ground_9".into()]));
    map.apply(&rm).unwrap();
    let b = m.update(&map, &t, 3.0, &AlwaysClear).unwrap().unwrap();
    assert!(matches!(&b.ops[..], [DeltaOp::AddConnections(c)] if c.len() == 1));
    apply_minimal(&mut map, &b);
    // Someone else removed the object: it is not re-added.
    let mut rm = DeltaBatch::new("basestation", 1, 4.0);
    rm.ops
        .push(DeltaOp::RemoveNodes(vec!["discovered_person_0".into()]));
    map.apply(&rm).unwrap();
    assert!(m.update(&map, &t, 4.0, &AlwaysClear).unwrap().is_none());
}

#[test]
fn synthetic_sequence_end_to_end_into_the_map() {
    // The synthetic objects placed around a line of regions every 5 m.
    let scenario = Scenario::default();
    let mut map = SemanticMap::new();
    let mut add = DeltaBatch::new("jackal_1_regions", 1, 0.0);
    let regions: Vec<Node> = (0..8)
        .map(|i| Node::region(format!("ground_{i}"), 5.0 * i as f64, 0.0))
        .collect();
    let edges = (1..8)
        .map(|i| semantic_map::Connection::new(format!("ground_{}", i - 1), format!("ground_{i}")))
        .collect();
    add.ops.push(DeltaOp::AddNodes(regions));
    add.ops.push(DeltaOp::AddConnections(edges));
    map.apply(&add).unwrap();

    let mut tracker = Tracker::new(TrackerConfig::default(), &scenario.labels()).unwrap();
    let mut m = mapper();
    let (mut batches, mut ops) = (0, 0);
    for f in scenario.generate() {
        let obs: Vec<_> = f.observations.iter().map(|o| o.0.clone()).collect();
        let robot = f.robot;
        tracker
            .update_in_view(f.stamp, &obs, &|p| scenario.in_view(robot, p))
            .unwrap();
        if let Some(b) = m
            .update(&map, &tracker.tracks(), f.stamp, &AlwaysClear)
            .unwrap()
        {
            batches += 1;
            ops += b.op_count();
            apply_minimal(&mut map, &b);
        }
    }
    let objects: Vec<&Node> = map.objects().collect();
    println!(
        "{} frames -> {batches} batches, {ops} elementary edits, {} object nodes: {}",
        scenario.frames,
        objects.len(),
        objects
            .iter()
            .map(|o| o.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert_eq!(objects.len(), scenario.objects.len());
    for o in &objects {
        assert_eq!(map.regions_seeing(&o.name).unwrap().len(), 1, "{}", o.name);
    }
    assert!(map.contains("discovered_chair_0") && map.contains("discovered_chair_1"));
    assert!(ops < 400, "minimal batches: {ops} edits for 200 frames");
}

#[test]
fn bad_input() {
    let map = common::triage();
    let mut m = mapper();
    let nan = vec![track(0, "person", [f64::NAN, 0.0, 0.0], 0.5, 1.0)];
    let e = m
        .update(&map, &nan, 1.0, &AlwaysClear)
        .unwrap_err()
        .to_string();
    assert!(e.contains("tracks[0] (id 0): position"), "{e}");
    let twice = vec![
        track(1, "person", [0.0; 3], 0.5, 1.0),
        track(1, "car", [1.0; 3], 0.5, 1.0),
    ];
    let e = m
        .update(&map, &twice, 1.0, &AlwaysClear)
        .unwrap_err()
        .to_string();
    assert!(e.contains("tracks[1]: id 1 given twice"), "{e}");
    let e = m
        .update(&map, &[], f64::NAN, &AlwaysClear)
        .unwrap_err()
        .to_string();
    assert!(e.contains("stamp NaN is not finite"), "{e}");
    assert!(
        m.describe(0, "  ")
            .unwrap_err()
            .to_string()
            .contains("empty")
    );
    let e = ObjectMapper::new("jackal 1", 1, MapperConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("robot name") && e.contains("jackal 1"), "{e}");
    let e = ObjectMapper::new(
        "jackal_1",
        1,
        MapperConfig {
            name_prefix: "found it".into(),
            ..MapperConfig::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("name_prefix"), "{e}");
    let e = ObjectMapper::new(
        "jackal_1",
        1,
        MapperConfig {
            max_connection_distance: -1.0,
            ..MapperConfig::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("max_connection_distance"), "{e}");
    // A label that makes no name characters still gives a valid name.
    let mut m = mapper();
    let b = m
        .update(
            &map,
            &[track(0, "\"()\"", [0.0; 3], 0.5, 1.0)],
            1.0,
            &AlwaysClear,
        )
        .unwrap()
        .unwrap();
    assert_eq!(m.name_of(0), Some("discovered_object_0"));
    let mut map2 = map.clone();
    map2.apply(&b).unwrap();
}
