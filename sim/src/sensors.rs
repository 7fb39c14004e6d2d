//! Sensor models. Each takes the world, the true pose and a seeded RNG and returns the ROS 2
//! message the real pipelines read: PointCloud2 and LaserScan by ray casting, RGB and depth
//! images with CameraInfo, object detections (JSON), overhead label images, NavSatFix, Imu.

use std::f64::consts::PI;

use bags::{
    CameraInfo, Header, Image, Imu, LaserScan, NavSatFix, PointCloud2, PointField, Quaternion,
    RegionOfInterest, Vector3,
};
use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use serde::Serialize;

use crate::geom;
use crate::platform::{CameraSpec, LidarSpec, OverheadSpec};
use crate::raycast::{Scene, Target};
use crate::world::{OBJECT_LABEL_ID, TerrainClass, WorldSpec};

/// A seeded random stream (ChaCha8), one per robot and sensor so streams do not interfere.
#[derive(Debug, Clone)]
pub struct Rng(ChaCha8Rng);

impl Rng {
    /// The stream `name` of run seed `seed`.
    pub fn new(seed: u64, name: &str) -> Rng {
        // FNV-1a of the name, mixed with the seed.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in name.bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
        Rng(ChaCha8Rng::seed_from_u64(seed ^ h.rotate_left(17)))
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }

    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
}

/// A planar pose with height: the robot's base frame in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Up, metres (ground height, or altitude for the UAV).
    pub z: f64,
    /// Heading, radians from east, counter-clockwise.
    pub yaw: f64,
}

impl Pose {
    /// A world point from base-frame coordinates.
    pub fn to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw.sin_cos();
        [
            self.x + c * p[0] - s * p[1],
            self.y + s * p[0] + c * p[1],
            self.z + p[2],
        ]
    }

    /// A world direction from a base-frame direction.
    pub fn dir_to_world(&self, d: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw.sin_cos();
        [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]]
    }

    /// Base-frame coordinates of a world point.
    pub fn to_base(&self, p: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy, p[2] - self.z]
    }
}

/// Header with a stamp in nanoseconds.
pub fn header(stamp_ns: u64, frame: &str) -> Header {
    Header::new(frame, stamp_ns)
}

/// A yaw-only quaternion.
pub fn yaw_quat(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    }
}

/// The quaternion of a rotation matrix given by its columns (the child axes in the parent).
pub fn quat_from_axes(x: [f64; 3], y: [f64; 3], z: [f64; 3]) -> Quaternion {
    let m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
    let tr = m[0][0] + m[1][1] + m[2][2];
    let (qw, qx, qy, qz);
    if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        qw = 0.25 * s;
        qx = (m[2][1] - m[1][2]) / s;
        qy = (m[0][2] - m[2][0]) / s;
        qz = (m[1][0] - m[0][1]) / s;
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        qw = (m[2][1] - m[1][2]) / s;
        qx = 0.25 * s;
        qy = (m[0][1] + m[1][0]) / s;
        qz = (m[0][2] + m[2][0]) / s;
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        qw = (m[0][2] - m[2][0]) / s;
        qx = (m[0][1] + m[1][0]) / s;
        qy = 0.25 * s;
        qz = (m[1][2] + m[2][1]) / s;
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        qw = (m[1][0] - m[0][1]) / s;
        qx = (m[0][2] + m[2][0]) / s;
        qy = (m[1][2] + m[2][1]) / s;
        qz = 0.25 * s;
    }
    Quaternion {
        x: qx,
        y: qy,
        z: qz,
        w: qw,
    }
}

/// Forward camera optical frame (x right, y down, z forward) in the base frame.
pub fn forward_optical() -> Quaternion {
    quat_from_axes([0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
}

/// Downward camera optical frame (x right, y backward, z down) in the base frame.
pub fn downward_optical() -> Quaternion {
    quat_from_axes([0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0])
}

/// Intensity of a return by what it hit (plus noise added by the caller).
fn intensity(world: &WorldSpec, t: Target) -> f32 {
    match t {
        Target::Ground(TerrainClass::Road) => 12.0,
        Target::Ground(TerrainClass::Sidewalk) => 35.0,
        Target::Ground(TerrainClass::Grass) => 25.0,
        Target::Ground(TerrainClass::Rough) => 30.0,
        Target::Ground(_) => 5.0,
        Target::Building(_) => 80.0,
        Target::Object(i) => 100.0 + (label_hash(&world.objects[i].label) % 100) as f32,
        Target::Hazard(_) => 60.0,
    }
}

fn label_hash(s: &str) -> u32 {
    s.bytes()
        .fold(2166136261u32, |h, b| (h ^ b as u32).wrapping_mul(16777619))
}

/// One LiDAR revolution: the 3D cloud (x, y, z, intensity as float32, ring as uint16; in the
/// LiDAR frame) and the 2D scan of the horizontal plane (`inf` where nothing returns).
pub fn lidar(
    world: &WorldSpec,
    scene: &Scene,
    spec: &LidarSpec,
    pose: &Pose,
    t: f64,
    rng: &mut Rng,
    stamp_ns: u64,
) -> (PointCloud2, LaserScan) {
    let origin = pose.to_world([0.0, 0.0, spec.height]);
    let cands = scene.candidates(world, [origin[0], origin[1]], spec.max_range, t);
    let mut column = Vec::new();
    let mut data: Vec<u8> = Vec::with_capacity(spec.channels * spec.azimuth_samples * 20);
    let mut n = 0u32;
    let (el0, el1) = (
        spec.elevation_deg.0.to_radians(),
        spec.elevation_deg.1.to_radians(),
    );
    let elevations: Vec<(f64, f64)> = (0..spec.channels)
        .map(|r| {
            let e = if spec.channels == 1 {
                0.0
            } else {
                el0 + (el1 - el0) * r as f64 / (spec.channels - 1) as f64
            };
            e.sin_cos()
        })
        .collect();
    let (sy, cy) = pose.yaw.sin_cos();
    for a in 0..spec.azimuth_samples {
        let az = -PI + 2.0 * PI * a as f64 / spec.azimuth_samples as f64;
        let (sa, ca) = az.sin_cos();
        // World azimuth of the column.
        let (wx, wy) = (cy * ca - sy * sa, sy * ca + cy * sa);
        scene.column(&cands, [origin[0], origin[1]], wx, wy, &mut column);
        for (ring, &(se, ce)) in elevations.iter().enumerate() {
            let bd = [ce * ca, ce * sa, se];
            let d = [ce * wx, ce * wy, se];
            let Some(hit) = scene.cast(world, origin, d, spec.max_range, &column) else {
                continue;
            };
            if matches!(hit.target, Target::Ground(TerrainClass::Water)) || rng.chance(spec.dropout)
            {
                continue;
            }
            let r = hit.range + spec.range_sigma * rng.normal();
            if r < spec.min_range {
                continue;
            }
            let p = [(r * bd[0]) as f32, (r * bd[1]) as f32, (r * bd[2]) as f32];
            let i = intensity(world, hit.target) + 2.0 * rng.normal() as f32;
            for v in [p[0], p[1], p[2], i.max(0.0)] {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&(ring as u16).to_le_bytes());
            data.extend_from_slice(&[0, 0]);
            n += 1;
        }
    }
    let field = |name: &str, offset: u32, datatype: u8| PointField {
        name: name.into(),
        offset,
        datatype,
        count: 1,
    };
    let cloud = PointCloud2 {
        header: header(stamp_ns, "lidar_link"),
        height: 1,
        width: n,
        fields: vec![
            field("x", 0, 7),
            field("y", 4, 7),
            field("z", 8, 7),
            field("intensity", 12, 7),
            field("ring", 16, 4),
        ],
        is_bigendian: false,
        point_step: 20,
        row_step: 20 * n,
        data: data.into(),
        is_dense: true,
    };
    // 2D scan in the horizontal plane at the LiDAR's height.
    let beams = spec.scan_beams.max(1);
    let inc = 2.0 * PI / beams as f64;
    let mut ranges = Vec::with_capacity(beams);
    let all_range = spec.max_range.min(30.0);
    for b in 0..beams {
        let az = -PI + inc * b as f64;
        let (sa, ca) = az.sin_cos();
        let d = pose.dir_to_world([ca, sa, 0.0]);
        scene.column(&cands, [origin[0], origin[1]], d[0], d[1], &mut column);
        let r = match scene.cast(world, origin, d, all_range, &column) {
            Some(h) if !rng.chance(spec.dropout) => {
                (h.range + spec.range_sigma * rng.normal()).max(spec.min_range) as f32
            }
            _ => f32::INFINITY,
        };
        ranges.push(r);
    }
    let scan = LaserScan {
        header: header(stamp_ns, "lidar_link"),
        angle_min: -PI as f32,
        angle_max: (-PI + inc * (beams - 1) as f64) as f32,
        angle_increment: inc as f32,
        time_increment: 0.0,
        scan_time: (1.0 / spec.rate_hz) as f32,
        range_min: spec.min_range as f32,
        range_max: all_range as f32,
        ranges,
        intensities: Vec::new(),
    };
    (cloud, scan)
}

/// Pinhole intrinsics `(fx, fy, cx, cy)` of a `w × h` image with horizontal FOV `hfov_deg`.
pub fn intrinsics(w: u32, h: u32, hfov_deg: f64) -> (f64, f64, f64, f64) {
    let fx = (w as f64 / 2.0) / (hfov_deg.to_radians() / 2.0).tan();
    (fx, fx, w as f64 / 2.0, h as f64 / 2.0)
}

/// CameraInfo for pinhole intrinsics.
pub fn camera_info(stamp_ns: u64, frame: &str, w: u32, h: u32, hfov_deg: f64) -> CameraInfo {
    let (fx, fy, cx, cy) = intrinsics(w, h, hfov_deg);
    CameraInfo {
        header: header(stamp_ns, frame),
        height: h,
        width: w,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest {
            x_offset: 0,
            y_offset: 0,
            height: 0,
            width: 0,
            do_rectify: false,
        },
    }
}

fn object_color(label: &str) -> [u8; 3] {
    let h = label_hash(label);
    [
        150 + (h % 100) as u8,
        (h >> 8) as u8 % 200,
        (h >> 16) as u8 % 200,
    ]
}

/// The RGB image (terrain and object colours, sky above) and the 32FC1 depth image (z depth,
/// metres; NaN where nothing returns) of a forward camera, rendered by ray casting.
pub fn rgbd(
    world: &WorldSpec,
    scene: &Scene,
    spec: &CameraSpec,
    pose: &Pose,
    t: f64,
    rng: &mut Rng,
    stamp_ns: u64,
) -> (Image, Image) {
    let (w, h) = spec.size;
    let (fx, fy, cx, cy) = intrinsics(w, h, spec.hfov_deg);
    let origin = pose.to_world([0.0, 0.0, spec.height]);
    let range = spec.max_range * 3.0;
    let cands = scene.candidates(world, [origin[0], origin[1]], range, t);
    let mut column = Vec::new();
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    let mut depth = vec![0u8; (w * h * 4) as usize];
    let mut pix = vec![[0u8; 3]; (w * h) as usize];
    for u in 0..w {
        let xo = (u as f64 + 0.5 - cx) / fx;
        // Base frame: forward = z_opt, left = -x_opt, up = -y_opt.
        let hd = pose.dir_to_world([1.0, -xo, 0.0]);
        let hn = (hd[0] * hd[0] + hd[1] * hd[1]).sqrt();
        scene.column(
            &cands,
            [origin[0], origin[1]],
            hd[0] / hn,
            hd[1] / hn,
            &mut column,
        );
        for v in 0..h {
            let yo = (v as f64 + 0.5 - cy) / fy;
            let n = (1.0 + xo * xo + yo * yo).sqrt();
            let d = pose.dir_to_world([1.0 / n, -xo / n, -yo / n]);
            let k = (v * w + u) as usize;
            let (c, z) = match scene.cast(world, origin, d, range, &column) {
                Some(hit) => {
                    let c = match hit.target {
                        Target::Ground(class) => class.color(),
                        Target::Building(_) => TerrainClass::Building.color(),
                        Target::Object(i) => object_color(&world.objects[i].label),
                        Target::Hazard(_) => [120, 90, 40],
                    };
                    let z = hit.range / n;
                    let shade = (1.0 - (hit.range / range) * 0.4).clamp(0.5, 1.0);
                    let c = c.map(|x| (x as f64 * shade) as u8);
                    let zn = if z <= spec.max_range {
                        (z * (1.0 + 0.002 * z * rng.normal())) as f32
                    } else {
                        f32::NAN
                    };
                    (c, zn)
                }
                None => ([135, 190, 235], f32::NAN),
            };
            pix[k] = c;
            depth[k * 4..k * 4 + 4].copy_from_slice(&z.to_le_bytes());
        }
    }
    for p in &pix {
        rgb.extend_from_slice(p);
    }
    let color = Image {
        header: header(stamp_ns, "camera_optical"),
        height: h,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: rgb.into(),
    };
    let depth = Image {
        header: header(stamp_ns, "camera_optical"),
        height: h,
        width: w,
        encoding: "32FC1".into(),
        is_bigendian: 0,
        step: w * 4,
        data: depth.into(),
    };
    (color, depth)
}

/// One detection of the simulated open-vocabulary detector.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// Class label.
    pub label: String,
    /// Confidence in `[0, 1]`.
    pub score: f64,
    /// Centre in the camera optical frame (x right, y down, z forward), metres.
    pub position: [f64; 3],
    /// Box size (length, width, height), metres.
    pub size: [f64; 3],
    /// Pixel box `[u_min, v_min, u_max, v_max]` in the colour image.
    pub bbox: [f64; 4],
    /// The true object (`null` for a false positive): for evaluation only, pipelines must
    /// not use it.
    pub truth: Option<String>,
}

/// A frame of detections: what `/camera/detections` carries as JSON in a `std_msgs/String`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detections {
    /// Stamp, seconds.
    pub stamp: f64,
    /// Frame of the positions.
    pub frame_id: String,
    /// The detections.
    pub detections: Vec<Detection>,
}

/// `true` when nothing solid lies between `from` and the object `index`'s centre.
pub fn line_of_sight(
    world: &WorldSpec,
    scene: &Scene,
    from: [f64; 3],
    index: usize,
    t: f64,
) -> bool {
    let o = &world.objects[index];
    let z = world.ground_height(o.position[0], o.position[1]) + o.size[2] * 0.5;
    let v = [
        o.position[0] - from[0],
        o.position[1] - from[1],
        z - from[2],
    ];
    let dist = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if dist < 1e-6 {
        return true;
    }
    let d = [v[0] / dist, v[1] / dist, v[2] / dist];
    let cands = scene.candidates(world, [from[0], from[1]], dist, t);
    let mut all = Vec::new();
    scene.all(&cands, &mut all);
    match scene.cast(world, from, d, dist, &all) {
        None => true,
        Some(h) => h.target == Target::Object(index) || h.range >= dist - 0.3,
    }
}

/// Detections of objects in the camera's view: misses growing with range, position noise
/// growing with range, occasional false positives drawn from the world's labels.
pub fn detect(
    world: &WorldSpec,
    scene: &Scene,
    spec: &CameraSpec,
    pose: &Pose,
    t: f64,
    rng: &mut Rng,
) -> Detections {
    let (w, h) = spec.size;
    let (fx, fy, cx, cy) = intrinsics(w, h, spec.hfov_deg);
    let cam = pose.to_world([0.0, 0.0, spec.height]);
    let half = spec.hfov_deg.to_radians() / 2.0;
    let mut out = Vec::new();
    for (i, o) in world.objects.iter().enumerate() {
        let z = world.ground_height(o.position[0], o.position[1]) + o.size[2] * 0.5;
        let b = pose.to_base([o.position[0], o.position[1], z]);
        let b = [b[0], b[1], b[2] - spec.height];
        let range = (b[0] * b[0] + b[1] * b[1]).sqrt();
        if b[0] <= 0.3 || range > spec.max_range || b[1].atan2(b[0]).abs() > half {
            continue;
        }
        let p_miss = spec.miss_rate + 0.25 * (range / spec.max_range).powi(2);
        // Draw before the visibility test so the stream does not depend on occlusion order.
        let miss = rng.chance(p_miss);
        let noise = [rng.normal(), rng.normal(), rng.normal()];
        let score_noise = rng.uniform();
        if miss || !line_of_sight(world, scene, cam, i, t) {
            continue;
        }
        let sigma = spec.position_sigma * range.max(1.0);
        let opt = [
            -b[1] + sigma * noise[0],
            -b[2] + sigma * noise[1],
            b[0] + sigma * noise[2],
        ];
        out.push(Detection {
            label: o.label.clone(),
            score: (0.95 - 0.3 * range / spec.max_range - 0.1 * score_noise).clamp(0.05, 1.0),
            position: opt,
            size: o.size,
            bbox: project_box(opt, o.size, fx, fy, cx, cy, w, h),
            truth: Some(o.name.clone()),
        });
    }
    let labels = world.labels();
    if !labels.is_empty() && rng.chance(spec.false_positive_rate) {
        let label = labels[(rng.uniform() * labels.len() as f64) as usize % labels.len()].clone();
        let range = 2.0 + rng.uniform() * (spec.max_range - 2.0).max(0.0);
        let ang = (rng.uniform() * 2.0 - 1.0) * half;
        let opt = [-range * ang.sin(), 0.3 * rng.normal(), range * ang.cos()];
        let size = [0.5, 0.5, 0.5];
        out.push(Detection {
            label,
            score: 0.25 + 0.2 * rng.uniform(),
            position: opt,
            size,
            bbox: project_box(opt, size, fx, fy, cx, cy, w, h),
            truth: None,
        });
    }
    Detections {
        stamp: t,
        frame_id: "camera_optical".into(),
        detections: out,
    }
}

#[allow(clippy::too_many_arguments)]
fn project_box(
    c: [f64; 3],
    size: [f64; 3],
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    w: u32,
    h: u32,
) -> [f64; 4] {
    let z = c[2].max(0.1);
    let half_w = size[0].max(size[1]) / 2.0;
    let half_h = size[2] / 2.0;
    let u0 = (fx * (c[0] - half_w) / z + cx).clamp(0.0, w as f64);
    let u1 = (fx * (c[0] + half_w) / z + cx).clamp(0.0, w as f64);
    let v0 = (fy * (c[1] - half_h) / z + cy).clamp(0.0, h as f64);
    let v1 = (fy * (c[1] + half_h) / z + cy).clamp(0.0, h as f64);
    [u0, v0, u1, v1]
}

/// The overhead label image (mono8: 0 outside the world, 1–6 terrain classes in
/// [`TerrainClass::ALL`] order, 7 objects and active hazards) and its colour rendering, seen
/// from `pose` (altitude in `pose.z`) by a downward camera.
pub fn overhead(
    world: &WorldSpec,
    spec: &OverheadSpec,
    pose: &Pose,
    t: f64,
    stamp_ns: u64,
) -> (Image, Image) {
    let n = spec.size;
    let (fx, fy, cx, cy) = intrinsics(n, n, spec.fov_deg);
    let alt = (pose.z - world.ground_height(pose.x, pose.y)).max(1.0);
    let mut labels = Vec::with_capacity((n * n) as usize);
    let mut rgb = Vec::with_capacity((n * n * 3) as usize);
    for v in 0..n {
        for u in 0..n {
            let xo = (u as f64 + 0.5 - cx) / fx;
            let yo = (v as f64 + 0.5 - cy) / fy;
            // Optical x = right (-left), y = backward: forward = -yo, left = -xo.
            let p = pose.to_world([-yo * alt, -xo * alt, 0.0]);
            let (id, color) = match world.cell_of(p[0], p[1]) {
                None => (0u8, [0u8, 0, 0]),
                Some((gx, gy)) => {
                    let hazard = world.hazards.iter().any(|hz| {
                        hz.active(t) && geom::point_in_polygon([p[0], p[1]], &hz.polygon)
                    });
                    if let Some(o) = world.cell_object(gx, gy) {
                        (OBJECT_LABEL_ID, object_color(&o.label))
                    } else if hazard {
                        (OBJECT_LABEL_ID, [120, 90, 40])
                    } else {
                        let c = world.cell_class(gx, gy);
                        (c.label_id(), c.color())
                    }
                }
            };
            labels.push(id);
            rgb.extend_from_slice(&color);
        }
    }
    let img = |encoding: &str, step: u32, data: Vec<u8>| Image {
        header: header(stamp_ns, "uav_camera_optical"),
        height: n,
        width: n,
        encoding: encoding.into(),
        is_bigendian: 0,
        step,
        data: data.into(),
    };
    (img("mono8", n, labels), img("rgb8", n * 3, rgb))
}

/// A GPS fix of world point `(x, y, z)` with `sigma` metres of horizontal noise.
pub fn gps_fix(
    world: &WorldSpec,
    p: [f64; 3],
    sigma: f64,
    rng: &mut Rng,
    stamp_ns: u64,
) -> NavSatFix {
    let (nx, ny, nz) = (
        sigma * rng.normal(),
        sigma * rng.normal(),
        1.5 * sigma * rng.normal(),
    );
    let (lat, lon) = world.gps_origin.to_lat_lon(p[0] + nx, p[1] + ny);
    let var = sigma * sigma;
    NavSatFix {
        header: header(stamp_ns, "gps_link"),
        status: 0,
        service: 1,
        latitude: lat,
        longitude: lon,
        altitude: world.gps_origin.altitude + p[2] + nz,
        position_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 2.25 * var],
        position_covariance_type: 2,
    }
}

/// An IMU sample: level attitude at `yaw`, yaw rate, forward acceleration plus gravity.
pub fn imu(yaw: f64, yaw_rate: f64, accel: f64, rng: &mut Rng, stamp_ns: u64) -> Imu {
    let q = yaw_quat(yaw + 0.002 * rng.normal());
    let diag = |v: f64| [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v];
    Imu {
        header: header(stamp_ns, "base_link"),
        orientation: q,
        orientation_covariance: diag(4e-6),
        angular_velocity: Vector3 {
            x: 0.002 * rng.normal(),
            y: 0.002 * rng.normal(),
            z: yaw_rate + 0.002 * rng.normal(),
        },
        angular_velocity_covariance: diag(4e-6),
        linear_acceleration: Vector3 {
            x: accel + 0.02 * rng.normal(),
            y: 0.02 * rng.normal(),
            z: 9.80665 + 0.02 * rng.normal(),
        },
        linear_acceleration_covariance: diag(4e-4),
    }
}
