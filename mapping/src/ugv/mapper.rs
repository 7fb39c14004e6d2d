//! The online UGV mapper: scans and poses in, delta batches out.
//!
//! Each scan is checked (finite pose, time moving forward, no odometry jump, finite points),
//! integrated into the occupancy grid (laser beams directly; 3D clouds through ground
//! segmentation and a virtual scan of the nearest obstacle per bearing), and every
//! `update_period` the region graph is updated around the robot. Every `publish_period` the
//! net change since the last batch becomes one minimal [`DeltaBatch`] (removals, additions,
//! moves, edges, the robot's region), which is applied to the mapper's own
//! [`SemanticMap`] first: a batch that would not apply is never sent.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use super::UgvError;
use super::grid::OccupancyGrid;
use super::ground::{GroundLabels, GroundSegmenter};
use super::profile::RobotProfile;
use super::regions::{PlacementParams, RegionGraph};
use super::slam::{LoopClosure, Pose2, Slam2d, SlamParams, SlamStats};
use semantic_map::delta::{Connection, DeltaBatch, DeltaOp, NodeUpdate};
use semantic_map::map::SemanticMap;
use semantic_map::node::{Node, NodeKind, Position};

/// One sensor reading in the sensor's own frame.
#[derive(Debug, Clone, Copy)]
pub enum ScanData<'a> {
    /// A planar laser scan (sensor_msgs/LaserScan).
    Planar {
        /// Bearing of the first beam, radians.
        angle_min: f32,
        /// Bearing step, radians.
        angle_increment: f32,
        /// Shorter ranges are invalid.
        range_min: f32,
        /// Longer ranges are no return.
        range_max: f32,
        /// One range per beam (NaN/inf allowed: skipped or no return).
        ranges: &'a [f32],
    },
    /// A 3D point cloud (sensor_msgs/PointCloud2, x y z).
    Cloud {
        /// Points, possibly with NaN or infinite coordinates.
        points: &'a [[f32; 3]],
        /// Sensor height above the ground under it, when known.
        sensor_height: Option<f64>,
    },
}

/// A problem with one input; the scan it came with was skipped or trimmed, the map is intact.
#[derive(Debug, Clone, PartialEq)]
pub enum MapWarning {
    /// Points or ranges with NaN/inf coordinates were dropped.
    NonFinitePoints {
        /// How many.
        count: usize,
    },
    /// The scan held no usable point.
    EmptyScan,
    /// The pose held NaN or infinite values; scan skipped.
    BadPose,
    /// The stamp is older than the previous scan's; scan skipped.
    TimeBackwards {
        /// Previous stamp, s.
        previous: f64,
        /// This stamp, s.
        now: f64,
    },
    /// The odometry jumped; the jump was removed (the pose continues from before it).
    OdometryJump {
        /// Jump length, m.
        distance: f64,
        /// Heading change, rad.
        yaw: f64,
        /// Time since the previous scan, s.
        dt: f64,
    },
}

impl std::fmt::Display for MapWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MapWarning::NonFinitePoints { count } => {
                write!(f, "{count} points with NaN or infinite coordinates dropped")
            }
            MapWarning::EmptyScan => write!(f, "scan has no usable point; skipped"),
            MapWarning::BadPose => write!(f, "pose is not finite; scan skipped"),
            MapWarning::TimeBackwards { previous, now } => write!(
                f,
                "time went backwards ({now:.3} s after {previous:.3} s); scan skipped"
            ),
            MapWarning::OdometryJump { distance, yaw, dt } => write!(
                f,
                "odometry jumped {distance:.2} m / {:.0}° in {dt:.3} s; jump removed",
                yaw.to_degrees()
            ),
        }
    }
}

/// Counters of what the mapper did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapperStats {
    /// Scans integrated.
    pub scans: usize,
    /// Scans skipped.
    pub skipped: usize,
    /// Warnings issued.
    pub warnings: usize,
    /// Batches emitted.
    pub batches: usize,
    /// Graph updates run.
    pub updates: usize,
    /// Nodes ever placed / moved / removed.
    pub placed: usize,
    /// Node moves.
    pub moved: usize,
    /// Node removals.
    pub removed: usize,
    /// Ground points / all points of 3D clouds.
    pub ground_points: usize,
    /// All points of 3D clouds.
    pub cloud_points: usize,
    /// Laser scans whose pose scan matching corrected.
    pub matched: usize,
    /// Nodes the final pass removed because their component holds no node of the driven
    /// path and could not be joined to one (unreachable islands).
    pub islands_removed: usize,
    /// Times an optimisation of the SLAM graph moved the map (grid rebuilt, regions and
    /// path moved with their keyframes).
    pub relocations: usize,
    /// Region nodes merged into an older node at the same place after a relocation.
    pub merged: usize,
}

/// A robot pose sample on the driven path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    /// Time, s.
    pub stamp: f64,
    /// Position in the map frame (the odometry frame with jumps removed, or SLAM's), m.
    pub pos: (f64, f64),
    /// Heading, rad.
    pub yaw: f64,
}

/// The online mapper of one robot.
#[derive(Debug, Clone)]
pub struct UgvMapper {
    profile: RobotProfile,
    grid: OccupancyGrid,
    graph: RegionGraph,
    ground: GroundSegmenter,
    labels: GroundLabels,
    map: SemanticMap,
    published_nodes: BTreeMap<u32, (f64, f64)>,
    published_edges: BTreeSet<(u32, u32)>,
    published_location: Option<u32>,
    robot_node: Option<u32>,
    seq: u64,
    last_stamp: Option<f64>,
    last_raw: Option<Isometry3<f64>>,
    correction: Isometry3<f64>,
    robot: Option<(f64, f64)>,
    last_update: f64,
    last_publish: f64,
    path: Vec<PathSample>,
    /// Path sample indices by 1 m bucket (for "was the robot here before?").
    path_buckets: std::collections::HashMap<(i32, i32), Vec<u32>>,
    /// Path samples before this index were checked by `repair_path`.
    repaired: usize,
    stats: MapperStats,
    bins: Vec<(f32, f32)>,
    field: Option<Field>,
    slam: Option<SlamState>,
    /// How the optimisations since the last [`UgvMapper::take_relocation`] moved the map
    /// frame, composed into one.
    relocation: Option<Relocation>,
}

/// How optimisations of the SLAM graph moved the map frame under what was placed in it:
/// each keyframe's pose before and after. A thing placed from the robot's view at some stamp
/// keeps its offset from the newest keyframe at that stamp (the first one, for earlier
/// stamps), as a region keeps its offset from the keyframe it was anchored to. A keyframe
/// added after the first of the optimisations has its pose from then as its `before`.
#[derive(Debug, Clone, PartialEq)]
pub struct Relocation {
    /// Keyframe stamps, s (ascending).
    stamps: Vec<f64>,
    before: Vec<Pose2>,
    after: Vec<Pose2>,
}

impl Relocation {
    /// The relocation of keyframes stamped `stamps` (s, ascending) from poses `before` to
    /// `after`.
    pub(crate) fn new(stamps: Vec<f64>, before: Vec<Pose2>, after: Vec<Pose2>) -> Self {
        Relocation {
            stamps,
            before,
            after,
        }
    }

    /// `map (after) ← map (before)` for what was placed from the robot's view at `stamp`
    /// (seconds); the identity where there is no keyframe.
    pub fn at(&self, stamp: f64) -> Pose2 {
        let k = self
            .stamps
            .partition_point(|s| *s <= stamp)
            .saturating_sub(1);
        match (self.before.get(k), self.after.get(k)) {
            (Some(b), Some(a)) => a.compose(&b.inverse()),
            _ => Pose2::default(),
        }
    }

    /// This relocation followed by one from `before` to `after` (the first's `after`, and the
    /// poses of keyframes added since, are the second's `before`).
    fn then(mut self, stamps: Vec<f64>, before: Vec<Pose2>, after: Vec<Pose2>) -> Self {
        let known = self.before.len().min(before.len());
        self.before.extend_from_slice(&before[known..]);
        self.stamps = stamps;
        self.after = after;
        self
    }
}

/// The SLAM of planar scans and what the map keeps to follow its optimised poses.
#[derive(Debug, Clone)]
struct SlamState {
    slam: Slam2d,
    /// The keyframes' scans (the grid is rebuilt from them after an optimisation).
    scans: Vec<KeptScan>,
    /// Keyframe poses as the map last used them.
    used: Vec<Pose2>,
    /// Keyframe poses as of the last optimisation: those the robot's pose (and so whatever
    /// was placed from its view) was taken from since.
    placed: Vec<Pose2>,
    /// Keyframe each region is anchored to (the robot's newest keyframe when it appeared).
    anchors: std::collections::HashMap<u32, usize>,
    /// Keyframe of each path sample.
    path_keyframe: Vec<usize>,
    /// Every integrated scan: stamp and front-end pose.
    trajectory: Vec<(f64, Pose2)>,
    /// An optimisation moved the keyframes since the map last followed them.
    follow_due: bool,
    /// Stamp when the map last followed an optimisation, s.
    last_follow: f64,
    /// Keyframes when the map last followed an optimisation.
    follow_keyframes: usize,
    /// The grid being drawn again from the optimised keyframes, when it is.
    redraw: Option<Redraw>,
}

/// The grid drawn again from the keyframes' scans at their optimised poses, a few keyframes
/// after each scan ([`REDRAW_RAYS_PER_SCAN`]), so that no scan waits for the whole map to be
/// redrawn. The live grid serves meanwhile; the map follows the optimisation (the grid,
/// path and regions move together) when the last keyframe is drawn.
#[derive(Debug, Clone)]
struct Redraw {
    grid: OccupancyGrid,
    /// The pose each keyframe is drawn at: the optimised ones when it started, then those of
    /// the keyframes added since.
    poses: Vec<Pose2>,
    /// Keyframes drawn so far.
    drawn: usize,
}

/// Beams of keyframes a redraw draws after each scan: 166 of ACES's keyframes (361 beams
/// each), up to 26 ms of one core with 20 cm cells and 10 m of range, where redrawing its
/// whole map at once took up to 69 ms, and that grows with the map.
const REDRAW_RAYS_PER_SCAN: usize = 60_000;

/// Bag seconds between two rebuilds of the map after optimisations: while a loop is being
/// closed the graph moves every few keyframes, and redrawing the grid each time would cost
/// more than the SLAM itself ...
const FOLLOW_PERIOD_S: f64 = 5.0;
/// ... and a rebuild (every keyframe drawn again) waits until the keyframes grew by this
/// fraction since the last, so that all rebuilds together draw each keyframe at most about
/// `1 + 1 / FOLLOW_GROWTH` times however long the run.
const FOLLOW_GROWTH: f64 = 0.125;

/// What the SLAM made of one planar scan.
struct SlamStep {
    pose: Isometry3<f64>,
    keyframe: bool,
    matched: bool,
}

#[derive(Debug, Clone)]
struct KeptScan {
    angle_min: f32,
    angle_increment: f32,
    range_min: f32,
    range_max: f32,
    ranges: Vec<f32>,
}

/// A cached scan-matching likelihood window.
#[derive(Debug, Clone)]
struct Field {
    origin: (i32, i32),
    n: usize,
    values: Vec<f32>,
    center: (f64, f64),
    scans: usize,
    max: f64,
}

/// After a relocation, nodes of different visits closer than this many spacings merge.
const REVISIT_MERGE: f64 = 0.9;

const BINS: usize = 1440;
/// A path sample at least this old (s) ...
const REVISIT_AGE: f64 = 60.0;
/// ... within this distance (m) of the robot means the robot re-drives known ground.
const REVISIT_RADIUS: f64 = 1.0;

impl UgvMapper {
    /// A mapper with `profile` (validated here); with the profile's `slam` settings, laser
    /// scans are posed by the 2D SLAM (see [`UgvMapper::enable_slam`]).
    pub fn new(profile: RobotProfile) -> Result<Self, UgvError> {
        profile.validate().map_err(|problem| UgvError::Profile {
            origin: "profile".into(),
            problem,
        })?;
        Ok(UgvMapper {
            grid: OccupancyGrid::new(profile.cell_size, profile.tile_cells, profile.max_tiles),
            graph: RegionGraph::new(profile.node_spacing),
            ground: GroundSegmenter::new(profile.ground.clone()),
            labels: GroundLabels::default(),
            map: SemanticMap::new(),
            published_nodes: BTreeMap::new(),
            published_edges: BTreeSet::new(),
            published_location: None,
            robot_node: None,
            seq: 0,
            last_stamp: None,
            last_raw: None,
            correction: Isometry3::identity(),
            robot: None,
            last_update: f64::NEG_INFINITY,
            last_publish: f64::NEG_INFINITY,
            path: Vec::new(),
            path_buckets: std::collections::HashMap::new(),
            repaired: 0,
            stats: MapperStats::default(),
            bins: vec![(f32::INFINITY, 0.0); BINS],
            field: None,
            slam: None,
            relocation: None,
            profile,
        })
        .and_then(|mut m| {
            if let Some(params) = m.profile.slam.clone() {
                m.enable_slam(params)?;
            }
            Ok(m)
        })
    }

    /// Maps planar scans with 2D SLAM (`params`): poses from scan-to-submap matching and
    /// loop closure instead of the odometry (and instead of the grid scan matching of
    /// `scan_matching`); the grid, the driven path and the regions follow each optimisation
    /// of the graph.
    pub fn with_slam(mut self, params: SlamParams) -> Result<Self, UgvError> {
        self.enable_slam(params)?;
        Ok(self)
    }

    /// [`UgvMapper::with_slam`] on a mapper in place; call it before the first scan.
    pub fn enable_slam(&mut self, params: SlamParams) -> Result<(), UgvError> {
        if self.stats.scans > 0 {
            return Err(UgvError::Profile {
                origin: "slam".into(),
                problem: format!(
                    "enabled after {} scans; enable it before the first",
                    self.stats.scans
                ),
            });
        }
        let slam = Slam2d::new(params).map_err(|e| UgvError::Profile {
            origin: "slam".into(),
            problem: e.to_string(),
        })?;
        self.slam = Some(SlamState {
            slam,
            scans: Vec::new(),
            used: Vec::new(),
            placed: Vec::new(),
            anchors: std::collections::HashMap::new(),
            path_keyframe: Vec::new(),
            trajectory: Vec::new(),
            follow_due: false,
            redraw: None,
            last_follow: f64::NEG_INFINITY,
            follow_keyframes: 0,
        });
        Ok(())
    }

    /// How the SLAM's optimisations since the last call moved the map frame (`None`: none
    /// ran): what the caller placed in the map frame from the robot's view (objects) follows
    /// it, as the regions and the path here do. Taken after every scan, it moves each thing
    /// placed before it once.
    pub fn take_relocation(&mut self) -> Option<Relocation> {
        self.relocation.take()
    }

    /// The SLAM's counters, when it runs.
    pub fn slam_stats(&self) -> Option<&SlamStats> {
        self.slam.as_ref().map(|s| s.slam.stats())
    }

    /// How long the SLAM's loop-closure searches took beside it, when SLAM runs.
    pub fn slam_search_timing(&self) -> Option<super::slam::SearchTiming> {
        self.slam.as_ref().map(|s| s.slam.search_timing())
    }

    /// Every loop closure that passed the scan checks (accepted or not), when SLAM runs.
    pub fn loop_closures(&self) -> &[LoopClosure] {
        self.slam.as_ref().map_or(&[], |s| s.slam.closures())
    }

    /// Every integrated scan's sensor pose (stamp, pose in the map frame), with SLAM's
    /// latest optimisation applied; without SLAM, the driven path's samples.
    pub fn trajectory(&self) -> Vec<(f64, Pose2)> {
        match &self.slam {
            Some(s) => s
                .trajectory
                .iter()
                .map(|(t, local)| (*t, s.slam.optimized_pose(*t, local)))
                .collect(),
            None => self
                .path
                .iter()
                .map(|p| (p.stamp, Pose2::new(p.pos.0, p.pos.1, p.yaw)))
                .collect(),
        }
    }

    /// The profile.
    pub fn profile(&self) -> &RobotProfile {
        &self.profile
    }
    /// The occupancy grid.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }
    /// The region graph.
    pub fn graph(&self) -> &RegionGraph {
        &self.graph
    }
    /// The map as published so far (every emitted batch applied).
    pub fn map(&self) -> &SemanticMap {
        &self.map
    }
    /// The driven path, one sample per 0.1 m (jumps removed).
    pub fn path(&self) -> &[PathSample] {
        &self.path
    }
    /// Counters.
    pub fn stats(&self) -> &MapperStats {
        &self.stats
    }
    /// `map ← odom`: the correction the mapper applies to the odometry (scan matching, odometry
    /// jumps, and with SLAM the latest planar scan's optimised pose); identity until one.
    /// A pose in the odometry frame times this is in the frame of the map's regions.
    pub fn map_from_odom(&self) -> Isometry3<f64> {
        self.correction
    }

    /// The robot's position in the map frame (the corrected odometry, jumps removed), once a
    /// scan was integrated.
    pub fn robot_position(&self) -> Option<(f64, f64)> {
        self.robot
    }

    /// Name of region `id`: `<robot>_region_<id>`.
    pub fn region_name(&self, id: u32) -> String {
        format!("{}_region_{id}", self.profile.robot)
    }

    /// Integrates one scan taken at `stamp` (s) with the sensor at `odom_from_sensor`.
    /// Returns the warnings; a scan with a bad pose or stamp is skipped whole.
    pub fn add_scan(
        &mut self,
        stamp: f64,
        odom_from_sensor: &Isometry3<f64>,
        scan: ScanData<'_>,
    ) -> Vec<MapWarning> {
        let mut warnings = Vec::new();
        let t = odom_from_sensor.translation.vector;
        let q = odom_from_sensor.rotation;
        if !(stamp.is_finite()
            && t.iter().all(|v| v.is_finite())
            && q.coords.iter().all(|v| v.is_finite()))
        {
            warnings.push(MapWarning::BadPose);
            return self.skip(warnings);
        }
        if let Some(prev) = self.last_stamp
            && stamp < prev
        {
            warnings.push(MapWarning::TimeBackwards {
                previous: prev,
                now: stamp,
            });
            return self.skip(warnings);
        }
        if let Some(w) = self.bridge_odometry_jump(stamp, odom_from_sensor) {
            warnings.push(w);
        }
        self.last_raw = Some(*odom_from_sensor);
        self.last_stamp = Some(stamp);
        let mut pose = self.correction * odom_from_sensor;
        let mut integrate = true;
        if let ScanData::Planar {
            angle_min,
            angle_increment,
            range_min,
            range_max,
            ranges,
        } = scan
            && let Some(step) = self.slam_step(
                stamp,
                // The raw odometry: what looks like a jump (a fast turn between two sparse
                // odometry messages, e.g. aces.mcap at 543 s) is motion the scans agree with.
                odom_from_sensor,
                KeptScan {
                    angle_min,
                    angle_increment,
                    range_min,
                    range_max,
                    ranges: Vec::new(),
                },
                ranges,
            )
        {
            pose = step.pose;
            // The SLAM's `map ← odom`: what other scans and the camera's objects are posed
            // with until the next planar scan.
            self.correction = pose * odom_from_sensor.inverse();
            self.stats.matched += usize::from(step.matched);
            // Only keyframes are drawn (a robot standing still adds no evidence).
            integrate = step.keyframe;
            if self.follow_due(stamp) {
                self.start_redraw();
            }
        }
        if let ScanData::Planar {
            angle_min,
            angle_increment,
            range_min,
            range_max,
            ranges,
        } = scan
            && self.slam.is_none()
            && self.profile.scan_matching
            && self.stats.scans >= 10
            && let Some(delta) = self.match_planar(
                &pose,
                angle_min,
                angle_increment,
                range_min,
                range_max,
                ranges,
            )
        {
            pose = delta * pose;
            self.correction = delta * self.correction;
            self.stats.matched += 1;
        }
        let origin = (pose.translation.vector.x, pose.translation.vector.y);
        let used = match scan {
            _ if !integrate => true,
            ScanData::Planar {
                angle_min,
                angle_increment,
                range_min,
                range_max,
                ranges,
            } => self.integrate_planar(
                &pose,
                angle_min,
                angle_increment,
                range_min,
                range_max,
                ranges,
                &mut warnings,
            ),
            ScanData::Cloud {
                points,
                sensor_height,
            } => self.integrate_cloud(&pose, points, sensor_height, &mut warnings),
        };
        if !used {
            warnings.push(MapWarning::EmptyScan);
        }
        self.redraw_step(REDRAW_RAYS_PER_SCAN);
        // The robot's footprint is free whatever was drawn there, and stays free (traversed).
        self.clear_footprint(origin);
        self.robot = Some(origin);
        self.sample_path(stamp, origin, pose.rotation.euler_angles().2);
        self.grid.evict_far_from(origin.0, origin.1);
        self.stats.scans += 1;
        self.stats.warnings += warnings.len();
        if stamp - self.last_update >= self.profile.update_period {
            self.update_graph(stamp);
        }
        warnings
    }

    /// An odometry jump since the last scan (faster than the robot can go, or turning more
    /// than 90° between scans) is bridged: the correction changes so that the corrected pose
    /// continues from the last one. Returns the warning when there was one.
    fn bridge_odometry_jump(
        &mut self,
        stamp: f64,
        odom_from_sensor: &Isometry3<f64>,
    ) -> Option<MapWarning> {
        let (prev_raw, prev_stamp) = (self.last_raw?, self.last_stamp?);
        let dt = stamp - prev_stamp;
        let step = prev_raw.inverse() * odom_from_sensor;
        let d = step.translation.vector.xy().norm();
        let yaw = step.rotation.euler_angles().2.abs();
        if d > self.profile.max_speed * dt.max(0.05) + 0.5 || yaw > 3.0 * dt.max(0.05) + 0.5 {
            let prev_corrected = self.correction * prev_raw;
            self.correction = prev_corrected * odom_from_sensor.inverse();
            return Some(MapWarning::OdometryJump {
                distance: d,
                yaw,
                dt,
            });
        }
        None
    }

    /// A driven-path sample at `origin` once the robot moved 0.1 m from the last one
    /// (indexed by its 1 m bucket, and tied to the SLAM's newest keyframe).
    fn sample_path(&mut self, stamp: f64, origin: (f64, f64), yaw: f64) {
        if self
            .path
            .last()
            .is_some_and(|s| (s.pos.0 - origin.0).hypot(s.pos.1 - origin.1) < 0.1)
        {
            return;
        }
        let key = (origin.0.floor() as i32, origin.1.floor() as i32);
        self.path_buckets
            .entry(key)
            .or_default()
            .push(self.path.len() as u32);
        self.path.push(PathSample {
            stamp,
            pos: origin,
            yaw,
        });
        if let Some(st) = self.slam.as_mut() {
            st.path_keyframe
                .push(st.slam.keyframes().len().saturating_sub(1));
        }
    }

    /// The SLAM's pose for a planar scan (`odom`: the raw odometry pose), and
    /// whether it became a keyframe (its scan is kept) and moved the graph; `None` without
    /// SLAM or when the SLAM failed (the odometry pose is used then).
    fn slam_step(
        &mut self,
        stamp: f64,
        odom: &Isometry3<f64>,
        mut kept: KeptScan,
        ranges: &[f32],
    ) -> Option<SlamStep> {
        let st = self.slam.as_mut()?;
        if !(kept.angle_min.is_finite() && kept.angle_increment.is_finite()) {
            return None;
        }
        let pts: Vec<(f64, f64)> = ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r >= kept.range_min && **r < kept.range_max)
            .map(|(k, &r)| {
                let a = (kept.angle_min + kept.angle_increment * k as f32) as f64;
                (r as f64 * a.cos(), r as f64 * a.sin())
            })
            .collect();
        let matched_before = st.slam.stats().matched;
        let u = st
            .slam
            .add_scan(stamp, Some(Pose2::from_isometry(odom)), &pts)
            .ok()?;
        st.trajectory.push((stamp, u.local));
        if let Some(k) = u.keyframe {
            kept.ranges = ranges.to_vec();
            st.scans.push(kept);
            st.used.push(st.slam.keyframe_poses()[k]);
            st.placed.push(st.slam.keyframe_poses()[k]);
        }
        let matched = st.slam.stats().matched > matched_before;
        if u.optimized {
            self.optimised();
        }
        let mut pose = u.pose.to_isometry();
        pose.translation.vector.z = odom.translation.vector.z;
        Some(SlamStep {
            pose,
            keyframe: u.keyframe.is_some(),
            matched,
        })
    }

    /// After an optimisation of the SLAM graph: the map is to follow it, and what was placed
    /// from the robot's view is to move with it ([`UgvMapper::take_relocation`]).
    fn optimised(&mut self) {
        let Some(st) = self.slam.as_mut() else {
            return;
        };
        st.follow_due = true;
        let after = st.slam.keyframe_poses().to_vec();
        let before = std::mem::replace(&mut st.placed, after.clone());
        let stamps = st.slam.keyframes().iter().map(|k| k.stamp).collect();
        self.relocation = Some(match self.relocation.take() {
            Some(r) => r.then(stamps, before, after),
            None => Relocation::new(stamps, before, after),
        });
    }

    /// Whether the map should follow the optimised keyframes now: an optimisation moved them,
    /// `FOLLOW_PERIOD_S` passed since the last time and the keyframes grew by
    /// `FOLLOW_GROWTH` (marks it done).
    fn follow_due(&mut self, stamp: f64) -> bool {
        let Some(st) = self.slam.as_mut() else {
            return false;
        };
        let keyframes = st.slam.keyframes().len();
        let grown = (keyframes - st.follow_keyframes.min(keyframes)) as f64;
        if !st.follow_due
            || st.redraw.is_some()
            || stamp - st.last_follow < FOLLOW_PERIOD_S
            || grown < FOLLOW_GROWTH * st.follow_keyframes as f64
        {
            return false;
        }
        st.follow_due = false;
        st.last_follow = stamp;
        st.follow_keyframes = keyframes;
        true
    }

    /// Anchors the regions that have no keyframe yet to the newest one.
    fn anchor_new_regions(&mut self) {
        let Some(st) = self.slam.as_mut() else {
            return;
        };
        let Some(k) = st.slam.keyframes().len().checked_sub(1) else {
            return;
        };
        st.anchors
            .retain(|id, _| self.graph.nodes().contains_key(id));
        for id in self.graph.nodes().keys() {
            st.anchors.entry(*id).or_insert(k);
        }
    }

    /// Starts moving the map with the optimised keyframes ([`Redraw`]); `false` (nothing to
    /// do) when no keyframe moved by half a cell since the map last followed them.
    fn start_redraw(&mut self) -> bool {
        let cell = self.grid.cell_size();
        let reach = self.profile.max_range;
        let grid = || {
            OccupancyGrid::new(
                self.profile.cell_size,
                self.profile.tile_cells,
                self.profile.max_tiles,
            )
        };
        let Some(st) = self.slam.as_mut() else {
            return false;
        };
        let poses = st.slam.keyframe_poses().to_vec();
        let moved = st
            .used
            .iter()
            .zip(&poses)
            .map(|(a, b)| a.dist(b) + reach * super::slam::pose::wrap(a.th - b.th).abs())
            .fold(0.0f64, f64::max);
        if moved < 0.5 * cell {
            return false;
        }
        st.redraw = Some(Redraw {
            grid: grid(),
            poses,
            drawn: 0,
        });
        true
    }

    /// Draws the running redraw's next keyframes, about `rays` beams of them, and moves the
    /// map once every keyframe is drawn. Keyframes added while it runs are drawn where the
    /// live grid drew them.
    fn redraw_step(&mut self, rays: usize) {
        // Most scans: nothing to redraw.
        if self.slam.as_ref().is_none_or(|st| st.redraw.is_none()) {
            return;
        }
        let Some(mut st) = self.slam.take() else {
            return;
        };
        let Some(mut redraw) = st.redraw.take() else {
            self.slam = Some(st);
            return;
        };
        std::mem::swap(&mut self.grid, &mut redraw.grid);
        let mut ignored = Vec::new();
        let mut drawn_rays = 0;
        while redraw.drawn < st.scans.len() && drawn_rays < rays {
            let k = redraw.drawn;
            if k == redraw.poses.len() {
                redraw.poses.push(st.used[k]);
            }
            let scan = &st.scans[k];
            self.integrate_planar(
                &redraw.poses[k].to_isometry(),
                scan.angle_min,
                scan.angle_increment,
                scan.range_min,
                scan.range_max,
                &scan.ranges,
                &mut ignored,
            );
            drawn_rays += scan.ranges.len().max(1);
            redraw.drawn += 1;
        }
        std::mem::swap(&mut self.grid, &mut redraw.grid);
        if redraw.drawn < st.scans.len() {
            st.redraw = Some(redraw);
            self.slam = Some(st);
        } else {
            self.slam = Some(st);
            self.follow_redraw(redraw);
        }
    }

    /// Moves the map with a finished redraw: each path sample and region keeps its offset from
    /// its keyframe, the redrawn grid replaces the live one, regions brought together at one
    /// place merge, and what the new grid contradicts goes.
    fn follow_redraw(&mut self, redraw: Redraw) {
        self.anchor_new_regions();
        let Some(mut st) = self.slam.take() else {
            return;
        };
        let Redraw { grid, poses, .. } = redraw;
        let old = std::mem::replace(&mut st.used, poses);
        let new = &st.used;
        let shift = |k: usize, p: (f64, f64)| new[k].apply(old[k].inverse().apply(p));
        for (s, &k) in self.path.iter_mut().zip(&st.path_keyframe) {
            s.pos = shift(k, s.pos);
            s.yaw = super::slam::pose::wrap(s.yaw + new[k].th - old[k].th);
        }
        self.path_buckets.clear();
        for (i, s) in self.path.iter().enumerate() {
            let key = (s.pos.0.floor() as i32, s.pos.1.floor() as i32);
            self.path_buckets.entry(key).or_default().push(i as u32);
        }
        let moves: Vec<(u32, (f64, f64))> = self
            .graph
            .nodes()
            .iter()
            .map(|(&id, r)| (id, shift(st.anchors.get(&id).copied().unwrap_or(0), r.pos)))
            .collect();
        self.stats.moved += self.graph.relocate(&moves);
        self.grid = grid;
        let samples: Vec<(f64, f64)> = self.path.iter().map(|s| s.pos).collect();
        for at in samples {
            self.clear_footprint(at);
        }
        if let Some(last) = new.last() {
            self.grid.evict_far_from(last.x, last.y);
        }
        self.slam = Some(st);
        self.stats.relocations += 1;
        self.settle_regions();
    }

    /// After a relocation, over the whole grid: regions closer than half the spacing with a
    /// clear segment between them merge, then nodes in and edges across occupied cells go.
    fn settle_regions(&mut self) {
        let Some((lo, hi)) = self.grid.bounds() else {
            return;
        };
        let (w, h) = ((hi.0 - lo.0 + 1) as usize, (hi.1 - lo.1 + 1) as usize);
        if w * h > 16 << 20 {
            return;
        }
        let view = self.grid.view(lo, w, h);
        let p = self.placement();
        let mut st = super::regions::UpdateStats::default();
        let mut merged = self
            .graph
            .merge_close(&view, 0.5 * p.spacing, 0.5 * p.radius, &mut st);
        merged.extend(self.graph.merge_revisits(
            &view,
            REVISIT_MERGE * p.spacing,
            0.5 * p.radius,
            &mut st,
        ));
        self.follow_merges(&merged);
        let ids: Vec<u32> = self.graph.nodes().keys().copied().collect();
        self.graph.check(&view, &ids, &p, true, &mut st);
        self.stats.removed += st.removed;
        if let Some(id) = self.robot_node
            && !self.graph.nodes().contains_key(&id)
        {
            self.robot_node = None;
        }
    }

    /// Counts the `(kept, removed)` merges and moves the robot's node along them (in order:
    /// a kept node may itself have merged later).
    fn follow_merges(&mut self, merged: &[(u32, u32)]) {
        self.stats.merged += merged.len();
        if let Some(mut now) = self.robot_node {
            for &(keep, gone) in merged {
                if gone == now {
                    now = keep;
                }
            }
            self.robot_node = Some(now);
        }
    }

    fn skip(&mut self, warnings: Vec<MapWarning>) -> Vec<MapWarning> {
        self.stats.skipped += 1;
        self.stats.warnings += warnings.len();
        warnings
    }

    fn clear_footprint(&mut self, at: (f64, f64)) {
        let r = self.profile.footprint_radius;
        let c = self.grid.cell_size();
        let k = (r / c).ceil() as i32;
        let cc = self.grid.cell_of(at.0, at.1);
        for dy in -k..=k {
            for dx in -k..=k {
                let cell = (cc.0 + dx, cc.1 + dy);
                let (x, y) = self.grid.center_of(cell);
                if (x - at.0).hypot(y - at.1) <= r {
                    self.grid.force_free(cell, -20);
                    self.grid.mark_traversed(cell);
                }
            }
        }
    }

    /// The correction (about the sensor) that best aligns the scan's hits with the grid's
    /// obstacles, searched over ±0.15 m and ±2° then refined; `None` when the grid holds too
    /// little to match against or no candidate is clearly better than no correction.
    fn match_planar(
        &mut self,
        pose: &Isometry3<f64>,
        angle_min: f32,
        inc: f32,
        range_min: f32,
        range_max: f32,
        ranges: &[f32],
    ) -> Option<Isometry3<f64>> {
        if !(angle_min.is_finite() && inc.is_finite()) {
            return None;
        }
        let max = self.profile.max_range.min(range_max as f64);
        let pts: Vec<(f64, f64)> = ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| {
                r.is_finite() && **r >= range_min && (**r as f64) < max && **r < range_max
            })
            .map(|(k, &r)| {
                let a = (angle_min + inc * k as f32) as f64;
                let v = pose.rotation * Vector3::new(r as f64 * a.cos(), r as f64 * a.sin(), 0.0);
                (v.x, v.y)
            })
            .collect();
        if pts.len() < 20 {
            return None;
        }
        let c = self.grid.cell_size();
        let o = (pose.translation.vector.x, pose.translation.vector.y);
        // The likelihood field is rebuilt when the robot left its centre by a metre, or
        // after 10 scans (it changes slowly).
        let stale = self.field.as_ref().is_none_or(|f| {
            f.scans >= 10 || (f.center.0 - o.0).hypot(f.center.1 - o.1) > 1.0 || f.max != max
        });
        if stale {
            let half = max + 1.5;
            let n = (2.0 * half / c).ceil() as usize;
            let origin = self.grid.cell_of(o.0 - half, o.1 - half);
            self.field = Some(Field {
                origin,
                n,
                values: self.grid.likelihood(origin, n, n),
                center: o,
                scans: 0,
                max,
            });
        }
        let f = self.field.as_mut().expect("just built");
        f.scans += 1;
        let (origin, n, field) = (f.origin, f.n, &f.values);
        let (x0, y0) = (origin.0 as f64 * c, origin.1 as f64 * c);
        let score = |dx: f64, dy: f64, dth: f64| -> f64 {
            let (s, co) = dth.sin_cos();
            let mut sum = 0.0f32;
            for &(px, py) in &pts {
                let x = co * px - s * py + o.0 + dx;
                let y = s * px + co * py + o.1 + dy;
                let (i, j) = (((x - x0) / c) as isize, ((y - y0) / c) as isize);
                if i >= 0 && j >= 0 && (i as usize) < n && (j as usize) < n {
                    sum += field[j as usize * n + i as usize];
                }
            }
            sum as f64
        };
        let base = score(0.0, 0.0, 0.0);
        if base < 0.2 * pts.len() as f64 {
            return None; // too little known around to match against
        }
        let mut best = (base, 0.0, 0.0, 0.0);
        let search =
            |best: &mut (f64, f64, f64, f64), step_xy: f64, k_xy: i32, step_th: f64, k_th: i32| {
                let (_, bx, by, bt) = *best;
                for it in -k_th..=k_th {
                    for ix in -k_xy..=k_xy {
                        for iy in -k_xy..=k_xy {
                            let (dx, dy, dt) = (
                                bx + ix as f64 * step_xy,
                                by + iy as f64 * step_xy,
                                bt + it as f64 * step_th,
                            );
                            let sc = score(dx, dy, dt);
                            if sc > best.0 + 1e-9 {
                                *best = (sc, dx, dy, dt);
                            }
                        }
                    }
                }
            };
        search(&mut best, 0.05, 3, 1f64.to_radians(), 2);
        search(&mut best, 0.02, 1, 0.4f64.to_radians(), 1);
        // Only a clear improvement moves the pose (corridors leave one direction free).
        if best.0 < base + 0.03 * pts.len() as f64 {
            return None;
        }
        let (_, dx, dy, dt) = best;
        let about = Isometry3::translation(o.0, o.1, 0.0);
        let rot = Isometry3::rotation(Vector3::new(0.0, 0.0, dt));
        Some(Isometry3::translation(dx, dy, 0.0) * about * rot * about.inverse())
    }

    #[allow(clippy::too_many_arguments)]
    fn integrate_planar(
        &mut self,
        pose: &Isometry3<f64>,
        angle_min: f32,
        inc: f32,
        range_min: f32,
        range_max: f32,
        ranges: &[f32],
        warnings: &mut Vec<MapWarning>,
    ) -> bool {
        let max = (self.profile.max_range as f32).min(if range_max > 0.0 {
            range_max
        } else {
            f32::INFINITY
        });
        let o = (pose.translation.vector.x, pose.translation.vector.y);
        let mut bad = 0;
        let mut used = false;
        if !(angle_min.is_finite() && inc.is_finite()) {
            warnings.push(MapWarning::NonFinitePoints {
                count: ranges.len(),
            });
            return false;
        }
        for (k, &r) in ranges.iter().enumerate() {
            if r.is_nan() || r == f32::NEG_INFINITY {
                bad += 1;
                continue;
            }
            if r < range_min.max(0.0) {
                continue;
            }
            // No return (at or past range_max), or past our range: free space only.
            let (hit, rr) = if r >= range_max || r.is_infinite() || r > max {
                (false, max)
            } else {
                (true, r)
            };
            let a = angle_min + inc * k as f32;
            let p = pose * Point3::new((rr * a.cos()) as f64, (rr * a.sin()) as f64, 0.0);
            self.grid.cast(o, (p.x, p.y), hit);
            used = true;
        }
        if bad > 0 {
            warnings.push(MapWarning::NonFinitePoints { count: bad });
        }
        used
    }

    fn integrate_cloud(
        &mut self,
        pose: &Isometry3<f64>,
        points: &[[f32; 3]],
        sensor_height: Option<f64>,
        warnings: &mut Vec<MapWarning>,
    ) -> bool {
        // Gravity-aligned, sensor at the origin.
        let r: UnitQuaternion<f64> = pose.rotation;
        let m = r.to_rotation_matrix();
        let m = m.matrix();
        let level: Vec<[f32; 3]> = points
            .iter()
            .map(|p| {
                let v = m * Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                [v.x as f32, v.y as f32, v.z as f32]
            })
            .collect();
        // A height set in the profile wins over the one from the transforms.
        let sh = if self.profile.sensor_height > 0.0 {
            Some(self.profile.sensor_height)
        } else {
            sensor_height
        };
        let mut labels = std::mem::take(&mut self.labels);
        self.ground.segment(&level, sh, &mut labels);
        if labels.non_finite > 0 {
            warnings.push(MapWarning::NonFinitePoints {
                count: labels.non_finite,
            });
        }
        let o = (pose.translation.vector.x, pose.translation.vector.y);
        let max = self.profile.max_range as f32;
        let (hmin, hmax) = (
            self.profile.obstacle_min_height as f32,
            self.profile.obstacle_max_height as f32,
        );
        // Virtual scan: nearest obstacle and farthest ground per bearing.
        self.bins.fill((f32::INFINITY, 0.0));
        let mut obstacles = Vec::new();
        let mut ground_cells = Vec::new();
        let mut any = false;
        for (k, p) in level.iter().enumerate() {
            let h = labels.height[k];
            if !h.is_finite() {
                continue;
            }
            let d = (p[0] * p[0] + p[1] * p[1]).sqrt();
            if d > max || d < self.profile.ground.min_range as f32 {
                continue;
            }
            any = true;
            let b = (((p[1].atan2(p[0]) + std::f32::consts::PI) / std::f32::consts::TAU)
                * BINS as f32) as usize
                % BINS;
            if labels.ground[k] {
                self.stats.ground_points += 1;
                self.bins[b].1 = self.bins[b].1.max(d);
                ground_cells.push((o.0 + p[0] as f64, o.1 + p[1] as f64));
            } else if h >= hmin && h <= hmax {
                self.bins[b].0 = self.bins[b].0.min(d);
                obstacles.push((o.0 + p[0] as f64, o.1 + p[1] as f64));
            }
        }
        self.stats.cloud_points += points.len();
        for (b, &(obs, gmax)) in self.bins.iter().enumerate() {
            let reach = obs.min(gmax);
            if reach <= 0.0 || !reach.is_finite() {
                continue;
            }
            let a = (b as f32 + 0.5) / BINS as f32 * std::f32::consts::TAU - std::f32::consts::PI;
            let end = (
                o.0 + (reach * a.cos()) as f64,
                o.1 + (reach * a.sin()) as f64,
            );
            self.grid.cast(o, end, false);
        }
        for g in ground_cells {
            let c = self.grid.cell_of(g.0, g.1);
            self.grid.update(c, super::grid::MISS);
        }
        for ob in obstacles {
            let c = self.grid.cell_of(ob.0, ob.1);
            self.grid.update(c, super::grid::HIT);
        }
        self.labels = labels;
        any
    }

    fn placement(&self) -> PlacementParams {
        PlacementParams {
            radius: self.profile.footprint_radius,
            spacing: self.profile.node_spacing,
            place_range: self.profile.place_range,
        }
    }

    fn update_graph(&mut self, stamp: f64) {
        let Some(robot) = self.robot else {
            return;
        };
        self.last_update = stamp;
        let p = self.placement();
        let half = p.place_range + 2.5 * p.spacing + p.radius + 1.0;
        let c = self.grid.cell_size();
        let n = (2.0 * half / c).ceil() as usize;
        let origin = self.grid.cell_of(robot.0 - half, robot.1 - half);
        let view = self.grid.view(origin, n, n);
        let revisit = self.revisiting(robot, stamp);
        let (mut st, node) = self
            .graph
            .update(&view, robot, stamp, self.robot_node, revisit, &p);
        self.robot_node = node.or(self
            .robot_node
            .filter(|id| self.graph.nodes().contains_key(id)));
        // The path driven since the last update stays covered and connected.
        let from = self.repaired.saturating_sub(1);
        let samples = self.path_tuples(from);
        self.graph.repair_path(
            &view,
            &samples,
            super::regions::LOCAL_SEARCH,
            0.5 * p.radius,
            &p,
            &mut st,
        );
        self.repaired = self.path.len();
        self.anchor_new_regions();
        self.stats.updates += 1;
        self.stats.placed += st.added;
        self.stats.moved += st.moved;
        self.stats.removed += st.removed;
    }

    /// `true` when the robot at `at` re-drives ground it drove before: a path sample at
    /// least `REVISIT_AGE` older lies within `REVISIT_RADIUS`.
    fn revisiting(&self, at: (f64, f64), stamp: f64) -> bool {
        let key = (at.0.floor() as i32, at.1.floor() as i32);
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                self.path_buckets
                    .get(&(key.0 + dx, key.1 + dy))
                    .is_some_and(|v| {
                        v.iter().any(|&i| {
                            let s = &self.path[i as usize];
                            s.stamp <= stamp - REVISIT_AGE
                                && (s.pos.0 - at.0).hypot(s.pos.1 - at.1) <= REVISIT_RADIUS
                        })
                    })
            })
        })
    }

    fn path_tuples(&self, from: usize) -> Vec<(f64, f64, f64)> {
        self.path[from.min(self.path.len())..]
            .iter()
            .map(|s| (s.pos.0, s.pos.1, s.stamp))
            .collect()
    }

    /// The final pass over the whole grid in memory (up to 64 M cells): what later evidence
    /// contradicts moves or goes (nodes in, and edges across, occupied cells), then the
    /// whole driven path is covered and joined again (`RegionGraph::repair_path`), and
    /// components are joined where a clear segment allows.
    pub fn check_everywhere(&mut self) {
        let Some((lo, hi)) = self.grid.bounds() else {
            return;
        };
        let (w, h) = ((hi.0 - lo.0 + 1) as usize, (hi.1 - lo.1 + 1) as usize);
        if w * h > 64 << 20 {
            return;
        }
        let view = self.grid.view(lo, w, h);
        let mut st = super::regions::UpdateStats::default();
        let p = self.placement();
        if self.slam.is_some() {
            // Visits placed after the last relocation may double older nodes too.
            let merged = self.graph.merge_revisits(
                &view,
                REVISIT_MERGE * p.spacing,
                0.5 * p.radius,
                &mut st,
            );
            self.follow_merges(&merged);
        }
        let ids: Vec<u32> = self.graph.nodes().keys().copied().collect();
        // Checked at the published positions (1 cm), so "no edge crosses an occupied cell"
        // holds for the map as sent, and driven edges may then keep no clearance at all.
        self.graph.round_positions(100.0);
        self.graph.check(&view, &ids, &p, true, &mut st);
        let samples = self.path_tuples(0);
        self.graph
            .repair_path(&view, &samples, usize::MAX, 0.0, &p, &mut st);
        self.graph.join_components(&view, &p, &mut st);
        self.stats.islands_removed += self.graph.prune_islands(&mut st);
        self.graph.round_positions(100.0);
        let ids: Vec<u32> = self.graph.nodes().keys().copied().collect();
        self.graph.check(&view, &ids, &p, true, &mut st);
        self.stats.placed += st.added;
        self.stats.moved += st.moved;
        self.stats.removed += st.removed;
        if let Some(id) = self.robot_node
            && !self.graph.nodes().contains_key(&id)
        {
            self.robot_node = None;
        }
        self.anchor_new_regions();
    }

    /// The batch of changes since the last one, when `publish_period` has passed since it
    /// and something changed (no batch is sent for no change).
    pub fn poll(&mut self, stamp: f64) -> Result<Option<DeltaBatch>, UgvError> {
        if stamp - self.last_publish < self.profile.publish_period {
            return Ok(None);
        }
        self.last_publish = stamp;
        self.emit(stamp)
    }

    /// A last graph update and the batch of whatever has not been sent: the SLAM's running
    /// loop-closure search is waited for and its closures added, and the map follows the
    /// optimisations at once.
    pub fn finish(&mut self, stamp: f64) -> Result<Option<DeltaBatch>, UgvError> {
        if let Some(st) = self.slam.as_mut()
            && st.slam.flush().unwrap_or(false)
        {
            self.optimised();
        }
        self.redraw_step(usize::MAX);
        if let Some(st) = self.slam.as_mut()
            && std::mem::take(&mut st.follow_due)
            && self.start_redraw()
        {
            self.redraw_step(usize::MAX);
        }
        self.update_graph(stamp);
        self.check_everywhere();
        self.emit(stamp)
    }

    fn node(&self, id: u32, pos: (f64, f64), first_seen: f64) -> Node {
        let mut n = Node::new(
            self.region_name(id),
            NodeKind::Region,
            Position::xy(pos.0, pos.1),
        );
        n.label = "region".into();
        n.robot = Some(self.profile.robot.clone());
        n.first_seen = Some(first_seen);
        n
    }

    fn emit(&mut self, stamp: f64) -> Result<Option<DeltaBatch>, UgvError> {
        let round = |v: f64| (v * 100.0).round() / 100.0;
        let nodes: BTreeMap<u32, (f64, f64)> = self
            .graph
            .nodes()
            .iter()
            .map(|(&id, r)| (id, (round(r.pos.0), round(r.pos.1))))
            .collect();
        let edges = self.graph.edges();
        let location = self.robot_node.filter(|id| nodes.contains_key(id));
        let removed: Vec<u32> = self
            .published_nodes
            .keys()
            .filter(|id| !nodes.contains_key(id))
            .copied()
            .collect();
        let mut added = Vec::new();
        let mut moved = Vec::new();
        for (&id, &pos) in &nodes {
            match self.published_nodes.get(&id) {
                None => added.push(id),
                Some(&old) if old != pos => moved.push(id),
                _ => {}
            }
        }
        let edge_removals: Vec<(u32, u32)> = self
            .published_edges
            .iter()
            .filter(|e| !edges.contains(e) && nodes.contains_key(&e.0) && nodes.contains_key(&e.1))
            .copied()
            .collect();
        let edge_adds: Vec<(u32, u32)> = edges.difference(&self.published_edges).copied().collect();
        let mut batch = DeltaBatch::new(self.profile.robot.clone(), self.seq + 1, stamp);
        if !edge_removals.is_empty() {
            batch.ops.push(DeltaOp::RemoveConnections(
                edge_removals
                    .iter()
                    .map(|&(a, b)| (self.region_name(a), self.region_name(b)))
                    .collect(),
            ));
        }
        if !removed.is_empty() {
            batch.ops.push(DeltaOp::RemoveNodes(
                removed.iter().map(|&id| self.region_name(id)).collect(),
            ));
        }
        if !added.is_empty() {
            batch.ops.push(DeltaOp::AddNodes(
                added
                    .iter()
                    .map(|&id| self.node(id, nodes[&id], self.graph.nodes()[&id].first_seen))
                    .collect(),
            ));
        }
        if !moved.is_empty() {
            batch.ops.push(DeltaOp::UpdateNodeAttributes(
                moved
                    .iter()
                    .map(|&id| NodeUpdate {
                        name: self.region_name(id),
                        position: Some(Position::xy(nodes[&id].0, nodes[&id].1)),
                        ..NodeUpdate::default()
                    })
                    .collect(),
            ));
        }
        if !edge_adds.is_empty() {
            batch.ops.push(DeltaOp::AddConnections(
                edge_adds
                    .iter()
                    .map(|&(a, b)| Connection::new(self.region_name(a), self.region_name(b)))
                    .collect(),
            ));
        }
        let location_lost = self
            .published_location
            .is_some_and(|id| removed.contains(&id));
        if location != self.published_location || location_lost {
            batch.ops.push(DeltaOp::UpdateRobotLocation {
                robot: None,
                region: location.map(|id| self.region_name(id)),
            });
        }
        if batch.ops.is_empty() {
            return Ok(None);
        }
        // Applied to our own map first: a batch that does not apply is not sent.
        self.map
            .apply(&batch)
            .map_err(|e| UgvError::Batch(e.to_string()))?;
        self.seq += 1;
        self.stats.batches += 1;
        self.published_nodes = nodes;
        self.published_edges = edges;
        self.published_location = location;
        Ok(Some(batch))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: (f64, f64), b: (f64, f64)) -> bool {
        (a.0 - b.0).hypot(a.1 - b.1) < 1e-9
    }

    /// Two optimisations composed into one move a thing placed before both as the two in turn
    /// would, and one placed from a keyframe added between them by the second alone.
    #[test]
    fn relocations_compose_per_keyframe() {
        let p = |x, y, th| Pose2::new(x, y, th);
        let first = Relocation {
            stamps: vec![0.0, 1.0],
            before: vec![p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0)],
            after: vec![p(0.0, 0.0, 0.0), p(1.0, 0.5, 0.1)],
        };
        // Keyframe 2 came after the first optimisation, at the pose it gave.
        let (stamps, before) = (vec![0.0, 1.0, 2.0], {
            let mut b = first.after.clone();
            b.push(p(2.0, 0.6, 0.1));
            b
        });
        let after = vec![p(0.0, 0.0, 0.0), p(1.0, 0.3, 0.05), p(2.1, 0.2, 0.0)];
        let second = Relocation {
            stamps: stamps.clone(),
            before: before.clone(),
            after: after.clone(),
        };
        let both = first.clone().then(stamps, before, after);
        let thing = (1.5, 2.0);
        // Placed at 1.5 s, before both: the first's move, then the second's.
        let in_turn = second.at(1.5).apply(first.at(1.5).apply(thing));
        assert!(close(both.at(1.5).apply(thing), in_turn));
        // Placed at 2.5 s, after the first: the second's move only.
        assert!(close(
            both.at(2.5).apply(thing),
            second.at(2.5).apply(thing)
        ));
        // Placed before the first keyframe: its move.
        assert!(close(both.at(-1.0).apply(thing), thing));
    }
}
