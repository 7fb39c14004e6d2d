//! The robot's own map joins the graph it was given: a robot that starts off the prior graph
//! drives to it by itself; a region it placed before the map arrived joins the prior region
//! it stands on; and with the free-space mapper on, no region is placed before a scan.

use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use protocol::to_agent;
use protocol::to_basestation;
use semantic_map::{DeltaBatch, DeltaOp, MapSnapshot, Node, SemanticMap};

fn profile(name: &str) -> AgentProfile {
    let path = format!(
        "{}/../profiles/agents/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    AgentProfile::load(std::path::Path::new(&path)).unwrap()
}

fn triage_prior() -> SemanticMap {
    let path = format!("{}/../maps/triage_prior.json", env!("CARGO_MANIFEST_DIR"));
    semantic_map::read_prior_map_file(std::path::Path::new(&path)).unwrap()
}

struct Rig {
    agent: Agent,
    robot: SimRobot,
    log: Vec<String>,
    outcomes: usize,
    _dir: tempfile::TempDir,
}

fn rig(prior: SemanticMap, start: [f64; 3], mapper: bool) -> Rig {
    let spec = sim::WorldSpec::load("triage_park").unwrap();
    let p = profile("jackal_1");
    let robot = SimRobot::new(sim::World::new(spec, 3), &p, start).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, prior, dir.path(), Timing::default()).unwrap();
    if mapper {
        agent
            .enable_free_space_mapper(robot.lidar_height())
            .unwrap();
    }
    Rig {
        agent,
        robot,
        log: Vec::new(),
        outcomes: 0,
        _dir: dir,
    }
}

impl Rig {
    /// Runs `secs` robot seconds; `scans` decides whether the scans reach the agent.
    fn run(&mut self, secs: f64, scans: bool) {
        let end = self.robot.time() + secs;
        while self.robot.time() < end {
            self.robot.advance(0.05);
            if !scans {
                // What the robot sensed never reaches the agent.
                let _ = self.robot.take_sensed();
            }
            self.agent.tick(&mut self.robot).unwrap();
            for (_, bytes) in self.agent.take_outgoing() {
                if let Ok(to_basestation::Message::Outcome(_)) = to_basestation::decode(&bytes) {
                    self.outcomes += 1;
                }
            }
            self.log.extend(self.agent.take_log());
        }
    }

    /// The region the robot reported last.
    fn location(&self) -> String {
        self.agent
            .map()
            .robot_location("jackal_1")
            .expect("a location")
            .to_string()
    }
}

#[test]
fn a_robot_off_the_prior_graph_drives_to_it_and_joins_it() {
    // The README's example: the Jackal starts 16.1 m from ground_1.
    let mut r = rig(triage_prior(), [-16.0, 2.0, 0.0], false);
    r.run(120.0, true);
    let here = r.location();
    let map = r.agent.map();
    assert!(
        map.path_exists(&here, "ground_1").unwrap(),
        "{here} is not joined to ground_1; log: {:#?}",
        r.log
    );
    // The first region it placed joined too: it reaches ground_3 over the graph.
    assert!(map.path_exists("jackal_1_b1_path_1", "ground_3").unwrap());
    assert!(
        r.log
            .iter()
            .any(|l| l.contains("driving to its nearest region ground_1")),
        "{:#?}",
        r.log
    );
    // A drive of its own reports no outcome.
    assert_eq!(r.outcomes, 0);
    assert!(r.agent.idle());
}

#[test]
fn a_region_placed_before_the_map_arrived_joins_the_prior_region_it_stands_on() {
    // No map at the start (a robot whose basestation map comes later).
    let mut r = rig(SemanticMap::new(), [0.2, 0.1, 0.0], false);
    r.run(1.0, true);
    let first = r.location();
    assert_eq!(first, "jackal_1_b1_path_1");
    // Now the basestation's map arrives: a region 0.22 m away.
    let mut map = SemanticMap::new();
    let own = r.agent.map().node(&first).unwrap().clone();
    map.apply(
        &DeltaBatch::new("basestation", 1, 0.0).with(DeltaOp::AddNodes(vec![
            Node::region("region_1", 0.0, 0.0),
            own,
        ])),
    )
    .unwrap();
    let snapshot = MapSnapshot {
        seqs: Default::default(),
        map,
    };
    r.agent
        .handle(to_agent::Message::Map(Box::new(snapshot)), &mut r.robot)
        .unwrap();
    r.run(1.0, true);
    assert!(
        r.agent.map().edge(&first, "region_1").is_some(),
        "{first} not joined to region_1; log: {:#?}",
        r.log
    );
    assert!(
        r.log
            .iter()
            .any(|l| l.contains("joined jackal_1_b1_path_1 to region_1"))
    );
}

#[test]
fn with_the_free_space_mapper_no_region_is_placed_before_a_scan() {
    let mut r = rig(SemanticMap::new(), [0.2, 0.1, 0.0], true);
    r.run(2.0, false);
    assert_eq!(r.agent.map().regions().count(), 0);
    r.run(2.0, true);
    assert!(r.agent.map().regions().count() > 0);
}
