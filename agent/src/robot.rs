//! The robot interface the behaviors run on, and its simulator implementation
//! ([`SimRobot`], on a `sim::World`). The ROS 2 implementation lives in [`crate::ros2`]
//! when built with the `ros2` feature.

use mapping::pipeline::{LocatedDetection, LocatedFrame, SensorMessage};
use protocol::to_basestation::Pose2;
use thiserror::Error;

use crate::profile::AgentProfile;

/// What the robot's motion controller reports.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// No goal.
    Idle,
    /// Driving to a goal or following a velocity command.
    Moving,
    /// The last goal was reached.
    Arrived,
    /// Stopped: something is in the way.
    Blocked {
        /// What (`hazard "debris_1"`).
        by: String,
    },
    /// The goal cannot be reached (the local planner found no path).
    NoPath,
}

/// One thing the robot sensed, in the order it arrived: what the agent's onboard pipeline
/// (`mapping::pipeline::OnboardPipeline`) maps.
#[derive(Debug, Clone)]
pub enum Sensed {
    /// A time-stamped sensor message on `topic` (odometry, TF, a scan or cloud, a colour
    /// image raw or compressed, a depth image, their calibrations), received at
    /// `log_time_ns` (used when its header has no stamp).
    Message {
        /// The topic it came on (warnings name it).
        topic: String,
        /// Receive time, ns.
        log_time_ns: u64,
        /// The message, tagged with its role.
        msg: Box<SensorMessage>,
    },
    /// A frame of detections the robot's own camera backend placed in 3D (the simulator's
    /// camera): boxes, labels, scores and positions in the camera's optical frame.
    Located {
        /// The detection topic.
        topic: String,
        /// Receive time, ns.
        log_time_ns: u64,
        /// The frame.
        frame: Box<LocatedFrame>,
    },
}

/// One frame of a downward (overhead) camera, already segmented: a class index per pixel,
/// with the camera's intrinsics and nadir pose at the time of the frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OverheadFrame {
    /// Robot time of the frame, seconds.
    pub stamp: f64,
    /// Image columns.
    pub width: u32,
    /// Image rows.
    pub height: u32,
    /// Row-major class index per pixel (into `classes`).
    pub labels: Vec<u16>,
    /// Class names; index 0 is `background` (outside the world / unknown).
    pub classes: Vec<String>,
    /// Focal lengths and principal point `[fx, fy, cx, cy]`, pixels.
    pub intrinsics: [f64; 4],
    /// Camera centre `[x, y]` in the map frame and height above the ground, metres.
    pub position: [f64; 3],
    /// Heading of the image top (radians from the map x axis).
    pub yaw: f64,
}

/// What the VLM said about an object the robot looked at.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// `false` when the object was not in view (too far, occluded, no camera).
    pub visible: bool,
    /// The answer text.
    pub answer: String,
}

/// Failures of the robot interface.
#[derive(Debug, Error)]
pub enum RobotError {
    /// A command the robot refused (bad value, unknown object).
    #[error("robot {robot}: {problem}")]
    Refused {
        /// Robot name.
        robot: String,
        /// What is wrong.
        problem: String,
    },
    /// Inspection needs a VLM and none is configured.
    #[error("robot {robot}: no VLM configured ({hint})")]
    NoVlm {
        /// Robot name.
        robot: String,
        /// What is missing.
        hint: String,
    },
    /// The middleware failed.
    #[error("robot {robot}: {problem}")]
    Transport {
        /// Robot name.
        robot: String,
        /// What failed.
        problem: String,
    },
}

/// What behaviors need from a robot: time, pose, goals, velocity, sensing and the VLM.
pub trait RobotInterface {
    /// Robot time, seconds (sim time in simulation).
    fn time(&self) -> f64;
    /// Advances by `dt` seconds of robot time (simulation: steps the world; real robot:
    /// waits and takes the messages that arrived).
    fn advance(&mut self, dt: f64);
    /// What the robot sensed since the last call, in arrival order.
    fn take_sensed(&mut self) -> Vec<Sensed>;
    /// The pose in the map frame, once known.
    fn pose(&self) -> Option<Pose2>;
    /// The motion controller's state.
    fn motion(&self) -> Motion;
    /// Sends a navigation goal (Nav2 `NavigateToPose`, or the simulator's planner).
    fn go_to(&mut self, x: f64, y: f64) -> Result<(), RobotError>;
    /// Commands a velocity (m/s, rad/s) until the next command.
    fn set_velocity(&mut self, v: f64, w: f64) -> Result<(), RobotError>;
    /// Stops.
    fn stop(&mut self) -> Result<(), RobotError>;
    /// The vocabulary of the robot's own detector backend (the simulator's camera); a robot
    /// whose images the agent's detector reads ignores it.
    fn set_labels(&mut self, _labels: &[String]) {}
    /// Whether a behavior is looking (a look-around): a camera that costs much to run (the
    /// simulator's ray-cast detector) detects only then; a real robot's camera runs anyway
    /// and ignores it.
    fn set_looking(&mut self, _on: bool) {}
    /// The labels the robot's own detector backend finds when no vocabulary was set (the
    /// simulator: every object label of its world); `None` when the agent's detector reads
    /// the robot's images.
    fn backend_labels(&self) -> Option<Vec<String>> {
        None
    }
    /// Captures an image of `object` and asks the VLM `query` about it.
    fn inspect(&mut self, object: &str, query: &str) -> Result<Observation, RobotError>;
    /// The latest overhead camera frame since the last call (`None` without an overhead
    /// camera or when no new frame came).
    fn take_overhead(&mut self) -> Option<OverheadFrame> {
        None
    }
    /// Log lines of the interface since the last call (fallbacks, bad messages).
    fn take_log(&mut self) -> Vec<String> {
        Vec::new()
    }
}

impl SimRobot {
    /// The world object a map node stands for. The simulated VLM answers by world-object
    /// name, but a discovered object carries the name a robot gave it
    /// (`chemical_barrel_spot_1_2_4`, `uav_1_b1_person_0_from_uav`): such a name resolves to
    /// the nearest world object (to this robot, whose camera looks at it) whose label appears
    /// in the name as a whole `_`-separated part. Unknown names pass through unchanged.
    fn world_object_for(&self, object: &str) -> String {
        let spec = self.world.spec();
        if spec.object(object).is_some() {
            return object.to_string();
        }
        let p = pose2(self.robot().pose());
        let slug = |label: &str| -> String {
            label
                .chars()
                .map(|c| if c.is_alphanumeric() { c } else { '_' })
                .collect()
        };
        let wrapped = format!("_{object}_");
        spec.objects
            .iter()
            .filter(|o| wrapped.contains(&format!("_{}_", slug(&o.label))))
            .min_by(|a, b| {
                let d = |o: &&sim::world::Object| (o.position[0] - p.x).hypot(o.position[1] - p.y);
                d(a).total_cmp(&d(b))
            })
            .map_or_else(|| object.to_string(), |o| o.name.clone())
    }
}

/// A robot in the simulator: its own copy of the world with this one robot, stepped in
/// whole 10 ms ticks. Sensors are thinned for speed (LiDAR at 2 Hz, 4 channels, planar scans
/// only; no rendered images). What it senses is stamped in robot time: odometry at the true
/// pose (`map` ← `base_link`) after every step, the sensor mounts on `/tf_static`, the laser
/// scans, and — its camera being one more detector backend — the simulated detector's boxes,
/// labels, scores and optical-frame positions every [`SIM_DETECTION_PERIOD_S`] while a
/// behavior looks ([`RobotInterface::set_looking`]: a look-around), as the camera was read
/// on demand before the onboard pipeline.
pub struct SimRobot {
    world: sim::World,
    id: sim::RobotId,
    name: String,
    lidar_height: f64,
    camera: Option<sim::CameraSpec>,
    overhead: Option<OverheadFrame>,
    overhead_fov_deg: f64,
    sensed: Vec<Sensed>,
    mounts_sent: bool,
    looking: bool,
    next_detection: f64,
    vocabulary: Option<Vec<String>>,
    odometry: SimOdometry,
}

/// What a simulated robot reports as its odometry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SimOdometry {
    /// The true pose, in the map frame (a robot that localises itself).
    #[default]
    Truth,
    /// The platform's wheel or leg odometry (`sim::OdomDrift`, every term times `scale`),
    /// integrated from the measured velocities in an `odom` frame that starts at the start
    /// pose and drifts from the map; goals are taken in that frame, as a robot's navigation
    /// without a map takes them.
    Drifting {
        /// Multiplier of the platform's drift model (1: as the platform drifts).
        scale: f64,
    },
}

/// Robot seconds between the simulated camera's detection frames.
pub const SIM_DETECTION_PERIOD_S: f64 = 0.25;

/// The simulated camera counts a tracked object as missed only within this share of its
/// range: the tracker's view knows nothing of the buildings that hide farther objects.
const SIM_MISS_RANGE_SHARE: f64 = 0.5;

/// The vocabulary entry an open-vocabulary detector would answer `label` with: the entry
/// equal to it (ignoring case), else the longest entry that contains it or is contained in
/// it (`barrel` for `chemical barrel`); `None` when no entry matches.
pub fn vocabulary_match(label: &str, vocabulary: &[String]) -> Option<String> {
    let l = label.to_lowercase();
    if let Some(v) = vocabulary.iter().find(|v| v.to_lowercase() == l) {
        return Some(v.clone());
    }
    vocabulary
        .iter()
        .filter(|v| {
            let v = v.to_lowercase();
            !v.is_empty() && (l.contains(&v) || v.contains(&l))
        })
        .max_by_key(|v| v.len())
        .cloned()
}

impl SimRobot {
    /// Puts the profile's robot into `world` at `start` (`[x, y, yaw]`), with the true pose
    /// as its odometry.
    pub fn new(
        world: sim::World,
        profile: &AgentProfile,
        start: [f64; 3],
    ) -> Result<SimRobot, RobotError> {
        SimRobot::with_odometry(world, profile, start, SimOdometry::Truth)
    }

    /// [`SimRobot::new`] with the odometry `odometry`.
    pub fn with_odometry(
        mut world: sim::World,
        profile: &AgentProfile,
        start: [f64; 3],
        odometry: SimOdometry,
    ) -> Result<SimRobot, RobotError> {
        let mut sim_profile = sim::Profile::of(profile.platform);
        if let SimOdometry::Drifting { scale } = odometry {
            if !(scale.is_finite() && scale >= 0.0) {
                return Err(RobotError::Refused {
                    robot: profile.name.clone(),
                    problem: format!("odometry drift scale must be ≥ 0, got {scale}"),
                });
            }
            sim_profile.drift = sim_profile.drift.scaled(scale);
        }
        sim_profile.capabilities = profile.capabilities();
        sim_profile.max_speed = profile.speeds.max;
        if !sim_profile
            .capabilities
            .contains(&behaviors::Capability::Lidar)
        {
            sim_profile.lidar = None;
        }
        if !sim_profile
            .capabilities
            .contains(&behaviors::Capability::Camera)
        {
            sim_profile.camera = None;
        }
        if let Some(l) = &mut sim_profile.lidar {
            l.rate_hz = 2.0;
            l.channels = 4;
            l.azimuth_samples = 360;
            l.scan_beams = 360;
            l.max_range = l.max_range.min(20.0);
        }
        if let Some(c) = &mut sim_profile.camera {
            c.rate_hz = 0.01;
        }
        let lidar_height = sim_profile.lidar.as_ref().map_or(0.0, |l| l.height);
        let camera = sim_profile.camera.clone();
        let overhead_fov_deg = sim_profile.overhead.as_ref().map_or(90.0, |o| o.fov_deg);
        let id = world
            .add_robot(&profile.name, sim_profile, start)
            .map_err(|e| RobotError::Refused {
                robot: profile.name.clone(),
                problem: e.to_string(),
            })?;
        Ok(SimRobot {
            world,
            id,
            name: profile.name.clone(),
            lidar_height,
            camera,
            overhead: None,
            overhead_fov_deg,
            sensed: Vec::new(),
            mounts_sent: false,
            looking: false,
            next_detection: 0.0,
            vocabulary: None,
            odometry,
        })
    }

    /// The reported pose: the true one, or the drifting odometry's.
    fn odometry_pose(&self) -> Pose2 {
        match self.odometry {
            SimOdometry::Truth => pose2(self.robot().pose()),
            SimOdometry::Drifting { .. } => {
                let [x, y, yaw] = self.robot().odom_pose();
                Pose2 { x, y, yaw }
            }
        }
    }

    /// The frame odometry poses and goals are in: `map`, or the drifting `odom`.
    fn odometry_frame(&self) -> &'static str {
        match self.odometry {
            SimOdometry::Truth => "map",
            SimOdometry::Drifting { .. } => "odom",
        }
    }

    /// A goal in the odometry frame, in the world: `world ← odom` is the true pose times
    /// the inverse of the odometry's.
    fn world_goal(&self, x: f64, y: f64) -> (f64, f64) {
        use mapping::ugv::slam::Pose2 as Se2;
        let (t, o) = (self.robot().pose(), self.odometry_pose());
        let world_from_odom =
            Se2::new(t.x, t.y, t.yaw).compose(&Se2::new(o.x, o.y, o.yaw).inverse());
        world_from_odom.apply((x, y))
    }

    /// `/tf_static`: the LiDAR (`lidar_link`) and the camera's optical frame
    /// (`camera_optical`: x right, y down, z forward) on `base_link`.
    fn mounts(&self) -> SensorMessage {
        let mut transforms = Vec::new();
        let mount = |child: &str, z: f64, rotation: bags::Quaternion| bags::TransformStamped {
            header: bags::Header {
                stamp: bags::Time::default(),
                frame_id: "base_link".into(),
            },
            child_frame_id: child.into(),
            transform: bags::Transform {
                translation: bags::Vector3 { x: 0.0, y: 0.0, z },
                rotation,
            },
        };
        let level = bags::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        };
        if self.lidar_height > 0.0 {
            transforms.push(mount("lidar_link", self.lidar_height, level));
        }
        if let Some(c) = &self.camera {
            let optical = bags::Quaternion {
                x: -0.5,
                y: 0.5,
                z: -0.5,
                w: 0.5,
            };
            transforms.push(mount("camera_optical", c.height, optical));
        }
        SensorMessage::TfStatic(bags::TfMessage { transforms })
    }

    /// The odometry, `map` (true pose) or `odom` (drifting) ← `base_link`, at robot time (the
    /// frame is level: heights are above the robot's ground).
    fn odometry(&self, stamp_ns: u64) -> SensorMessage {
        let p = self.odometry_pose();
        let (s, c) = (p.yaw / 2.0).sin_cos();
        SensorMessage::Odometry(bags::Odometry {
            header: bags::Header {
                stamp: bags::Time::from_nanos(stamp_ns),
                frame_id: self.odometry_frame().into(),
            },
            child_frame_id: "base_link".into(),
            pose: bags::Pose {
                position: bags::Point {
                    x: p.x,
                    y: p.y,
                    z: 0.0,
                },
                orientation: bags::Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: s,
                    w: c,
                },
            },
            ..bags::Odometry::default()
        })
    }

    /// The simulated detector's frame now, its labels answered in the vocabulary.
    fn detection_frame(&mut self, stamp_ns: u64) -> Option<LocatedFrame> {
        let c = self.camera.clone()?;
        let frame = self.world.detections(self.id);
        let detections = frame
            .detections
            .into_iter()
            .filter_map(|d| {
                let label = match &self.vocabulary {
                    Some(v) => vocabulary_match(&d.label, v)?,
                    None => d.label.clone(),
                };
                let range = d.position[0].hypot(d.position[2]);
                let b = d.bbox;
                Some(LocatedDetection {
                    detection: models::Detection {
                        label,
                        class: d.label,
                        score: d.score as f32,
                        box_xyxy: [b[0] as f32, b[1] as f32, b[2] as f32, b[3] as f32],
                    },
                    position_camera: d.position,
                    sigma: Some(c.position_sigma * range.max(1.0)),
                    description: None,
                })
            })
            .collect();
        Some(LocatedFrame {
            camera: sim::sensors::camera_info(
                stamp_ns,
                "camera_optical",
                c.size.0,
                c.size.1,
                c.hfov_deg,
            ),
            detections,
            max_range: c.max_range * SIM_MISS_RANGE_SHARE,
        })
    }

    /// Height of the LiDAR above the ground (0 without one), metres.
    pub fn lidar_height(&self) -> f64 {
        self.lidar_height
    }

    /// The simulated world.
    pub fn world(&self) -> &sim::World {
        &self.world
    }

    fn robot(&self) -> &sim::Robot {
        self.world.robot(self.id)
    }

    /// The simulator's "segmenter": the overhead label image (0 outside, 1–6 terrain
    /// classes, 7 objects and hazards) with object pixels given their object's class,
    /// looked up at the pixel's ground point.
    fn overhead_frame(&self, img: &bags::Image) -> Option<OverheadFrame> {
        let (w, h) = (img.width, img.height);
        if img.encoding != "mono8" || w == 0 || h == 0 || img.data.len() < (w * h) as usize {
            return None;
        }
        let spec = self.world.spec();
        let pose = self.robot().pose();
        let alt = (pose.z - spec.ground_height(pose.x, pose.y)).max(1.0);
        let f = (w as f64 / 2.0) / (self.overhead_fov_deg.to_radians() / 2.0).tan();
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let mut classes: Vec<String> = std::iter::once("background".to_string())
            .chain(
                sim::TerrainClass::ALL
                    .iter()
                    .map(|c| c.as_str().to_string()),
            )
            .collect();
        let (s, c) = pose.yaw.sin_cos();
        let mut labels = Vec::with_capacity((w * h) as usize);
        for v in 0..h {
            for u in 0..w {
                let id = img.data[(v * img.step.max(w) + u) as usize];
                let class = if id == sim::world::OBJECT_LABEL_ID {
                    // Optical x right, y backward (as the simulator renders it).
                    let fwd = -((v as f64 + 0.5 - cy) / f) * alt;
                    let left = -((u as f64 + 0.5 - cx) / f) * alt;
                    let (x, y) = (pose.x + c * fwd - s * left, pose.y + s * fwd + c * left);
                    let label = spec
                        .cell_of(x, y)
                        .and_then(|(gx, gy)| spec.cell_object(gx, gy))
                        .map_or("hazard".to_string(), |o| o.label.clone());
                    match classes.iter().position(|k| *k == label) {
                        Some(i) => i as u16,
                        None => {
                            classes.push(label);
                            (classes.len() - 1) as u16
                        }
                    }
                } else if (id as usize) < 7 {
                    id as u16
                } else {
                    0
                };
                labels.push(class);
            }
        }
        Some(OverheadFrame {
            stamp: self.world.time(),
            width: w,
            height: h,
            labels,
            classes,
            intrinsics: [f, f, cx, cy],
            position: [pose.x, pose.y, alt],
            yaw: pose.yaw,
        })
    }
}

fn pose2(p: sim::Pose) -> Pose2 {
    Pose2 {
        x: p.x,
        y: p.y,
        yaw: p.yaw,
    }
}

impl RobotInterface for SimRobot {
    fn time(&self) -> f64 {
        self.world.time()
    }

    fn advance(&mut self, dt: f64) {
        let message = |topic: &str, stamp_ns: u64, msg: SensorMessage| Sensed::Message {
            topic: topic.to_string(),
            log_time_ns: stamp_ns,
            msg: Box::new(msg),
        };
        if !self.mounts_sent {
            self.mounts_sent = true;
            let t0 = (self.world.time() * 1e9).round() as u64;
            self.sensed.push(message("tf_static", t0, self.mounts()));
            self.sensed.push(message("odom", t0, self.odometry(t0)));
        }
        let outputs = self.world.step(dt);
        let now_ns = (self.world.time() * 1e9).round() as u64;
        // The pose first, so every scan of this step lies within the odometry.
        self.sensed
            .push(message("odom", now_ns, self.odometry(now_ns)));
        let mut overhead = None;
        for o in outputs {
            match o.msg {
                sim::Msg::Image(img) if o.topic == "overhead/labels" => overhead = Some(img),
                sim::Msg::Scan(mut s) => {
                    let stamp = o.stamp_ns.saturating_sub(sim::sim::EPOCH_NS);
                    s.header.stamp = bags::Time::from_nanos(stamp);
                    self.sensed
                        .push(message("scan", stamp, SensorMessage::LaserScan(s)));
                }
                _ => {}
            }
        }
        if let Some(img) = overhead
            && let Some(frame) = self.overhead_frame(&img)
        {
            self.overhead = Some(frame);
        }
        if self.looking
            && self.world.time() >= self.next_detection
            && let Some(frame) = self.detection_frame(now_ns)
        {
            self.next_detection = self.world.time() + SIM_DETECTION_PERIOD_S;
            self.sensed.push(Sensed::Located {
                topic: "camera/detections".into(),
                log_time_ns: now_ns,
                frame: Box::new(frame),
            });
        }
    }

    fn take_sensed(&mut self) -> Vec<Sensed> {
        std::mem::take(&mut self.sensed)
    }

    fn set_labels(&mut self, labels: &[String]) {
        self.vocabulary = Some(labels.to_vec());
    }

    fn set_looking(&mut self, on: bool) {
        self.looking = on;
    }

    fn backend_labels(&self) -> Option<Vec<String>> {
        self.camera.as_ref().map(|_| self.world.spec().labels())
    }

    fn take_overhead(&mut self) -> Option<OverheadFrame> {
        self.overhead.take()
    }

    fn pose(&self) -> Option<Pose2> {
        Some(self.odometry_pose())
    }

    fn motion(&self) -> Motion {
        match self.robot().status() {
            sim::MotionStatus::Idle => Motion::Idle,
            sim::MotionStatus::Moving => Motion::Moving,
            sim::MotionStatus::Arrived => Motion::Arrived,
            sim::MotionStatus::Blocked { by } => Motion::Blocked { by: by.clone() },
            sim::MotionStatus::NoPath { .. } => Motion::NoPath,
        }
    }

    fn go_to(&mut self, x: f64, y: f64) -> Result<(), RobotError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(RobotError::Refused {
                robot: self.name.clone(),
                problem: format!("goal ({x}, {y}) is not finite"),
            });
        }
        let (x, y) = self.world_goal(x, y);
        self.world.robot_mut(self.id).set_goal(x, y);
        Ok(())
    }

    fn set_velocity(&mut self, v: f64, w: f64) -> Result<(), RobotError> {
        self.world.robot_mut(self.id).set_velocity(v, w);
        Ok(())
    }

    fn stop(&mut self) -> Result<(), RobotError> {
        self.world.robot_mut(self.id).stop();
        Ok(())
    }

    fn inspect(&mut self, object: &str, query: &str) -> Result<Observation, RobotError> {
        let object = self.world_object_for(object);
        let answer = self
            .world
            .vlm(self.id, &object, query)
            .map_err(|e| RobotError::Refused {
                robot: self.name.clone(),
                problem: e.to_string(),
            })?;
        Ok(Observation {
            visible: answer.visible,
            answer: answer.answer,
        })
    }
}
