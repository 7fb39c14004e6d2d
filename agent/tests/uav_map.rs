//! The UAV road-graph mapper on a simulated UAV: a flight over
//! `triage_park` adds `_from_uav` road regions near the flown area, joined to the map, and
//! the objects seen near the roads; missing or bad frames are skipped without a panic.

use agent::{
    Agent, AgentProfile, OverheadFrame, RobotInterface, SimRobot, Timing, UavMapperConfig,
};
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::{self, OutcomeReport};
use semantic_map::{NodeKind, SemanticMap};

fn profile(name: &str) -> AgentProfile {
    let path = format!(
        "{}/../profiles/agents/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    AgentProfile::load(std::path::Path::new(&path)).unwrap()
}

fn uav_rig(start: [f64; 3]) -> (Agent, SimRobot, tempfile::TempDir) {
    let spec = sim::WorldSpec::builtin("triage_park").unwrap();
    let prior = sim::truth_map(&spec).unwrap();
    let p = profile("uav_1");
    let robot = SimRobot::new(sim::World::new(spec, 5), &p, start).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, prior, dir.path(), Timing::default()).unwrap();
    agent.enable_uav_mapper(UavMapperConfig::default(), 10.0);
    (agent, robot, dir)
}

fn run(agent: &mut Agent, robot: &mut SimRobot, call: &str, max_s: f64) -> OutcomeReport {
    let m = to_agent::Message::Subtask(Subtask {
        id: 1,
        call: call.to_string(),
        deadline_s: None,
        mode: Mode::Queue,
    });
    agent.handle(m, robot).unwrap();
    let end = robot.time() + max_s;
    while robot.time() < end {
        robot.advance(0.1);
        agent.tick(robot).unwrap();
        for (_, bytes) in agent.take_outgoing() {
            if let Ok(to_basestation::Message::Outcome(o)) = to_basestation::decode(&bytes) {
                return o;
            }
        }
    }
    panic!("no outcome for {call} within {max_s} s");
}

fn uav_nodes(map: &SemanticMap, kind: NodeKind) -> Vec<&semantic_map::Node> {
    map.nodes()
        .filter(|n| n.kind == kind && n.name.ends_with("_from_uav"))
        .collect()
}

#[test]
fn explore_flight_adds_road_regions_and_the_barrel_from_overhead_frames() {
    let (mut agent, mut robot, _dir) = uav_rig([0.0, 0.0, 0.0]);
    let before = agent.map().len();
    let o = run(
        &mut agent,
        &mut robot,
        "uav_explore_to(x=44.0, y=100.0)",
        120.0,
    );
    let o = o.outcome();
    println!("{}", o.render());
    assert!(o.success, "{o:?}");
    let map = agent.map();
    let roads = uav_nodes(map, NodeKind::Region);
    let objects = uav_nodes(map, NodeKind::Object);
    println!(
        "footprints {}, uav batches {}, map {} -> {} nodes, {} UAV road regions, objects: {:?}",
        agent.uav_footprints(),
        agent.stats().uav_batches,
        before,
        map.len(),
        roads.len(),
        objects
            .iter()
            .map(|n| format!(
                "{} '{}' at ({:.1}, {:.1})",
                n.name, n.label, n.position.x, n.position.y
            ))
            .collect::<Vec<_>>()
    );
    assert!(agent.uav_footprints() >= 4);
    assert_eq!(agent.stats().rejected_batches, 0);
    assert!(roads.len() >= 5, "{} road regions", roads.len());
    // Every UAV road region lies on or near a road of the world (main, north, east roads).
    let on_road = |x: f64, y: f64| {
        let near = |x0: f64, x1: f64, y0: f64, y1: f64| {
            x >= x0 - 4.0 && x <= x1 + 4.0 && y >= y0 - 4.0 && y <= y1 + 4.0
        };
        near(-3.0, 3.0, -10.0, 56.0)
            || near(-3.0, 60.0, 50.0, 56.0)
            || near(40.0, 46.0, 56.0, 115.0)
            || near(6.0, 32.0, 38.0, 48.0)
    };
    let off: Vec<_> = roads
        .iter()
        .filter(|n| !on_road(n.position.x, n.position.y))
        .map(|n| (n.name.clone(), n.position.x, n.position.y))
        .collect();
    assert!(
        off.len() * 5 <= roads.len(),
        "off-road UAV regions: {off:?}"
    );
    // Road regions along the east road, which the flight passed over.
    assert!(
        roads
            .iter()
            .any(|n| (40.0..=46.0).contains(&n.position.x) && n.position.y > 80.0)
    );
    // Joined to the ground regions of the map.
    let linked = roads
        .iter()
        .filter(|n| map.neighbors(&n.name).any(|m| !m.ends_with("_from_uav")))
        .count();
    println!(
        "{} of {} UAV road regions off the roads (±4 m), {linked} joined to ground regions",
        off.len(),
        roads.len()
    );
    assert!(linked >= 1, "no UAV region connected to the map");
    assert!(
        objects.iter().any(|n| n.label == "chemical barrel"
            && (n.position.x - 48.0).hypot(n.position.y - 100.0) < 3.0),
        "no chemical barrel from the UAV"
    );
    for n in &objects {
        assert!(
            map.neighbors(&n.name).next().is_some(),
            "{} not connected",
            n.name
        );
    }
}

#[test]
fn uav_map_of_a_region_maps_the_roads_around_it() {
    let (mut agent, mut robot, _dir) = uav_rig([0.0, 0.0, 0.0]);
    let target = agent
        .map()
        .nearest_region(30.0, 53.0)
        .unwrap()
        .0
        .name
        .clone();
    let o = run(
        &mut agent,
        &mut robot,
        &format!("uav_map(region_node='{target}')"),
        120.0,
    );
    let o = o.outcome();
    println!("{}", o.render());
    assert!(o.success, "{o:?}");
    let roads = uav_nodes(agent.map(), NodeKind::Region);
    println!(
        "footprints {}, {} UAV road regions",
        agent.uav_footprints(),
        roads.len()
    );
    // The north road (y 50..56) under the region.
    assert!(
        roads
            .iter()
            .any(|n| (48.0..=58.0).contains(&n.position.y) && (20.0..=40.0).contains(&n.position.x)),
        "no UAV region on the north road"
    );
}

#[test]
fn missing_and_bad_overhead_frames_are_skipped_without_a_panic() {
    let (mut agent, mut robot, _dir) = uav_rig([0.0, 0.0, 0.0]);
    // No frame yet (nothing advanced): tick takes none.
    agent.tick(&mut robot).unwrap();
    assert_eq!(agent.uav_footprints(), 0);
    let bad = OverheadFrame {
        stamp: 1.0,
        width: 10,
        height: 10,
        labels: vec![1; 7],
        classes: vec!["background".into(), "road".into()],
        intrinsics: [5.0, 5.0, 5.0, 5.0],
        position: [0.0, 0.0, 30.0],
        yaw: 0.0,
    };
    agent.map_overhead(&bad, 1.0).unwrap();
    let no_road = OverheadFrame {
        labels: vec![0; 100],
        classes: vec!["background".into()],
        stamp: 5.0,
        ..bad.clone()
    };
    agent.map_overhead(&no_road, 5.0).unwrap();
    let log = agent.take_log();
    assert!(log.iter().any(|l| l.contains("10×10")), "{log:?}");
    assert_eq!(agent.stats().uav_batches, 0);
    // A frame without road pixels is a footprint with nothing to add.
    let empty = OverheadFrame {
        labels: vec![0; 100],
        stamp: 20.0,
        position: [50.0, 0.0, 30.0],
        ..bad
    };
    agent.map_overhead(&empty, 20.0).unwrap();
    assert_eq!(agent.stats().uav_batches, 0);
    assert_eq!(agent.uav_footprints(), 1);
}

#[test]
fn an_idle_uav_maps_nothing() {
    // Frames taken while no subtask runs are dropped: the planner's first round sees the
    // prior map only (the UAV is not flying a mission yet).
    let (mut agent, mut robot, _dir) = uav_rig([0.0, 0.0, 0.0]);
    let before = agent.map().len();
    while robot.time() < 5.0 {
        robot.advance(0.1);
        agent.tick(&mut robot).unwrap();
    }
    assert_eq!(agent.uav_footprints(), 0);
    assert_eq!(agent.stats().uav_batches, 0);
    assert_eq!(agent.map().len(), before);
}
