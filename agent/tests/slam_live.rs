//! The agent's live 2D SLAM in the simulator, in process. A Jackal whose wheel odometry
//! drifts (six times the platform's model: a worn, slipping drivetrain) drives once around a
//! 120 m ring road between long smooth walls (`worlds/corridor_loop.json`) on three
//! navigations. Along each straight stretch the walls pin its scans across the road only, so
//! the odometry's error along the road stays in the SLAM's front end until the ring closes.
//! On the last navigation, home, the SLAM closes the loop against the first submaps: the
//! graph is optimised, the robot's regions move (delta batches re-pose them), the running
//! goal is sent again where it now lies in the odometry frame, and the navigation still ends
//! where the world has its goal — checked on the simulator's true pose, not on anything the
//! agent believes. The same drive without SLAM, on the drifting odometry alone, is run too,
//! and its outcome is printed beside it.

use std::collections::HashMap;

use agent::{Agent, AgentProfile, RobotInterface, SimOdometry, SimRobot, Timing};
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::{self, OutcomeReport};
use semantic_map::{DeltaOp, SemanticMap};

/// Odometry drift, times the Jackal's model.
const DRIFT: f64 = 6.0;

/// The ring's corners the robot drives to, then its start: once around.
const STOPS: [[f64; 2]; 3] = [[22.5, 10.5], [22.5, -10.5], [-22.5, -4.0]];

fn rig(slam: bool) -> (Rig, SemanticMap) {
    let root = env!("CARGO_MANIFEST_DIR");
    let spec = sim::WorldSpec::load(&format!("{root}/worlds/corridor_loop.json")).unwrap();
    let prior = sim::truth_map(&spec).unwrap();
    let start = [spec.start[0], spec.start[1], spec.start[2]];
    let path = format!("{root}/../profiles/agents/jackal_1.json");
    let mut p = AgentProfile::load(std::path::Path::new(&path)).unwrap();
    p.slam = slam.then(mapping::ugv::slam::SlamParams::default);
    let odometry = SimOdometry::Drifting { scale: DRIFT };
    let robot = SimRobot::with_odometry(sim::World::new(spec, 1), &p, start, odometry).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, prior.clone(), dir.path(), Timing::default()).unwrap();
    agent
        .enable_free_space_mapper(robot.lidar_height())
        .unwrap();
    let rig = Rig {
        seen: Default::default(),
        batches: Default::default(),
        agent,
        robot,
        largest_move: 0.0,
        positions: HashMap::new(),
        _dir: dir,
    };
    (rig, prior)
}

struct Rig {
    /// Outcomes taken.
    seen: std::collections::BTreeSet<u64>,
    /// Delta batches taken.
    batches: std::collections::BTreeSet<u64>,
    agent: Agent,
    robot: SimRobot,
    /// The largest move of one of the robot's regions in one delta batch since it was reset, m.
    largest_move: f64,
    /// Where each of the robot's regions was last published.
    positions: HashMap<String, [f64; 2]>,
    _dir: tempfile::TempDir,
}

impl Rig {
    fn navigate(&mut self, id: u64, region: &str) {
        let m = to_agent::Message::Subtask(Subtask {
            id,
            call: format!("ugv_navigate(region_node='{region}')"),
            deadline_s: None,
            mode: Mode::Queue,
        });
        self.agent.handle(m, &mut self.robot).unwrap();
    }

    /// Steps until the subtask's outcome arrives (or `max_s` robot seconds pass).
    fn run(&mut self, max_s: f64) -> Option<OutcomeReport> {
        let end = self.robot.time() + max_s;
        while self.robot.time() < end {
            self.robot.advance(0.05);
            self.agent.tick(&mut self.robot).unwrap();
            for (_, bytes) in self.agent.take_outgoing() {
                match to_basestation::decode(&bytes) {
                    Ok(to_basestation::Message::Outcome(o)) if self.seen.insert(o.seq) => {
                        return Some(o);
                    }
                    // Each batch once: the agent sends unacknowledged ones again.
                    Ok(to_basestation::Message::Deltas(b)) if self.batches.insert(b.batch.seq) => {
                        self.follow(&b.batch.ops)
                    }
                    _ => {}
                }
            }
        }
        None
    }

    /// Keeps the published region positions and the largest move among them.
    fn follow(&mut self, ops: &[DeltaOp]) {
        for op in ops {
            match op {
                DeltaOp::AddNodes(nodes) => {
                    for n in nodes {
                        self.positions
                            .insert(n.name.clone(), [n.position.x, n.position.y]);
                    }
                }
                DeltaOp::UpdateNodeAttributes(updates) => {
                    for u in updates {
                        if let Some(p) = &u.position
                            && let Some(old) = self.positions.insert(u.name.clone(), [p.x, p.y])
                        {
                            self.largest_move = self.largest_move.max(dist(old, [p.x, p.y]));
                        }
                    }
                }
                _ => {}
            }
        }
    }

    /// The simulator's true position, m.
    fn true_position(&self) -> [f64; 2] {
        let p = self.robot.world().robots()[0].pose();
        [p.x, p.y]
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// What the drive home showed.
#[derive(Debug)]
struct Home {
    /// Every navigation before it succeeded.
    legs_ok: bool,
    /// Its own success.
    ok: bool,
    /// Loop closures accepted while it ran.
    closures: usize,
    /// The largest distance a region moved in one batch while it ran, m.
    largest_move: f64,
    /// Goals sent again because `map ← odom` moved them, over the whole drive.
    resent: u64,
    /// The true distance from home at the end, m.
    off: f64,
}

/// Once around the ring: the region nearest each stop in turn.
fn around_the_ring(slam: bool) -> Home {
    let (mut r, prior) = rig(slam);
    let mut legs_ok = true;
    for (i, stop) in STOPS.iter().enumerate() {
        let goal = prior
            .nearest_region(stop[0], stop[1])
            .unwrap()
            .0
            .name
            .clone();
        let closures = r
            .agent
            .pipeline()
            .ugv()
            .slam_stats()
            .map_or(0, |s| s.accepted);
        r.largest_move = 0.0;
        r.navigate(i as u64 + 1, &goal);
        let o = r.run(300.0).expect("the navigation ends");
        println!("slam {slam}: to {goal}: {}", o.outcome().render());
        if i + 1 < STOPS.len() {
            legs_ok &= o.outcome().success;
            if !legs_ok {
                break;
            }
            continue;
        }
        let home = prior.node(&goal).unwrap().position;
        let accepted = r
            .agent
            .pipeline()
            .ugv()
            .slam_stats()
            .map_or(0, |s| s.accepted);
        for line in r.agent.take_log() {
            if line.contains("map frame moved") {
                println!("  {line}");
            }
        }
        return Home {
            legs_ok,
            ok: o.outcome().success,
            closures: accepted - closures,
            largest_move: r.largest_move,
            resent: r.agent.map_frame().resent(),
            off: dist(r.true_position(), [home.x, home.y]),
        };
    }
    Home {
        legs_ok,
        ok: false,
        closures: 0,
        largest_move: 0.0,
        resent: r.agent.map_frame().resent(),
        off: f64::INFINITY,
    }
}

#[test]
fn a_loop_closure_during_a_navigation_moves_regions_and_the_robot_still_arrives() {
    let with = around_the_ring(true);
    println!("with SLAM: {with:?}");
    assert!(with.legs_ok && with.ok, "a navigation failed: {with:?}");
    assert!(with.closures > 0, "no loop closure on the way home");
    assert!(
        with.largest_move >= 0.5,
        "the closure moved no region by 0.5 m: {with:?}"
    );
    assert!(with.resent > 0, "the running goal was never sent again");
    assert!(
        with.off <= agent::exec::ARRIVED_WITHIN_M,
        "ended {:.2} m from home (true pose)",
        with.off
    );
    let without = around_the_ring(false);
    println!("without SLAM: {without:?}");
    assert!(
        !(without.legs_ok && without.ok) || without.off > with.off,
        "the drifting odometry alone did as well: {without:?}"
    );
}
