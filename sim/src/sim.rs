//! The running simulation: [`World`] holds the world, its ray-casting scene and any number of
//! robots; [`World::step`] advances time in fixed 10 ms ticks, moves every robot (unicycle
//! kinematics, speed per terrain class, collision with buildings, objects and active hazards)
//! and returns the sensor messages that fell due.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::sync::Arc;

use bags::{
    Odometry, Point, Pose as RosPose, TfMessage, Transform, TransformStamped, Twist, Vector3,
};
use behaviors::team::{Capability, Platform};
use serde::Serialize;

use crate::error::SimError;
use crate::geom::{self, P2};
use crate::plan::CostMap;
use crate::platform::Profile;
use crate::raycast::Scene;
use crate::sensors::{self, Detections, Pose, Rng};
use crate::world::WorldSpec;

/// The fixed simulation tick, seconds.
pub const TICK: f64 = 0.01;
/// Sim time zero as a ROS stamp, nanoseconds (2023-11-14T22:13:20Z).
pub const EPOCH_NS: u64 = 1_700_000_000_000_000_000;

/// A robot's index in its world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct RobotId(pub usize);

/// What a robot's motion controller is doing.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum MotionStatus {
    /// No command.
    Idle,
    /// Following a velocity command or a path.
    Moving,
    /// Reached its goal (or the end of its route).
    Arrived,
    /// Stopped because the next step would collide or leave traversable terrain.
    Blocked {
        /// What is in the way (`building "office_a"`, `terrain rough`, `hazard "debris_1"`).
        by: String,
    },
    /// No path to the goal exists on the platform's traversable terrain.
    NoPath {
        /// The goal.
        goal: [f64; 2],
    },
}

/// A sensor message that fell due in a step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Msg {
    /// 3D LiDAR cloud (`lidar/points`).
    Cloud(bags::PointCloud2),
    /// 2D laser scan (`scan`).
    Scan(bags::LaserScan),
    /// Drifting odometry (`odom`).
    Odom(bags::Odometry),
    /// The true pose (`ground_truth/pose`, frame `map`), for evaluation; a PoseStamped so
    /// that tools looking for the bag's odometry find only `odom`.
    Pose(bags::PoseStamped),
    /// Dynamic transforms (`tf`): `map → odom → base_link`.
    Tf(TfMessage),
    /// A camera image (colour, depth, overhead labels).
    Image(bags::Image),
    /// Camera intrinsics.
    CameraInfo(bags::CameraInfo),
    /// Object detections (`camera/detections`, JSON in `std_msgs/String`).
    Detections(Detections),
    /// GPS fix (`gps/fix`).
    Fix(bags::NavSatFix),
    /// IMU sample (`imu/data`).
    Imu(bags::Imu),
}

/// One output of [`World::step`]: the robot, the stamp, the topic (relative, without the
/// robot namespace) and the message.
#[derive(Debug, Clone)]
pub struct Output {
    /// Which robot produced it.
    pub robot: RobotId,
    /// ROS stamp, nanoseconds.
    pub stamp_ns: u64,
    /// Topic name without namespace (`lidar/points`).
    pub topic: &'static str,
    /// The message.
    pub msg: Msg,
}

/// An answer of the simulated VLM about one object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VlmAnswer {
    /// `false` when the robot cannot see the object (too far, out of sight, no camera).
    pub visible: bool,
    /// The answer text.
    pub answer: String,
    /// The object's attributes whose key or value shares a stem with a word of the query
    /// (empty when none did and the answer lists every attribute).
    pub relevant: BTreeMap<String, serde_json::Value>,
}

#[derive(Debug, Clone, Copy)]
struct Odom {
    pose: [f64; 3],
    scale: f64,
    yaw_bias: f64,
}

/// A robot in a world: its profile, true pose, controller state and sensor schedules.
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    profile: Profile,
    pose: Pose,
    v: f64,
    w: f64,
    accel: f64,
    cmd: Option<(f64, f64)>,
    goals: Vec<P2>,
    goal_index: usize,
    path: Vec<P2>,
    path_index: usize,
    replan: bool,
    blocked_for: f64,
    status: MotionStatus,
    odom: Odom,
    distance: f64,
    rng_motion: Rng,
    rng_lidar: Rng,
    rng_camera: Rng,
    rng_gps: Rng,
}

impl Robot {
    /// Its name (`jackal_1`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its platform profile.
    pub fn profile(&self) -> &Profile {
        &self.profile
    }

    /// The true pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The pose its odometry believes (`[x, y, yaw]` in the odom frame, which starts at the
    /// true start pose).
    pub fn odom_pose(&self) -> [f64; 3] {
        self.odom.pose
    }

    /// Current true forward speed and yaw rate.
    pub fn velocity(&self) -> (f64, f64) {
        (self.v, self.w)
    }

    /// Distance driven so far, metres.
    pub fn distance(&self) -> f64 {
        self.distance
    }

    /// Controller state.
    pub fn status(&self) -> &MotionStatus {
        &self.status
    }

    /// Commands a forward speed (m/s) and yaw rate (rad/s), clamped to the platform; clears
    /// any goal.
    pub fn set_velocity(&mut self, v: f64, w: f64) {
        let v = if v.is_finite() { v } else { 0.0 };
        let w = if w.is_finite() { w } else { 0.0 };
        self.cmd = Some((
            v.clamp(-self.profile.max_speed * 0.5, self.profile.max_speed),
            w.clamp(-self.profile.max_yaw_rate, self.profile.max_yaw_rate),
        ));
        self.goals.clear();
        self.path.clear();
        self.status = MotionStatus::Moving;
    }

    /// Sends the robot to `(x, y)` along a planned path (replaces any route).
    pub fn set_goal(&mut self, x: f64, y: f64) {
        self.set_route(vec![[x, y]]);
    }

    /// Sends the robot through `goals` in order; unreachable goals are skipped.
    pub fn set_route(&mut self, goals: Vec<P2>) {
        self.cmd = None;
        self.goals = goals;
        self.goal_index = 0;
        self.path.clear();
        self.replan = true;
        self.status = if self.goals.is_empty() {
            MotionStatus::Idle
        } else {
            MotionStatus::Moving
        };
    }

    /// Stops and forgets commands.
    pub fn stop(&mut self) {
        self.cmd = None;
        self.goals.clear();
        self.path.clear();
        self.status = MotionStatus::Idle;
    }

    /// The remaining planned waypoints of the current leg.
    pub fn path(&self) -> &[P2] {
        &self.path[self.path_index.min(self.path.len())..]
    }
}

/// The simulation: a world, its scene, robots and the clock.
pub struct World {
    spec: Arc<WorldSpec>,
    scene: Scene,
    robots: Vec<Robot>,
    costmaps: BTreeMap<Platform, Arc<CostMap>>,
    tick: u64,
    seed: u64,
    acc: f64,
}

impl World {
    /// A simulation of `spec` with run seed `seed` (all noise derives from it).
    pub fn new(spec: WorldSpec, seed: u64) -> World {
        let scene = Scene::new(&spec);
        World {
            spec: Arc::new(spec),
            scene,
            robots: Vec::new(),
            costmaps: BTreeMap::new(),
            tick: 0,
            seed,
            acc: 0.0,
        }
    }

    /// The world description.
    pub fn spec(&self) -> &WorldSpec {
        &self.spec
    }

    /// The ray-casting scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Sim time, seconds.
    pub fn time(&self) -> f64 {
        self.tick as f64 * TICK
    }

    /// Sim time as a ROS stamp, nanoseconds.
    pub fn stamp_ns(&self) -> u64 {
        EPOCH_NS + self.tick * 10_000_000
    }

    /// Adds a robot named `name` with `profile` at `[x, y, yaw]` (UAVs at their altitude).
    pub fn add_robot(
        &mut self,
        name: &str,
        profile: Profile,
        start: [f64; 3],
    ) -> Result<RobotId, SimError> {
        let bad = |problem: String| SimError::Robot {
            robot: name.to_string(),
            problem,
        };
        semantic_map::node::validate_name(name).map_err(|e| bad(e.to_string()))?;
        if self.robots.iter().any(|r| r.name == name) {
            return Err(bad("a robot of this name is already in the world".into()));
        }
        if !start.iter().all(|v| v.is_finite()) {
            return Err(bad(format!("start {start:?} is not finite")));
        }
        let ground = self.spec.ground_height(start[0], start[1]);
        let pose = Pose {
            x: start[0],
            y: start[1],
            z: ground + profile.altitude,
            yaw: start[2],
        };
        if !profile.flies()
            && let Some(by) = self.collision(&profile, [start[0], start[1]])
        {
            return Err(bad(format!(
                "cannot start at ({}, {}): {by}",
                start[0], start[1]
            )));
        }
        let mut rng_motion = Rng::new(self.seed, &format!("{name}/motion"));
        let d = profile.drift;
        let odom = Odom {
            pose: start,
            scale: 1.0 + d.scale_sigma * rng_motion.normal(),
            yaw_bias: d.yaw_bias_sigma * rng_motion.normal(),
        };
        self.costmaps
            .entry(profile.platform)
            .or_insert_with(|| Arc::new(CostMap::new(&self.spec, &profile)));
        self.robots.push(Robot {
            name: name.to_string(),
            pose,
            v: 0.0,
            w: 0.0,
            accel: 0.0,
            cmd: None,
            goals: Vec::new(),
            goal_index: 0,
            path: Vec::new(),
            path_index: 0,
            replan: false,
            blocked_for: 0.0,
            status: MotionStatus::Idle,
            odom,
            distance: 0.0,
            rng_motion,
            rng_lidar: Rng::new(self.seed, &format!("{name}/lidar")),
            rng_camera: Rng::new(self.seed, &format!("{name}/camera")),
            rng_gps: Rng::new(self.seed, &format!("{name}/gps")),
            profile,
        });
        Ok(RobotId(self.robots.len() - 1))
    }

    /// The robots, in the order added.
    pub fn robots(&self) -> &[Robot] {
        &self.robots
    }

    /// A robot.
    pub fn robot(&self, id: RobotId) -> &Robot {
        &self.robots[id.0]
    }

    /// A robot, to command it.
    pub fn robot_mut(&mut self, id: RobotId) -> &mut Robot {
        &mut self.robots[id.0]
    }

    /// A robot by name.
    pub fn robot_id(&self, name: &str) -> Option<RobotId> {
        self.robots.iter().position(|r| r.name == name).map(RobotId)
    }

    /// The planner's cost map of a platform added to this world.
    pub fn costmap(&self, platform: &Platform) -> Option<&CostMap> {
        self.costmaps.get(platform).map(|c| c.as_ref())
    }

    /// What the footprint of `profile` at `p` would hit now, if anything.
    pub fn collision(&self, profile: &Profile, p: P2) -> Option<String> {
        if profile.flies() {
            return None;
        }
        let spec = &self.spec;
        let r = profile.radius;
        let mut probes = vec![p];
        for k in 0..8 {
            let a = k as f64 * PI / 4.0;
            probes.push([p[0] + r * a.cos(), p[1] + r * a.sin()]);
        }
        for q in &probes {
            let Some((cx, cy)) = spec.cell_of(q[0], q[1]) else {
                return Some("the world's edge".into());
            };
            let class = spec.cell_class(cx, cy);
            if !profile.traversable(class) {
                return Some(match spec.area_at(q[0], q[1]) {
                    Some(a) => format!("{class} \"{}\"", a.name),
                    None => format!("{class} terrain"),
                });
            }
            if let Some(o) = spec.cell_object(cx, cy)
                && (geom::point_in_polygon(*q, &o.corners)
                    || geom::point_boundary_distance(*q, &o.corners) < spec.cell_size * 0.25)
            {
                return Some(format!("object \"{}\"", o.name));
            }
        }
        let t = self.time();
        for h in &spec.hazards {
            if h.active(t)
                && (geom::point_in_polygon(p, &h.polygon)
                    || geom::point_boundary_distance(p, &h.polygon) < r)
            {
                return Some(format!("hazard \"{}\"", h.name));
            }
        }
        None
    }

    /// The static transforms of a robot (`/tf_static`): base_link to its sensor frames.
    pub fn static_transforms(&self, id: RobotId) -> TfMessage {
        let r = &self.robots[id.0];
        let stamp = self.stamp_ns();
        let mut transforms = Vec::new();
        let mut add = |child: &str, z: f64, q: bags::Quaternion| {
            transforms.push(TransformStamped {
                header: sensors::header(stamp, "base_link"),
                child_frame_id: child.into(),
                transform: Transform {
                    translation: Vector3 { x: 0.0, y: 0.0, z },
                    rotation: q,
                },
            });
        };
        if let Some(l) = &r.profile.lidar {
            add("lidar_link", l.height, sensors::yaw_quat(0.0));
        }
        if let Some(c) = &r.profile.camera {
            add("camera_optical", c.height, sensors::forward_optical());
        }
        if r.profile.overhead.is_some() {
            add("uav_camera_optical", -0.1, sensors::downward_optical());
            add("gps_link", 0.1, sensors::yaw_quat(0.0));
        }
        TfMessage { transforms }
    }

    /// Advances by `dt` seconds (whole 10 ms ticks; the remainder carries to the next call)
    /// and returns the messages that fell due, in robot order within each tick.
    pub fn step(&mut self, dt: f64) -> Vec<Output> {
        let mut out = Vec::new();
        if !(dt.is_finite() && dt > 0.0) {
            return out;
        }
        self.acc += dt;
        let n = ((self.acc + 1e-9) / TICK).floor() as u64;
        self.acc -= n as f64 * TICK;
        for _ in 0..n {
            self.tick += 1;
            for i in 0..self.robots.len() {
                self.move_robot(i);
            }
            for i in 0..self.robots.len() {
                self.sense(i, &mut out);
            }
        }
        out
    }

    fn plan_leg(&mut self, i: usize) {
        let r = &self.robots[i];
        let from = [r.pose.x, r.pose.y];
        let flies = r.profile.flies();
        let radius = r.profile.radius;
        let platform = r.profile.platform;
        let t = self.time();
        loop {
            let r = &self.robots[i];
            let Some(&goal) = r.goals.get(r.goal_index) else {
                let r = &mut self.robots[i];
                r.path.clear();
                r.status = MotionStatus::Arrived;
                return;
            };
            if flies {
                let r = &mut self.robots[i];
                r.path = vec![goal];
                r.path_index = 0;
                return;
            }
            let cm = self.costmaps[&platform].clone();
            let hazards: Vec<&[P2]> = self
                .spec
                .hazards
                .iter()
                .filter(|h| h.active(t))
                .map(|h| h.polygon.as_slice())
                .collect();
            let start = cm.nearest_free(from, 2.0).unwrap_or(from);
            let path = cm
                .nearest_free(goal, 10.0)
                .and_then(|g| cm.plan(start, g, &hazards, radius + 0.2));
            let r = &mut self.robots[i];
            match path {
                Some(mut p) => {
                    if start != from && p.first() != Some(&start) {
                        // Off the obstacle's margin first (the robot stands in it).
                        p.insert(0, start);
                    }
                    r.path = p;
                    r.path_index = 0;
                    r.status = MotionStatus::Moving;
                    return;
                }
                None => {
                    r.status = MotionStatus::NoPath { goal };
                    r.goal_index += 1;
                    if r.goal_index >= r.goals.len() {
                        r.path.clear();
                        return;
                    }
                }
            }
        }
    }

    fn move_robot(&mut self, i: usize) {
        if self.robots[i].replan {
            self.robots[i].replan = false;
            self.plan_leg(i);
        }
        let (mut v_cmd, mut w_cmd) = (0.0, 0.0);
        {
            let r = &mut self.robots[i];
            if let Some((v, w)) = r.cmd {
                (v_cmd, w_cmd) = (v, w);
            } else if r.path_index < r.path.len() {
                let flies = r.profile.flies();
                let tol = if flies { 2.0 } else { 0.6 };
                let look = if flies { 6.0 } else { 1.5 };
                // Advance past reached waypoints: from `look` ahead where the path runs on
                // nearly straight, but a ground robot reaches a corner (a turn of more than
                // 25°) before it turns, so it does not cut the corner into what the path
                // went around.
                while r.path_index < r.path.len() {
                    let p = r.path[r.path_index];
                    let d = (p[0] - r.pose.x).hypot(p[1] - r.pose.y);
                    let last = r.path_index + 1 == r.path.len();
                    let before = match r.path_index {
                        0 => [r.pose.x, r.pose.y],
                        i => r.path[i - 1],
                    };
                    let corner = !flies
                        && !last
                        && turn(before, p, r.path[r.path_index + 1]) > 25f64.to_radians();
                    let reach = if last || corner { tol } else { look };
                    if d < reach {
                        r.path_index += 1;
                    } else {
                        break;
                    }
                }
                if r.path_index >= r.path.len() {
                    r.goal_index += 1;
                    r.replan = true;
                } else {
                    let p = r.path[r.path_index];
                    let heading = (p[1] - r.pose.y).atan2(p[0] - r.pose.x);
                    let err = wrap(heading - r.pose.yaw);
                    w_cmd = (2.0 * err).clamp(-r.profile.max_yaw_rate, r.profile.max_yaw_rate);
                    v_cmd = if err.abs() > PI / 3.0 {
                        0.0
                    } else {
                        r.profile.max_speed * err.cos().powi(2)
                    };
                }
            }
        }
        let spec = self.spec.clone();
        let (profile_flies, speed_here, max_speed) = {
            let r = &self.robots[i];
            let class = spec.terrain_at(r.pose.x, r.pose.y);
            let s = class.map_or(0.0, |c| r.profile.speed_on(c));
            (r.profile.flies(), s, r.profile.max_speed)
        };
        // Speed limit of the terrain under the robot (a robot stranded on terrain it cannot
        // drive may crawl off it).
        let limit = if profile_flies {
            max_speed
        } else if speed_here > 0.0 {
            speed_here
        } else {
            0.2
        };
        v_cmd = v_cmd.clamp(-limit * 0.5, limit);
        let r = &self.robots[i];
        let a_max = if profile_flies { 3.0 } else { 1.5 };
        let dv = (v_cmd - r.v).clamp(-a_max * TICK, a_max * TICK);
        let v = r.v + dv;
        let w = w_cmd;
        let yaw = wrap(r.pose.yaw + w * TICK);
        let (nx, ny) = (
            r.pose.x + v * TICK * ((r.pose.yaw + yaw) / 2.0).cos(),
            r.pose.y + v * TICK * ((r.pose.yaw + yaw) / 2.0).sin(),
        );
        let profile = r.profile.clone();
        let moved = (nx - r.pose.x).abs() + (ny - r.pose.y).abs() > 0.0;
        let hit = if moved {
            self.collision(&profile, [nx, ny])
        } else {
            None
        };
        let r = &mut self.robots[i];
        r.accel = dv / TICK;
        let (v_true, w_true);
        match hit {
            Some(by) => {
                r.v = 0.0;
                r.pose.yaw = yaw;
                r.w = w;
                r.blocked_for += TICK;
                r.status = MotionStatus::Blocked { by };
                (v_true, w_true) = (0.0, w);
                if r.cmd.is_none() && r.blocked_for > 2.0 && !r.goals.is_empty() {
                    // Give the planner a chance to route around what appeared.
                    r.blocked_for = 0.0;
                    r.replan = true;
                }
            }
            None => {
                r.distance += (nx - r.pose.x).hypot(ny - r.pose.y);
                r.pose.x = nx;
                r.pose.y = ny;
                r.pose.yaw = yaw;
                r.v = v;
                r.w = w;
                r.blocked_for = 0.0;
                if matches!(r.status, MotionStatus::Blocked { .. }) {
                    r.status = MotionStatus::Moving;
                }
                (v_true, w_true) = (v, w);
            }
        }
        r.pose.z = spec.ground_height(r.pose.x, r.pose.y) + r.profile.altitude;
        // Odometry integrates the measured velocities.
        let d = r.profile.drift;
        let vm = v_true * r.odom.scale + d.speed_noise * r.rng_motion.normal();
        let wm = w_true + r.odom.yaw_bias + d.yaw_rate_noise * r.rng_motion.normal();
        let vm = if v_true == 0.0 && w_true == 0.0 {
            0.0
        } else {
            vm
        };
        let wm = if v_true == 0.0 && w_true == 0.0 {
            0.0
        } else {
            wm
        };
        let o = &mut r.odom.pose;
        let yaw_mid = o[2] + wm * TICK / 2.0;
        o[0] += vm * TICK * yaw_mid.cos();
        o[1] += vm * TICK * yaw_mid.sin();
        o[2] = wrap(o[2] + wm * TICK);
    }

    fn sense(&mut self, i: usize, out: &mut Vec<Output>) {
        let tick = self.tick;
        let stamp = self.stamp_ns();
        let t = self.time();
        let spec = self.spec.clone();
        let id = RobotId(i);
        let due = |hz: f64| {
            let period = ((1.0 / hz) / TICK).round().max(1.0) as u64;
            tick.is_multiple_of(period)
        };
        let push = |out: &mut Vec<Output>, topic: &'static str, msg: Msg| {
            out.push(Output {
                robot: id,
                stamp_ns: stamp,
                topic,
                msg,
            })
        };
        let r = &mut self.robots[i];
        if due(20.0) {
            let o = r.odom.pose;
            let odom = odometry(stamp, "odom", [o[0], o[1], r.pose.z], o[2], r.v, r.w);
            let truth = odometry(
                stamp,
                "map",
                [r.pose.x, r.pose.y, r.pose.z],
                r.pose.yaw,
                r.v,
                r.w,
            );
            // map → odom so that map → base_link is the true pose.
            let (dyaw, tx, ty) = {
                let dyaw = wrap(r.pose.yaw - o[2]);
                let (s, c) = dyaw.sin_cos();
                (
                    dyaw,
                    r.pose.x - (c * o[0] - s * o[1]),
                    r.pose.y - (s * o[0] + c * o[1]),
                )
            };
            let tf = TfMessage {
                transforms: vec![
                    TransformStamped {
                        header: sensors::header(stamp, "map"),
                        child_frame_id: "odom".into(),
                        transform: Transform {
                            translation: Vector3 {
                                x: tx,
                                y: ty,
                                z: 0.0,
                            },
                            rotation: sensors::yaw_quat(dyaw),
                        },
                    },
                    TransformStamped {
                        header: sensors::header(stamp, "odom"),
                        child_frame_id: "base_link".into(),
                        transform: Transform {
                            translation: Vector3 {
                                x: o[0],
                                y: o[1],
                                z: r.pose.z,
                            },
                            rotation: sensors::yaw_quat(o[2]),
                        },
                    },
                ],
            };
            push(out, "odom", Msg::Odom(odom));
            push(
                out,
                "ground_truth/pose",
                Msg::Pose(bags::PoseStamped {
                    header: truth.header,
                    pose: truth.pose,
                }),
            );
            push(out, "tf", Msg::Tf(tf));
        }
        if let Some(l) = r.profile.lidar.clone()
            && due(l.rate_hz)
        {
            let (cloud, scan) =
                sensors::lidar(&spec, &self.scene, &l, &r.pose, t, &mut r.rng_lidar, stamp);
            push(out, "lidar/points", Msg::Cloud(cloud));
            push(out, "scan", Msg::Scan(scan));
        }
        if let Some(c) = r.profile.camera.clone()
            && due(c.rate_hz)
        {
            let (rgb, depth) =
                sensors::rgbd(&spec, &self.scene, &c, &r.pose, t, &mut r.rng_camera, stamp);
            let info =
                sensors::camera_info(stamp, "camera_optical", c.size.0, c.size.1, c.hfov_deg);
            let det = sensors::detect(&spec, &self.scene, &c, &r.pose, t, &mut r.rng_camera);
            push(out, "camera/color/image_raw", Msg::Image(rgb));
            push(
                out,
                "camera/color/camera_info",
                Msg::CameraInfo(info.clone()),
            );
            push(out, "camera/depth/image_rect", Msg::Image(depth));
            push(out, "camera/depth/camera_info", Msg::CameraInfo(info));
            push(out, "camera/detections", Msg::Detections(det));
        }
        if let Some(ov) = r.profile.overhead.clone() {
            if due(ov.rate_hz) {
                let (labels, rgb) = sensors::overhead(&spec, &ov, &r.pose, t, stamp);
                let info =
                    sensors::camera_info(stamp, "uav_camera_optical", ov.size, ov.size, ov.fov_deg);
                push(out, "overhead/labels", Msg::Image(labels));
                push(out, "overhead/image", Msg::Image(rgb));
                push(out, "overhead/camera_info", Msg::CameraInfo(info));
            }
            if due(5.0) {
                let fix = sensors::gps_fix(
                    &spec,
                    [r.pose.x, r.pose.y, r.pose.z],
                    0.3,
                    &mut r.rng_gps,
                    stamp,
                );
                push(out, "gps/fix", Msg::Fix(fix));
            }
            if due(50.0) {
                let imu = sensors::imu(r.pose.yaw, r.w, r.accel, &mut r.rng_gps, stamp);
                push(out, "imu/data", Msg::Imu(imu));
            }
        }
    }

    /// Detections of what robot `id`'s camera sees now (empty without a camera), drawing on
    /// its camera noise stream.
    pub fn detections(&mut self, id: RobotId) -> Detections {
        let t = self.time();
        let r = &mut self.robots[id.0];
        match r.profile.camera.clone() {
            Some(c) => sensors::detect(&self.spec, &self.scene, &c, &r.pose, t, &mut r.rng_camera),
            None => Detections {
                stamp: t,
                frame_id: "camera_optical".into(),
                detections: Vec::new(),
            },
        }
    }

    /// Asks the simulated VLM about `object` as robot `id` sees it: when the robot has a camera
    /// (or overhead camera), is within 10 m (40 m from the air) and has a line of sight, the
    /// answer is what the world holds about the object ([`crate::vlm::describe`]: label,
    /// description, the attributes relevant to `query`), never the query's own words.
    pub fn vlm(&self, id: RobotId, object: &str, query: &str) -> Result<VlmAnswer, SimError> {
        let r = &self.robots[id.0];
        let Some(index) = self.spec.objects.iter().position(|o| o.name == object) else {
            return Err(SimError::Robot {
                robot: r.name.clone(),
                problem: format!("no object named \"{object}\" in the world"),
            });
        };
        let o = &self.spec.objects[index];
        let caps = &r.profile.capabilities;
        let (has_cam, reach, eye) = if caps.contains(&Capability::Camera) {
            let h = r.profile.camera.as_ref().map_or(0.5, |c| c.height);
            (true, 10.0, r.pose.to_world([0.0, 0.0, h]))
        } else if caps.contains(&Capability::OverheadCamera) {
            (true, 40.0, [r.pose.x, r.pose.y, r.pose.z])
        } else {
            (false, 0.0, [r.pose.x, r.pose.y, r.pose.z])
        };
        let dist = (o.position[0] - eye[0]).hypot(o.position[1] - eye[1]);
        let no = |why: String| {
            Ok(VlmAnswer {
                visible: false,
                answer: why,
                relevant: BTreeMap::new(),
            })
        };
        if !has_cam {
            return no(format!("{} has no camera", r.name));
        }
        if dist > reach {
            return no(format!(
                "{} is {dist:.1} m away, too far to inspect (within {reach} m)",
                o.name
            ));
        }
        if !sensors::line_of_sight(&self.spec, &self.scene, eye, index, self.time()) {
            return no(format!("{} is out of sight", o.name));
        }
        let described = crate::vlm::describe(o, query);
        Ok(VlmAnswer {
            visible: true,
            answer: described.text,
            relevant: described.relevant,
        })
    }
}

fn odometry(stamp: u64, frame: &str, p: [f64; 3], yaw: f64, v: f64, w: f64) -> Odometry {
    let mut pc = [0.0; 36];
    let mut tc = [0.0; 36];
    for k in 0..6 {
        pc[k * 7] = 0.01;
        tc[k * 7] = 0.01;
    }
    Odometry {
        header: sensors::header(stamp, frame),
        child_frame_id: "base_link".into(),
        pose: RosPose {
            position: Point {
                x: p[0],
                y: p[1],
                z: p[2],
            },
            orientation: sensors::yaw_quat(yaw),
        },
        pose_covariance: pc,
        twist: Twist {
            linear: Vector3 {
                x: v,
                y: 0.0,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: w,
            },
        },
        twist_covariance: tc,
    }
}

/// The turn at `b` of the path `a`, `b`, `c`, radians (0: straight on).
fn turn(a: P2, b: P2, c: P2) -> f64 {
    let h1 = (b[1] - a[1]).atan2(b[0] - a[0]);
    let h2 = (c[1] - b[1]).atan2(c[0] - b[0]);
    wrap(h2 - h1).abs()
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}
