//! Behavior execution in the simulator, in process (no network): blocked edge, capability
//! refusal, map_region, inspect, explore with regions added, cancel and pre-empt, deadline.

use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use behaviors::FailureReason;
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::{self, OutcomeReport};
use semantic_map::{DeltaBatch, DeltaOp, NodeKind, SemanticMap};

fn world_path() -> String {
    format!("{}/worlds/outpost.json", env!("CARGO_MANIFEST_DIR"))
}

fn profile(name: &str) -> AgentProfile {
    let path = format!(
        "{}/../profiles/agents/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    AgentProfile::load(std::path::Path::new(&path)).unwrap()
}

/// The ground truth without the regions west of x = -20 (unexplored).
pub fn partial_prior(spec: &sim::WorldSpec) -> SemanticMap {
    let mut map = sim::truth_map(spec).unwrap();
    let west: Vec<String> = map
        .regions()
        .filter(|n| n.position.x < -20.0)
        .map(|n| n.name.clone())
        .collect();
    map.apply(&DeltaBatch::new("basestation", 1, 0.0).with(DeltaOp::RemoveNodes(west)))
        .unwrap();
    map
}

struct Rig {
    seen: std::collections::BTreeSet<u64>,
    agent: Agent,
    robot: SimRobot,
    _dir: tempfile::TempDir,
}

fn rig(name: &str) -> Rig {
    let spec = sim::WorldSpec::load(&world_path()).unwrap();
    let prior = partial_prior(&spec);
    let p = profile(name);
    let start = p.sim_start.unwrap();
    let robot = SimRobot::new(sim::World::new(spec, 3), &p, start).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let lidar = p.capabilities().contains(&behaviors::Capability::Lidar);
    let mut agent = Agent::new(p, prior, dir.path(), Timing::default()).unwrap();
    if lidar {
        agent
            .enable_free_space_mapper(robot.lidar_height())
            .unwrap();
    }
    Rig {
        seen: Default::default(),
        agent,
        robot,
        _dir: dir,
    }
}

fn nearest(map: &SemanticMap, x: f64, y: f64) -> String {
    map.nearest_region(x, y).unwrap().0.name.clone()
}

impl Rig {
    fn send(&mut self, id: u64, call: &str, mode: Mode) {
        let m = to_agent::Message::Subtask(Subtask {
            id,
            call: call.to_string(),
            deadline_s: None,
            mode,
        });
        self.agent.handle(m, &mut self.robot).unwrap();
    }

    /// Steps until an outcome arrives (or `max_s` robot seconds pass).
    fn run(&mut self, max_s: f64) -> Vec<OutcomeReport> {
        let end = self.robot.time() + max_s;
        let mut outcomes = Vec::new();
        while self.robot.time() < end {
            self.robot.advance(0.05);
            self.agent.tick(&mut self.robot).unwrap();
            for (_, bytes) in self.agent.take_outgoing() {
                if let Ok(to_basestation::Message::Outcome(o)) = to_basestation::decode(&bytes)
                    && self.seen.insert(o.seq)
                {
                    outcomes.push(o);
                }
            }
            if !outcomes.is_empty() && self.agent.idle() {
                break;
            }
        }
        outcomes
    }
}

#[test]
fn blocked_edge_fails_with_its_reason_and_leaves_the_map() {
    let mut r = rig("jackal_1");
    let target = nearest(r.agent.map(), 38.0, 2.0);
    r.send(
        1,
        &format!("ugv_navigate(region_node='{target}')"),
        Mode::Queue,
    );
    let out = r.run(120.0);
    assert_eq!(out.len(), 1, "{out:?}");
    let o = out[0].outcome();
    println!("{}", o.render());
    let Some(FailureReason::Blocked { from, to }) = &o.reason else {
        panic!("expected a blocked edge, got {o:?}");
    };
    let (a, b) = (
        r.agent.map().node(from).unwrap(),
        r.agent.map().node(to).unwrap(),
    );
    assert!(
        a.position.x < 31.0 && b.position.x > 33.0,
        "{from} {:?} -> {to} {:?}",
        a.position,
        b.position
    );
    assert!(r.agent.map().edge(from, to).is_none(), "edge removed");
    assert!(
        o.render()
            .contains(&format!("path between {from} and {to} was blocked"))
    );
    assert!(!o.map_batches.is_empty());
}

#[test]
fn inspect_is_refused_for_the_husky_with_the_reason() {
    let mut r = rig("husky_1");
    r.send(
        1,
        "ugv_inspect(object_node='barrel_1', query='is it leaking?')",
        Mode::Queue,
    );
    let out = r.run(5.0);
    let o = out[0].outcome();
    println!("{}", o.render());
    assert_eq!(
        o.reason,
        Some(FailureReason::Capability {
            missing: "camera".into()
        })
    );
    assert!(o.render().contains("robot has no camera"));
}

#[test]
fn spot_maps_a_region_and_inspects_the_barrel() {
    let mut r = rig("spot_1");
    let viewpoint = nearest(r.agent.map(), 10.0, 4.0);
    r.send(
        1,
        &format!("ugv_map_region(region_node='{viewpoint}')"),
        Mode::Queue,
    );
    let out = r.run(120.0);
    let o = out[0].outcome();
    println!("{}", o.render());
    assert!(o.success, "{o:?}");
    // The simulated camera's detections went through the tracker and the object mapper:
    // the barrel 3 m north of the region is one object node of the Spot's, placed within
    // 1 m, connected to the region, and named in the answer.
    let map = r.agent.map();
    let barrels: Vec<&semantic_map::Node> = map
        .nodes()
        .filter(|n| n.kind == NodeKind::Object && n.label == "chemical barrel")
        .filter(|n| n.robot.as_deref() == Some("spot_1"))
        .collect();
    assert_eq!(barrels.len(), 1, "{barrels:?}");
    let barrel = barrels[0];
    assert!(
        barrel.name.starts_with("spot_1_b1_chemical_barrel_"),
        "{}",
        barrel.name
    );
    let off = (barrel.position.x - 10.0).hypot(barrel.position.y - 7.0);
    assert!(off < 1.0, "the barrel node is {off:.2} m from the barrel");
    assert!(map.edge(&barrel.name, &viewpoint).is_some());
    let answer = o.answer.as_deref().unwrap_or("");
    assert!(
        answer.contains("in view: ")
            && answer.contains(&format!("{} (chemical barrel)", barrel.name)),
        "{answer}"
    );
    assert!(r.agent.stats().detection_frames > 0);
    assert!(!r.agent.pipeline().tracker().tracks().is_empty());
    r.send(
        2,
        "ugv_inspect(object_node='barrel_1', query='is it leaking?')",
        Mode::Queue,
    );
    let out = r.run(120.0);
    let o = out[0].outcome();
    println!("{}", o.render());
    assert!(o.success, "{o:?}");
    assert!(
        o.answer.as_deref().unwrap_or("").contains("leaking"),
        "{o:?}"
    );
}

#[test]
fn explore_adds_regions_in_unknown_space_and_reaches_the_coordinate() {
    let mut r = rig("husky_1");
    let before = r.agent.map().regions().count();
    r.send(1, "ugv_explore_to_coord(x=-34.0, y=0.0)", Mode::Queue);
    let out = r.run(120.0);
    let o = out[0].outcome();
    println!("{}", o.render());
    assert!(o.success, "{o:?}");
    let added: Vec<String> = r
        .agent
        .map()
        .regions()
        .filter(|n| n.name.starts_with("husky_1_b1_"))
        .map(|n| n.name.clone())
        .collect();
    assert!(added.len() >= 2, "regions added: {added:?}");
    assert!(r.agent.map().regions().count() > before);
    // The added regions connect to the known map.
    let home = nearest(r.agent.map(), -16.0, -2.0);
    assert!(
        r.agent
            .map()
            .path_exists(&home, added.last().unwrap())
            .unwrap()
    );
}

#[test]
fn cancel_preempt_and_deadline() {
    let mut r = rig("jackal_1");
    let far = nearest(r.agent.map(), 28.0, 2.0);
    r.send(
        1,
        &format!("ugv_navigate(region_node='{far}')"),
        Mode::Queue,
    );
    r.send(
        2,
        &format!("ugv_navigate(region_node='{far}')"),
        Mode::Queue,
    );
    r.robot.advance(0.05);
    r.agent.tick(&mut r.robot).unwrap();
    r.send(3, "ugv_explore_to_coord(x=-30.0, y=0.0)", Mode::Preempt);
    let mut reasons = Vec::new();
    for (_, b) in r.agent.take_outgoing() {
        if let Ok(to_basestation::Message::Outcome(o)) = to_basestation::decode(&b)
            && r.seen.insert(o.seq)
        {
            reasons.push((o.subtask, o.outcome().reason));
        }
    }
    assert_eq!(
        reasons,
        vec![
            (1, Some(FailureReason::Preempted)),
            (2, Some(FailureReason::Preempted))
        ]
    );
    r.agent
        .handle(to_agent::Message::Cancel { subtask: 3 }, &mut r.robot)
        .unwrap();
    let out: Vec<_> = r
        .agent
        .take_outgoing()
        .into_iter()
        .filter_map(|(_, b)| match to_basestation::decode(&b) {
            Ok(to_basestation::Message::Outcome(o)) if r.seen.insert(o.seq) => Some(o),
            _ => None,
        })
        .collect();
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].outcome().reason, Some(FailureReason::Cancelled));
    // Deadline.
    let m = to_agent::Message::Subtask(Subtask {
        id: 4,
        call: format!("ugv_navigate(region_node='{far}')"),
        deadline_s: Some(3.0),
        mode: Mode::Queue,
    });
    r.agent.handle(m, &mut r.robot).unwrap();
    let out = r.run(10.0);
    assert_eq!(
        out[0].outcome().reason,
        Some(FailureReason::Timeout { after_s: 3.0 })
    );
    // A repeated id is ignored; a bad call is answered.
    r.send(4, "ugv_navigate(region_node='x')", Mode::Queue);
    r.send(5, "ugv_fly(", Mode::Queue);
    let out = r.run(2.0);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].subtask, 5);
    assert!(out[0].outcome().render().contains("cannot parse"));
}

/// A rig on the triage park with `regions` and `edges` as the map, the Jackal at `start`.
fn park_rig(regions: &[(&str, f64, f64)], edges: &[(&str, &str)], start: [f64; 3]) -> Rig {
    let spec = sim::WorldSpec::load("triage_park").unwrap();
    let mut prior = SemanticMap::new();
    let batch = DeltaBatch::new("prior", 1, 0.0)
        .with(DeltaOp::AddNodes(
            regions
                .iter()
                .map(|(n, x, y)| semantic_map::Node::region(*n, *x, *y))
                .collect(),
        ))
        .with(DeltaOp::AddConnections(
            edges
                .iter()
                .map(|(a, b)| semantic_map::Connection::new(*a, *b))
                .collect(),
        ));
    prior.apply(&batch).unwrap();
    let p = profile("jackal_1");
    let robot = SimRobot::new(sim::World::new(spec, 7), &p, start).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let agent = Agent::new(p, prior, dir.path(), Timing::default()).unwrap();
    Rig {
        seen: Default::default(),
        agent,
        robot,
        _dir: dir,
    }
}

/// A region the graph routes through lies in the triage park's pond: the leg into it ends
/// on the shore, short of it, so that edge leaves the map and the robot re-plans over the
/// graph's other way round, and the navigation succeeds.
#[test]
fn a_blocked_edge_is_removed_and_the_robot_goes_around_it() {
    let regions = [
        ("north", -22.0, -20.0),
        ("pond", -22.0, -33.5),
        ("south", -22.0, -46.0),
        ("west", -36.0, -33.5),
    ];
    let edges = [
        ("north", "pond"),
        ("pond", "south"),
        ("north", "west"),
        ("west", "south"),
    ];
    let mut r = park_rig(&regions, &edges, [-22.0, -20.0, -1.57]);
    r.send(1, "ugv_navigate(region_node='south')", Mode::Queue);
    let out = r.run(150.0);
    assert_eq!(out.len(), 1, "{out:?}");
    let o = out[0].outcome();
    assert!(o.success, "{}", o.render());
    let pose = r.robot.pose().unwrap();
    assert!((pose.x + 22.0).hypot(pose.y + 46.0) < 2.5, "{pose:?}");
    let map = r.agent.map();
    assert!(map.edge("north", "pond").is_none(), "blocked edge left");
    assert!(map.edge("pond", "south").is_some() && map.edge("west", "south").is_some());
}

/// `set_labels` changes the vocabulary live: the simulated camera answers in it (its
/// "chemical barrel" is the planner's "barrel"), so the look-around maps a `barrel`.
#[test]
fn set_labels_changes_what_the_look_around_maps() {
    let mut r = rig("spot_1");
    r.send(1, "set_labels(labels=['barrel'])", Mode::Queue);
    let out = r.run(5.0);
    let o = out[0].outcome();
    assert!(o.success, "{}", o.render());
    assert_eq!(r.agent.labels(), ["barrel".to_string()]);
    let viewpoint = nearest(r.agent.map(), 10.0, 4.0);
    r.send(
        2,
        &format!("ugv_map_region(region_node='{viewpoint}')"),
        Mode::Queue,
    );
    let out = r.run(120.0);
    let o = out[0].outcome();
    println!("{} (at {:.1} s)", o.render(), r.robot.time());
    assert!(o.success, "{}", o.render());
    let labels: Vec<String> = r
        .agent
        .map()
        .nodes()
        .filter(|n| n.kind == NodeKind::Object && n.robot.as_deref() == Some("spot_1"))
        .map(|n| n.label.clone())
        .collect();
    assert_eq!(labels, ["barrel"], "{}", o.render());
    assert!(
        o.answer
            .as_deref()
            .unwrap_or("")
            .contains("spot_1_b1_barrel_0 (barrel)"),
        "{}",
        o.render()
    );
}
