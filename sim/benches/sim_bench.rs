//! Simulator speed: ray-casting cost of one LiDAR revolution (16 × 512 beams plus the 720-beam
//! 2D scan), an RGB-D frame, and one simulated second (all sensors, no bag writing) with one
//! robot and with four robots at once. `bench/sim_bench.sh` turns the step times into
//! simulated seconds per wall second.

use behaviors::team::Platform;
use criterion::{Criterion, criterion_group, criterion_main};
use sim::sensors::{self, Pose, Rng};
use sim::{Profile, World, WorldSpec, auto_route};

fn world_with(platforms: &[Platform]) -> World {
    let spec = WorldSpec::builtin("triage_park").unwrap();
    let s = spec.start;
    let mut w = World::new(spec, 1);
    for (i, p) in platforms.iter().enumerate() {
        let start = [s[0] - 1.5 * i as f64, s[1], s[2]];
        let id = w
            .add_robot(&format!("{p}_{i}"), Profile::of(*p), start)
            .unwrap();
        let route = auto_route(&w, id);
        w.robot_mut(id).set_route(route);
    }
    w
}

fn bench(c: &mut Criterion) {
    let spec = WorldSpec::builtin("triage_park").unwrap();
    let scene = sim::raycast::Scene::new(&spec);
    let jackal = Profile::of(Platform::Jackal);
    let lidar = jackal.lidar.clone().unwrap();
    let camera = jackal.camera.clone().unwrap();
    let mut rng = Rng::new(1, "bench");
    // On the main road facing north, offices and cars in view.
    let pose = Pose {
        x: 0.0,
        y: 20.0,
        z: 0.0,
        yaw: std::f64::consts::FRAC_PI_2,
    };
    let mut g = c.benchmark_group("raycast");
    g.bench_function("lidar_scan_16x512_plus_2d_720", |b| {
        b.iter(|| sensors::lidar(&spec, &scene, &lidar, &pose, 0.0, &mut rng, 0))
    });
    g.bench_function("rgbd_frame_80x60_and_detections", |b| {
        b.iter(|| {
            let f = sensors::rgbd(&spec, &scene, &camera, &pose, 0.0, &mut rng, 0);
            let d = sensors::detect(&spec, &scene, &camera, &pose, 0.0, &mut rng);
            (f, d)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("step_1s");
    g.sample_size(10);
    let mut one = world_with(&[Platform::Jackal]);
    g.bench_function("1_robot_jackal", |b| b.iter(|| one.step(1.0).len()));
    let mut four = world_with(&[
        Platform::Jackal,
        Platform::Husky,
        Platform::Spot,
        Platform::Uav,
    ]);
    g.bench_function("4_robots_jackal_husky_spot_uav", |b| {
        b.iter(|| four.step(1.0).len())
    });
    g.finish();

    let mut g = c.benchmark_group("world");
    g.sample_size(10);
    g.bench_function("load_triage_park", |b| {
        b.iter(|| WorldSpec::builtin("triage_park").unwrap())
    });
    g.bench_function("truth_map_triage_park", |b| {
        b.iter(|| sim::truth_map(&spec).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
