//! The step API: kinematics, speed per terrain, collisions, traversability, hazards, several
//! robots at once, sensor reads, the VLM.

use behaviors::team::Platform;
use sim::{MotionStatus, Msg, Profile, World, WorldSpec};

fn yard(seed: u64) -> World {
    World::new(WorldSpec::builtin("yard").unwrap(), seed)
}

/// A profile with a coarse LiDAR so debug-build tests stay fast.
fn light(p: Platform) -> Profile {
    let mut pr = Profile::of(p);
    if let Some(l) = pr.lidar.as_mut() {
        l.azimuth_samples = 128;
        l.channels = 8;
    }
    pr
}

#[test]
fn velocity_commands_follow_unicycle_kinematics_and_terrain_speed() {
    let mut w = yard(1);
    let id = w
        .add_robot("jackal_1", light(Platform::Jackal), [-15.0, 0.0, 0.0])
        .unwrap();
    w.robot_mut(id).set_velocity(10.0, 0.0); // clamped to the platform
    w.step(5.0);
    let p = w.robot(id).pose();
    let (v, _) = w.robot(id).velocity();
    assert!((v - 1.5).abs() < 1e-9, "Jackal top speed on road, got {v}");
    assert!(
        p.x > -15.0 + 6.0 && p.x < -15.0 + 7.6 && p.y.abs() < 1e-6,
        "{p:?}"
    );
    // On grass the Jackal is slower (0.7 × 1.5 m/s).
    let g = w
        .add_robot("jackal_2", light(Platform::Jackal), [-15.0, -10.0, 0.0])
        .unwrap();
    w.robot_mut(g).set_velocity(10.0, 0.0);
    w.step(3.0);
    assert!((w.robot(g).velocity().0 - 1.05).abs() < 1e-9);
    // Turning in place.
    w.robot_mut(g).set_velocity(0.0, 0.5);
    let yaw0 = w.robot(g).pose().yaw;
    w.step(1.0);
    assert!((sim::sim::wrap(w.robot(g).pose().yaw - yaw0) - 0.5).abs() < 0.02);
}

#[test]
fn collisions_and_traversability() {
    let mut w = yard(2);
    // Driving north into the shed (x 10–20, y 8–16).
    let j = w
        .add_robot(
            "jackal_1",
            light(Platform::Jackal),
            [15.0, 4.0, std::f64::consts::FRAC_PI_2],
        )
        .unwrap();
    w.robot_mut(j).set_velocity(1.0, 0.0);
    w.step(8.0);
    let p = w.robot(j).pose();
    assert!(
        p.y < 8.0 - 0.3 + 1e-6 && p.y > 7.0,
        "stopped at the wall: {p:?}"
    );
    match w.robot(j).status() {
        MotionStatus::Blocked { by } => assert_eq!(by, "building \"shed\""),
        s => panic!("{s:?}"),
    }
    // A Jackal cannot drive onto rough terrain (x −15–0, y 8–20); a Husky can.
    let j2 = w
        .add_robot(
            "jackal_2",
            light(Platform::Jackal),
            [-8.0, 4.0, std::f64::consts::FRAC_PI_2],
        )
        .unwrap();
    let h = w
        .add_robot(
            "husky_1",
            light(Platform::Husky),
            [-6.0, 4.0, std::f64::consts::FRAC_PI_2],
        )
        .unwrap();
    w.robot_mut(j2).set_velocity(1.0, 0.0);
    w.robot_mut(h).set_velocity(1.0, 0.0);
    w.step(10.0);
    assert!(w.robot(j2).pose().y < 8.0);
    assert!(matches!(w.robot(j2).status(), MotionStatus::Blocked { by } if by.contains("rough")));
    assert!(
        w.robot(h).pose().y > 9.0,
        "Husky on rough: {:?}",
        w.robot(h).pose()
    );
    // The UAV flies over the shed at 30 m.
    let u = w
        .add_robot(
            "uav_1",
            Profile::of(Platform::Uav),
            [15.0, 4.0, std::f64::consts::FRAC_PI_2],
        )
        .unwrap();
    w.robot_mut(u).set_velocity(8.0, 0.0);
    w.step(3.0);
    let p = w.robot(u).pose();
    assert!(p.y > 16.0 && (p.z - 30.0).abs() < 0.2, "{p:?}");
    // A robot cannot start inside a building.
    let err = w
        .add_robot("jackal_3", light(Platform::Jackal), [15.0, 12.0, 0.0])
        .unwrap_err()
        .to_string();
    assert!(err.contains("building \"shed\""), "{err}");
}

#[test]
fn goals_are_planned_around_obstacles_and_hazards_block_passages() {
    let mut w = yard(3);
    // Goal behind the shed: the planned path goes around it.
    let j = w
        .add_robot("jackal_1", light(Platform::Jackal), [15.0, 5.0, 0.0])
        .unwrap();
    w.robot_mut(j).set_goal(15.0, 19.0);
    let mut min_clear = f64::INFINITY;
    for _ in 0..400 {
        w.step(0.1);
        let p = w.robot(j).pose();
        let dx = (10.0 - p.x).max(p.x - 20.0).max(0.0);
        let dy = (8.0 - p.y).max(p.y - 16.0).max(0.0);
        min_clear = min_clear.min(dx.hypot(dy));
        if *w.robot(j).status() == MotionStatus::Arrived {
            break;
        }
    }
    assert_eq!(
        *w.robot(j).status(),
        MotionStatus::Arrived,
        "{:?}",
        w.robot(j).pose()
    );
    assert!(
        min_clear >= 0.3,
        "kept the footprint off the shed: {min_clear}"
    );
    // A goal inside the pond is moved to its shore (the nearest free cell within 10 m); one
    // outside the world has no path.
    let h = w
        .add_robot("husky_1", light(Platform::Husky), [-10.0, 0.0, 0.0])
        .unwrap();
    w.robot_mut(h).set_goal(30.0, -10.0);
    w.step(0.1);
    assert_eq!(*w.robot(h).status(), MotionStatus::Moving);
    let end = *w.robot(h).path().last().unwrap();
    assert!(w.spec().terrain_at(end[0], end[1]) != Some(sim::TerrainClass::Water));
    w.robot_mut(h).set_goal(300.0, -10.0);
    w.step(0.1);
    assert!(
        matches!(w.robot(h).status(), MotionStatus::NoPath { .. }),
        "{:?}",
        w.robot(h).status()
    );
    // Debris appears on the road at x 28–30 from t = 10 s: a robot commanded along the road
    // meets it and reports it.
    let mut w = yard(4);
    let r = w
        .add_robot("spot_1", light(Platform::Spot), [20.0, 0.0, 0.0])
        .unwrap();
    w.robot_mut(r).set_velocity(0.5, 0.0);
    w.step(9.0);
    assert!(w.robot(r).pose().x < 28.0);
    w.step(12.0);
    assert!(w.robot(r).pose().x < 28.0, "{:?}", w.robot(r).pose());
    match w.robot(r).status() {
        MotionStatus::Blocked { by } => assert_eq!(by, "hazard \"debris_1\""),
        s => panic!("{s:?}"),
    }
}

#[test]
fn four_robots_at_once_with_sensor_outputs() {
    let mut w = yard(5);
    let ids: Vec<_> = [
        ("jackal_1", Platform::Jackal, [-10.0, 0.0, 0.0]),
        ("husky_1", Platform::Husky, [-12.0, 0.0, 0.0]),
        ("spot_1", Platform::Spot, [-14.0, 0.0, 0.0]),
        ("uav_1", Platform::Uav, [-16.0, 0.0, 0.0]),
    ]
    .into_iter()
    .map(|(n, p, s)| w.add_robot(n, light(p), s).unwrap())
    .collect();
    for &id in &ids {
        w.robot_mut(id).set_goal(5.0, 0.5);
    }
    let mut topics = std::collections::BTreeMap::<(usize, &str), usize>::new();
    for _ in 0..10 {
        for o in w.step(0.1) {
            *topics.entry((o.robot.0, o.topic)).or_default() += 1;
            if let Msg::Cloud(c) = &o.msg {
                assert!(c.width > 100, "cloud with ground returns: {}", c.width);
            }
        }
    }
    // 1 s: odometry at 20 Hz, LiDAR at 10 Hz, camera at 5 Hz, overhead at 1 Hz, GPS 5 Hz.
    assert_eq!(topics[&(0, "odom")], 20);
    assert_eq!(topics[&(0, "lidar/points")], 10);
    assert_eq!(topics[&(0, "camera/detections")], 5);
    assert_eq!(topics[&(1, "lidar/points")], 10);
    assert!(
        !topics.contains_key(&(1, "camera/detections")),
        "Husky has no camera"
    );
    assert!(
        !topics.contains_key(&(2, "lidar/points")),
        "Spot has no LiDAR"
    );
    assert_eq!(topics[&(2, "camera/color/image_raw")], 5);
    assert_eq!(topics[&(3, "overhead/labels")], 1);
    assert_eq!(topics[&(3, "gps/fix")], 5);
    assert_eq!(topics[&(3, "imu/data")], 50);
    assert_eq!(w.robots().len(), 4);
}

#[test]
fn lidar_ranges_match_the_geometry() {
    let mut w = yard(6);
    let mut p = Profile::of(Platform::Husky);
    p.lidar.as_mut().unwrap().dropout = 0.0;
    // Facing east 5 m west of the shed's wall (x = 10), between y 8 and 16.
    let id = w.add_robot("husky_1", p, [5.0, 12.0, 0.0]).unwrap();
    let out = w.step(0.1);
    let scan = out
        .iter()
        .find_map(|o| match &o.msg {
            Msg::Scan(s) => Some(s.clone()),
            _ => None,
        })
        .unwrap();
    let ahead = scan.ranges.len() / 2; // angle 0
    let r = scan.ranges[ahead] as f64;
    assert!((r - 5.0).abs() < 0.1, "wall at 5 m, got {r}");
    // Ground returns: the lowest ring hits flat-ish ground near h / tan(15°).
    let cloud = out
        .iter()
        .find_map(|o| match &o.msg {
            Msg::Cloud(c) => Some(c.clone()),
            _ => None,
        })
        .unwrap();
    let pts = cloud.points().unwrap();
    let ground = pts
        .column("z")
        .unwrap()
        .iter()
        .filter(|&&z| z < -0.5)
        .count();
    assert!(ground > 100, "ground returns below the sensor: {ground}");
    let _ = id;
}

#[test]
fn detections_and_vlm_answers_come_from_the_objects() {
    let mut w = yard(7);
    // Looking at the barrel (8, 4) from 5 m west.
    let id = w
        .add_robot("jackal_1", light(Platform::Jackal), [3.0, 4.0, 0.0])
        .unwrap();
    let mut seen = 0;
    for _ in 0..20 {
        let d = w.detections(id);
        if d.detections
            .iter()
            .any(|x| x.label == "chemical barrel" && (x.position[2] - 5.0).abs() < 1.0)
        {
            seen += 1;
        }
    }
    assert!(seen >= 15, "barrel detected in {seen}/20 frames");
    let a = w
        .vlm(id, "chemical_barrel_1", "Is the barrel leaking or damaged?")
        .unwrap();
    assert!(a.visible);
    assert!(
        a.answer.contains("leaking") && a.answer.contains("dented side"),
        "{}",
        a.answer
    );
    assert!(a.relevant.contains_key("condition"));
    // Too far, out of sight, or no camera.
    let far = w.vlm(id, "car_1", "damage?").unwrap();
    assert!(
        !far.visible && far.answer.contains("too far"),
        "{}",
        far.answer
    );
    let h = w
        .add_robot("husky_1", light(Platform::Husky), [3.0, 5.0, 0.0])
        .unwrap();
    assert!(!w.vlm(h, "chemical_barrel_1", "leaking?").unwrap().visible);
    assert!(w.vlm(id, "unicorn_1", "?").is_err());
}

#[test]
fn hazards_appear_in_the_lidar_from_their_time_on() {
    // Facing east on the road 4 m before the debris (x 28–30), which appears at t = 10 s.
    let mut w = yard(8);
    let mut p = Profile::of(Platform::Husky);
    p.lidar.as_mut().unwrap().dropout = 0.0;
    w.add_robot("husky_1", p, [24.0, 0.0, 0.0]).unwrap();
    let ahead = |out: &[sim::Output]| {
        out.iter()
            .find_map(|o| match &o.msg {
                Msg::Scan(s) => Some(s.ranges[s.ranges.len() / 2]),
                _ => None,
            })
            .unwrap()
    };
    let before = ahead(&w.step(0.1));
    assert!(before > 10.0, "nothing ahead before t = 10 s: {before}");
    w.step(10.0);
    let after = ahead(&w.step(0.1));
    assert!((after - 4.0).abs() < 0.1, "debris 4 m ahead: {after}");
}

#[test]
fn odometry_drifts_and_truth_does_not() {
    let mut w = yard(9);
    let id = w
        .add_robot("spot_1", light(Platform::Spot), [-15.0, 0.0, 0.0])
        .unwrap();
    w.robot_mut(id).set_velocity(1.0, 0.0);
    w.step(20.0);
    let (t, o) = (w.robot(id).pose(), w.robot(id).odom_pose());
    let err = (t.x - o[0]).hypot(t.y - o[1]);
    assert!(err > 1e-3 && err < 1.0, "drift after 20 m: {err}");
    // Perfect odometry when the drift is scaled to zero.
    let mut w = yard(9);
    let mut p = light(Platform::Spot);
    p.drift = p.drift.scaled(0.0);
    let id = w.add_robot("spot_1", p, [-15.0, 0.0, 0.0]).unwrap();
    w.robot_mut(id).set_velocity(1.0, 0.0);
    w.step(20.0);
    let (t, o) = (w.robot(id).pose(), w.robot(id).odom_pose());
    assert!((t.x - o[0]).hypot(t.y - o[1]) < 1e-9);
}
