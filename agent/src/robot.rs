//! The robot interface the behaviors run on, and its simulator implementation
//! ([`SimRobot`], on a `sim::World`). The ROS 2 implementation lives in [`crate::ros2`]
//! when built with the `ros2` feature.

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

/// One object detection in the map frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Class label.
    pub label: String,
    /// Confidence, 0 to 1.
    pub score: f64,
    /// Position in the map frame, metres.
    pub position: [f64; 2],
}

/// A LiDAR reading with the sensor pose in the map frame: a planar scan (`ranges`), or a 3D
/// cloud (`cloud`, sensor frame, x forward and z up) that the free-space mapper's ground
/// segmentation separates into ground and obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Robot time, seconds.
    pub stamp: f64,
    /// Sensor pose.
    pub pose: Pose2,
    /// Sensor height above the ground, metres.
    pub height: f64,
    /// Bearing of the first beam, radians.
    pub angle_min: f32,
    /// Bearing step, radians.
    pub angle_increment: f32,
    /// Shorter ranges are invalid.
    pub range_min: f32,
    /// Longer ranges are no return.
    pub range_max: f32,
    /// One range per beam (empty for a cloud).
    pub ranges: Vec<f32>,
    /// The points of a 3D cloud (empty for a planar scan).
    pub cloud: Vec<[f32; 3]>,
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
    /// waits and takes the messages that arrived) and returns the new laser scans.
    fn advance(&mut self, dt: f64) -> Vec<Scan>;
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
    /// The detections of the forward camera now (empty without a camera).
    fn detections(&mut self) -> Vec<Detection>;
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
        let Some(p) = self.pose() else {
            return object.to_string();
        };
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
/// whole 10 ms ticks. Sensors are thinned for speed (LiDAR at 2 Hz, 4 channels; the camera
/// is only read on demand).
pub struct SimRobot {
    world: sim::World,
    id: sim::RobotId,
    name: String,
    lidar_height: f64,
    overhead: Option<OverheadFrame>,
    overhead_fov_deg: f64,
}

impl SimRobot {
    /// Puts the profile's robot into `world` at `start` (`[x, y, yaw]`).
    pub fn new(
        mut world: sim::World,
        profile: &AgentProfile,
        start: [f64; 3],
    ) -> Result<SimRobot, RobotError> {
        let mut sim_profile = sim::Profile::of(profile.platform);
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
            overhead: None,
            overhead_fov_deg,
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

    fn advance(&mut self, dt: f64) -> Vec<Scan> {
        let outputs = self.world.step(dt);
        let pose = pose2(self.robot().pose());
        let t = self.world.time();
        let mut overhead = None;
        let scans = outputs
            .into_iter()
            .filter_map(|o| match o.msg {
                sim::Msg::Image(img) if o.topic == "overhead/labels" => {
                    overhead = Some(img);
                    None
                }
                sim::Msg::Scan(s) => Some(Scan {
                    stamp: t,
                    pose,
                    height: self.lidar_height,
                    angle_min: s.angle_min,
                    angle_increment: s.angle_increment,
                    range_min: s.range_min,
                    range_max: s.range_max,
                    ranges: s.ranges,
                    cloud: Vec::new(),
                }),
                _ => None,
            })
            .collect();
        if let Some(img) = overhead
            && let Some(frame) = self.overhead_frame(&img)
        {
            self.overhead = Some(frame);
        }
        scans
    }

    fn take_overhead(&mut self) -> Option<OverheadFrame> {
        self.overhead.take()
    }

    fn pose(&self) -> Option<Pose2> {
        Some(pose2(self.robot().pose()))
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

    fn detections(&mut self) -> Vec<Detection> {
        let pose = self.robot().pose();
        let frame = self.world.detections(self.id);
        frame
            .detections
            .into_iter()
            .map(|d| {
                // Optical frame: x right, y down, z forward.
                let (fwd, left) = (d.position[2], -d.position[0]);
                let (s, c) = pose.yaw.sin_cos();
                Detection {
                    label: d.label,
                    score: d.score,
                    position: [pose.x + fwd * c - left * s, pose.y + fwd * s + left * c],
                }
            })
            .collect()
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
