//! 3D LiDAR odometry in the manner of KISS-ICP (Vizzo et al., "KISS-ICP: In Defense of
//! Point-to-Point ICP", RA-L 2023): each scan is voxel-downsampled twice (a map frame at half
//! the voxel size, a registration source at 1.5 voxels), its pose is predicted with a constant
//! velocity model, refined by point-to-point ICP against a local voxel-hash map of recent
//! scans with a Geman-McClure kernel whose scale follows an adaptive threshold, and the map is
//! then extended with the scan and cropped around the sensor.
//!
//! Poses are `odom_from_velodyne`: the sensor frame of each scan in the odometry frame, whose
//! origin is the sensor frame of the first scan.

use foldhash::{HashMap, HashMapExt, HashSet, HashSetExt};
use nalgebra::{
    Isometry3, Matrix3, Matrix3x6, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use bags::PointTable;

/// Errors of the LiDAR odometry.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LidarOdometryError {
    /// A scan with no points at all.
    #[error("scan {scan}: the cloud has no points")]
    EmptyCloud {
        /// Index of the scan in registration order.
        scan: usize,
    },
    /// A cloud that lacks one of the coordinate fields.
    #[error("scan {scan}: the cloud has no `{field}` field (fields: {fields})")]
    MissingField {
        /// Index of the scan in registration order.
        scan: usize,
        /// The missing field (`x`, `y` or `z`).
        field: &'static str,
        /// The fields the cloud has, comma-separated.
        fields: String,
    },
    /// A point with a NaN or infinite coordinate.
    #[error("scan {scan}: point {point} has a non-finite coordinate {xyz:?}")]
    NonFinite {
        /// Index of the scan in registration order.
        scan: usize,
        /// Index of the first such point in the cloud.
        point: usize,
        /// Its coordinates.
        xyz: [f64; 3],
    },
    /// A scan whose points all lie outside the range window.
    #[error(
        "scan {scan}: none of its {points} points lies between {min_range} m and {max_range} m"
    )]
    NothingInRange {
        /// Index of the scan in registration order.
        scan: usize,
        /// How many points the scan had.
        points: usize,
        /// The near limit.
        min_range: f64,
        /// The far limit.
        max_range: f64,
    },
    /// A configuration value out of range.
    #[error("lidar odometry config: {0}")]
    Config(String),
}

/// Parameters; the defaults are KISS-ICP's for a 100 m automotive LiDAR.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarOdometryConfig {
    /// Voxel edge of the local map (m); the scan is downsampled at half and 1.5 times it.
    pub voxel_size: f64,
    /// Points farther than this from the sensor are dropped, and map voxels farther than this
    /// from the current sensor position are removed (m).
    pub max_range: f64,
    /// Points nearer than this are dropped (the vehicle itself) (m).
    pub min_range: f64,
    /// At most this many points are kept per map voxel.
    pub max_points_per_voxel: usize,
    /// The correspondence scale before any motion has been observed (m).
    pub initial_threshold: f64,
    /// Deviations from the prediction below this are not used to adapt the threshold (m).
    pub min_motion: f64,
    /// ICP stops after this many Gauss-Newton steps.
    pub max_iterations: usize,
    /// ICP stops when a step's norm falls below this.
    pub convergence: f64,
}

impl Default for LidarOdometryConfig {
    fn default() -> Self {
        LidarOdometryConfig {
            voxel_size: 1.0,
            max_range: 100.0,
            min_range: 0.0,
            max_points_per_voxel: 20,
            initial_threshold: 2.0,
            min_motion: 0.1,
            max_iterations: 500,
            convergence: 1e-4,
        }
    }
}

impl LidarOdometryConfig {
    fn check(&self) -> Result<(), LidarOdometryError> {
        let positive = [
            ("voxel_size", self.voxel_size),
            ("max_range", self.max_range),
            ("initial_threshold", self.initial_threshold),
            ("convergence", self.convergence),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(LidarOdometryError::Config(format!(
                    "{name} must be a positive number, got {v}"
                )));
            }
        }
        if !(self.min_range.is_finite() && self.min_range >= 0.0 && self.min_range < self.max_range)
        {
            return Err(LidarOdometryError::Config(format!(
                "min_range must lie in [0, max_range = {}), got {}",
                self.max_range, self.min_range
            )));
        }
        if !(self.min_motion.is_finite() && self.min_motion >= 0.0) {
            return Err(LidarOdometryError::Config(format!(
                "min_motion must be a non-negative number, got {}",
                self.min_motion
            )));
        }
        if self.max_points_per_voxel == 0 || self.max_iterations == 0 {
            return Err(LidarOdometryError::Config(
                "max_points_per_voxel and max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// The `x y z` of every point of `table`, checked: the fields must exist and every
/// coordinate must be finite.
pub fn points_from_table(
    table: &PointTable,
    scan: usize,
) -> Result<Vec<Vector3<f64>>, LidarOdometryError> {
    let column = |field: &'static str| {
        table
            .index(field)
            .ok_or_else(|| LidarOdometryError::MissingField {
                scan,
                field,
                fields: table.names.join(", "),
            })
    };
    let (x, y, z) = (column("x")?, column("y")?, column("z")?);
    let k = table.names.len();
    Ok(table
        .values
        .chunks_exact(k)
        .map(|r| Vector3::new(r[x], r[y], r[z]))
        .collect())
}

type VoxelKey = [i32; 3];

fn voxel_of(p: &Vector3<f64>, size: f64) -> VoxelKey {
    [
        (p.x / size).floor() as i32,
        (p.y / size).floor() as i32,
        (p.z / size).floor() as i32,
    ]
}

/// One point per voxel of edge `size` (the first one seen), in input order.
fn voxel_downsample(points: &[Vector3<f64>], size: f64) -> Vec<Vector3<f64>> {
    let mut seen: HashSet<VoxelKey> = HashSet::with_capacity(points.len() / 4);
    points
        .iter()
        .filter(|p| seen.insert(voxel_of(p, size)))
        .copied()
        .collect()
}

/// The local map: up to `max_points` points per voxel, in the odometry frame.
#[derive(Debug, Clone)]
struct VoxelHashMap {
    voxel_size: f64,
    max_points: usize,
    voxels: HashMap<VoxelKey, Vec<Vector3<f64>>>,
}

impl VoxelHashMap {
    fn new(voxel_size: f64, max_points: usize) -> Self {
        VoxelHashMap {
            voxel_size,
            max_points,
            voxels: HashMap::new(),
        }
    }

    fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    fn point_count(&self) -> usize {
        self.voxels.values().map(Vec::len).sum()
    }

    /// Adds `points` (already in the odometry frame) to their voxels while room is left,
    /// skipping a point closer than `voxel_size / sqrt(max_points)` to one already there (so a
    /// voxel's points spread over it instead of piling up where the sensor stood still).
    fn add(&mut self, points: impl Iterator<Item = Vector3<f64>>) {
        let spacing = self.voxel_size / (self.max_points as f64).sqrt();
        let spacing2 = spacing * spacing;
        for p in points {
            let v = self
                .voxels
                .entry(voxel_of(&p, self.voxel_size))
                .or_default();
            if v.len() < self.max_points && v.iter().all(|q| (q - p).norm_squared() >= spacing2) {
                v.push(p);
            }
        }
    }

    /// Drops every voxel whose first point is farther than `max_range` from `origin`.
    fn crop(&mut self, origin: &Vector3<f64>, max_range: f64) {
        let r2 = max_range * max_range;
        self.voxels.retain(|_, pts| {
            pts.first()
                .is_some_and(|p| (p - origin).norm_squared() < r2)
        });
    }

    /// The map point nearest to `q` among the 27 voxels around it, with its squared distance.
    fn nearest(&self, q: &Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
        let [i, j, k] = voxel_of(q, self.voxel_size);
        let mut best: Option<(Vector3<f64>, f64)> = None;
        for di in -1..=1 {
            for dj in -1..=1 {
                for dk in -1..=1 {
                    let Some(pts) = self.voxels.get(&[i + di, j + dj, k + dk]) else {
                        continue;
                    };
                    for p in pts {
                        let d2 = (p - q).norm_squared();
                        if best.is_none_or(|(_, b)| d2 < b) {
                            best = Some((*p, d2));
                        }
                    }
                }
            }
        }
        best
    }
}

/// The correspondence scale: the RMS of how far registered poses deviated from the motion
/// prediction, counting only deviations of at least `min_motion`.
#[derive(Debug, Clone)]
struct AdaptiveThreshold {
    initial: f64,
    min_motion: f64,
    max_range: f64,
    sum_squares: f64,
    samples: usize,
}

impl AdaptiveThreshold {
    fn sigma(&self) -> f64 {
        if self.samples == 0 {
            self.initial
        } else {
            (self.sum_squares / self.samples as f64).sqrt()
        }
    }

    /// Records the correction ICP made to a prediction: its translation plus the arc its
    /// rotation sweeps at `max_range`.
    fn update(&mut self, correction: &Isometry3<f64>) {
        let theta = correction.rotation.angle();
        let error =
            correction.translation.vector.norm() + 2.0 * self.max_range * (theta / 2.0).sin();
        if error > self.min_motion {
            self.sum_squares += error * error;
            self.samples += 1;
        }
    }
}

/// The per-scan statistics of a registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegistrationStats {
    /// Points of the scan kept after the range window.
    pub points_in_range: usize,
    /// Points of the registration source (the coarser downsampling).
    pub source_points: usize,
    /// Source points with a map neighbour within the correspondence distance, at the end.
    pub correspondences: usize,
    /// Gauss-Newton steps taken.
    pub iterations: usize,
    /// The correspondence scale sigma used for this scan (m).
    pub sigma: f64,
    /// Points in the local map after the update.
    pub map_points: usize,
}

/// KISS-ICP style LiDAR odometry: feed scans in order, get `odom_from_velodyne` per scan.
#[derive(Debug, Clone)]
pub struct LidarOdometry {
    config: LidarOdometryConfig,
    map: VoxelHashMap,
    threshold: AdaptiveThreshold,
    odom_from_velodyne: Vec<Isometry3<f64>>,
}

impl LidarOdometry {
    /// An odometry with an empty map; the config is checked.
    pub fn new(config: LidarOdometryConfig) -> Result<Self, LidarOdometryError> {
        config.check()?;
        Ok(LidarOdometry {
            map: VoxelHashMap::new(config.voxel_size, config.max_points_per_voxel),
            threshold: AdaptiveThreshold {
                initial: config.initial_threshold,
                min_motion: config.min_motion,
                max_range: config.max_range,
                sum_squares: 0.0,
                samples: 0,
            },
            odom_from_velodyne: Vec::new(),
            config,
        })
    }

    /// `odom_from_velodyne` of every scan registered so far, in order.
    pub fn poses(&self) -> &[Isometry3<f64>] {
        &self.odom_from_velodyne
    }

    /// Registers the next scan of a decoded cloud (see [`LidarOdometry::register`]).
    pub fn register_table(
        &mut self,
        table: &PointTable,
    ) -> Result<(Isometry3<f64>, RegistrationStats), LidarOdometryError> {
        let points = points_from_table(table, self.odom_from_velodyne.len())?;
        self.register(&points)
    }

    /// Registers the next scan (points in the sensor frame) and returns its
    /// `odom_from_velodyne`. A bad scan is an error and leaves the odometry unchanged.
    pub fn register(
        &mut self,
        points: &[Vector3<f64>],
    ) -> Result<(Isometry3<f64>, RegistrationStats), LidarOdometryError> {
        let scan = self.odom_from_velodyne.len();
        let in_range = self.range_window(points, scan)?;
        let frame = voxel_downsample(&in_range, 0.5 * self.config.voxel_size);
        let source = voxel_downsample(&frame, 1.5 * self.config.voxel_size);
        let sigma = self.threshold.sigma();
        let prediction = self.predict();
        let (pose, iterations, correspondences) = if self.map.is_empty() {
            (prediction, 0, 0)
        } else {
            self.align(&source, prediction, 3.0 * sigma, sigma / 3.0)
        };
        self.threshold.update(&(prediction.inverse() * pose));
        self.map.add(
            frame
                .iter()
                .map(|p| pose * Point3::from(*p))
                .map(|p| p.coords),
        );
        self.map
            .crop(&pose.translation.vector, self.config.max_range);
        self.odom_from_velodyne.push(pose);
        let stats = RegistrationStats {
            points_in_range: in_range.len(),
            source_points: source.len(),
            correspondences,
            iterations,
            sigma,
            map_points: self.map.point_count(),
        };
        Ok((pose, stats))
    }

    /// The scan's finite points between `min_range` and `max_range`.
    fn range_window(
        &self,
        points: &[Vector3<f64>],
        scan: usize,
    ) -> Result<Vec<Vector3<f64>>, LidarOdometryError> {
        if points.is_empty() {
            return Err(LidarOdometryError::EmptyCloud { scan });
        }
        if let Some((point, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            return Err(LidarOdometryError::NonFinite {
                scan,
                point,
                xyz: [p.x, p.y, p.z],
            });
        }
        let (lo, hi) = (self.config.min_range, self.config.max_range);
        let kept: Vec<_> = points
            .iter()
            .filter(|p| (lo..=hi).contains(&p.norm()))
            .copied()
            .collect();
        if kept.is_empty() {
            return Err(LidarOdometryError::NothingInRange {
                scan,
                points: points.len(),
                min_range: lo,
                max_range: hi,
            });
        }
        Ok(kept)
    }

    /// The constant-velocity prediction: the last pose moved again by the last motion.
    fn predict(&self) -> Isometry3<f64> {
        match self.odom_from_velodyne.as_slice() {
            [] => Isometry3::identity(),
            [only] => *only,
            [.., before, last] => last * (before.inverse() * last),
        }
    }

    /// Point-to-point ICP of `source` (sensor frame) against the map from `guess`, with
    /// correspondences up to `max_distance` weighted by a Geman-McClure kernel of scale
    /// `kernel`. Returns the pose, the steps taken and the final correspondence count.
    fn align(
        &self,
        source: &[Vector3<f64>],
        guess: Isometry3<f64>,
        max_distance: f64,
        kernel: f64,
    ) -> (Isometry3<f64>, usize, usize) {
        let mut pose = guess;
        let max_d2 = max_distance * max_distance;
        let mut correspondences = 0;
        for iteration in 1..=self.config.max_iterations {
            let mut jtj = Matrix6::<f64>::zeros();
            let mut jtr = Vector6::<f64>::zeros();
            correspondences = 0;
            for s in source {
                let p = (pose * Point3::from(*s)).coords;
                let Some((q, d2)) = self.map.nearest(&p) else {
                    continue;
                };
                if d2 > max_d2 {
                    continue;
                }
                correspondences += 1;
                let r = p - q;
                // KISS-ICP's Geman-McClure weight: the scale is added to the squared residual
                // as it is (not squared), which makes the kernel wider than sigma / 3 m.
                let w = {
                    let c = kernel + r.norm_squared();
                    kernel * kernel / (c * c)
                };
                // d(p)/d(translation, rotation) for a left perturbation: [I | -[p]x].
                let mut j = Matrix3x6::<f64>::zeros();
                j.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&Matrix3::identity());
                j.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(-p.cross_matrix()));
                jtj += w * j.transpose() * j;
                jtr += w * j.transpose() * r;
            }
            let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else {
                return (pose, iteration - 1, correspondences);
            };
            let delta = Isometry3::from_parts(
                Translation3::from(Vector3::new(step[0], step[1], step[2])),
                UnitQuaternion::from_scaled_axis(Vector3::new(step[3], step[4], step[5])),
            );
            pose = delta * pose;
            if step.norm() < self.config.convergence {
                return (pose, iteration, correspondences);
            }
        }
        (pose, self.config.max_iterations, correspondences)
    }
}
