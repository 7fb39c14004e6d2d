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
//! and its outcome is printed beside it. With objects in the ring's corners and the camera
//! on, the objects seen before the closure move with the views they were seen from: each
//! ends where the map's own optimised pose of the robot, as it passed the object, puts it.

use std::collections::HashMap;

use agent::{Agent, AgentProfile, RobotInterface, SimOdometry, SimRobot, Timing};
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::{self, OutcomeReport};
use semantic_map::{DeltaOp, NodeKind, SemanticMap};

/// Odometry drift, times the Jackal's model.
const DRIFT: f64 = 6.0;

/// The ring's corners the robot drives to, then its start: once around.
const STOPS: [[f64; 2]; 3] = [[22.5, 10.5], [22.5, -10.5], [-22.5, -4.0]];

/// Four objects, one in each outer corner of the ring (out of the robot's way, so the drive
/// is the one without them), each of its own label.
const OBJECTS: &str = r#"[
    {"name": "barrel_nw", "label": "chemical barrel", "position": [-24.3, 12.3], "size": [0.5, 0.5, 0.2], "description": "a blue drum in the north-west corner"},
    {"name": "bin_ne", "label": "trash can", "position": [24.3, 12.3], "size": [0.5, 0.5, 0.2], "description": "a grey bin in the north-east corner"},
    {"name": "cone_se", "label": "traffic cone", "position": [24.3, -12.3], "size": [0.5, 0.5, 0.2], "description": "an orange cone in the south-east corner"},
    {"name": "box_sw", "label": "cardboard box", "position": [-24.3, -12.3], "size": [0.5, 0.5, 0.2], "description": "a brown box in the south-west corner"}
]"#;

/// The robot on the ring; with `objects`, the ring holds [`OBJECTS`] and the robot's camera
/// runs the whole drive (a real robot's camera does; the simulator's otherwise detects only
/// while a behavior looks around).
fn rig(slam: bool, objects: bool) -> (Rig, SemanticMap) {
    let root = env!("CARGO_MANIFEST_DIR");
    let path = format!("{root}/worlds/corridor_loop.json");
    let mut world: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    if objects {
        world["objects"] = serde_json::from_str(OBJECTS).unwrap();
    }
    let spec = sim::WorldSpec::from_json(&world.to_string(), &path).unwrap();
    let prior = sim::truth_map(&spec).unwrap();
    let start = [spec.start[0], spec.start[1], spec.start[2]];
    let path = format!("{root}/../profiles/agents/jackal_1.json");
    let mut p = AgentProfile::load(std::path::Path::new(&path)).unwrap();
    p.slam = slam.then(mapping::ugv::slam::SlamParams::default);
    let odometry = SimOdometry::Drifting { scale: DRIFT };
    let mut robot = SimRobot::with_odometry(sim::World::new(spec, 1), &p, start, odometry).unwrap();
    robot.set_looking(objects);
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
        largest_object_move: 0.0,
        positions: HashMap::new(),
        labels: HashMap::new(),
        truth: Vec::new(),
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
    /// The same for its objects, m.
    largest_object_move: f64,
    /// Where each of the robot's regions and objects was last published.
    positions: HashMap<String, [f64; 2]>,
    /// The label of each object node published.
    labels: HashMap<String, String>,
    /// The simulator's true pose at each step: (time, x, y, yaw).
    truth: Vec<(f64, f64, f64, f64)>,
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
            let p = self.robot.world().robots()[0].pose();
            self.truth.push((self.robot.time(), p.x, p.y, p.yaw));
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
                        if n.kind == NodeKind::Object {
                            self.labels.insert(n.name.clone(), n.label.clone());
                        }
                    }
                }
                DeltaOp::UpdateNodeAttributes(updates) => {
                    for u in updates {
                        if let Some(p) = &u.position
                            && let Some(old) = self.positions.insert(u.name.clone(), [p.x, p.y])
                        {
                            let largest = if self.labels.contains_key(&u.name) {
                                &mut self.largest_object_move
                            } else {
                                &mut self.largest_move
                            };
                            *largest = largest.max(dist(old, [p.x, p.y]));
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

impl Rig {
    /// The simulator's true pose (x, y, yaw) at robot time `t` (the nearest step at or after
    /// it; the last one after the drive).
    fn true_at(&self, t: f64) -> (f64, f64, f64) {
        let i = self.truth.partition_point(|s| s.0 < t);
        let s = self.truth[i.min(self.truth.len() - 1)];
        (s.1, s.2, s.3)
    }

    /// Each published object against the world's object of its label (each label is one
    /// object of the world), by name.
    fn objects(&self) -> Vec<ObjectCheck> {
        let trajectory = self.agent.pipeline().ugv().trajectory();
        let truth = &self.robot.world().spec().objects;
        let mut out: Vec<ObjectCheck> = self
            .labels
            .iter()
            .filter_map(|(name, label)| {
                let at = *self.positions.get(name)?;
                let o = truth.iter().find(|o| &o.label == label)?;
                let world = [o.position[0], o.position[1]];
                // The robot's pose, in the map and in the world, where it passed nearest the
                // object: the map puts the object at the world's offset from that pose.
                let (t, map) = trajectory.iter().min_by(|a, b| {
                    let (qa, qb) = (self.true_at(a.0), self.true_at(b.0));
                    dist([qa.0, qa.1], world).total_cmp(&dist([qb.0, qb.1], world))
                })?;
                let q = self.true_at(*t);
                let (c, s) = (q.2.cos(), q.2.sin());
                let (dx, dy) = (world[0] - q.0, world[1] - q.1);
                let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                let (c, s) = (map.th.cos(), map.th.sin());
                let expected = [map.x + c * lx - s * ly, map.y + s * lx + c * ly];
                Some(ObjectCheck {
                    name: name.clone(),
                    from_world: dist(at, world),
                    from_map: dist(at, expected),
                    map_pose_off: dist([map.x, map.y], [q.0, q.1]),
                })
            })
            .collect();
        out.sort_by(|a, b| a.name.cmp(&b.name));
        out
    }
}

/// One object node at the end of the drive.
#[derive(Debug)]
#[allow(dead_code)] // printed
struct ObjectCheck {
    name: String,
    /// Its distance from the world's object, m.
    from_world: f64,
    /// Its distance from where the map's optimised pose of the robot, as it passed nearest
    /// the object, puts the world's object (at its true offset from the robot), m: how far
    /// it is from agreeing with the map around it.
    from_map: f64,
    /// How far that optimised pose is from the robot's true pose then, m.
    map_pose_off: f64,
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
    /// The objects published, at the end.
    objects: Vec<ObjectCheck>,
    /// The largest distance an object moved in one batch while it ran, m.
    largest_object_move: f64,
}

/// Once around the ring: the region nearest each stop in turn.
fn around_the_ring(slam: bool, objects: bool) -> Home {
    let (mut r, prior) = rig(slam, objects);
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
        r.largest_object_move = 0.0;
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
            objects: r.objects(),
            largest_object_move: r.largest_object_move,
        };
    }
    Home {
        legs_ok,
        ok: false,
        closures: 0,
        largest_move: 0.0,
        resent: r.agent.map_frame().resent(),
        off: f64::INFINITY,
        objects: r.objects(),
        largest_object_move: 0.0,
    }
}

#[test]
fn a_loop_closure_during_a_navigation_moves_regions_and_the_robot_still_arrives() {
    let with = around_the_ring(true, false);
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
    let without = around_the_ring(false, false);
    println!("without SLAM: {without:?}");
    assert!(
        !(without.legs_ok && without.ok) || without.off > with.off,
        "the drifting odometry alone did as well: {without:?}"
    );
}

/// Objects follow the loop closure. Each object is anchored to the view it was last seen
/// from and moves when the SLAM re-poses that view, so at the end every object agrees with
/// the map around it: it lies where the map's optimised pose of the robot, as it passed the
/// object, puts it. The box in the south-west corner is seen just before the ring closes,
/// with the odometry's drift in its pose; the closure moves it back.
#[test]
fn a_loop_closure_moves_the_objects_seen_before_it_with_the_map() {
    let home = around_the_ring(true, true);
    println!("with SLAM and objects: {home:#?}");
    assert!(home.legs_ok && home.ok, "a navigation failed: {home:?}");
    assert!(home.closures > 0, "no loop closure on the way home");
    assert_eq!(home.objects.len(), 4, "not every object was mapped once");
    assert!(
        home.largest_object_move >= 0.5,
        "the closure moved no object by 0.5 m: {home:?}"
    );
    for o in &home.objects {
        assert!(
            o.from_map <= 0.3,
            "{} is {:.2} m from where the map puts it",
            o.name,
            o.from_map
        );
    }
}
