//! Submap likelihood fields and the scan matchers that search them.
//!
//! A field holds, per cell, `exp(-d²/2σ²)` of the distance `d` to the nearest laser hit
//! inserted into it (the hits are splatted with a precomputed kernel, so inserting a scan
//! costs its points times the kernel, not a distance transform). Matching maximises the mean
//! field value under the scan's points:
//!
//! - [`Field::refine`]: Gauss–Newton on the bilinearly interpolated field, with a quadratic
//!   prior pulling towards the predicted pose (so a corridor's free direction stays with the
//!   prediction) — the scan-to-submap odometry;
//! - [`Pyramid::search`]: exhaustive branch and bound over a window of positions and
//!   headings (Olson's multi-resolution correlative matching, as in Cartographer's fast
//!   correlative matcher): each level holds the maximum of the field over a square of 2^h
//!   cells, so a level's score bounds every finer candidate beneath it and the search finds
//!   the window's best discretised pose exactly — the loop-closure search.

use super::pose::Pose2;

/// A growable likelihood field in a submap's frame.
#[derive(Debug, Clone)]
pub struct Field {
    res: f64,
    /// Cell index of `data[0]`.
    origin: (i32, i32),
    w: usize,
    h: usize,
    data: Vec<f32>,
    /// Kernels for `SUB × SUB` positions of a hit within its cell.
    kernels: Vec<Vec<f32>>,
    kr: i32,
}

/// Sub-cell positions of a hit for which a kernel is precomputed, per axis.
pub const SUB: i32 = 4;

impl Field {
    /// An empty field of cell size `res` whose hits spread with standard deviation `sigma`.
    pub fn new(res: f64, sigma: f64) -> Self {
        let kr = (3.0 * sigma / res).ceil() as i32;
        let side = (2 * kr + 1) as usize;
        let mut kernels = Vec::new();
        for sy in 0..SUB {
            for sx in 0..SUB {
                // The hit at this sub-cell position, relative to its cell's centre.
                let ox = ((sx as f64 + 0.5) / SUB as f64 - 0.5) * res;
                let oy = ((sy as f64 + 0.5) / SUB as f64 - 0.5) * res;
                let mut kernel = vec![0.0f32; side * side];
                for dy in -kr..=kr {
                    for dx in -kr..=kr {
                        let ex = dx as f64 * res - ox;
                        let ey = dy as f64 * res - oy;
                        kernel[((dy + kr) as usize) * side + (dx + kr) as usize] =
                            (-(ex * ex + ey * ey) / (2.0 * sigma * sigma)).exp() as f32;
                    }
                }
                kernels.push(kernel);
            }
        }
        Field {
            res,
            origin: (0, 0),
            w: 0,
            h: 0,
            data: Vec::new(),
            kernels,
            kr,
        }
    }

    /// Cell size, m.
    pub fn resolution(&self) -> f64 {
        self.res
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.data.capacity() * 4
    }

    /// The cell holding point `p`.
    pub fn cell_of(&self, p: (f64, f64)) -> (i32, i32) {
        (
            (p.0 / self.res).floor() as i32,
            (p.1 / self.res).floor() as i32,
        )
    }

    /// Grows the field (by at least 4 m a side) so that cells `lo..=hi` exist.
    fn ensure(&mut self, lo: (i32, i32), hi: (i32, i32)) {
        let (x1, y1) = (
            self.origin.0 + self.w as i32 - 1,
            self.origin.1 + self.h as i32 - 1,
        );
        if self.w > 0 && lo.0 >= self.origin.0 && lo.1 >= self.origin.1 && hi.0 <= x1 && hi.1 <= y1
        {
            return;
        }
        let pad = (4.0 / self.res) as i32;
        let (nlo, nhi) = if self.w == 0 {
            ((lo.0 - pad, lo.1 - pad), (hi.0 + pad, hi.1 + pad))
        } else {
            (
                (self.origin.0.min(lo.0 - pad), self.origin.1.min(lo.1 - pad)),
                (x1.max(hi.0 + pad), y1.max(hi.1 + pad)),
            )
        };
        let (nw, nh) = ((nhi.0 - nlo.0 + 1) as usize, (nhi.1 - nlo.1 + 1) as usize);
        let mut data = vec![0.0f32; nw * nh];
        for j in 0..self.h {
            let dst =
                (j as i32 + self.origin.1 - nlo.1) as usize * nw + (self.origin.0 - nlo.0) as usize;
            data[dst..dst + self.w].copy_from_slice(&self.data[j * self.w..(j + 1) * self.w]);
        }
        self.origin = nlo;
        self.w = nw;
        self.h = nh;
        self.data = data;
    }

    /// The hit `p` quantised to a quarter cell (`SUB` per cell and axis), as stored by
    /// submaps.
    pub fn fine_of(&self, p: (f64, f64)) -> (i32, i32) {
        let q = self.res / SUB as f64;
        ((p.0 / q).floor() as i32, (p.1 / q).floor() as i32)
    }

    /// The centre of a quarter cell of [`Field::fine_of`].
    pub fn fine_center(&self, f: (i32, i32)) -> (f64, f64) {
        let q = self.res / SUB as f64;
        ((f.0 as f64 + 0.5) * q, (f.1 as f64 + 0.5) * q)
    }

    /// Inserts hits (in the field's frame).
    pub fn insert(&mut self, hits: &[(f64, f64)]) {
        if hits.is_empty() {
            return;
        }
        let fine: Vec<(i32, i32)> = hits.iter().map(|&p| self.fine_of(p)).collect();
        let cells: Vec<(i32, i32)> = fine
            .iter()
            .map(|f| (f.0.div_euclid(SUB), f.1.div_euclid(SUB)))
            .collect();
        let lo = cells
            .iter()
            .fold((i32::MAX, i32::MAX), |a, c| (a.0.min(c.0), a.1.min(c.1)));
        let hi = cells
            .iter()
            .fold((i32::MIN, i32::MIN), |a, c| (a.0.max(c.0), a.1.max(c.1)));
        self.ensure(
            (lo.0 - self.kr, lo.1 - self.kr),
            (hi.0 + self.kr, hi.1 + self.kr),
        );
        let side = (2 * self.kr + 1) as usize;
        for (c, f) in cells.into_iter().zip(fine) {
            let x0 = (c.0 - self.kr - self.origin.0) as usize;
            let y0 = (c.1 - self.kr - self.origin.1) as usize;
            let kernel = &self.kernels[(f.1.rem_euclid(SUB) * SUB + f.0.rem_euclid(SUB)) as usize];
            for ky in 0..side {
                let row = (y0 + ky) * self.w + x0;
                let dst = &mut self.data[row..row + side];
                let src = &kernel[ky * side..(ky + 1) * side];
                for (d, s) in dst.iter_mut().zip(src) {
                    *d = d.max(*s);
                }
            }
        }
    }

    /// The field at cell `c` (0 outside).
    #[inline]
    pub fn at(&self, c: (i32, i32)) -> f32 {
        let (x, y) = (c.0 - self.origin.0, c.1 - self.origin.1);
        if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
            0.0
        } else {
            self.data[y as usize * self.w + x as usize]
        }
    }

    /// The field at `p`, interpolated bicubically (Catmull–Rom, so that a wall's maximum
    /// is not pulled onto the cell centres as with bilinear interpolation), and its
    /// gradient.
    fn sample(&self, p: (f64, f64)) -> (f64, f64, f64) {
        // Cell centres sit at (i + 0.5)·res.
        let gx = p.0 / self.res - 0.5;
        let gy = p.1 / self.res - 0.5;
        let (fx, fy) = (gx.floor(), gy.floor());
        let (ix, iy) = (fx as i32, fy as i32);
        let (wx, dwx) = catmull_rom(gx - fx);
        let (wy, dwy) = catmull_rom(gy - fy);
        let (mut v, mut dx, mut dy) = (0.0, 0.0, 0.0);
        for (j, (wyj, dwyj)) in wy.iter().zip(&dwy).enumerate() {
            let (mut row, mut drow) = (0.0, 0.0);
            for (i, (wxi, dwxi)) in wx.iter().zip(&dwx).enumerate() {
                let f = self.at((ix + i as i32 - 1, iy + j as i32 - 1)) as f64;
                row += wxi * f;
                drow += dwxi * f;
            }
            v += wyj * row;
            dx += wyj * drow;
            dy += dwyj * row;
        }
        (v, dx / self.res, dy / self.res)
    }

    /// Mean interpolated field under `points` (sensor frame) at `pose`.
    pub fn score(&self, pose: &Pose2, points: &[(f64, f64)]) -> f64 {
        if points.is_empty() {
            return 0.0;
        }
        points
            .iter()
            .map(|&p| self.sample(pose.apply(p)).0)
            .sum::<f64>()
            / points.len() as f64
    }

    /// Fraction of `points` at `pose` that lie within `dist` of a hit of the field.
    pub fn agreement(&self, pose: &Pose2, points: &[(f64, f64)], min_value: f64) -> f64 {
        if points.is_empty() {
            return 0.0;
        }
        let n = points
            .iter()
            .filter(|&&p| self.at(self.cell_of(pose.apply(p))) as f64 >= min_value)
            .count();
        n as f64 / points.len() as f64
    }

    /// Gauss–Newton refinement of `start` that maximises the field under `points`, with the
    /// prior `weights` (translation, rotation) pulling towards `prior`. Returns the pose and
    /// its mean field value.
    pub fn refine(
        &self,
        start: &Pose2,
        prior: &Pose2,
        points: &[(f64, f64)],
        weights: (f64, f64),
    ) -> (Pose2, f64) {
        let mut pose = *start;
        let n = points.len().max(1) as f64;
        for _ in 0..12 {
            let (s, c) = pose.th.sin_cos();
            let mut h = nalgebra::Matrix3::<f64>::zeros();
            let mut g = nalgebra::Vector3::<f64>::zeros();
            for &(px, py) in points {
                let q = (pose.x + c * px - s * py, pose.y + s * px + c * py);
                let (v, dx, dy) = self.sample(q);
                // residual 1 - v; d(residual)/d(x, y, th)
                let dqx_dth = -s * px - c * py;
                let dqy_dth = c * px - s * py;
                let j = nalgebra::Vector3::new(-dx, -dy, -(dx * dqx_dth + dy * dqy_dth));
                h += j * j.transpose();
                g += j * (1.0 - v);
            }
            // The prior, scaled to the number of points (as a per-point weight).
            let (wt, wr) = (weights.0 * n, weights.1 * n);
            h[(0, 0)] += wt;
            h[(1, 1)] += wt;
            h[(2, 2)] += wr;
            g[0] += wt * (pose.x - prior.x);
            g[1] += wt * (pose.y - prior.y);
            g[2] += wr * super::pose::wrap(pose.th - prior.th);
            let Some(mut step) = h.lu().solve(&(-g)) else {
                break;
            };
            // Backtracking: a step must lower the cost (field misfit plus prior).
            let cost = |q: &Pose2| -> f64 {
                let misfit: f64 = points
                    .iter()
                    .map(|&p| (1.0 - self.sample(q.apply(p)).0).powi(2))
                    .sum();
                misfit
                    + wt * ((q.x - prior.x).powi(2) + (q.y - prior.y).powi(2))
                    + wr * super::pose::wrap(q.th - prior.th).powi(2)
            };
            let now = cost(&pose);
            let mut moved = false;
            for _ in 0..6 {
                let trial = Pose2::new(pose.x + step[0], pose.y + step[1], pose.th + step[2]);
                if cost(&trial) < now {
                    pose = trial;
                    moved = true;
                    break;
                }
                step *= 0.5;
            }
            if !moved || (step[0].abs() < 1e-4 && step[1].abs() < 1e-4 && step[2].abs() < 1e-5) {
                break;
            }
        }
        let sc = self.score(&pose, points);
        (pose, sc)
    }

    /// How well `points` at `pose` pin the translation: the smaller over the larger
    /// eigenvalue of the translation block of the matching Hessian (Σ JᵀJ). Near 0 in a
    /// corridor (sliding along it changes nothing), near 1 in a corner.
    pub fn translation_constraint(&self, pose: &Pose2, points: &[(f64, f64)]) -> f64 {
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for &p in points {
            let (_, dx, dy) = self.sample(pose.apply(p));
            a += dx * dx;
            b += dx * dy;
            c += dy * dy;
        }
        let tr = a + c;
        let disc = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
        let (hi, lo) = (0.5 * (tr + disc), 0.5 * (tr - disc));
        if hi <= 0.0 { 0.0 } else { (lo / hi).max(0.0) }
    }

    /// Brute-force search of a small window (`±k_xy` steps of `step_xy`, `±k_th` steps of
    /// `step_th`) around `center`: the best pose by mean field value.
    pub fn grid_search(
        &self,
        center: &Pose2,
        points: &[(f64, f64)],
        (step_xy, k_xy): (f64, i32),
        (step_th, k_th): (f64, i32),
    ) -> (Pose2, f64) {
        let mut best = (*center, self.score_cells(center, points));
        let mut rotated = Vec::with_capacity(points.len());
        for it in -k_th..=k_th {
            let th = center.th + it as f64 * step_th;
            let (s, c) = th.sin_cos();
            rotated.clear();
            rotated.extend(points.iter().map(|&(x, y)| (c * x - s * y, s * x + c * y)));
            for iy in -k_xy..=k_xy {
                for ix in -k_xy..=k_xy {
                    let (dx, dy) = (
                        center.x + ix as f64 * step_xy,
                        center.y + iy as f64 * step_xy,
                    );
                    let mut sum = 0.0f32;
                    for &(x, y) in &rotated {
                        sum += self.at(self.cell_of((x + dx, y + dy)));
                    }
                    let sc = sum as f64 / points.len().max(1) as f64;
                    if sc > best.1 + 1e-9 {
                        best = (Pose2::new(dx, dy, th), sc);
                    }
                }
            }
        }
        best
    }

    fn score_cells(&self, pose: &Pose2, points: &[(f64, f64)]) -> f64 {
        let sum: f32 = points
            .iter()
            .map(|&p| self.at(self.cell_of(pose.apply(p))))
            .sum();
        sum as f64 / points.len().max(1) as f64
    }
}

/// Catmull–Rom weights of the four samples around `t` ∈ [0, 1) and their derivatives.
fn catmull_rom(t: f64) -> ([f64; 4], [f64; 4]) {
    let (t2, t3) = (t * t, t * t * t);
    (
        [
            0.5 * (-t3 + 2.0 * t2 - t),
            0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
            0.5 * (-3.0 * t3 + 4.0 * t2 + t),
            0.5 * (t3 - t2),
        ],
        [
            0.5 * (-3.0 * t2 + 4.0 * t - 1.0),
            0.5 * (9.0 * t2 - 10.0 * t),
            0.5 * (-9.0 * t2 + 8.0 * t + 1.0),
            0.5 * (3.0 * t2 - 2.0 * t),
        ],
    )
}

/// Maxima of a field over squares of 2^h cells, h = 0..depth, for branch and bound.
#[derive(Debug, Clone)]
pub struct Pyramid {
    res: f64,
    origin: (i32, i32),
    w: usize,
    h: usize,
    /// levels[h][y·w + x] = max of the field over cells x..x+2^h, y..y+2^h (field origin).
    levels: Vec<Vec<f32>>,
}

/// One branch-and-bound candidate: rotation index, offset in cells, level, bound.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    rot: usize,
    ox: i32,
    oy: i32,
    level: usize,
    score: f32,
}

impl Pyramid {
    /// The pyramid of `field` with `depth` levels.
    pub fn new(field: &Field, depth: usize) -> Self {
        let (w, h) = (field.w, field.h);
        let mut levels = vec![field.data.clone()];
        for l in 1..depth {
            let prev = &levels[l - 1];
            let half = 1usize << (l - 1);
            // Max over x..x+2^l from two squares of 2^(l-1) (first along x, then y).
            let mut tmp = vec![0.0f32; w * h];
            for y in 0..h {
                let row = y * w;
                for x in 0..w {
                    let a = prev[row + x];
                    let b = if x + half < w {
                        prev[row + x + half]
                    } else {
                        0.0
                    };
                    tmp[row + x] = a.max(b);
                }
            }
            let mut out = vec![0.0f32; w * h];
            for y in 0..h {
                for x in 0..w {
                    let a = tmp[y * w + x];
                    let b = if y + half < h {
                        tmp[(y + half) * w + x]
                    } else {
                        0.0
                    };
                    out[y * w + x] = a.max(b);
                }
            }
            levels.push(out);
        }
        Pyramid {
            res: field.res,
            origin: field.origin,
            w,
            h,
            levels,
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.levels.iter().map(|l| l.capacity() * 4).sum()
    }

    #[inline]
    fn at(&self, level: usize, c: (i32, i32)) -> f32 {
        let (x, y) = (c.0 - self.origin.0, c.1 - self.origin.1);
        if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
            0.0
        } else {
            self.levels[level][y as usize * self.w + x as usize]
        }
    }

    /// The best discretised pose within `±window_xy` m and `±window_th` rad of `center` whose
    /// mean field value is at least `min_score`, with that value; `None` when none reaches it.
    pub fn search(
        &self,
        center: &Pose2,
        points: &[(f64, f64)],
        window_xy: f64,
        window_th: f64,
        min_score: f64,
    ) -> Option<(Pose2, f64)> {
        self.search_excluding(center, points, window_xy, window_th, min_score, None)
    }

    /// [`Pyramid::search`] over the window less the disk `exclude` (centre x, y and radius,
    /// m, in the field's frame): the best pose that is a different place from the one at
    /// the disk's centre, which tells whether a match is unique.
    pub fn search_excluding(
        &self,
        center: &Pose2,
        points: &[(f64, f64)],
        window_xy: f64,
        window_th: f64,
        min_score: f64,
        exclude: Option<(f64, f64, f64)>,
    ) -> Option<(Pose2, f64)> {
        self.branch_and_bound(
            center,
            points,
            (window_xy, window_th),
            min_score,
            exclude,
            false,
        )
    }

    /// Some pose of the window less the disk `exclude` (see [`Pyramid::search_excluding`])
    /// that scores at least `min_score`, the first the search reaches (not necessarily the
    /// best): whether another place matches that well, at a fraction of a full search.
    pub fn any_excluding(
        &self,
        center: &Pose2,
        points: &[(f64, f64)],
        window_xy: f64,
        window_th: f64,
        min_score: f64,
        exclude: (f64, f64, f64),
    ) -> Option<(Pose2, f64)> {
        self.branch_and_bound(
            center,
            points,
            (window_xy, window_th),
            min_score,
            Some(exclude),
            true,
        )
    }

    /// The branch and bound of the searches above; `stop_at_first`: stop at the first pose that
    /// reaches `min_score`.
    fn branch_and_bound(
        &self,
        center: &Pose2,
        points: &[(f64, f64)],
        (window_xy, window_th): (f64, f64),
        min_score: f64,
        exclude: Option<(f64, f64, f64)>,
        stop_at_first: bool,
    ) -> Option<(Pose2, f64)> {
        if points.is_empty() {
            return None;
        }
        let depth = self.levels.len();
        let max_r = points
            .iter()
            .map(|p| p.0.hypot(p.1))
            .fold(0.0f64, f64::max)
            .max(self.res);
        // The heading step that moves the farthest point by about one cell.
        let dth = (1.0 - self.res * self.res / (2.0 * max_r * max_r))
            .clamp(-1.0, 1.0)
            .acos()
            .max(1e-4);
        let nth = (window_th / dth).ceil() as i32;
        let nxy = (window_xy / self.res).ceil() as i32;
        // Each rotation's points, discretised, relative to the window's lowest offset.
        let mut rotations: Vec<(f64, Vec<(i32, i32)>)> = Vec::new();
        for k in -nth..=nth {
            let th = center.th + k as f64 * dth;
            let (s, c) = th.sin_cos();
            let cells = points
                .iter()
                .map(|&(x, y)| {
                    let px = center.x + c * x - s * y;
                    let py = center.y + s * x + c * y;
                    (
                        (px / self.res).floor() as i32 - nxy,
                        (py / self.res).floor() as i32 - nxy,
                    )
                })
                .collect();
            rotations.push((th, cells));
        }
        let span = 2 * nxy + 1;
        let n = points.len() as f32;
        // Whether the offsets [ox, ox + size) × [oy, oy + size) lie wholly in the excluded
        // disk (its farthest corner inside).
        let excluded = |ox: i32, oy: i32, size: i32| -> bool {
            let Some((ex, ey, r)) = exclude else {
                return false;
            };
            let x0 = center.x + (ox - nxy) as f64 * self.res - ex;
            let y0 = center.y + (oy - nxy) as f64 * self.res - ey;
            let x1 = x0 + (size - 1) as f64 * self.res;
            let y1 = y0 + (size - 1) as f64 * self.res;
            x0.abs().max(x1.abs()).hypot(y0.abs().max(y1.abs())) <= r
        };
        let score = |rot: usize, ox: i32, oy: i32, level: usize| -> f32 {
            rotations[rot]
                .1
                .iter()
                .map(|&(x, y)| self.at(level, (x + ox, y + oy)))
                .sum::<f32>()
                / n
        };
        // Top-level candidates, best first.
        let top = depth - 1;
        let step = 1i32 << top;
        let mut stack: Vec<Candidate> = Vec::new();
        let mut first = Vec::new();
        for rot in 0..rotations.len() {
            let mut oy = 0;
            while oy < span {
                let mut ox = 0;
                while ox < span {
                    first.push(Candidate {
                        rot,
                        ox,
                        oy,
                        level: top,
                        score: score(rot, ox, oy, top),
                    });
                    ox += step;
                }
                oy += step;
            }
        }
        first.sort_by(|a, b| a.score.total_cmp(&b.score));
        stack.extend(
            first
                .into_iter()
                .filter(|c| c.score as f64 >= min_score && !excluded(c.ox, c.oy, step)),
        );
        let mut best: Option<Candidate> = None;
        let mut best_score = min_score as f32;
        while let Some(c) = stack.pop() {
            if c.score < best_score || (best.is_some() && c.score <= best_score) {
                continue;
            }
            if c.level == 0 {
                best_score = c.score;
                best = Some(c);
                if stop_at_first {
                    break;
                }
                continue;
            }
            let l = c.level - 1;
            let half = 1i32 << l;
            let mut children = Vec::with_capacity(4);
            for (dx, dy) in [(0, 0), (half, 0), (0, half), (half, half)] {
                let (ox, oy) = (c.ox + dx, c.oy + dy);
                if ox >= span || oy >= span {
                    continue;
                }
                if excluded(ox, oy, half) {
                    continue;
                }
                let s = score(c.rot, ox, oy, l);
                if s >= best_score {
                    children.push(Candidate {
                        rot: c.rot,
                        ox,
                        oy,
                        level: l,
                        score: s,
                    });
                }
            }
            children.sort_by(|a, b| a.score.total_cmp(&b.score));
            stack.extend(children);
        }
        let b = best?;
        let th = rotations[b.rot].0;
        Some((
            Pose2::new(
                center.x + (b.ox - nxy) as f64 * self.res,
                center.y + (b.oy - nxy) as f64 * self.res,
                th,
            ),
            b.score as f64,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A room's walls as points 2 cm apart.
    fn room() -> Vec<(f64, f64)> {
        let mut pts = Vec::new();
        for k in 0..400 {
            let t = k as f64 * 0.02;
            pts.push((t - 3.0, -2.0));
            pts.push((t - 3.0, 3.0));
            pts.push((-3.0, t * 0.625 - 2.0));
            pts.push((5.0, t * 0.625 - 2.0));
        }
        // A pillar breaks the symmetry.
        for k in 0..50 {
            let a = k as f64 * 0.125;
            pts.push((1.0 + 0.3 * a.cos(), 0.5 + 0.3 * a.sin()));
        }
        pts
    }

    #[test]
    fn a_repeating_place_has_an_alternative_as_good_as_the_best() {
        // A corridor with a post every 2 m: shifted by 2 m along it, a scan fits as well.
        let mut map = Vec::new();
        for k in 0..1000 {
            let x = k as f64 * 0.02 - 10.0;
            map.push((x, -1.0));
            map.push((x, 1.0));
        }
        for post in -4..=4 {
            for k in 0..20 {
                let a = k as f64 * 0.314;
                map.push((post as f64 * 2.0 + 0.1 * a.cos(), -0.8 + 0.1 * a.sin()));
            }
        }
        let mut f = Field::new(0.05, 0.1);
        f.insert(&map);
        let pyr = Pyramid::new(&f, 6);
        // What the robot at x = 0.3 sees within 5 m.
        let truth = Pose2::new(0.3, 0.0, 0.0);
        let scan: Vec<(f64, f64)> = map
            .iter()
            .filter(|p| (p.0 - truth.x).abs() < 5.0)
            .step_by(3)
            .map(|&p| truth.inverse().apply(p))
            .collect();
        let start = Pose2::new(0.0, 0.0, 0.0);
        let (best, sc) = pyr.search(&start, &scan, 2.5, 0.1, 0.3).expect("a match");
        let (other, other_score) = pyr
            .search_excluding(&start, &scan, 2.5, 0.1, 0.3, Some((best.x, best.y, 1.0)))
            .expect("the next post's place");
        assert!((other.x - best.x).abs() > 1.5, "{best:?} {other:?}");
        assert!(other_score > 0.9 * sc, "{other_score} vs {sc}");
        // Excluding a disk that holds the whole window leaves nothing.
        assert!(
            pyr.search_excluding(&start, &scan, 0.5, 0.1, 0.3, Some((0.0, 0.0, 1.0)))
                .is_none()
        );
    }

    #[test]
    fn branch_and_bound_and_refinement_find_a_displaced_scan() {
        let mut f = Field::new(0.05, 0.1);
        f.insert(&room());
        let truth = Pose2::new(0.7, -0.4, 0.15);
        // The scan: the room seen from `truth`, every 7th point.
        let scan: Vec<(f64, f64)> = room()
            .iter()
            .step_by(7)
            .map(|&p| truth.inverse().apply(p))
            .collect();
        let pyr = Pyramid::new(&f, 6);
        let (found, sc) = pyr
            .search(&Pose2::new(0.0, 0.0, 0.0), &scan, 1.5, 0.3, 0.5)
            .expect("a match");
        assert!(found.dist(&truth) < 0.06, "{found:?}");
        assert!((found.th - truth.th).abs() < 0.01, "{found:?}");
        assert!(sc > 0.9);
        let (refined, sc) = f.refine(&found, &found, &scan, (0.0, 0.0));
        assert!(refined.dist(&truth) < 0.01, "{refined:?}");
        assert!((refined.th - truth.th).abs() < 0.002);
        assert!(sc > 0.95);
        assert!(f.agreement(&refined, &scan, 0.6) > 0.95);
        // The room has one pillar: no other place matches nearly as well.
        let (other, other_score) = pyr
            .search_excluding(
                &Pose2::new(0.0, 0.0, 0.0),
                &scan,
                1.5,
                0.3,
                0.2,
                Some((found.x, found.y, 0.5)),
            )
            .expect("some other pose scores above 0.2");
        assert!(other.dist(&found) > 0.5, "{other:?}");
        assert!(other_score < 0.8 * sc, "{other_score} vs {sc}");
        // Far off, the threshold rejects.
        assert!(
            pyr.search(&Pose2::new(20.0, 20.0, 0.0), &scan, 1.0, 0.1, 0.5)
                .is_none()
        );
    }
}
