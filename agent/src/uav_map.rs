//! The UAV road-graph mapper on a flying robot: overhead frames (segmented label images with
//! their nadir pose), rate- and spacing-gated, go through `mapping::uav`'s per-frame step
//! (skeleton variant), and what changed in the road graph comes out as delta operations with
//! the nodes renamed into the robot's namespace (`<robot>_b<boot>_road_<i>_from_uav`,
//! `<robot>_b<boot>_<label>_<k>_from_uav`).

use mapping::uav::geo::{CameraPose, Georegistration, Intrinsics};
use mapping::uav::skeleton::SkeletonParams;
use mapping::uav::{BinaryMask, FrameMapper, FrameMapperConfig, SegmentedFrame, Variant};
use nalgebra::Vector3;
use semantic_map::{Connection, DeltaOp};

use crate::robot::OverheadFrame;

/// Settings of the on-board UAV mapper.
#[derive(Debug, Clone)]
pub struct UavMapperConfig {
    /// Frames closer together than this (robot seconds) are skipped.
    pub min_period_s: f64,
    /// Frames taken less than this far (metres) from the last one used are skipped.
    pub min_spacing_m: f64,
    /// Object components smaller than this (pixels) are ignored.
    pub min_object_px: usize,
    /// Sightings of the same label within this distance (metres) are one object.
    pub same_object_m: f64,
    /// Skeleton-variant settings.
    pub skeleton: SkeletonParams,
}

impl Default for UavMapperConfig {
    fn default() -> Self {
        UavMapperConfig {
            min_period_s: 2.0,
            min_spacing_m: 12.0,
            min_object_px: 1,
            same_object_m: 3.0,
            skeleton: SkeletonParams::default(),
        }
    }
}

/// The road-graph mapper state of one UAV (one boot).
pub struct UavMapper {
    config: UavMapperConfig,
    frames: FrameMapper,
    robot: String,
    prefix: String,
    last: Option<(f64, [f64; 2])>,
}

impl UavMapper {
    /// A mapper for `robot` whose nodes are named `<prefix><name>_from_uav`.
    pub fn new(robot: &str, prefix: &str, config: UavMapperConfig) -> Self {
        let frames = FrameMapper::new(FrameMapperConfig {
            skeleton: config.skeleton,
            min_object_px: config.min_object_px,
            same_object_m: config.same_object_m,
            ..FrameMapperConfig::new(Variant::Skeleton)
        });
        UavMapper {
            config,
            frames,
            robot: robot.to_string(),
            prefix: prefix.to_string(),
            last: None,
        }
    }

    /// Footprints added to the graph so far.
    pub fn footprints(&self) -> usize {
        self.frames.frames()
    }

    /// The map name of a pipeline node name.
    pub fn rename(&self, name: &str) -> String {
        format!("{}{name}_from_uav", self.prefix)
    }

    /// Adds `frame` when it is due (rate and spacing); returns the renamed delta operations
    /// of what changed (empty when skipped or unchanged). Errors name the frame and why.
    pub fn add(&mut self, frame: &OverheadFrame) -> Result<Vec<DeltaOp>, String> {
        let xy = [frame.position[0], frame.position[1]];
        if let Some((t, p)) = self.last
            && (frame.stamp - t < self.config.min_period_s
                || (xy[0] - p[0]).hypot(xy[1] - p[1]) < self.config.min_spacing_m)
        {
            return Ok(Vec::new());
        }
        let what = format!("overhead frame at t={:.1} s", frame.stamp);
        let n = frame.width as usize * frame.height as usize;
        if n == 0 || frame.labels.len() != n {
            return Err(format!(
                "{what}: {} labels for {}×{} pixels",
                frame.labels.len(),
                frame.width,
                frame.height
            ));
        }
        self.last = Some((frame.stamp, xy));
        let Some(road_class) = frame.classes.iter().position(|c| c == "road") else {
            return Err(format!("{what}: no class named \"road\""));
        };
        let mask = |class: usize| BinaryMask {
            width: frame.width,
            height: frame.height,
            data: frame.labels.iter().map(|&l| l as usize == class).collect(),
        };
        let road = mask(road_class);
        // Objects: every class after the terrain ones (the label image's object classes).
        let objects: Vec<(String, BinaryMask)> = frame
            .classes
            .iter()
            .enumerate()
            .filter(|(i, c)| *i > 6 && c.as_str() != "background")
            .map(|(i, c)| (c.clone(), mask(i)))
            .filter(|(_, m)| m.count() > 0)
            .collect();
        let [fx, fy, cx, cy] = frame.intrinsics;
        let geo = Georegistration {
            intrinsics: Intrinsics {
                width: frame.width,
                height: frame.height,
                fx,
                fy,
                cx,
                cy,
            },
            pose: CameraPose::nadir(
                Vector3::new(frame.position[0], frame.position[1], frame.position[2]),
                frame.yaw,
            ),
            ground_z: 0.0,
        };
        let m_per_px = geo.intrinsics.ground_sample_distance(frame.position[2]);
        self.frames
            .add(&SegmentedFrame {
                what: &what,
                road: &road,
                objects: &objects,
                geo: &geo,
                pixel_area_m2: m_per_px * m_per_px,
            })
            .map_err(|e| e.to_string())?;
        let batch = self
            .frames
            .delta(&self.robot, 0, frame.stamp)
            .map_err(|e| e.to_string())?;
        Ok(batch
            .ops
            .into_iter()
            .filter_map(|op| self.renamed(op))
            .collect())
    }

    fn renamed(&self, op: DeltaOp) -> Option<DeltaOp> {
        Some(match op {
            DeltaOp::AddNodes(mut nodes) => {
                for n in &mut nodes {
                    n.name = self.rename(&n.name);
                }
                DeltaOp::AddNodes(nodes)
            }
            DeltaOp::RemoveNodes(names) => {
                DeltaOp::RemoveNodes(names.iter().map(|n| self.rename(n)).collect())
            }
            DeltaOp::AddConnections(conns) => DeltaOp::AddConnections(
                conns
                    .into_iter()
                    .map(|c| Connection {
                        a: self.rename(&c.a),
                        b: self.rename(&c.b),
                        ..c
                    })
                    .collect(),
            ),
            DeltaOp::RemoveConnections(pairs) => DeltaOp::RemoveConnections(
                pairs
                    .iter()
                    .map(|(a, b)| (self.rename(a), self.rename(b)))
                    .collect(),
            ),
            DeltaOp::UpdateNodeAttributes(mut updates) => {
                for u in &mut updates {
                    u.name = self.rename(&u.name);
                }
                DeltaOp::UpdateNodeAttributes(updates)
            }
            DeltaOp::UpdateRobotLocation { .. } | DeltaOp::NoUpdates => return None,
        })
    }
}
