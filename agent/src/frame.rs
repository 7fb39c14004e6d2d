//! The map frame an agent works in when its SLAM corrects the robot's odometry.
//!
//! The robot's pose and its navigation goals are in the odometry frame (`odom`), which
//! drifts; the map's regions and objects are in the SLAM's `map` frame. [`MapFrame`] holds
//! `map ← odom` and the goal being driven to, and [`InMap`] is the robot seen through it:
//! poses come out in the map frame and goals go in the odometry frame. After an optimisation
//! moves `map ← odom` (a loop closure), [`MapFrame::follow`] re-sends the running goal where
//! it now lies in the odometry frame, so a navigation keeps heading for the same place.

use mapping::ugv::slam::Pose2 as Se2;
use protocol::to_basestation::Pose2;

use crate::robot::{Motion, Observation, OverheadFrame, RobotError, RobotInterface, Sensed};

/// A goal is sent again once the correction moved its odometry-frame position this far, m.
pub const GOAL_RESEND_M: f64 = 0.25;

/// The robot's pose taken through a planar transform (`t · pose`).
fn transformed(t: &Se2, p: Pose2) -> Pose2 {
    let q = t.compose(&Se2::new(p.x, p.y, p.yaw));
    Pose2 {
        x: q.x,
        y: q.y,
        yaw: q.th,
    }
}

/// A point taken through a planar transform.
fn apply(t: &Se2, p: [f64; 2]) -> [f64; 2] {
    let (x, y) = t.apply((p[0], p[1]));
    [x, y]
}

/// `map ← odom` and the goal the robot drives to, kept between ticks.
#[derive(Debug, Clone, Default)]
pub struct MapFrame {
    map_from_odom: Se2,
    /// The goal in the map frame, while one is being driven to.
    goal: Option<[f64; 2]>,
    /// Where it was sent, in the odometry frame.
    sent: [f64; 2],
    /// Goals sent again after the correction moved.
    resent: u64,
}

impl MapFrame {
    /// `map ← odom` now.
    pub fn map_from_odom(&self) -> Se2 {
        self.map_from_odom
    }

    /// How many goals were sent again because the correction moved them.
    pub fn resent(&self) -> u64 {
        self.resent
    }

    /// Takes the SLAM's newest `map ← odom`; a running goal that now lies more than
    /// [`GOAL_RESEND_M`] from where it was sent in the odometry frame is sent again there.
    /// Returns a log line when it was.
    pub fn follow(&mut self, map_from_odom: Se2, robot: &mut dyn RobotInterface) -> Option<String> {
        self.map_from_odom = map_from_odom;
        let goal = self.goal?;
        let odom = apply(&map_from_odom.inverse(), goal);
        let moved = (odom[0] - self.sent[0]).hypot(odom[1] - self.sent[1]);
        if moved <= GOAL_RESEND_M {
            return None;
        }
        self.sent = odom;
        self.resent += 1;
        match robot.go_to(odom[0], odom[1]) {
            Ok(()) => Some(format!(
                "the map frame moved (the SLAM re-posed the odometry): goal ({:.2}, {:.2}) sent again at \
                 ({:.2}, {:.2}) in the odometry frame, {moved:.2} m from before",
                goal[0], goal[1], odom[0], odom[1]
            )),
            Err(e) => Some(format!("resending the goal after the map frame moved: {e}")),
        }
    }
}

/// The robot in the map frame: poses through `map ← odom`, goals back through its inverse.
pub struct InMap<'a> {
    robot: &'a mut dyn RobotInterface,
    frame: &'a mut MapFrame,
}

impl<'a> InMap<'a> {
    /// `robot` seen through `frame`.
    pub fn new(robot: &'a mut dyn RobotInterface, frame: &'a mut MapFrame) -> Self {
        InMap { robot, frame }
    }
}

impl RobotInterface for InMap<'_> {
    fn time(&self) -> f64 {
        self.robot.time()
    }
    fn advance(&mut self, dt: f64) {
        self.robot.advance(dt)
    }
    fn take_sensed(&mut self) -> Vec<Sensed> {
        self.robot.take_sensed()
    }
    fn pose(&self) -> Option<Pose2> {
        let m = self.frame.map_from_odom;
        self.robot.pose().map(|p| transformed(&m, p))
    }
    fn motion(&self) -> Motion {
        self.robot.motion()
    }
    fn go_to(&mut self, x: f64, y: f64) -> Result<(), RobotError> {
        let odom = apply(&self.frame.map_from_odom.inverse(), [x, y]);
        self.robot.go_to(odom[0], odom[1])?;
        self.frame.goal = Some([x, y]);
        self.frame.sent = odom;
        Ok(())
    }
    fn set_velocity(&mut self, v: f64, w: f64) -> Result<(), RobotError> {
        self.frame.goal = None;
        self.robot.set_velocity(v, w)
    }
    fn stop(&mut self) -> Result<(), RobotError> {
        self.frame.goal = None;
        self.robot.stop()
    }
    fn set_labels(&mut self, labels: &[String]) {
        self.robot.set_labels(labels)
    }
    fn set_looking(&mut self, on: bool) {
        self.robot.set_looking(on)
    }
    fn backend_labels(&self) -> Option<Vec<String>> {
        self.robot.backend_labels()
    }
    fn inspect(&mut self, object: &str, query: &str) -> Result<Observation, RobotError> {
        self.robot.inspect(object, query)
    }
    fn take_overhead(&mut self) -> Option<OverheadFrame> {
        self.robot.take_overhead()
    }
    fn take_log(&mut self) -> Vec<String> {
        self.robot.take_log()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A robot that only records the goals it was sent (odometry frame).
    #[derive(Default)]
    struct Goals(Vec<[f64; 2]>);

    impl RobotInterface for Goals {
        fn time(&self) -> f64 {
            0.0
        }
        fn advance(&mut self, _dt: f64) {}
        fn take_sensed(&mut self) -> Vec<Sensed> {
            Vec::new()
        }
        fn pose(&self) -> Option<Pose2> {
            Some(Pose2::default())
        }
        fn motion(&self) -> Motion {
            Motion::Idle
        }
        fn go_to(&mut self, x: f64, y: f64) -> Result<(), RobotError> {
            self.0.push([x, y]);
            Ok(())
        }
        fn set_velocity(&mut self, _v: f64, _w: f64) -> Result<(), RobotError> {
            Ok(())
        }
        fn stop(&mut self) -> Result<(), RobotError> {
            Ok(())
        }
        fn inspect(&mut self, _o: &str, _q: &str) -> Result<Observation, RobotError> {
            Err(RobotError::Refused {
                robot: "test".into(),
                problem: "no camera".into(),
            })
        }
    }

    #[test]
    fn a_running_goal_follows_the_correction_and_a_stopped_one_does_not() {
        let (mut robot, mut frame) = (Goals::default(), MapFrame::default());
        InMap::new(&mut robot, &mut frame).go_to(10.0, 0.0).unwrap();
        assert_eq!(robot.0, [[10.0, 0.0]]);
        // A small correction: not sent again.
        let small = Se2::new(0.1, 0.0, 0.0);
        assert!(frame.follow(small, &mut robot).is_none());
        // The map frame moved 1 m: the same map goal lies 1 m off in the odometry frame.
        let moved = Se2::new(1.0, 0.0, 0.0);
        assert!(frame.follow(moved, &mut robot).is_some());
        assert_eq!(robot.0.last(), Some(&[9.0, 0.0]));
        assert_eq!(frame.resent(), 1);
        // Poses come out in the map frame.
        let p = InMap::new(&mut robot, &mut frame).pose().unwrap();
        assert!((p.x - 1.0).abs() < 1e-12);
        // Stopped: a later move of the frame sends nothing.
        InMap::new(&mut robot, &mut frame).stop().unwrap();
        let far = Se2::new(3.0, 0.0, 0.0);
        assert!(frame.follow(far, &mut robot).is_none());
        assert_eq!(robot.0.len(), 2);
    }

    #[test]
    fn planar_transforms_compose_with_their_inverse() {
        let t = Se2::new(3.0, -1.5, 0.7);
        let p = [2.0, 5.0];
        let back = apply(&t.inverse(), apply(&t, p));
        assert!((back[0] - p[0]).abs() < 1e-12 && (back[1] - p[1]).abs() < 1e-12);
        let q = apply(&t, [1.0, 0.0]);
        assert!((q[0] - (3.0 + 0.7f64.cos())).abs() < 1e-12);
        assert!((q[1] - (-1.5 + 0.7f64.sin())).abs() < 1e-12);
        let pose = transformed(
            &t,
            Pose2 {
                x: 0.0,
                y: 0.0,
                yaw: 3.0,
            },
        );
        let wrapped = mapping::ugv::slam::pose::wrap(3.7);
        assert!((pose.yaw - wrapped).abs() < 1e-12 && pose.yaw < std::f64::consts::PI);
    }
}
