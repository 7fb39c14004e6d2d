//! Ground segmentation of 3D LiDAR clouds with an elevation grid (GroundGrid-like).
//!
//! Why an elevation grid rather than Patchwork++'s concentric zones: the ground height is
//! *propagated* outwards from the sensor, cell by cell, with a bounded slope and step, so
//! a slope is followed wherever it goes, a curb (a step up to `max_step`) stays ground, and
//! a cell whose lowest return is far above its neighbours' ground (a car roof, a wall, a
//! point on a car's body) inherits the interpolated ground from around it instead of
//! becoming ground itself, so points under and on cars are measured against the road. It
//! is also two passes over the points and one over the cells, with no plane fitting,
//! which makes it fast. Points are then ground when they lie within `point_threshold` of
//! the bilinearly interpolated ground height (or of their own cell's, across a step, so a
//! curb face is not smoothed into a ramp).

use super::profile::GroundParams;

/// Per-point output of [`GroundSegmenter::segment`].
#[derive(Debug, Clone, Default)]
pub struct GroundLabels {
    /// `true` for ground points.
    pub ground: Vec<bool>,
    /// Height above the local ground, metres (NaN for non-finite points).
    pub height: Vec<f32>,
    /// Points with a NaN or infinite coordinate.
    pub non_finite: usize,
}

impl GroundLabels {
    /// Number of ground points.
    pub fn ground_count(&self) -> usize {
        self.ground.iter().filter(|g| **g).count()
    }
}

/// The elevation-grid segmenter; keeps its buffers between clouds.
#[derive(Debug, Clone)]
pub struct GroundSegmenter {
    params: GroundParams,
    n: usize,
    min_z: Vec<f32>,
    ground: Vec<f32>,
    age: Vec<u16>,
}

const EMPTY: f32 = f32::INFINITY;

impl GroundSegmenter {
    /// A segmenter with `params` (validated by the profile).
    pub fn new(params: GroundParams) -> Self {
        let n = (2.0 * params.range / params.cell_size).ceil().max(3.0) as usize | 1;
        GroundSegmenter {
            params,
            n,
            min_z: vec![EMPTY; n * n],
            ground: vec![0.0; n * n],
            age: vec![0; n * n],
        }
    }

    /// The settings.
    pub fn params(&self) -> &GroundParams {
        &self.params
    }

    /// Labels `points` (sensor at the origin, z up, gravity-aligned). `sensor_height` is the
    /// sensor's height above the ground under it when known; otherwise the ground under the
    /// sensor is estimated from the lowest returns near it. Non-finite points are
    /// non-ground with a NaN height; an empty cloud gives empty labels.
    pub fn segment(
        &mut self,
        points: &[[f32; 3]],
        sensor_height: Option<f64>,
        out: &mut GroundLabels,
    ) {
        out.ground.clear();
        out.height.clear();
        out.non_finite = 0;
        out.ground.resize(points.len(), false);
        out.height.resize(points.len(), f32::NAN);
        self.min_z.fill(EMPTY);
        let p = &self.params;
        let min_r2 = (p.min_range * p.min_range) as f32;
        let half = (self.n / 2) as f32 + 0.5;
        let inv = 1.0 / p.cell_size as f32;
        let nf = self.n as f32;
        let n = self.n;
        let min_z = &mut self.min_z[..];
        let mut non_finite = 0usize;
        for q in points {
            let (x, y, z) = (q[0], q[1], q[2]);
            if !(x.is_finite() && y.is_finite() && z.is_finite()) {
                non_finite += 1;
                continue;
            }
            let cx = x * inv + half;
            let cy = y * inv + half;
            // The range test also rejects points outside the grid (and is false for NaN).
            if x * x + y * y >= min_r2 && cx >= 0.0 && cy >= 0.0 && cx < nf && cy < nf {
                // Truncation is floor for these non-negative values (and needs no libm call).
                if let Some(m) = min_z.get_mut(cy as usize * n + cx as usize) {
                    *m = m.min(z);
                }
            }
        }
        out.non_finite = non_finite;
        let seed = match sensor_height.filter(|h| h.is_finite()) {
            Some(h) => -h as f32,
            None => self.estimate_seed(),
        };
        self.propagate(seed);
        self.classify(points, out);
    }

    /// Ground under the sensor from the 20th percentile of the cell minima within 12 m.
    fn estimate_seed(&self) -> f32 {
        let r = (12.0 / self.params.cell_size).ceil() as isize;
        let c = (self.n / 2) as isize;
        let mut v = Vec::new();
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (c + dx, c + dy);
                if x < 0 || y < 0 || x >= self.n as isize || y >= self.n as isize {
                    continue;
                }
                let m = self.min_z[y as usize * self.n + x as usize];
                if m.is_finite() {
                    v.push(m);
                }
            }
        }
        if v.is_empty() {
            return 0.0;
        }
        let k = v.len() / 5;
        *v.select_nth_unstable_by(k, f32::total_cmp).1
    }

    /// Ring by ring from the sensor cell: each cell's ground is its lowest return when that
    /// is within slope and step of the ground predicted from the inner ring, else the
    /// prediction (with its age, which widens the tolerance for the next ring).
    fn propagate(&mut self, seed: f32) {
        let n = self.n as isize;
        let c = n / 2;
        let p = &self.params;
        let slope_step = (p.max_slope * p.cell_size) as f32;
        let step = p.max_step as f32;
        // Neighbour weights 1/age² by age (ages are at most 60).
        let mut weight = [0f32; 64];
        for (a, w) in weight.iter_mut().enumerate().skip(1) {
            *w = 1.0 / (a * a) as f32;
        }
        let ci = (c * n + c) as usize;
        self.ground[ci] = seed;
        self.age[ci] = 1;
        for r in 1..=c {
            // Cells of ring r (Chebyshev distance r from the centre).
            let mut visit = |x: isize, y: isize| {
                let i = (y * n + x) as usize;
                let mut sum = 0.0f32;
                let mut wsum = 0.0f32;
                let mut min_age = u16::MAX;
                for (dx, dy) in [
                    (-1, -1),
                    (0, -1),
                    (1, -1),
                    (-1, 0),
                    (1, 0),
                    (-1, 1),
                    (0, 1),
                    (1, 1),
                ] {
                    let (nx, ny) = (x + dx, y + dy);
                    if (nx - c).abs().max((ny - c).abs()) >= r
                        || nx < 0
                        || ny < 0
                        || nx >= n
                        || ny >= n
                    {
                        continue;
                    }
                    let j = (ny * n + nx) as usize;
                    let a = self.age[j];
                    let w = weight[(a as usize).min(63)];
                    sum += w * self.ground[j];
                    wsum += w;
                    min_age = min_age.min(a);
                }
                let pred = if wsum > 0.0 { sum / wsum } else { seed };
                let tol = step + slope_step * min_age as f32;
                let m = self.min_z[i];
                if m.is_finite() && m <= pred + tol && m >= pred - tol - slope_step {
                    self.ground[i] = m;
                    self.age[i] = 1;
                } else {
                    self.ground[i] = pred;
                    self.age[i] = min_age.saturating_add(1).min(60);
                }
            };
            for x in (c - r)..=(c + r) {
                visit(x, c - r);
                visit(x, c + r);
            }
            for y in (c - r + 1)..(c + r) {
                visit(c - r, y);
                visit(c + r, y);
            }
        }
    }

    fn classify(&self, points: &[[f32; 3]], out: &mut GroundLabels) {
        let n = self.n;
        let half = (n / 2) as f32;
        let inv = 1.0 / self.params.cell_size as f32;
        let th = self.params.point_threshold as f32;
        let step = 0.5 * self.params.max_step as f32;
        let min_r2 = (self.params.min_range * self.params.min_range) as f32;
        let lim = (n - 1) as f32;
        let g = &self.ground[..];
        for ((q, height), ground) in points
            .iter()
            .zip(out.height.iter_mut())
            .zip(out.ground.iter_mut())
        {
            if !(q[0].is_finite() && q[1].is_finite() && q[2].is_finite()) {
                continue;
            }
            // Bilinear interpolation between the four surrounding cell centres.
            let fx = q[0] * inv + half;
            let fy = q[1] * inv + half;
            if !(fx >= 0.0 && fy >= 0.0 && fx < lim && fy < lim) {
                continue;
            }
            let (ix, iy) = (fx as usize, fy as usize);
            let (tx, ty) = (fx - ix as f32, fy - iy as f32);
            let i = iy * n + ix;
            let (Some(&[a, b]), Some(&[c, d])) = (
                g.get(i..i + 2).map(|s| [s[0], s[1]]).as_ref(),
                g.get(i + n..i + n + 2).map(|s| [s[0], s[1]]).as_ref(),
            ) else {
                continue;
            };
            let lo = a.min(b).min(c.min(d));
            let hi = a.max(b).max(c.max(d));
            let gz = if hi - lo > step {
                // A step (curb) between the cells: no smoothing across it, the point is
                // measured against the ground of its own cell.
                match (tx >= 0.5, ty >= 0.5) {
                    (false, false) => a,
                    (true, false) => b,
                    (false, true) => c,
                    (true, true) => d,
                }
            } else {
                (a * (1.0 - tx) + b * tx) * (1.0 - ty) + (c * (1.0 - tx) + d * tx) * ty
            };
            let h = q[2] - gz;
            *height = h;
            *ground = h < th && q[0] * q[0] + q[1] * q[1] >= min_r2;
        }
    }
}
