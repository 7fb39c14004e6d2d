//! 3D localisation of a detection box: depth image (or LiDAR points projected through a
//! calibration) + pinhole intrinsics (+ a camera pose) → position in the camera and map
//! frames, using a robust depth statistic in which background inside the box cannot win.
//!
//! The statistic: valid depths from the central part of the box go into a histogram with
//! bins of constant relative width (`bin_rel`, 3 % by default), lightly smoothed. Each local
//! maximum is a depth mode; its basin extends down to the neighbouring minima (tails below
//! `tail_ratio` of the peak are cut). The nearest mode whose basin holds at least
//! `min_cluster_fraction` of the samples and whose peak reaches `peak_ratio` of the highest
//! peak is the object: objects occlude what is behind them, so the wall or floor seen around
//! a chair is farther, and a continuous floor leading from the object to the wall forms no
//! peak of its own. The basin's points are back-projected; the per-axis median is the position.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl Intrinsics {
    /// TUM RGB-D defaults (fx = fy = 525, cx = 319.5, cy = 239.5).
    pub const TUM: Intrinsics = Intrinsics {
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
    };

    /// Back-projects pixel (u, v) at depth z (metres along the optical axis).
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> [f64; 3] {
        [(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z]
    }

    /// Projects a camera-frame point to pixels (None behind the camera).
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64)> {
        (p[2] > 0.0).then(|| {
            (
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            )
        })
    }

    /// Parses "fx,fy,cx,cy".
    pub fn parse(s: &str) -> Result<Self> {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| ModelError::InvalidInput(format!("intrinsics `{s}`: {e}")))?;
        if v.len() != 4 || v[0] <= 0.0 || v[1] <= 0.0 {
            return Err(ModelError::InvalidInput(format!(
                "intrinsics `{s}`: need fx,fy,cx,cy with fx, fy > 0"
            )));
        }
        Ok(Self {
            fx: v[0],
            fy: v[1],
            cx: v[2],
            cy: v[3],
        })
    }
}

/// A depth map in metres; 0 or non-finite means no measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major depths in metres.
    pub data: Vec<f32>,
}

impl DepthImage {
    /// Wraps metric depths, checking the buffer length.
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<Self> {
        if data.len() != width as usize * height as usize {
            return Err(ModelError::BadImage {
                what: "depth image".into(),
                message: format!(
                    "{width}x{height} needs {} values, got {}",
                    width as usize * height as usize,
                    data.len()
                ),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// From raw integer depths and metres per unit (TUM: 1/5000, many sensors: 1/1000).
    pub fn from_u16(width: u32, height: u32, raw: &[u16], metres_per_unit: f32) -> Result<Self> {
        if !(metres_per_unit > 0.0 && metres_per_unit.is_finite()) {
            return Err(ModelError::InvalidInput(format!(
                "depth scale must be > 0, got {metres_per_unit}"
            )));
        }
        Self::new(
            width,
            height,
            raw.iter().map(|&d| d as f32 * metres_per_unit).collect(),
        )
    }

    /// Reads a 16-bit (or 8-bit) single-channel PNG depth file.
    pub fn load_png(path: &Path, metres_per_unit: f32) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| ModelError::ImageDecode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let img = image::load_from_memory(&bytes).map_err(|e| ModelError::ImageDecode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let color = img.color();
        if color.channel_count() != 1 {
            return Err(ModelError::ImageDecode {
                path: path.to_path_buf(),
                message: format!("a depth image must have one channel, this one is {color:?}"),
            });
        }
        let g = img.to_luma16();
        let (w, h) = g.dimensions();
        let raw = g.into_raw();
        // 8-bit files were widened by 257 in to_luma16; undo that to keep units.
        if color == image::ColorType::L8 {
            let raw: Vec<u16> = raw.iter().map(|v| v / 257).collect();
            return Self::from_u16(w, h, &raw, metres_per_unit);
        }
        Self::from_u16(w, h, &raw, metres_per_unit)
    }

    /// Depth at (x, y) if valid.
    pub fn at(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let d = self.data[y as usize * self.width as usize + x as usize];
        (d.is_finite() && d > 0.0).then_some(d)
    }
}

/// A rigid transform `target ← source` (rotation matrix, translation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Row-major rotation matrix.
    pub rotation: [[f64; 3]; 3],
    /// Translation.
    pub translation: [f64; 3],
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
    };

    /// From a unit quaternion (x, y, z, w) — as in a ROS TF — and a translation.
    pub fn from_quaternion(q: [f64; 4], t: [f64; 3]) -> Self {
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
            .sqrt()
            .max(1e-12);
        let (x, y, z, w) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
        Pose {
            rotation: [
                [
                    1.0 - 2.0 * (y * y + z * z),
                    2.0 * (x * y - z * w),
                    2.0 * (x * z + y * w),
                ],
                [
                    2.0 * (x * y + z * w),
                    1.0 - 2.0 * (x * x + z * z),
                    2.0 * (y * z - x * w),
                ],
                [
                    2.0 * (x * z - y * w),
                    2.0 * (y * z + x * w),
                    1.0 - 2.0 * (x * x + y * y),
                ],
            ],
            translation: t,
        }
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let mut o = self.translation;
        for (i, oi) in o.iter_mut().enumerate() {
            *oi += r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2];
        }
        o
    }

    /// Composition `self ∘ other` (apply `other` first).
    pub fn compose(&self, other: &Pose) -> Pose {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3)
                    .map(|k| self.rotation[i][k] * other.rotation[k][j])
                    .sum();
            }
        }
        Pose {
            rotation: r,
            translation: self.apply(other.translation),
        }
    }
}

/// Parameters of the robust depth statistic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalizeOptions {
    /// Fraction of the box width/height trimmed from each side before sampling (default 0.15).
    pub shrink: f32,
    /// Depths outside this range (metres) are ignored (default 0.1..=40).
    pub min_depth: f32,
    /// See `min_depth`.
    pub max_depth: f32,
    /// Relative width of a depth-histogram bin (default 0.03).
    pub bin_rel: f32,
    /// A mode's basin must hold at least this fraction of the valid samples (default 0.15).
    pub min_cluster_fraction: f32,
    /// A mode's peak must reach this fraction of the highest peak (default 0.25).
    pub peak_ratio: f32,
    /// Bins of a basin below this fraction of its peak are cut off (default 0.2).
    pub tail_ratio: f32,
    /// At least this many valid samples are needed (default 5).
    pub min_samples: usize,
    /// Sample every n-th pixel in x and y (default 1; larger boxes may use 2 or more).
    pub stride: u32,
}

impl Default for LocalizeOptions {
    fn default() -> Self {
        Self {
            shrink: 0.15,
            min_depth: 0.1,
            max_depth: 40.0,
            bin_rel: 0.03,
            min_cluster_fraction: 0.15,
            peak_ratio: 0.25,
            tail_ratio: 0.2,
            min_samples: 5,
            stride: 1,
        }
    }
}

/// Summary of the depths seen inside a box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthStats {
    /// Valid samples used.
    pub valid: usize,
    /// Pixels (or points) looked at.
    pub sampled: usize,
    /// Median depth of the chosen (foreground) cluster.
    pub depth: f64,
    /// Median absolute deviation of the chosen cluster.
    pub spread: f64,
    /// Share of valid samples in the chosen cluster.
    pub cluster_fraction: f64,
    /// Median of all valid samples (for comparison: background pulls this away).
    pub median_all: f64,
    /// Number of depth modes (histogram peaks) found.
    pub clusters: usize,
}

/// A localised detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Localized {
    /// Position in the camera optical frame (x right, y down, z forward), metres.
    pub position_camera: [f64; 3],
    /// Position in the target (map) frame when a pose was given.
    pub position_map: Option<[f64; 3]>,
    /// The depth statistics behind it.
    pub stats: DepthStats,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn check_box(b: &[f32; 4]) -> Result<()> {
    if b.iter().any(|v| !v.is_finite()) || b[2] <= b[0] || b[3] <= b[1] {
        return Err(ModelError::InvalidInput(format!(
            "box {b:?} is not a valid [x1, y1, x2, y2]"
        )));
    }
    Ok(())
}

/// The robust statistic on `(depth, point)` samples: nearest significant depth mode,
/// per-axis median of the points in its basin. `None` with fewer than `min_samples`.
pub fn foreground_cluster(
    samples: Vec<(f64, [f64; 3])>,
    sampled: usize,
    opts: &LocalizeOptions,
) -> Option<([f64; 3], DepthStats)> {
    let samples: Vec<(f64, [f64; 3])> = samples
        .into_iter()
        .filter(|s| s.0 > 0.0 && s.0.is_finite())
        .collect();
    if samples.len() < opts.min_samples.max(1) {
        return None;
    }
    let n = samples.len();
    let mut all: Vec<f64> = samples.iter().map(|s| s.0).collect();
    let median_all = median(&mut all);
    let dmin = all[0];
    let step = (1.0 + (opts.bin_rel as f64).max(1e-3)).ln();
    let bin_of = |d: f64| ((d / dmin).ln() / step).floor().max(0.0) as usize;
    let nb = bin_of(all[n - 1]) + 1;
    let mut hist = vec![0f64; nb];
    for s in &samples {
        hist[bin_of(s.0)] += 1.0;
    }
    // Smooth with a [1 2 3 2 1] kernel.
    let kern = [1.0, 2.0, 3.0, 2.0, 1.0];
    let sm: Vec<f64> = (0..nb)
        .map(|i| {
            let mut acc = 0.0;
            for (k, w) in kern.iter().enumerate() {
                let j = i as isize + k as isize - 2;
                if j >= 0 && (j as usize) < nb {
                    acc += w * hist[j as usize];
                }
            }
            acc / 9.0
        })
        .collect();
    // Peaks (plateaus count once, at their first bin).
    let peaks: Vec<usize> = (0..nb)
        .filter(|&i| {
            sm[i] > 0.0 && (i == 0 || sm[i] > sm[i - 1]) && {
                let mut j = i + 1;
                while j < nb && sm[j] == sm[i] {
                    j += 1;
                }
                j == nb || sm[j] < sm[i]
            }
        })
        .collect();
    let top = peaks.iter().map(|&p| sm[p]).fold(0.0, f64::max);
    let basin = |p: usize| {
        let floor = sm[p] * opts.tail_ratio as f64;
        let (mut a, mut b) = (p, p);
        while a > 0 && sm[a - 1] <= sm[a] && sm[a - 1] >= floor && sm[a - 1] > 0.0 {
            a -= 1;
        }
        while b + 1 < nb && sm[b + 1] <= sm[b] && sm[b + 1] >= floor && sm[b + 1] > 0.0 {
            b += 1;
        }
        (a, b)
    };
    let mass = |(a, b): (usize, usize)| hist[a..=b].iter().sum::<f64>();
    let need = opts.min_cluster_fraction as f64 * n as f64;
    let chosen = peaks
        .iter()
        .map(|&p| (p, basin(p)))
        .find(|&(p, ab)| sm[p] >= opts.peak_ratio as f64 * top && mass(ab) >= need)
        .or_else(|| {
            // No mode is big enough: take the heaviest.
            peaks
                .iter()
                .map(|&p| (p, basin(p)))
                .max_by(|x, y| mass(x.1).total_cmp(&mass(y.1)))
        })?;
    let (a, b) = chosen.1;
    let c: Vec<&(f64, [f64; 3])> = samples
        .iter()
        .filter(|s| (a..=b).contains(&bin_of(s.0)))
        .collect();
    if c.is_empty() {
        return None;
    }
    let mut ds: Vec<f64> = c.iter().map(|x| x.0).collect();
    let depth = median(&mut ds);
    let mut dev: Vec<f64> = ds.iter().map(|d| (d - depth).abs()).collect();
    let spread = median(&mut dev);
    let mut p = [0.0; 3];
    for (k, pk) in p.iter_mut().enumerate() {
        let mut v: Vec<f64> = c.iter().map(|x| x.1[k]).collect();
        *pk = median(&mut v);
    }
    Some((
        p,
        DepthStats {
            valid: n,
            sampled,
            depth,
            spread,
            cluster_fraction: c.len() as f64 / n as f64,
            median_all,
            clusters: peaks.len(),
        },
    ))
}

/// Localises a box (in depth-image pixels) from a registered depth image. `Ok(None)` when
/// the box holds too few valid depths.
pub fn localize_box(
    box_xyxy: [f32; 4],
    depth: &DepthImage,
    k: &Intrinsics,
    map_from_camera: Option<&Pose>,
    opts: &LocalizeOptions,
) -> Result<Option<Localized>> {
    check_box(&box_xyxy)?;
    if depth.width == 0 || depth.height == 0 {
        return Err(ModelError::BadImage {
            what: "depth image".into(),
            message: "image is 0x0".into(),
        });
    }
    let [x1, y1, x2, y2] = box_xyxy;
    let (sw, sh) = ((x2 - x1) * opts.shrink, (y2 - y1) * opts.shrink);
    let clampx = |v: f32| v.clamp(0.0, depth.width as f32);
    let clampy = |v: f32| v.clamp(0.0, depth.height as f32);
    let (ax, bx) = (
        clampx(x1 + sw).floor() as u32,
        clampx(x2 - sw).ceil() as u32,
    );
    let (ay, by) = (
        clampy(y1 + sh).floor() as u32,
        clampy(y2 - sh).ceil() as u32,
    );
    if ax >= bx || ay >= by {
        return Err(ModelError::InvalidInput(format!(
            "box {box_xyxy:?} lies outside the {}x{} depth image",
            depth.width, depth.height
        )));
    }
    let step = opts.stride.max(1) as usize;
    let mut samples = Vec::new();
    let mut sampled = 0;
    for y in (ay..by).step_by(step) {
        for x in (ax..bx).step_by(step) {
            sampled += 1;
            if let Some(d) = depth.at(x, y)
                && d >= opts.min_depth
                && d <= opts.max_depth
            {
                let d = d as f64;
                samples.push((d, k.back_project(x as f64, y as f64, d)));
            }
        }
    }
    Ok(
        foreground_cluster(samples, sampled, opts).map(|(p, stats)| Localized {
            position_camera: p,
            position_map: map_from_camera.map(|t| t.apply(p)),
            stats,
        }),
    )
}

/// A 3x4 projection matrix (e.g. KITTI `P2`) mapping camera-frame points to pixels.
pub type Projection = [[f64; 4]; 3];

/// Projects a camera-frame point with `P`; returns (u, v) when in front of the camera.
pub fn project_p(p: &Projection, x: [f64; 3]) -> Option<(f64, f64)> {
    let h = |r: &[f64; 4]| r[0] * x[0] + r[1] * x[1] + r[2] * x[2] + r[3];
    let w = h(&p[2]);
    (w > 1e-6).then(|| (h(&p[0]) / w, h(&p[1]) / w))
}

/// Localises a box from LiDAR points: each point is moved into the camera frame with
/// `camera_from_lidar` (e.g. `R0_rect · Tr_velo_to_cam`), projected with `P`, and those
/// falling in the (shrunk) box feed the same robust statistic on their camera-frame depth.
pub fn localize_box_lidar(
    box_xyxy: [f32; 4],
    points: &[[f32; 3]],
    camera_from_lidar: &Pose,
    p: &Projection,
    map_from_camera: Option<&Pose>,
    opts: &LocalizeOptions,
) -> Result<Option<Localized>> {
    check_box(&box_xyxy)?;
    let [x1, y1, x2, y2] = box_xyxy.map(|v| v as f64);
    let (sw, sh) = (
        (x2 - x1) * opts.shrink as f64,
        (y2 - y1) * opts.shrink as f64,
    );
    let mut samples = Vec::new();
    let mut sampled = 0;
    for q in points {
        let c = camera_from_lidar.apply([q[0] as f64, q[1] as f64, q[2] as f64]);
        let Some((u, v)) = project_p(p, c) else {
            continue;
        };
        if u >= x1 + sw && u <= x2 - sw && v >= y1 + sh && v <= y2 - sh {
            sampled += 1;
            if c[2] >= opts.min_depth as f64 && c[2] <= opts.max_depth as f64 {
                samples.push((c[2], c));
            }
        }
    }
    Ok(
        foreground_cluster(samples, sampled, opts).map(|(p, stats)| Localized {
            position_camera: p,
            position_map: map_from_camera.map(|t| t.apply(p)),
            stats,
        }),
    )
}

/// Scales a box from an image of size `from` to one of size `to` (e.g. colour → depth
/// resolution when both cover the same field of view).
pub fn scale_box(b: [f32; 4], from: (u32, u32), to: (u32, u32)) -> [f32; 4] {
    let sx = to.0 as f32 / from.0.max(1) as f32;
    let sy = to.1 as f32 / from.1.max(1) as f32;
    [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy]
}

/// A detection with its 3D position (None when its box held too little valid depth).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalizedDetection {
    /// The detection, box in colour-image pixels.
    #[serde(flatten)]
    pub detection: crate::detector::Detection,
    /// Position in the camera optical frame, metres.
    pub position_camera: Option<[f64; 3]>,
    /// Position in the map frame when a pose was given.
    pub position_map: Option<[f64; 3]>,
    /// Depth statistics behind the position.
    pub depth_stats: Option<DepthStats>,
}

/// Localises every detection of a colour image of size `color_size` in a registered depth
/// image (boxes are rescaled when the resolutions differ; `k` is the depth camera's).
pub fn localize_detections(
    detections: &[crate::detector::Detection],
    color_size: (u32, u32),
    depth: &DepthImage,
    k: &Intrinsics,
    map_from_camera: Option<&Pose>,
    opts: &LocalizeOptions,
) -> Result<Vec<LocalizedDetection>> {
    let (dw, dh) = (depth.width, depth.height);
    if color_size.0 == 0 || color_size.1 == 0 {
        return Err(ModelError::BadImage {
            what: "colour image".into(),
            message: format!("size {}x{}", color_size.0, color_size.1),
        });
    }
    let ratio_c = color_size.0 as f64 / color_size.1 as f64;
    let ratio_d = dw as f64 / dh.max(1) as f64;
    if (ratio_c - ratio_d).abs() > 0.02 * ratio_c {
        return Err(ModelError::BadImage {
            what: "depth image".into(),
            message: format!(
                "{dw}x{dh} depth does not have the aspect ratio of the {}x{} colour image; register it first",
                color_size.0, color_size.1
            ),
        });
    }
    detections
        .iter()
        .map(|d| {
            let b = scale_box(d.box_xyxy, color_size, (dw, dh));
            let l = localize_box(b, depth, k, map_from_camera, opts)?;
            Ok(LocalizedDetection {
                detection: d.clone(),
                position_camera: l.map(|l| l.position_camera),
                position_map: l.and_then(|l| l.position_map),
                depth_stats: l.map(|l| l.stats),
            })
        })
        .collect()
}
