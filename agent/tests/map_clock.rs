//! The map's times are on one clock, the robot's sensor clock: a robot whose own time is not
//! its messages' stamps (on ROS 2, seconds since the agent started against ROS time) still
//! gives its regions and objects first/last-seen times on the stamps' clock, the look-around
//! region's last seen included.

use agent::robot::{Motion, Observation, OverheadFrame, RobotError, Sensed};
use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::Pose2;

/// Robot time this far ahead of the simulated sensors' stamps, seconds.
const OFFSET_S: f64 = 1000.0;

/// The simulator with its robot time shifted: the sensed messages keep the world's stamps.
struct ShiftedClock(SimRobot);

impl RobotInterface for ShiftedClock {
    fn time(&self) -> f64 {
        self.0.time() + OFFSET_S
    }
    fn advance(&mut self, dt: f64) {
        self.0.advance(dt)
    }
    fn take_sensed(&mut self) -> Vec<Sensed> {
        self.0.take_sensed()
    }
    fn pose(&self) -> Option<Pose2> {
        self.0.pose()
    }
    fn motion(&self) -> Motion {
        self.0.motion()
    }
    fn go_to(&mut self, x: f64, y: f64) -> Result<(), RobotError> {
        self.0.go_to(x, y)
    }
    fn set_velocity(&mut self, v: f64, w: f64) -> Result<(), RobotError> {
        self.0.set_velocity(v, w)
    }
    fn stop(&mut self) -> Result<(), RobotError> {
        self.0.stop()
    }
    fn set_labels(&mut self, labels: &[String]) {
        self.0.set_labels(labels)
    }
    fn set_looking(&mut self, on: bool) {
        self.0.set_looking(on)
    }
    fn backend_labels(&self) -> Option<Vec<String>> {
        self.0.backend_labels()
    }
    fn inspect(&mut self, object: &str, query: &str) -> Result<Observation, RobotError> {
        self.0.inspect(object, query)
    }
    fn take_overhead(&mut self) -> Option<OverheadFrame> {
        self.0.take_overhead()
    }
    fn take_log(&mut self) -> Vec<String> {
        self.0.take_log()
    }
}

#[test]
fn regions_objects_and_the_look_around_are_stamped_on_the_sensor_clock() {
    let root = env!("CARGO_MANIFEST_DIR");
    let spec = sim::WorldSpec::load(&format!("{root}/worlds/outpost.json")).unwrap();
    let prior = sim::truth_map(&spec).unwrap();
    let p = AgentProfile::load(std::path::Path::new(&format!(
        "{root}/../profiles/agents/spot_1.json"
    )))
    .unwrap();
    let start = p.sim_start.unwrap();
    let sim = SimRobot::new(sim::World::new(spec, 3), &p, start).unwrap();
    let lidar_height = sim.lidar_height();
    let mut robot = ShiftedClock(sim);
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, prior, dir.path(), Timing::default()).unwrap();
    agent.enable_free_space_mapper(lidar_height).unwrap();
    let viewpoint = agent
        .map()
        .nearest_region(10.0, 4.0)
        .unwrap()
        .0
        .name
        .clone();
    let call = format!("ugv_map_region(region_node='{viewpoint}')");
    agent
        .handle(
            to_agent::Message::Subtask(Subtask {
                id: 1,
                call,
                deadline_s: None,
                mode: Mode::Queue,
            }),
            &mut robot,
        )
        .unwrap();
    let began = robot.0.time();
    while robot.0.time() < began + 120.0 && !(robot.0.time() > began + 1.0 && agent.idle()) {
        robot.advance(0.05);
        agent.tick(&mut robot).unwrap();
        let _ = agent.take_outgoing();
    }
    let ended = robot.0.time();
    assert!(agent.idle(), "the look-around ended");
    let on_sensor_clock = |what: &str, t: Option<f64>| {
        if let Some(t) = t {
            assert!(
                (0.0..=ended + 1e-6).contains(&t),
                "{what} at {t} s: not on the sensor clock (0..{ended} s; robot time is {OFFSET_S} s ahead)"
            );
        }
    };
    let mut stamped = 0;
    for n in agent
        .map()
        .nodes()
        .filter(|n| n.robot.as_deref() == Some("spot_1"))
    {
        on_sensor_clock(&format!("{} first seen", n.name), n.first_seen);
        on_sensor_clock(&format!("{} last seen", n.name), n.last_seen);
        stamped += usize::from(n.first_seen.is_some());
    }
    assert!(
        agent
            .map()
            .objects()
            .any(|o| o.robot.as_deref() == Some("spot_1")),
        "the look-around mapped an object"
    );
    assert!(stamped > 0);
    let region = agent.map().node(&viewpoint).unwrap();
    assert!(region.last_seen.is_some(), "the look-around sets last seen");
    on_sensor_clock(&format!("{viewpoint} last seen"), region.last_seen);
}
