//! The ROS 2 robot interface on loopback DDS. A second `ros2-client` node plays the robot:
//! it publishes odometry, laser scans and a camera image, runs a Nav2 `NavigateToPose`
//! action server (or takes `PoseStamped` goals), and drives on `cmd_vel`. Every test has its
//! own DDS domain; both participants use only 127.0.0.1.
#![cfg(feature = "ros2")]

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use agent::ros2::Ros2Robot;
use agent::ros2::msgs::{
    Header, Image, LaserScan, NavigateToPoseFeedback, NavigateToPoseGoal, NavigateToPoseResult,
    Odometry, Pose, PoseStamped, Time, Twist, quaternion_from_yaw,
};
use agent::{Agent, AgentProfile, Motion, RobotInterface, Sensed, Timing};
use mapping::pipeline::SensorMessage;
use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation;
use ros2_client::action::{ActionServerQosPolicies, GetResultResponse, SendGoalResponse};
use ros2_client::action_msgs::{
    CancelGoalResponse, CancelGoalResponseEnum, GoalId, GoalStatusEnum,
};
use ros2_client::builtin_interfaces;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{Context, ServiceMapping};
use ros2_client::qos::{Durability, History, QosProfile};
use ros2_client::{ActionTypeName, MessageTypeName, Name, NodeName, NodeOptions, RmwRequestId};
use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, SemanticMap};

fn context(domain: u16) -> Context {
    let dp = DomainParticipantBuilder::new(domain)
        .with_only_networks([Ipv4Addr::LOCALHOST])
        .build()
        .expect("DDS participant on loopback");
    Context::from_domain_participant(dp).expect("ROS 2 context")
}

fn profile(domain: u16, navigation: &str) -> AgentProfile {
    let json = format!(
        r#"{{"name":"jackal_9","platform":"jackal","speeds":{{"max":1.0,"nominal":0.8}},
            "namespace":"/jackal_9",
            "ros2":{{"domain_id":{domain},"navigation":"{navigation}","action_wait_s":1.5}}}}"#
    );
    AgentProfile::from_json(&json, "test").unwrap()
}

/// What the fake robot offers.
#[derive(Clone, Copy, Default)]
struct Offer {
    nav2: bool,
    goal_topic: bool,
    /// A wall across the world at this x (the robot cannot pass; scans see it).
    wall_x: Option<f64>,
}

/// What the fake robot saw and where it is.
#[derive(Debug, Default)]
struct Seen {
    pose: [f64; 3],
    cmd_vel: u64,
    nav2_goals: Vec<[f64; 2]>,
    topic_goals: Vec<[f64; 2]>,
    cancels: u64,
    results_sent: u64,
}

struct Fake {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for Fake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

fn header(frame: &str) -> Header {
    Header {
        stamp: Time::default(),
        frame_id: frame.into(),
    }
}

/// Starts the fake robot in `domain`, namespace `/jackal_9`, at the origin facing +x.
fn fake_robot(domain: u16, offer: Offer) -> Fake {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let stop = Arc::new(AtomicBool::new(false));
    let (seen2, stop2) = (seen.clone(), stop.clone());
    let thread = std::thread::spawn(move || {
        let ctx = context(domain);
        let mut node = ctx
            .new_node(
                NodeName::new("/jackal_9", "fake_base").unwrap(),
                NodeOptions::new().enable_rosout(false),
            )
            .unwrap();
        let topic = |node: &mut ros2_client::dds::Node, name: &str, pkg: &str, ty: &str| {
            node.create_topic(
                &Name::parse(name).unwrap(),
                MessageTypeName::new(pkg, ty),
                &qos(),
            )
            .unwrap()
        };
        let t = topic(&mut node, "odom", "nav_msgs", "Odometry");
        let odom = node.create_publisher::<Odometry>(&t, None).unwrap();
        let t = topic(&mut node, "scan", "sensor_msgs", "LaserScan");
        let scan = node.create_publisher::<LaserScan>(&t, None).unwrap();
        let t = topic(&mut node, "camera/color/image_raw", "sensor_msgs", "Image");
        let image = node.create_publisher::<Image>(&t, None).unwrap();
        let t = topic(&mut node, "cmd_vel", "geometry_msgs", "Twist");
        let cmd = node.create_subscription::<Twist>(&t, None).unwrap();
        let t = topic(&mut node, "goal_pose", "geometry_msgs", "PoseStamped");
        let goals = node.create_subscription::<PoseStamped>(&t, None).unwrap();
        let server = offer.nav2.then(|| {
            node.create_action_server::<NavigateToPoseGoal, NavigateToPoseResult, NavigateToPoseFeedback>(
                ServiceMapping::Enhanced,
                &Name::parse("navigate_to_pose").unwrap(),
                &ActionTypeName::new("nav2_msgs", "NavigateToPose"),
                ActionServerQosPolicies {
                    goal_service: qos(),
                    result_service: qos(),
                    cancel_service: qos(),
                    feedback_publisher: qos(),
                    status_publisher: qos(),
                },
            )
            .unwrap()
        });
        let (mut x, mut y, mut yaw) = (0.0f64, 0.0f64, 0.0f64);
        let mut goal: Option<[f64; 2]> = None;
        let mut twist = (0.0, 0.0);
        let mut nav_goal: Option<GoalId> = None;
        let mut result_req: Option<(RmwRequestId, GoalId)> = None;
        let mut tick = 0u64;
        let dt: f64 = 0.01;
        while !stop2.load(Ordering::SeqCst) {
            tick += 1;
            while let Ok(Some((t, _))) = cmd.take() {
                twist = (t.linear.x, t.angular.z);
                goal = None;
                seen2.lock().unwrap().cmd_vel += 1;
            }
            if offer.goal_topic {
                while let Ok(Some((g, _))) = goals.take() {
                    let p = [g.pose.position.x, g.pose.position.y];
                    goal = Some(p);
                    seen2.lock().unwrap().topic_goals.push(p);
                }
            }
            if let Some(s) = &server {
                // A new goal pre-empts the active one, as in Nav2.
                while let Ok(Some((req, g))) = s.receive_goal() {
                    let p = [g.goal.pose.pose.position.x, g.goal.pose.pose.position.y];
                    seen2.lock().unwrap().nav2_goals.push(p);
                    goal = Some(p);
                    twist = (0.0, 0.0);
                    nav_goal = Some(g.goal_id);
                    let _ = s.send_goal_response(
                        req,
                        SendGoalResponse {
                            accepted: true,
                            stamp: builtin_interfaces::Time::ZERO,
                        },
                    );
                }
                while let Ok(Some((req, r))) = s.receive_result_request() {
                    result_req = Some((req, r.goal_id));
                }
                // (The request's goal id is private in ros2-client: cancel the active goal.)
                while let Ok(Some((req, _))) = s.receive_cancel_request() {
                    seen2.lock().unwrap().cancels += 1;
                    let id = nav_goal.unwrap_or(GoalId::ZERO);
                    let _ = s.send_cancel_response(
                        req,
                        CancelGoalResponse {
                            return_code: CancelGoalResponseEnum::None,
                            goals_canceling: vec![],
                        },
                    );
                    if nav_goal == Some(id) {
                        goal = None;
                        nav_goal = None;
                    }
                    if let Some((req, rid)) = result_req
                        && rid == id
                    {
                        let _ = s.send_result(
                            req,
                            GetResultResponse {
                                status: GoalStatusEnum::Canceled,
                                result: NavigateToPoseResult::default(),
                            },
                        );
                        result_req = None;
                    }
                }
            }
            // Motion: straight to a goal at 1 m/s, or the commanded twist.
            let (mut nx, mut ny) = (x, y);
            if let Some(g) = goal {
                let d = (g[0] - x).hypot(g[1] - y);
                if d < 0.02 {
                    goal = None;
                    if let (Some(s), Some((req, id))) = (&server, result_req)
                        && Some(id) == nav_goal
                    {
                        let _ = s.send_result(
                            req,
                            GetResultResponse {
                                status: GoalStatusEnum::Succeeded,
                                result: NavigateToPoseResult::default(),
                            },
                        );
                        result_req = None;
                        seen2.lock().unwrap().results_sent += 1;
                    }
                } else {
                    let step = (1.0 * dt).min(d);
                    yaw = (g[1] - y).atan2(g[0] - x);
                    nx += step * yaw.cos();
                    ny += step * yaw.sin();
                }
            } else {
                yaw += twist.1 * dt;
                nx += twist.0 * dt * yaw.cos();
                ny += twist.0 * dt * yaw.sin();
            }
            if offer.wall_x.is_none_or(|w| nx < w - 0.3) {
                (x, y) = (nx, ny);
            }
            seen2.lock().unwrap().pose = [x, y, yaw];
            if tick.is_multiple_of(5) {
                let _ = odom.publish(Odometry {
                    header: header("map"),
                    child_frame_id: "base_link".into(),
                    pose: Pose {
                        position: agent::ros2::msgs::Point { x, y, z: 0.0 },
                        orientation: quaternion_from_yaw(yaw),
                    },
                    ..Default::default()
                });
            }
            if tick.is_multiple_of(20) {
                let n = 180;
                let inc = std::f32::consts::TAU / n as f32;
                let ranges = (0..n)
                    .map(|i| {
                        let b = yaw + (-std::f64::consts::PI + i as f64 * inc as f64);
                        match offer.wall_x {
                            Some(w) if b.cos() > 1e-3 => (((w - x) / b.cos()) as f32).min(25.0),
                            _ => 25.0,
                        }
                    })
                    .collect();
                let _ = scan.publish(LaserScan {
                    header: header("base_link"),
                    angle_min: -std::f32::consts::PI,
                    angle_max: std::f32::consts::PI - inc,
                    angle_increment: inc,
                    range_min: 0.1,
                    range_max: 20.0,
                    ranges,
                    ..Default::default()
                });
            }
            if tick.is_multiple_of(50) {
                let _ = image.publish(Image {
                    header: header("camera"),
                    height: 3,
                    width: 4,
                    encoding: "rgb8".into(),
                    is_bigendian: 0,
                    step: 12,
                    data: (0..36).collect::<Vec<u8>>().into(),
                });
            }
            std::thread::sleep(Duration::from_secs_f64(dt));
        }
    });
    Fake {
        seen,
        stop,
        thread: Some(thread),
    }
}

/// Advances until `done` holds or `max_s` seconds pass; prints the interface's log.
fn advance_until(
    robot: &mut Ros2Robot,
    max_s: f64,
    mut done: impl FnMut(&mut Ros2Robot) -> bool,
) -> bool {
    let end = robot.time() + max_s;
    while robot.time() < end {
        robot.advance(0.05);
        for line in robot.take_log() {
            println!("[ros2] {line}");
        }
        if done(robot) {
            return true;
        }
    }
    false
}

fn connect(domain: u16, navigation: &str) -> Ros2Robot {
    let p = profile(domain, navigation);
    let mut robot = Ros2Robot::connect(&p).unwrap();
    assert!(
        advance_until(&mut robot, 30.0, |r| r.pose().is_some()),
        "no odometry from the fake robot in domain {domain}"
    );
    robot
}

#[test]
fn nav2_goal_is_accepted_driven_reported_arrived_and_cancelled_by_stop() {
    let fake = fake_robot(
        141,
        Offer {
            nav2: true,
            ..Offer::default()
        },
    );
    let mut robot = connect(141, "nav2");
    robot.go_to(3.0, 0.5).unwrap();
    assert_eq!(robot.motion(), Motion::Moving);
    assert!(advance_until(&mut robot, 30.0, |r| r.motion() != Motion::Moving));
    assert_eq!(robot.motion(), Motion::Arrived);
    let p = robot.pose().unwrap();
    assert!((p.x - 3.0).hypot(p.y - 0.5) < 0.2, "{p:?}");
    assert!(!robot.using_fallback());
    // A second goal, stopped on the way: the action goal is cancelled.
    robot.go_to(-3.0, 0.0).unwrap();
    advance_until(&mut robot, 1.0, |_| false);
    robot.stop().unwrap();
    assert!(advance_until(&mut robot, 10.0, |_| fake
        .seen
        .lock()
        .unwrap()
        .cancels
        >= 1));
    assert_eq!(robot.motion(), Motion::Idle);
    let got = robot.received();
    let seen = fake.seen.lock().unwrap();
    println!("received {got:?}; the robot saw {seen:?}");
    assert_eq!(seen.nav2_goals.len(), 2);
    assert_eq!(seen.results_sent, 1);
    assert!(got.odometry > 10 && got.scans > 0 && got.images > 0 && got.bad == 0);
}

#[test]
fn odometry_scans_and_images_are_handed_on_as_they_came() {
    let _fake = fake_robot(
        142,
        Offer {
            wall_x: Some(5.0),
            ..Offer::default()
        },
    );
    let mut robot = connect(142, "cmd_vel");
    let mut sensed = Vec::new();
    let has = |sensed: &[Sensed], kind: fn(&SensorMessage) -> bool| {
        sensed
            .iter()
            .any(|s| matches!(s, Sensed::Message { msg, .. } if kind(msg)))
    };
    assert!(advance_until(&mut robot, 20.0, |r| {
        sensed.extend(r.take_sensed());
        has(&sensed, |m| matches!(m, SensorMessage::LaserScan(_)))
            && has(&sensed, |m| matches!(m, SensorMessage::ColorImage(_)))
    }));
    assert!(has(&sensed, |m| matches!(m, SensorMessage::Odometry(_))));
    let (topic, scan) = sensed
        .iter()
        .find_map(|s| match s {
            Sensed::Message { topic, msg, .. } => match msg.as_ref() {
                SensorMessage::LaserScan(l) => Some((topic.clone(), l.clone())),
                _ => None,
            },
            _ => None,
        })
        .unwrap();
    assert_eq!(topic, "scan");
    assert_eq!(scan.header.frame_id, "base_link");
    assert_eq!(scan.ranges.len(), 180);
    let ahead = scan.ranges[90];
    assert!((ahead - 5.0).abs() < 0.05, "range ahead {ahead}");
    // No TF: the body pose is the sensor's.
    assert!(robot.pose().unwrap().x.abs() < 1e-6);
}

#[test]
fn without_a_nav2_server_goals_fall_back_to_cmd_vel_which_stops_at_obstacles() {
    let fake = fake_robot(
        143,
        Offer {
            wall_x: Some(4.0),
            ..Offer::default()
        },
    );
    let mut robot = connect(143, "nav2");
    robot.go_to(2.0, 1.0).unwrap();
    assert!(advance_until(&mut robot, 40.0, |r| r.motion() != Motion::Moving));
    assert_eq!(robot.motion(), Motion::Arrived);
    assert!(robot.using_fallback());
    let p = robot.pose().unwrap();
    assert!((p.x - 2.0).hypot(p.y - 1.0) <= 0.6, "{p:?}");
    // Through the wall at x = 4: the controller stops in front of it and says why.
    robot.go_to(8.0, 1.0).unwrap();
    assert!(advance_until(&mut robot, 40.0, |r| matches!(
        r.motion(),
        Motion::Blocked { .. }
    )));
    let Motion::Blocked { by } = robot.motion() else {
        unreachable!()
    };
    println!("blocked by {by}");
    assert!(by.contains("scan return"), "{by}");
    let p = robot.pose().unwrap();
    assert!(p.x < 4.0, "{p:?}");
    robot.stop().unwrap();
    assert!(fake.seen.lock().unwrap().cmd_vel > 10);
}

#[test]
fn goal_topic_mode_publishes_pose_stamped_and_judges_arrival_by_odometry() {
    let fake = fake_robot(
        144,
        Offer {
            goal_topic: true,
            ..Offer::default()
        },
    );
    let mut robot = connect(144, "goal_pose");
    // The first goal may go out before discovery has matched the subscription: resend.
    let mut arrived = false;
    for _ in 0..5 {
        robot.go_to(-2.0, 2.0).unwrap();
        if advance_until(&mut robot, 8.0, |r| r.motion() == Motion::Arrived) {
            arrived = true;
            break;
        }
    }
    assert!(arrived, "{:?}", fake.seen.lock().unwrap());
    let seen = fake.seen.lock().unwrap();
    assert_eq!(seen.topic_goals.last(), Some(&[-2.0, 2.0]));
    assert!(seen.nav2_goals.is_empty());
}

struct StubVlm(Arc<Mutex<Vec<(u32, u32, String)>>>);

impl models::Vlm for StubVlm {
    fn ask(&mut self, image: &models::RgbImage, question: &str) -> models::Result<String> {
        self.0
            .lock()
            .unwrap()
            .push((image.width(), image.height(), question.to_string()));
        Ok("the valve is open".into())
    }
}

#[test]
fn inspect_asks_the_vlm_about_the_camera_image_and_says_when_none_is_configured() {
    let _fake = fake_robot(145, Offer::default());
    let mut robot = connect(145, "cmd_vel");
    assert!(advance_until(&mut robot, 20.0, |r| r.received().images > 0));
    robot.set_vlm(Box::new(models::NoVlm {
        hint: "missing base URL".into(),
    }));
    let err = robot.inspect("valve_1", "Is it open?").unwrap_err();
    println!("{err}");
    assert!(
        matches!(&err, agent::robot::RobotError::NoVlm { hint, .. } if hint == "missing base URL")
    );
    let asked = Arc::new(Mutex::new(Vec::new()));
    robot.set_vlm(Box::new(StubVlm(asked.clone())));
    let o = robot.inspect("valve_1", "Is it open?").unwrap();
    assert!(o.visible);
    assert_eq!(o.answer, "the valve is open");
    let asked = asked.lock().unwrap();
    assert_eq!((asked[0].0, asked[0].1), (4, 3));
    assert!(asked[0].2.contains("valve_1") && asked[0].2.contains("Is it open?"));
}

#[test]
fn agent_runs_a_navigate_subtask_on_the_ros2_robot() {
    let _fake = fake_robot(
        146,
        Offer {
            nav2: true,
            ..Offer::default()
        },
    );
    let p = profile(146, "nav2");
    let mut robot = connect(146, "nav2");
    let mut map = SemanticMap::new();
    let batch = DeltaBatch::new("basestation", 1, 0.0)
        .with(DeltaOp::AddNodes(vec![
            Node::region("r0", 0.0, 0.0),
            Node::region("r1", 3.0, 0.0),
            Node::region("r2", 6.0, 0.0),
        ]))
        .with(DeltaOp::AddConnections(vec![
            Connection::new("r0", "r1"),
            Connection::new("r1", "r2"),
        ]));
    map.apply(&batch).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut agent = Agent::new(p, map, dir.path(), Timing::default()).unwrap();
    let subtask = to_agent::Message::Subtask(Subtask {
        id: 1,
        call: "ugv_navigate(region_node='r2')".into(),
        deadline_s: Some(60.0),
        mode: Mode::Queue,
    });
    agent.handle(subtask, &mut robot).unwrap();
    let mut outcome = None;
    let end = robot.time() + 60.0;
    while outcome.is_none() && robot.time() < end {
        robot.advance(0.05);
        agent.tick(&mut robot).unwrap();
        for (_, bytes) in agent.take_outgoing() {
            if let Ok(to_basestation::Message::Outcome(o)) = to_basestation::decode(&bytes) {
                outcome = Some(o.outcome().clone());
            }
        }
    }
    let o = outcome.expect("an outcome within 60 s");
    println!("{}", o.render());
    assert!(o.success, "{o:?}");
    let pose = robot.pose().unwrap();
    assert!((pose.x - 6.0).hypot(pose.y) < 1.3, "{pose:?}");
}
