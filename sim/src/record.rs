//! Recording: automatic routes through a world and a sink that writes [`Output`]s to an MCAP
//! bag with ROS 2 schemas (the `bags` writer), one robot un-namespaced or several under
//! `/<robot>/…`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use bags::McapWriter;
use bags::cdr::CdrWriter;
use behaviors::team::Platform;
use serde::Serialize;

use crate::error::SimError;
use crate::geom::P2;
use crate::platform::Profile;
use crate::sim::{Msg, Output, RobotId, World};
use crate::world::WorldSpec;

/// The `ros2msg` definition of `std_msgs/msg/String` (detections are JSON in it).
pub const STRING_SCHEMA: &str = "string data\n";

/// Writes simulator outputs to an MCAP file.
pub struct BagSink {
    writer: McapWriter<BufWriter<File>>,
    namespaced: bool,
    counts: BTreeMap<String, u64>,
}

impl BagSink {
    /// Creates `path`; with `namespaced`, topics go under `/<robot name>/`.
    pub fn create(path: &Path, namespaced: bool) -> Result<BagSink, SimError> {
        Ok(BagSink {
            writer: McapWriter::create_with(path, true)?,
            namespaced,
            counts: BTreeMap::new(),
        })
    }

    fn topic(&self, robot: &str, rel: &str) -> String {
        if self.namespaced {
            format!("/{robot}/{rel}")
        } else {
            format!("/{rel}")
        }
    }

    /// Writes robot `id`'s static transforms on `/tf_static` (namespaced when several robots).
    pub fn write_static(&mut self, world: &World, id: RobotId) -> Result<(), SimError> {
        let msg = world.static_transforms(id);
        let topic = self.topic(world.robot(id).name(), "tf_static");
        self.writer.write(&topic, world.stamp_ns(), &msg)?;
        *self.counts.entry(topic).or_default() += 1;
        Ok(())
    }

    /// Writes outputs of [`World::step`].
    pub fn write(&mut self, world: &World, outputs: &[Output]) -> Result<(), SimError> {
        for o in outputs {
            let topic = self.topic(world.robot(o.robot).name(), o.topic);
            let t = o.stamp_ns;
            match &o.msg {
                Msg::Cloud(m) => self.writer.write(&topic, t, m)?,
                Msg::Scan(m) => self.writer.write(&topic, t, m)?,
                Msg::Odom(m) => self.writer.write(&topic, t, m)?,
                Msg::Pose(m) => self.writer.write(&topic, t, m)?,
                Msg::Tf(m) => self.writer.write(&topic, t, m)?,
                Msg::Image(m) => self.writer.write(&topic, t, m)?,
                Msg::CameraInfo(m) => self.writer.write(&topic, t, m)?,
                Msg::Fix(m) => self.writer.write(&topic, t, m)?,
                Msg::Imu(m) => self.writer.write(&topic, t, m)?,
                Msg::Detections(d) => {
                    self.writer.add_topic_with_schema(
                        &topic,
                        "std_msgs/msg/String",
                        STRING_SCHEMA,
                    )?;
                    let json = serde_json::to_string(d).unwrap_or_else(|_| "{}".into());
                    let mut w = CdrWriter::new(true);
                    w.string(&json);
                    self.writer.write_raw(&topic, t, t, &w.into_bytes())?;
                }
            }
            *self.counts.entry(topic).or_default() += 1;
        }
        Ok(())
    }

    /// Messages written per topic.
    pub fn counts(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// Finishes the file (summary and footer).
    pub fn finish(self) -> Result<BTreeMap<String, u64>, SimError> {
        self.writer.finish()?;
        Ok(self.counts)
    }
}

/// The automatic route of robot `id`: ground robots visit the world's tour for their platform
/// (else the common tour, else the objects) and come back, repeatedly; the UAV flies a lawnmower pattern over the world at altitude.
pub fn auto_route(world: &World, id: RobotId) -> Vec<P2> {
    let spec = world.spec();
    let r = world.robot(id);
    let start = [r.pose().x, r.pose().y];
    if r.profile().flies() {
        let [lo, hi] = spec.bounds;
        let inset = 15.0f64
            .min((hi[0] - lo[0]) / 4.0)
            .min((hi[1] - lo[1]) / 4.0);
        let mut pts = Vec::new();
        let mut y = lo[1] + inset;
        let mut left = true;
        while y <= hi[1] - inset + 1e-9 {
            let (a, b) = (lo[0] + inset, hi[0] - inset);
            if left {
                pts.push([a, y]);
                pts.push([b, y]);
            } else {
                pts.push([b, y]);
                pts.push([a, y]);
            }
            left = !left;
            y += 40.0;
        }
        pts.push(start);
        return pts;
    }
    let tour: Vec<P2> = if let Some(t) = spec.tours.get(r.profile().platform.as_str()) {
        t.clone()
    } else if spec.tour.is_empty() {
        spec.objects.iter().map(|o| o.position).collect()
    } else {
        spec.tour.clone()
    };
    let mut route = Vec::new();
    for _ in 0..4 {
        route.extend(tour.iter().copied());
        route.extend(tour.iter().rev().skip(1).copied());
        route.push(start);
    }
    route
}

/// What a recording did.
#[derive(Debug, Clone, Serialize)]
pub struct RecordSummary {
    /// World name.
    pub world: String,
    /// Robot name.
    pub robot: String,
    /// Platform.
    pub platform: String,
    /// Seed.
    pub seed: u64,
    /// Simulated seconds.
    pub duration: f64,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// Simulated seconds per wall second.
    pub realtime_factor: f64,
    /// Metres driven.
    pub distance: f64,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    /// The controller's final state.
    pub final_status: serde_json::Value,
}

/// Options of [`record`].
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The platform to drive.
    pub platform: Platform,
    /// Simulated seconds.
    pub duration: f64,
    /// Run seed.
    pub seed: u64,
    /// Multiplier of the platform's odometry drift (0: perfect odometry).
    pub drift: f64,
}

/// Drives one robot of `opts.platform` along its automatic route for `opts.duration` seconds
/// and records its sensors to `out` (un-namespaced topics).
pub fn record(
    spec: WorldSpec,
    opts: &RecordOptions,
    out: &Path,
) -> Result<RecordSummary, SimError> {
    let wall = Instant::now();
    let world_name = spec.name.clone();
    let start = spec.start;
    let mut world = World::new(spec, opts.seed);
    let mut profile = Profile::of(opts.platform);
    profile.drift = profile.drift.scaled(opts.drift);
    let name = format!("{}_1", opts.platform.as_str());
    let id = world.add_robot(&name, profile, start)?;
    let route = auto_route(&world, id);
    world.robot_mut(id).set_route(route);
    let mut sink = BagSink::create(out, false)?;
    sink.write_static(&world, id)?;
    let steps = (opts.duration / 0.1).round() as u64;
    for _ in 0..steps {
        let outputs = world.step(0.1);
        sink.write(&world, &outputs)?;
    }
    let topics = sink.finish()?;
    let wall_seconds = wall.elapsed().as_secs_f64();
    let r = world.robot(id);
    Ok(RecordSummary {
        world: world_name,
        robot: name,
        platform: opts.platform.as_str().into(),
        seed: opts.seed,
        duration: world.time(),
        wall_seconds,
        realtime_factor: world.time() / wall_seconds.max(1e-9),
        distance: r.distance(),
        topics,
        final_status: serde_json::to_value(r.status()).unwrap_or_default(),
    })
}
