//! A UAV and a ground robot see one car: the UAV's road-graph mapper (overhead frame, car
//! mask next to the road) and the ground robot's onboard pipeline (camera detections through
//! TF and the tracker) each publish a car node under their own names; where their streams
//! meet (a `MapReplica`), the same-object rule makes them one node.

use bags::{CameraInfo, Header, Odometry, TfMessage, TransformStamped};
use mapping::pipeline::{
    LocatedDetection, LocatedFrame, OnboardPipeline, PipelineConfig, SensorMessage,
};
use mapping::uav::{
    BinaryMask, CameraPose, FrameMapper, FrameMapperConfig, Georegistration, Intrinsics,
    SegmentedFrame, Variant,
};
use mapping::ugv::RobotProfile;
use models::Detection;
use nalgebra::Vector3;
use semantic_map::{MapReplica, NodeKind, Receipt, SameObjectRule, SemanticMap};

const T0: u64 = 1_000_000_000;
const STEP: u64 = 250_000_000;

/// The UAV's overhead frame over (0, 0) from 20 m: a road along x through the middle, a
/// 0.8 m × 0.8 m car beside it; returns the UAV's delta batch.
fn uav_batch() -> semantic_map::DeltaBatch {
    let (w, h) = (200u32, 200u32);
    let geo = Georegistration {
        intrinsics: Intrinsics {
            width: w,
            height: h,
            fx: 200.0,
            fy: 200.0,
            cx: 100.0,
            cy: 100.0,
        },
        pose: CameraPose::nadir(Vector3::new(0.0, 0.0, 20.0), 0.0),
        ground_z: 0.0,
    };
    let mask = |f: &dyn Fn(u32, u32) -> bool| BinaryMask {
        width: w,
        height: h,
        data: (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect(),
    };
    let road = mask(&|_, y| (95..105).contains(&y));
    let car = mask(&|x, y| (140..148).contains(&x) && (108..116).contains(&y));
    let mut mapper = FrameMapper::new(FrameMapperConfig::new(Variant::Skeleton));
    mapper
        .add(&SegmentedFrame {
            what: "overhead frame 0",
            road: &road,
            objects: &[("car".to_string(), car)],
            geo: &geo,
            pixel_area_m2: 0.01,
        })
        .unwrap();
    let mut batch = mapper.delta("uav_1", 1, 1.0).unwrap();
    // As the agent names them: the UAV's nodes carry its prefix and `_from_uav`.
    let rename = |n: &str| format!("uav_1_b1_{n}_from_uav");
    for op in &mut batch.ops {
        match op {
            semantic_map::DeltaOp::AddNodes(nodes) => {
                for n in nodes {
                    n.name = rename(&n.name);
                }
            }
            semantic_map::DeltaOp::AddConnections(cs) => {
                for c in cs {
                    c.a = rename(&c.a);
                    c.b = rename(&c.b);
                }
            }
            _ => {}
        }
    }
    batch
}

/// The ground robot drives along x from (-6, -3) looking +x and sees the car at `car`.
fn ground_batches(car: [f64; 3]) -> (Vec<semantic_map::DeltaBatch>, SemanticMap) {
    let mut p = OnboardPipeline::new(PipelineConfig {
        profile: RobotProfile {
            robot: "jackal_1_b1".into(),
            ..RobotProfile::default()
        },
        ..PipelineConfig::default()
    })
    .unwrap();
    let mut mount = TransformStamped {
        header: Header::new("base_link", 0),
        child_frame_id: "camera_optical".into(),
        ..Default::default()
    };
    mount.transform.translation.z = 0.5;
    mount.transform.rotation = bags::Quaternion {
        x: -0.5,
        y: 0.5,
        z: -0.5,
        w: 0.5,
    };
    p.push(
        "/tf_static",
        0,
        SensorMessage::TfStatic(TfMessage {
            transforms: vec![mount],
        }),
    );
    let base = |k: u64| [-6.0 + 0.2 * k as f64, -3.0];
    for k in 0..=12u64 {
        let t = T0 + k * STEP;
        let mut o = Odometry {
            header: Header::new("odom", t),
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        [o.pose.position.x, o.pose.position.y] = base(k);
        o.pose.orientation.w = 1.0;
        p.push("/odom", t, SensorMessage::Odometry(o));
    }
    let mut batches = Vec::new();
    for k in 0..10u64 {
        let t = T0 + k * STEP;
        let b = base(k);
        // Optical frame: x right (−y of the base), y down (−z), z forward (+x).
        let at = [-(car[1] - b[1]), -(car[2] - 0.5), car[0] - b[0]];
        let out = p.add_located(
            "camera/detections",
            t,
            LocatedFrame {
                camera: CameraInfo {
                    header: Header::new("camera_optical", t),
                    width: 640,
                    height: 480,
                    k: [400.0, 0.0, 320.0, 0.0, 400.0, 240.0, 0.0, 0.0, 1.0],
                    ..Default::default()
                },
                detections: vec![LocatedDetection {
                    detection: Detection {
                        label: "car".into(),
                        class: "car".into(),
                        score: 0.9,
                        box_xyxy: [300.0, 200.0, 360.0, 260.0],
                    },
                    position_camera: at,
                    sigma: Some(0.15),
                    description: None,
                }],
                max_range: 20.0,
            },
        );
        assert!(out.warnings.is_empty(), "{:?}", out.warnings);
        batches.extend(out.batches);
    }
    batches.extend(p.finish(T0 + 12 * STEP).batches);
    (batches, p.map().clone())
}

#[test]
fn a_uav_and_a_ground_robot_seeing_one_car_give_one_node() {
    let uav = uav_batch();
    let uav_map = {
        let mut m = SemanticMap::new();
        m.apply(&uav).unwrap();
        m
    };
    let uav_cars: Vec<_> = uav_map.objects().filter(|n| n.label == "car").collect();
    assert_eq!(uav_cars.len(), 1, "{uav_cars:?}");
    let uav_car = uav_cars[0].clone();
    // The ground robot localises the same car 0.6 m from where the UAV put it, in 3-D.
    let car = [uav_car.position.x + 0.4, uav_car.position.y - 0.45, 0.7];
    let (ground, ground_map) = ground_batches(car);
    let ground_cars: Vec<_> = ground_map.objects().collect();
    assert_eq!(ground_cars.len(), 1, "{ground_cars:?}");
    let ground_car = ground_cars[0].clone();
    assert_eq!(ground_car.robot.as_deref(), Some("jackal_1_b1"));
    assert!(ground_car.position.distance_xy(&uav_car.position) < 1.0);

    // Both streams reach the basestation's replica, in either order.
    let mut maps = Vec::new();
    for uav_first in [true, false] {
        let mut replica = MapReplica::new(SemanticMap::new());
        let mut feed = |b: &semantic_map::DeltaBatch| {
            let r = replica.receive(b.clone()).unwrap();
            assert!(matches!(r, Receipt::Applied { .. }), "{r:?}");
        };
        if uav_first {
            feed(&uav);
        }
        for b in &ground {
            feed(b);
        }
        if !uav_first {
            feed(&uav);
        }
        // Two car nodes where they meet, one after the same-object rule.
        assert_eq!(
            replica.map().objects().filter(|n| n.label == "car").count(),
            2
        );
        let merged = replica
            .map()
            .with_same_objects_merged(&SameObjectRule::default());
        let cars: Vec<_> = merged
            .map
            .nodes()
            .filter(|n| n.kind == NodeKind::Object && n.label == "car")
            .collect();
        assert_eq!(cars.len(), 1, "{cars:?}");
        let one = cars[0];
        assert_eq!(one.name, ground_car.name);
        assert_eq!(merged.resolve(&uav_car.name), ground_car.name);
        assert_eq!(one.position, ground_car.position);
        // Seen from the UAV's road and (where it has one) the ground robot's region.
        for ((object, region), _) in replica.map().object_connections() {
            assert!(
                merged.map.edge(merged.resolve(object), region).is_some(),
                "{object}--{region}"
            );
        }
        assert!(
            merged
                .map
                .neighbors(&one.name)
                .any(|r| r.starts_with("uav_1_")),
            "{:?}",
            merged.map.neighbors(&one.name).collect::<Vec<_>>()
        );
        maps.push(merged);
    }
    assert_eq!(maps[0], maps[1]);
}
