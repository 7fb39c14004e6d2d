//! The ROS 2 robot interface ([`Ros2Robot`]) over `ros2-client` (DDS): odometry, `/tf` and
//! `/tf_static`, laser scans, point clouds, the colour camera (raw or compressed) with its
//! CameraInfo and the registered depth image with its CameraInfo in, each handed on to the
//! agent's onboard pipeline as it came ([`RobotInterface::take_sensed`]); navigation goals
//! out as a Nav2 `NavigateToPose`
//! action, a `geometry_msgs/PoseStamped` goal topic, or velocity commands on `cmd_vel`
//! (the fallback when no Nav2 action server answers). Topic names come from the robot
//! profile (`topics`, relative to `namespace`); the DDS settings from its `ros2` section.
//!
//! Robot time is wall-clock seconds since the interface was created; [`Ros2Robot::advance`]
//! waits that long while it takes the messages that arrive.

pub mod msgs;

use std::collections::BTreeSet;
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

use bags::{Pixels, TfBuffer};
use mapping::pipeline::SensorMessage;
use models::{RgbImage, Vlm};
use protocol::to_basestation::Pose2;
use ros2_client::action::ActionClientQosPolicies;
use ros2_client::action_msgs::GoalStatusEnum;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{ActionClient, Context, Node, Publisher, ServiceMapping, Subscription};
use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use ros2_client::{ActionTypeName, MessageTypeName, Name, NodeName, NodeOptions, RmwRequestId};

use crate::profile::{AgentProfile, Navigation, Ros2Settings, Topics};
use crate::robot::{Motion, Observation, RobotError, RobotInterface, Sensed};
use msgs::{
    CameraInfo, CompressedImage, Header, Image, LaserScan, NavigateToPoseFeedback,
    NavigateToPoseGoal, NavigateToPoseResult, Odometry, PointCloud2, Pose, PoseStamped, TfMessage,
    Twist, planar_twist, quaternion_from_yaw, time_from_secs, yaw_of,
};

type NavClient = ActionClient<NavigateToPoseGoal, NavigateToPoseResult, NavigateToPoseFeedback>;
type GoalId = ros2_client::action_msgs::GoalId;

/// The `cmd_vel` controller's stop check on a cloud counts points from this height above
/// the ground, metres (lower ones are the ground).
const STOP_ABOVE_GROUND_M: f64 = 0.15;
/// ... up to this height above the sensor, metres.
const STOP_ABOVE_SENSOR_M: f64 = 0.5;

/// Velocity commands are repeated at this period while one is active, seconds.
const CMD_PERIOD_S: f64 = 0.1;

/// How many messages of each kind arrived (for logs and tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Received {
    /// `nav_msgs/Odometry`.
    pub odometry: u64,
    /// `sensor_msgs/LaserScan`.
    pub scans: u64,
    /// `sensor_msgs/PointCloud2`.
    pub clouds: u64,
    /// Colour images, `sensor_msgs/Image` or `sensor_msgs/CompressedImage`.
    pub images: u64,
    /// `sensor_msgs/CameraInfo` of the colour and the depth camera.
    pub camera_info: u64,
    /// Depth images.
    pub depth: u64,
    /// `tf2_msgs/TFMessage` on the dynamic and static topics.
    pub tf: u64,
    /// Scans and clouds placed through their TF mount (not the profile's height).
    pub mounted: u64,
    /// Messages that failed to decode or convert (logged).
    pub bad: u64,
}

#[derive(Debug, Clone)]
enum NavPhase {
    /// Goal sent, waiting for the server to accept it.
    Requested { req: RmwRequestId },
    /// Accepted; result requested.
    Accepted { result_req: RmwRequestId },
}

#[derive(Debug, Clone)]
enum Drive {
    Idle,
    /// A Nav2 goal.
    Nav2 {
        goal: [f64; 2],
        goal_id: GoalId,
        sent: f64,
        phase: NavPhase,
    },
    /// A goal published on the `PoseStamped` topic: arrival judged from odometry.
    GoalTopic {
        goal: [f64; 2],
    },
    /// The agent's own controller on `cmd_vel`; `blocked` names what is in the way.
    Controller {
        goal: [f64; 2],
        blocked: Option<String>,
    },
    /// A velocity the behavior asked for.
    Velocity {
        v: f64,
        w: f64,
    },
    /// The last goal ended so.
    Ended(Motion),
}

/// The latest scan or cloud with its sensor pose, for the `cmd_vel` controller's stop check.
#[derive(Debug, Clone)]
struct StopScan {
    stamp: f64,
    height: f64,
    angle_min: f32,
    angle_increment: f32,
    range_min: f32,
    ranges: Vec<f32>,
    /// Cloud points in the sensor frame (empty for a planar scan).
    cloud: Vec<[f32; 3]>,
}

/// The latest colour image, as it came.
#[derive(Debug, Clone)]
enum ColorFrame {
    Raw(Image),
    Compressed(CompressedImage),
}

impl ColorFrame {
    fn to_rgb(&self) -> Result<RgbImage, String> {
        match self {
            ColorFrame::Raw(i) => image_to_rgb(i),
            ColorFrame::Compressed(c) => {
                models::imaging::decode_image(&c.data, std::path::Path::new("CompressedImage"))
                    .map_err(|e| format!("{} image of {} bytes: {e}", c.format, c.data.len()))
            }
        }
    }
}

/// A robot reached over ROS 2.
pub struct Ros2Robot {
    name: String,
    settings: Ros2Settings,
    names: Topics,
    max_speed: f64,
    topics: Vec<(String, String)>,
    // Entities before the node and context they belong to (drop order).
    odom: Subscription<Odometry>,
    scan: Option<Subscription<LaserScan>>,
    points: Option<Subscription<PointCloud2>>,
    image_sub: Option<Subscription<Image>>,
    compressed_sub: Option<Subscription<CompressedImage>>,
    color_info_sub: Option<Subscription<CameraInfo>>,
    depth_sub: Option<Subscription<Image>>,
    depth_info_sub: Option<Subscription<CameraInfo>>,
    tf_sub: Option<Subscription<TfMessage>>,
    tf_static_sub: Option<Subscription<TfMessage>>,
    cmd_vel: Publisher<Twist>,
    goal_pub: Option<Publisher<PoseStamped>>,
    nav: Option<NavClient>,
    _node: Node,
    _context: Context,
    start: Instant,
    next_advance: f64,
    pose: Option<Pose2>,
    latest_scan: Option<StopScan>,
    sensed: Vec<Sensed>,
    image: Option<(f64, ColorFrame)>,
    drive: Drive,
    nav2_missing: bool,
    last_cmd: f64,
    vlm: Box<dyn Vlm + Send>,
    tf: TfBuffer,
    /// The body frame (odometry's `child_frame_id`).
    base_frame: Option<String>,
    /// Sensor frames already reported without a transform.
    untransformed: BTreeSet<String>,
    received: Received,
    log: Vec<String>,
}

fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Reliable, volatile, keep the last 10: commands, goals and action services.
fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(20)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Reliable, transient local, keep the last 100: `/tf_static` as `tf2_ros` publishes it, so
/// the mounts published before the agent started still arrive.
fn latched() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(20)),
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 100 })
}

/// Best effort, keep the last 10: matches both reliable and best-effort sensor writers.
fn sensor() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .history(History::KeepLast { depth: 10 })
}

/// [`sensor`] keeping the last `depth` samples.
fn keep_last(depth: usize) -> QosProfile {
    sensor().history(History::KeepLast { depth })
}

fn transport_error(robot: &str, problem: String) -> RobotError {
    RobotError::Transport {
        robot: robot.to_string(),
        problem,
    }
}

/// Creates the agent node's topics, subscriptions and publishers as the profile names them,
/// and records each one in use as (profile field, `package/Type`).
struct Wiring<'a> {
    node: &'a mut Node,
    robot: &'a str,
    topics: Vec<(String, String)>,
}

impl Wiring<'_> {
    fn fail(&self, problem: String) -> RobotError {
        transport_error(self.robot, problem)
    }

    /// Topic `name` of type `(package, Type)`, read from the profile field `field`.
    fn topic(
        &mut self,
        field: &str,
        name: &str,
        (package, ty): (&str, &str),
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, RobotError> {
        let full =
            Name::parse(name).map_err(|e| self.fail(format!("topics.{field} {name:?}: {e:?}")))?;
        let topic = self
            .node
            .create_topic(&full, MessageTypeName::new(package, ty), qos)
            .map_err(|e| self.fail(format!("topic {name}: {e:?}")))?;
        self.topics
            .push((field.to_string(), format!("{package}/{ty}")));
        Ok(topic)
    }

    fn subscribe<M: 'static>(
        &mut self,
        field: &str,
        name: &str,
        ty: (&str, &str),
        qos: QosProfile,
    ) -> Result<Subscription<M>, RobotError> {
        let topic = self.topic(field, name, ty, &qos)?;
        self.node
            .create_subscription(&topic, Some(qos))
            .map_err(|e| self.fail(format!("subscribe {name}: {e:?}")))
    }

    /// [`Wiring::subscribe`], or `None` when the profile leaves the topic empty.
    fn subscribe_if<M: 'static>(
        &mut self,
        field: &str,
        name: &str,
        ty: (&str, &str),
        qos: QosProfile,
    ) -> Result<Option<Subscription<M>>, RobotError> {
        if name.is_empty() {
            return Ok(None);
        }
        self.subscribe(field, name, ty, qos).map(Some)
    }

    /// A reliable publisher on `name`.
    fn publish<M: serde::Serialize>(
        &mut self,
        field: &str,
        name: &str,
        ty: (&str, &str),
    ) -> Result<Publisher<M>, RobotError> {
        let topic = self.topic(field, name, ty, &reliable())?;
        self.node
            .create_publisher(&topic, Some(reliable()))
            .map_err(|e| self.fail(format!("publish {name}: {e:?}")))
    }

    /// The colour camera: compressed when the profile names that topic, else raw, else none.
    #[allow(clippy::type_complexity)]
    fn colour_camera(
        &mut self,
        t: &Topics,
    ) -> Result<
        (
            Option<Subscription<Image>>,
            Option<Subscription<CompressedImage>>,
        ),
        RobotError,
    > {
        if !t.image_compressed.is_empty() {
            let ty = ("sensor_msgs", "CompressedImage");
            let sub = self.subscribe("image_compressed", &t.image_compressed, ty, keep_last(2))?;
            Ok((None, Some(sub)))
        } else {
            let ty = ("sensor_msgs", "Image");
            Ok((
                self.subscribe_if("image", &t.image, ty, keep_last(2))?,
                None,
            ))
        }
    }

    /// The Nav2 `NavigateToPose` action client, its services mapped as `service_mapping`
    /// says (`basic`, `cyclone`, else enhanced).
    fn nav2_client(
        &mut self,
        action: &str,
        service_mapping: &str,
    ) -> Result<NavClient, RobotError> {
        let name = Name::parse(action)
            .map_err(|e| self.fail(format!("topics.navigate_to_pose {action:?}: {e:?}")))?;
        let qos = ActionClientQosPolicies {
            goal_service: reliable(),
            result_service: reliable(),
            cancel_service: reliable(),
            feedback_subscription: reliable(),
            status_subscription: reliable(),
        };
        let mapping = match service_mapping {
            "basic" => ServiceMapping::Basic,
            "cyclone" => ServiceMapping::Cyclone,
            _ => ServiceMapping::Enhanced,
        };
        let client = self
            .node
            .create_action_client(
                mapping,
                &name,
                &ActionTypeName::new("nav2_msgs", "NavigateToPose"),
                qos,
            )
            .map_err(|e| self.fail(format!("action client {action}: {e:?}")))?;
        self.topics.push((
            "navigate_to_pose".into(),
            "nav2_msgs/action/NavigateToPose".into(),
        ));
        Ok(client)
    }
}

impl Ros2Robot {
    /// Joins DDS domain `profile.ros2.domain_id` on the profile's networks (loopback by
    /// default), creates node `spine_agent` in the profile's namespace and its topics; the
    /// VLM comes from the profile's `ros2.vlm_*` settings or the environment
    /// (`models::vlm::vlm_from_settings`), a `NoVlm` naming what is missing otherwise.
    pub fn connect(profile: &AgentProfile) -> Result<Ros2Robot, RobotError> {
        let settings = profile.ros2.clone();
        let vlm = models::vlm::vlm_from_settings(&models::VlmSettings {
            base_url: settings.vlm_base_url.clone(),
            model: settings.vlm_model.clone(),
            api_key: None,
        });
        let networks: Vec<IpAddr> = if settings.networks.is_empty() {
            vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]
        } else {
            settings
                .networks
                .iter()
                .map(|n| {
                    n.parse().map_err(|e| RobotError::Refused {
                        robot: profile.name.clone(),
                        problem: format!("ros2.networks entry {n:?}: {e}"),
                    })
                })
                .collect::<Result<_, _>>()?
        };
        let transport = |what: String| RobotError::Transport {
            robot: profile.name.clone(),
            problem: what,
        };
        let participant = DomainParticipantBuilder::new(settings.domain_id)
            .with_only_networks(networks)
            .build()
            .map_err(|e| transport(format!("DDS domain {}: {e:?}", settings.domain_id)))?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| transport(format!("ROS 2 context: {e:?}")))?;
        Ros2Robot::with_context(context, profile, vlm)
    }

    /// Like [`Ros2Robot::connect`] on an existing context and with a given VLM.
    pub fn with_context(
        context: Context,
        profile: &AgentProfile,
        vlm: Box<dyn Vlm + Send>,
    ) -> Result<Ros2Robot, RobotError> {
        let name = profile.name.clone();
        let settings = profile.ros2.clone();
        let namespace = profile.namespace.clone().unwrap_or_else(|| "/".to_string());
        let node_name = NodeName::new(&namespace, "spine_agent").map_err(|e| {
            transport_error(
                &name,
                format!("node name in namespace {namespace:?}: {e:?}"),
            )
        })?;
        let mut node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| transport_error(&name, format!("node: {e:?}")))?;
        let t = &profile.topics;
        let mut w = Wiring {
            node: &mut node,
            robot: &name,
            topics: Vec::new(),
        };
        let odom = w.subscribe("odom", &t.odom, ("nav_msgs", "Odometry"), sensor())?;
        let scan = w.subscribe_if("scan", &t.scan, ("sensor_msgs", "LaserScan"), sensor())?;
        let points = w.subscribe_if(
            "points",
            &t.points,
            ("sensor_msgs", "PointCloud2"),
            sensor(),
        )?;
        let (image_sub, compressed_sub) = w.colour_camera(t)?;
        let camera = image_sub.is_some() || compressed_sub.is_some();
        // Calibration and depth only mean something beside a colour camera.
        let with_camera = |name: &str| {
            if camera {
                name.to_string()
            } else {
                String::new()
            }
        };
        let info = ("sensor_msgs", "CameraInfo");
        let color_info_sub = w.subscribe_if(
            "camera_info",
            &with_camera(&t.camera_info),
            info,
            keep_last(2),
        )?;
        let depth_sub = w.subscribe_if(
            "depth",
            &with_camera(&t.depth),
            ("sensor_msgs", "Image"),
            keep_last(4),
        )?;
        let depth_info_sub = w.subscribe_if(
            "depth_info",
            &with_camera(&t.depth_info),
            info,
            keep_last(2),
        )?;
        let tf_msg = ("tf2_msgs", "TFMessage");
        let tf_sub = w.subscribe_if("tf", &t.tf, tf_msg, keep_last(100))?;
        let tf_static_sub = w.subscribe_if("tf_static", &t.tf_static, tf_msg, latched())?;
        let mut log = Vec::new();
        if !camera {
            log.push(
                "no camera topic (topics.image and topics.image_compressed are empty): free space is mapped, no objects"
                    .to_string(),
            );
        }
        let cmd_vel = w.publish("cmd_vel", &t.cmd_vel, ("geometry_msgs", "Twist"))?;
        let goal_pub = if settings.navigation == Navigation::GoalPose {
            let pose = ("geometry_msgs", "PoseStamped");
            Some(w.publish("goal_pose", &t.goal_pose, pose)?)
        } else {
            None
        };
        let nav = if settings.navigation == Navigation::Nav2 {
            Some(w.nav2_client(&t.navigate_to_pose, &settings.service_mapping)?)
        } else {
            None
        };
        let topics = w.topics;
        Ok(Ros2Robot {
            name,
            max_speed: profile.speeds.max,
            settings,
            names: profile.topics.clone(),
            topics,
            odom,
            scan,
            points,
            image_sub,
            compressed_sub,
            color_info_sub,
            depth_sub,
            depth_info_sub,
            tf_sub,
            tf_static_sub,
            cmd_vel,
            goal_pub,
            nav,
            _node: node,
            _context: context,
            start: Instant::now(),
            next_advance: 0.0,
            pose: None,
            latest_scan: None,
            sensed: Vec::new(),
            image: None,
            drive: Drive::Idle,
            nav2_missing: false,
            last_cmd: f64::NEG_INFINITY,
            vlm,
            tf: TfBuffer::new(1_000_000_000),
            base_frame: None,
            untransformed: BTreeSet::new(),
            received: Received::default(),
            log,
        })
    }

    /// Profile field and message type of each topic in use.
    pub fn topics(&self) -> &[(String, String)] {
        &self.topics
    }

    /// Message counts so far.
    pub fn received(&self) -> Received {
        self.received
    }

    /// `true` once a Nav2 goal went unanswered and goals go to the `cmd_vel` controller.
    pub fn using_fallback(&self) -> bool {
        self.nav2_missing
    }

    /// Replaces the VLM (tests, or a model chosen at run time).
    pub fn set_vlm(&mut self, vlm: Box<dyn Vlm + Send>) {
        self.vlm = vlm;
    }

    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn refused(&self, problem: String) -> RobotError {
        RobotError::Refused {
            robot: self.name.clone(),
            problem,
        }
    }

    fn publish_twist(&mut self, v: f64, w: f64) -> Result<(), RobotError> {
        self.last_cmd = self.now();
        self.cmd_vel
            .publish(planar_twist(v, w))
            .map_err(|e| RobotError::Transport {
                robot: self.name.clone(),
                problem: format!("publish on {}: {e:?}", self.names.cmd_vel),
            })
    }

    fn cancel_nav2(&mut self) {
        if let (Drive::Nav2 { goal_id, .. }, Some(nav)) = (&self.drive, &self.nav)
            && let Err(e) = nav.cancel_goal(*goal_id)
        {
            self.log.push(format!("Nav2 cancel failed: {e:?}"));
        }
    }

    fn pose_stamped(&self, x: f64, y: f64) -> PoseStamped {
        let yaw = self.pose.map_or(0.0, |p| (y - p.y).atan2(x - p.x));
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        PoseStamped {
            header: Header {
                stamp: time_from_secs(now),
                frame_id: self.settings.frame_id.clone(),
            },
            pose: Pose {
                position: msgs::Point { x, y, z: 0.0 },
                orientation: quaternion_from_yaw(yaw),
            },
        }
    }

    /// Takes every message that arrived: each is handed on to the agent's pipeline as it
    /// came; the pose, the latest scan (for the stop check) and the latest colour image (for
    /// the VLM) are kept here.
    fn drain(&mut self) {
        let now = self.now();
        let log_time_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let mut got: Vec<(String, SensorMessage)> = Vec::new();
        let mut errors: Vec<String> = Vec::new();
        macro_rules! take_all {
            ($sub:expr, $name:expr, |$m:ident| $body:expr) => {
                if let Some(sub) = $sub {
                    loop {
                        match sub.take() {
                            Ok(Some(($m, _))) => $body,
                            Ok(None) => break,
                            Err(e) => {
                                errors.push(format!("{}: {e:?}", $name));
                                break;
                            }
                        }
                    }
                }
            };
        }
        take_all!(Some(&self.odom), self.names.odom, |o| {
            let p = &o.pose;
            let pose = Pose2 {
                x: p.position.x,
                y: p.position.y,
                yaw: yaw_of(&p.orientation),
            };
            if pose.x.is_finite() && pose.y.is_finite() && pose.yaw.is_finite() {
                if !o.child_frame_id.is_empty() {
                    self.base_frame = Some(o.child_frame_id.clone());
                }
                self.pose = Some(pose);
                self.received.odometry += 1;
                got.push((self.names.odom.clone(), SensorMessage::Odometry(o)));
            } else {
                self.received.bad += 1;
                errors.push(format!("{}: pose {pose:?} is not finite", self.names.odom));
            }
        });
        take_all!(&self.tf_static_sub, self.names.tf_static, |m| {
            self.received.tf += 1;
            m.transforms.iter().for_each(|t| self.tf.add(t, true));
            got.push((self.names.tf_static.clone(), SensorMessage::TfStatic(m)));
        });
        take_all!(&self.tf_sub, self.names.tf, |m| {
            self.received.tf += 1;
            m.transforms.iter().for_each(|t| self.tf.add(t, false));
            got.push((self.names.tf.clone(), SensorMessage::Tf(m)));
        });
        let mut scans = Vec::new();
        take_all!(&self.scan, self.names.scan, |m| scans.push(m));
        let mut clouds = Vec::new();
        take_all!(&self.points, self.names.points, |m| clouds.push(m));
        take_all!(&self.color_info_sub, self.names.camera_info, |m| {
            self.received.camera_info += 1;
            got.push((self.names.camera_info.clone(), SensorMessage::ColorInfo(m)));
        });
        take_all!(&self.depth_info_sub, self.names.depth_info, |m| {
            self.received.camera_info += 1;
            got.push((self.names.depth_info.clone(), SensorMessage::DepthInfo(m)));
        });
        take_all!(&self.image_sub, self.names.image, |m| {
            self.received.images += 1;
            self.image = Some((now, ColorFrame::Raw(m.clone())));
            got.push((self.names.image.clone(), SensorMessage::ColorImage(m)));
        });
        take_all!(&self.compressed_sub, self.names.image_compressed, |m| {
            self.received.images += 1;
            self.image = Some((now, ColorFrame::Compressed(m.clone())));
            got.push((
                self.names.image_compressed.clone(),
                SensorMessage::ColorCompressed(m),
            ));
        });
        take_all!(&self.depth_sub, self.names.depth, |m| {
            self.received.depth += 1;
            got.push((self.names.depth.clone(), SensorMessage::DepthImage(m)));
        });
        for s in scans {
            self.received.scans += 1;
            let height = self.sensor_height(&s.header.frame_id);
            self.latest_scan = Some(StopScan {
                stamp: now,
                height,
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                range_min: s.range_min,
                ranges: s.ranges.clone(),
                cloud: Vec::new(),
            });
            got.push((self.names.scan.clone(), SensorMessage::LaserScan(s)));
        }
        for c in clouds {
            match cloud_points(&c) {
                Ok(cloud) => {
                    self.received.clouds += 1;
                    let height = self.sensor_height(&c.header.frame_id);
                    self.latest_scan = Some(StopScan {
                        stamp: now,
                        height,
                        angle_min: 0.0,
                        angle_increment: 0.0,
                        range_min: 0.0,
                        ranges: Vec::new(),
                        cloud,
                    });
                    got.push((self.names.points.clone(), SensorMessage::PointCloud(c)));
                }
                Err(e) => {
                    self.received.bad += 1;
                    errors.push(format!("points {}: {e}", self.names.points));
                }
            }
        }
        for e in errors {
            self.received.bad += 1;
            self.log.push(e);
        }
        // In stamp order (transforms first), so a colour frame meets the depth image of its
        // stamp even when several of each came at once.
        got.sort_by_key(|(_, m)| m.stamp_ns(log_time_ns).unwrap_or(0));
        self.sensed
            .extend(got.into_iter().map(|(topic, msg)| Sensed::Message {
                topic,
                log_time_ns,
                msg: Box::new(msg),
            }));
    }
}

impl Ros2Robot {
    /// The height above the ground of sensor `frame`, from the TF mount `base ← frame`;
    /// without one (no TF, or the frame is the body itself), the profile's
    /// `ros2.lidar_height`, said once per frame.
    fn sensor_height(&mut self, frame: &str) -> f64 {
        let fallback = self.settings.lidar_height;
        let Some(base) = self.base_frame.clone() else {
            return fallback;
        };
        let frame = frame.trim_start_matches('/');
        if frame.is_empty() || frame == base.trim_start_matches('/') {
            return fallback;
        }
        match self.tf.lookup(&base, frame, 0) {
            Ok(mount) => {
                self.received.mounted += 1;
                mount.translation.vector.z
            }
            Err(e) => {
                if self.untransformed.insert(frame.to_string()) {
                    self.log.push(format!(
                        "no TF mount {base} ← {frame} ({e}): the stop check takes its scans {fallback:.2} m up (ros2.lidar_height)"
                    ));
                }
                fallback
            }
        }
    }
}

/// The finite x/y/z points of a cloud (sensor frame); a cloud without them is an error.
pub fn cloud_points(cloud: &PointCloud2) -> Result<Vec<[f32; 3]>, String> {
    let table = cloud.points().map_err(|e| e.to_string())?;
    for f in ["x", "y", "z"] {
        if table.index(f).is_none() {
            return Err(format!("no field {f:?} in the point cloud"));
        }
    }
    Ok(table.xyz_finite())
}

/// An RGB image from a `sensor_msgs/Image` (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`).
pub fn image_to_rgb(image: &Image) -> Result<RgbImage, String> {
    let decoded = image.decode().map_err(|e| e.to_string())?;
    let (w, h) = (decoded.width, decoded.height);
    let rgb = match decoded.pixels {
        Pixels::Rgb8(p) => p,
        Pixels::Mono8(p) => p.iter().flat_map(|v| [*v, *v, *v]).collect(),
        _ => {
            return Err(format!(
                "encoding {:?} is not a colour image (rgb8, bgr8, rgba8, bgra8, mono8 are)",
                image.encoding
            ));
        }
    };
    RgbImage::from_raw(w, h, rgb).ok_or_else(|| format!("{w}×{h} image buffer size"))
}

impl Ros2Robot {
    /// The nearest return ahead (±20°) closer than the stop distance, in the latest scan
    /// of the last second.
    fn obstacle_ahead(&self, now: f64) -> Option<String> {
        let s = self.latest_scan.as_ref().filter(|s| now - s.stamp <= 1.0)?;
        let stop = self.settings.stop_distance;
        let ahead = |bearing: f64, r: f64| bearing.abs() <= 0.35 && r.is_finite() && r < stop;
        let mut nearest: Option<f64> = None;
        let mut keep = |r: f64| nearest = Some(nearest.map_or(r, |n: f64| n.min(r)));
        for (i, r) in s.ranges.iter().enumerate() {
            let bearing = wrap((s.angle_min + i as f32 * s.angle_increment) as f64);
            if *r >= s.range_min && ahead(bearing, *r as f64) {
                keep(*r as f64);
            }
        }
        // A cloud: the points from a body's height above the ground (under the sensor) to
        // just above the sensor, the only ones the robot could run into.
        for p in &s.cloud {
            let z = p[2] as f64;
            if z > STOP_ABOVE_GROUND_M - s.height && z < STOP_ABOVE_SENSOR_M {
                let (x, y) = (p[0] as f64, p[1] as f64);
                if ahead(y.atan2(x), x.hypot(y)) {
                    keep(x.hypot(y));
                }
            }
        }
        nearest.map(|d| format!("a scan return {d:.2} m ahead"))
    }

    /// Moves the goal state machine on: Nav2 responses and results, arrival on the goal
    /// topic, the cmd_vel controller, repeated velocity commands.
    fn update_drive(&mut self) {
        let now = self.now();
        let pos = self.pose.map(|p| [p.x, p.y]);
        let tolerance = self.settings.arrive_tolerance;
        match self.drive.clone() {
            Drive::Nav2 {
                goal,
                goal_id,
                sent,
                phase,
            } => {
                let Some(nav) = &self.nav else {
                    self.drive = Drive::Controller {
                        goal,
                        blocked: None,
                    };
                    return;
                };
                let mut next = None;
                match phase {
                    NavPhase::Requested { req } => match nav.receive_goal_response(req) {
                        Ok(Some(resp)) if resp.accepted => match nav.request_result(goal_id) {
                            Ok(result_req) => {
                                next = Some(Drive::Nav2 {
                                    goal,
                                    goal_id,
                                    sent,
                                    phase: NavPhase::Accepted { result_req },
                                })
                            }
                            Err(e) => {
                                self.log.push(format!(
                                    "Nav2 {}: result request failed: {e:?}",
                                    self.names.navigate_to_pose
                                ));
                                next = Some(Drive::Ended(Motion::NoPath));
                            }
                        },
                        Ok(Some(_)) => {
                            self.log.push(format!(
                                "Nav2 {} rejected the goal ({:.1}, {:.1})",
                                self.names.navigate_to_pose, goal[0], goal[1]
                            ));
                            next = Some(Drive::Ended(Motion::NoPath));
                        }
                        Ok(None) if now - sent > self.settings.action_wait_s => {
                            self.log.push(format!(
                                "no Nav2 action server answered on {} within {:.1} s: driving with {} instead",
                                self.names.navigate_to_pose, self.settings.action_wait_s, self.names.cmd_vel
                            ));
                            self.nav2_missing = true;
                            next = Some(Drive::Controller {
                                goal,
                                blocked: None,
                            });
                        }
                        Ok(None) => {}
                        Err(e) => {
                            self.log.push(format!(
                                "Nav2 {}: {e:?}; driving with {} instead",
                                self.names.navigate_to_pose, self.names.cmd_vel
                            ));
                            self.nav2_missing = true;
                            next = Some(Drive::Controller {
                                goal,
                                blocked: None,
                            });
                        }
                    },
                    NavPhase::Accepted { result_req } => match nav.receive_result(result_req) {
                        Ok(Some((GoalStatusEnum::Succeeded, _))) => {
                            next = Some(Drive::Ended(Motion::Arrived))
                        }
                        Ok(Some((GoalStatusEnum::Canceled, _))) => {
                            next = Some(Drive::Ended(Motion::Idle))
                        }
                        Ok(Some((status, result))) => {
                            self.log.push(format!(
                                "Nav2 ended the goal ({:.1}, {:.1}) as {status:?}: error {} {}",
                                goal[0], goal[1], result.error_code, result.error_msg
                            ));
                            next = Some(Drive::Ended(Motion::NoPath));
                        }
                        Ok(None) => {}
                        Err(e) => self.log.push(format!(
                            "Nav2 {}: result: {e:?}",
                            self.names.navigate_to_pose
                        )),
                    },
                }
                // Feedback and status are not needed (odometry gives the pose): drop them.
                while let Ok(Some(_)) = nav.receive_feedback(goal_id) {}
                while let Ok(Some(_)) = nav.receive_status() {}
                if let Some(n) = next {
                    self.drive = n;
                }
            }
            Drive::GoalTopic { goal } => {
                if pos.is_some_and(|p| dist(p, goal) <= tolerance) {
                    self.drive = Drive::Ended(Motion::Arrived);
                }
            }
            Drive::Controller { goal, .. } => {
                let Some(p) = self.pose else {
                    return;
                };
                if now - self.last_cmd < CMD_PERIOD_S {
                    return;
                }
                let d = dist([p.x, p.y], goal);
                if d <= tolerance {
                    let _ = self.publish_twist(0.0, 0.0);
                    self.drive = Drive::Ended(Motion::Arrived);
                    return;
                }
                let err = wrap((goal[1] - p.y).atan2(goal[0] - p.x) - p.yaw);
                let turn = self.settings.max_turn_rate;
                let w = (1.5 * err).clamp(-turn, turn);
                let mut v = if err.abs() > 0.6 {
                    0.0
                } else {
                    (self.max_speed * err.cos() * (d / 1.5).min(1.0)).max(0.1)
                };
                let blocked = if v > 0.0 {
                    self.obstacle_ahead(now)
                } else {
                    None
                };
                if blocked.is_some() {
                    v = 0.0;
                }
                if let Err(e) = self.publish_twist(v, if blocked.is_some() { 0.0 } else { w }) {
                    self.log.push(e.to_string());
                }
                self.drive = Drive::Controller { goal, blocked };
            }
            Drive::Velocity { v, w } => {
                if now - self.last_cmd >= CMD_PERIOD_S
                    && let Err(e) = self.publish_twist(v, w)
                {
                    self.log.push(e.to_string());
                }
            }
            Drive::Idle | Drive::Ended(_) => {}
        }
    }
}

impl RobotInterface for Ros2Robot {
    fn time(&self) -> f64 {
        self.now()
    }

    fn advance(&mut self, dt: f64) {
        let dt = if dt.is_finite() {
            dt.clamp(0.0, 10.0)
        } else {
            0.0
        };
        let now = self.now();
        // A steady cadence; after falling far behind, start again from now.
        let mut target = self.next_advance + dt;
        if target < now - dt {
            target = now;
        }
        self.next_advance = target;
        loop {
            self.drain();
            self.update_drive();
            let left = target - self.now();
            if left <= 0.0 {
                break;
            }
            std::thread::sleep(Duration::from_secs_f64(left.min(0.002)));
        }
    }

    fn take_sensed(&mut self) -> Vec<Sensed> {
        std::mem::take(&mut self.sensed)
    }

    fn pose(&self) -> Option<Pose2> {
        self.pose
    }

    fn motion(&self) -> Motion {
        match &self.drive {
            Drive::Idle => Motion::Idle,
            Drive::Nav2 { .. } | Drive::GoalTopic { .. } | Drive::Velocity { .. } => Motion::Moving,
            Drive::Controller { blocked, .. } => match blocked {
                Some(by) => Motion::Blocked { by: by.clone() },
                None => Motion::Moving,
            },
            Drive::Ended(m) => m.clone(),
        }
    }

    fn go_to(&mut self, x: f64, y: f64) -> Result<(), RobotError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(self.refused(format!("goal ({x}, {y}) is not finite")));
        }
        let goal = [x, y];
        // A new Nav2 goal pre-empts the active one on the server; other modes cancel here.
        let renav = matches!(self.drive, Drive::Nav2 { .. })
            && self.settings.navigation == Navigation::Nav2
            && !self.nav2_missing;
        if !renav {
            self.cancel_nav2();
        }
        self.drive = match (&self.settings.navigation, &self.nav, &self.goal_pub) {
            (Navigation::Nav2, Some(nav), _) if !self.nav2_missing => {
                let g = NavigateToPoseGoal {
                    pose: self.pose_stamped(x, y),
                    behavior_tree: String::new(),
                };
                match nav.send_goal(g) {
                    Ok((req, goal_id)) => Drive::Nav2 {
                        goal,
                        goal_id,
                        sent: self.now(),
                        phase: NavPhase::Requested { req },
                    },
                    Err(e) => {
                        self.log.push(format!(
                            "Nav2 {}: goal not sent ({e:?}); driving with {} instead",
                            self.names.navigate_to_pose, self.names.cmd_vel
                        ));
                        self.nav2_missing = true;
                        Drive::Controller {
                            goal,
                            blocked: None,
                        }
                    }
                }
            }
            (Navigation::GoalPose, _, Some(publisher)) => {
                publisher
                    .publish(self.pose_stamped(x, y))
                    .map_err(|e| RobotError::Transport {
                        robot: self.name.clone(),
                        problem: format!("publish on {}: {e:?}", self.names.goal_pose),
                    })?;
                Drive::GoalTopic { goal }
            }
            _ => Drive::Controller {
                goal,
                blocked: None,
            },
        };
        self.last_cmd = f64::NEG_INFINITY;
        self.update_drive();
        Ok(())
    }

    fn set_velocity(&mut self, v: f64, w: f64) -> Result<(), RobotError> {
        if !(v.is_finite() && w.is_finite()) {
            return Err(self.refused(format!("velocity ({v}, {w}) is not finite")));
        }
        self.cancel_nav2();
        let v = v.clamp(-self.max_speed, self.max_speed);
        self.drive = Drive::Velocity { v, w };
        self.publish_twist(v, w)
    }

    fn stop(&mut self) -> Result<(), RobotError> {
        self.cancel_nav2();
        self.drive = Drive::Idle;
        self.publish_twist(0.0, 0.0)
    }

    fn inspect(&mut self, object: &str, query: &str) -> Result<Observation, RobotError> {
        let now = self.now();
        let max_age = self.settings.image_max_age_s;
        let topic = if self.names.image_compressed.is_empty() {
            &self.names.image
        } else {
            &self.names.image_compressed
        };
        let Some((_, image)) = self.image.as_ref().filter(|(t, _)| now - t <= max_age) else {
            return Err(self.refused(format!(
                "no camera image on {topic} in the last {max_age:.1} s"
            )));
        };
        let rgb = image
            .to_rgb()
            .map_err(|e| self.refused(format!("image on {topic}: {e}")))?;
        let question = format!("The robot is looking at {object}. {query}");
        match self.vlm.ask(&rgb, &question) {
            Ok(answer) => Ok(Observation {
                visible: true,
                answer,
            }),
            Err(models::ModelError::VlmNotConfigured { hint }) => Err(RobotError::NoVlm {
                robot: self.name.clone(),
                hint,
            }),
            Err(e) => Err(self.refused(format!("VLM: {e}"))),
        }
    }

    fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }
}
