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

/// The elevation-grid segmenter; keeps its buffers between clouds (no allocation per cloud
/// once they have grown to the largest cloud seen).
#[derive(Debug, Clone)]
pub struct GroundSegmenter {
    params: GroundParams,
    n: usize,
    /// Lowest return per cell, in LANES copies of `n·n + 1` cells (the last collects the
    /// rejected points) while binning, then merged into the first.
    min_z: Vec<f32>,
    /// The propagated ground (row-major), with ages and weights.
    rows: Layer,
    /// The same, transposed, for the left and right columns of the rings.
    cols: Layer,
    /// A column's lowest returns.
    col_z: Vec<f32>,
    /// Per cell `i = iy·n + ix` the ground of the four cells `i, i+1, i+n, i+n+1` (the
    /// corners of the interpolation square), so a point reads them with one load, and 1
    /// where they differ by more than half a step (else 0).
    quad: Vec<[f32; 5]>,
    /// The CPU has AVX2: the point passes run their 8-wide builds.
    avx2: bool,
}

const EMPTY: f32 = f32::INFINITY;
/// Copies of the cell minima while binning (see [`bin_block`]).
const LANES: usize = 4;
const MAX_AGE: u16 = 60;

impl GroundSegmenter {
    /// A segmenter with `params` (validated by the profile).
    pub fn new(params: GroundParams) -> Self {
        let n = (2.0 * params.range / params.cell_size).ceil().max(3.0) as usize | 1;
        GroundSegmenter {
            params,
            n,
            min_z: vec![EMPTY; (n * n + 1) * LANES],
            rows: Layer::new(n * n),
            cols: Layer::new(n * n),
            col_z: vec![EMPTY; n],
            quad: vec![[0.0; 5]; n * n],
            #[cfg(target_arch = "x86_64")]
            avx2: std::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            avx2: false,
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
        out.non_finite = self.bin_points(points);
        let seed = match sensor_height.filter(|h| h.is_finite()) {
            Some(h) => -h as f32,
            None => self.estimate_seed(),
        };
        self.propagate(seed);
        self.fill_quads();
        self.classify(points, out);
    }

    /// The first pass: the lowest return per cell. Returns the number of non-finite points.
    fn bin_points(&mut self, points: &[[f32; 3]]) -> usize {
        let p = &self.params;
        let k = BinConsts {
            min_r2: (p.min_range * p.min_range) as f32,
            half: (self.n / 2) as f32 + 0.5,
            inv: 1.0 / p.cell_size as f32,
            nf: self.n as f32,
            n: self.n as u32,
        };
        self.min_z.fill(EMPTY);
        let non_finite = match self.avx2 {
            // SAFETY: the CPU has AVX2 (`new` checked), the only requirement of a function
            // compiled for it.
            #[cfg(target_arch = "x86_64")]
            true => unsafe { bin_avx2(&k, points, &mut self.min_z) },
            _ => bin_block(&k, points, &mut self.min_z),
        };
        self.merge_lanes();
        non_finite
    }

    /// Folds the LANES copies of the cell minima into the first.
    fn merge_lanes(&mut self) {
        let stride = self.n * self.n + 1;
        let (first, rest) = self.min_z.split_at_mut(stride);
        for lane in rest.chunks_exact(stride) {
            for (m, v) in first.iter_mut().zip(lane) {
                *m = if *v < *m { *v } else { *m };
            }
        }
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
    ///
    /// A cell of ring r (Chebyshev distance r from the centre) has its inner neighbours on
    /// the next row or column inwards only: for the top row `y = c - r` they are the cells
    /// `x-1..=x+1` of row `c - r + 1` clipped to ring r-1's span `c-r+1..=c+r-1`, and
    /// likewise for the other three sides, so no neighbour needs a test. The top and bottom
    /// rows (corners included) read only the rows inwards; the left and right columns read
    /// the columns inwards and their corners, which a transposed copy holds as rows: so every
    /// side is a row of one of the two layouts, and its cells with three inner neighbours are
    /// one loop over slices that vectorises.
    fn propagate(&mut self, seed: f32) {
        let n = self.n;
        let c = n / 2;
        let p = &self.params;
        let rule = Rule {
            slope_step: (p.max_slope * p.cell_size) as f32,
            step: p.max_step as f32,
        };
        let rows = &mut self.rows;
        let cols = &mut self.cols;
        let min_z = &self.min_z[..n * n];
        let col_z = &mut self.col_z[..];
        let ci = c * n + c;
        for l in [&mut *rows, &mut *cols] {
            (l.ground[ci], l.age[ci], l.weight[ci]) = (seed, 1, 1.0);
        }
        for r in 1..=c {
            let (lo, hi) = (c - r, c + r);
            // Ring r-1 spans lo+1..=hi-1 on both axes.
            let (ilo, ihi) = (lo + 1, hi - 1);
            for (y, iy) in [(lo, ilo), (hi, ihi)] {
                let z = &min_z[y * n..(y + 1) * n];
                rows.side(&rule, n, y, iy, lo..=hi, ilo, ihi, z);
                for x in [lo, hi] {
                    cols.ground[x * n + y] = rows.ground[y * n + x];
                    cols.age[x * n + y] = rows.age[y * n + x];
                    cols.weight[x * n + y] = rows.weight[y * n + x];
                }
            }
            for (x, ix) in [(lo, ilo), (hi, ihi)] {
                for (y, z) in col_z.iter_mut().enumerate().take(hi).skip(ilo) {
                    *z = min_z[y * n + x];
                }
                cols.side(&rule, n, x, ix, ilo..=ihi, ilo, ihi, col_z);
                for y in ilo..=ihi {
                    rows.ground[y * n + x] = cols.ground[x * n + y];
                }
            }
        }
    }

    /// The interpolation squares of the propagated ground.
    fn fill_quads(&mut self) {
        let n = self.n;
        let step = 0.5 * self.params.max_step as f32;
        let g = &self.rows.ground[..];
        for iy in 0..n - 1 {
            let row = &g[iy * n..(iy + 2) * n];
            let quads = &mut self.quad[iy * n..iy * n + n - 1];
            for (ix, q) in quads.iter_mut().enumerate() {
                let (a, b, c, d) = (row[ix], row[ix + 1], row[n + ix], row[n + ix + 1]);
                let lo = a.min(b).min(c.min(d));
                let hi = a.max(b).max(c.max(d));
                *q = [a, b, c, d, f32::from(u8::from(hi - lo > step))];
            }
        }
    }

    /// The second pass: each point against the bilinearly interpolated ground.
    fn classify(&self, points: &[[f32; 3]], out: &mut GroundLabels) {
        let k = ClassifyConsts {
            n: self.n as u32,
            half: (self.n / 2) as f32,
            inv: 1.0 / self.params.cell_size as f32,
            th: self.params.point_threshold as f32,
            min_r2: (self.params.min_range * self.params.min_range) as f32,
            lim: (self.n - 1) as f32,
        };
        out.ground.clear();
        out.height.clear();
        out.ground.resize(points.len(), false);
        out.height.resize(points.len(), f32::NAN);
        let (height, ground) = (&mut out.height[..], &mut out.ground[..]);
        match self.avx2 {
            // SAFETY: the CPU has AVX2 (`new` checked), the only requirement of a function
            // compiled for it.
            #[cfg(target_arch = "x86_64")]
            true => unsafe { classify_avx2(&k, points, &self.quad, height, ground) },
            _ => classify_points(&k, points, &self.quad, height, ground),
        }
    }
}

/// The propagation's acceptance rule.
struct Rule {
    slope_step: f32,
    step: f32,
}

impl Rule {
    /// A cell from the weighted sum of its inner neighbours' ground, their total weight and
    /// youngest age, and its lowest return `m`: (ground, age, weight 1/age²).
    #[inline(always)]
    fn apply(&self, sum: f32, wsum: f32, min_age: u16, m: f32) -> (f32, u16, f32) {
        // Every cell has an inner neighbour of age ≥ 1, so wsum > 0.
        let pred = sum / wsum;
        let tol = self.step + self.slope_step * min_age as f32;
        let a = min_age.saturating_add(1).min(MAX_AGE);
        if m.is_finite() & (m <= pred + tol) & (m >= pred - tol - self.slope_step) {
            (m, 1, 1.0)
        } else {
            (pred, a, 1.0 / (u32::from(a) * u32::from(a)) as f32)
        }
    }
}

/// Ground, age and neighbour weight (1/age²) per cell, in one layout (row-major, or
/// transposed for the columns).
#[derive(Debug, Clone)]
struct Layer {
    ground: Vec<f32>,
    age: Vec<u16>,
    weight: Vec<f32>,
}

/// Line `out` as `&mut` and line `inp` (≠ `out`) as `&` of a row-major `n`-wide grid.
fn two_lines<T>(v: &mut [T], n: usize, out: usize, inp: usize) -> (&mut [T], &[T]) {
    if out < inp {
        let (a, b) = v.split_at_mut(inp * n);
        (&mut a[out * n..(out + 1) * n], &b[..n])
    } else {
        let (a, b) = v.split_at_mut(out * n);
        (&mut b[..n], &a[inp * n..(inp + 1) * n])
    }
}

impl Layer {
    fn new(cells: usize) -> Self {
        Layer {
            ground: vec![0.0; cells],
            age: vec![0; cells],
            weight: vec![0.0; cells],
        }
    }

    /// Cells `span` of line `out` from line `inp`, their neighbours clipped to
    /// `ilo..=ihi`; `z` holds the lowest returns of line `out`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn side(
        &mut self,
        rule: &Rule,
        n: usize,
        out: usize,
        inp: usize,
        span: std::ops::RangeInclusive<usize>,
        ilo: usize,
        ihi: usize,
        z: &[f32],
    ) {
        let (og, ig) = two_lines(&mut self.ground, n, out, inp);
        let (oa, ia) = two_lines(&mut self.age, n, out, inp);
        let (ow, iw) = two_lines(&mut self.weight, n, out, inp);
        // Cells with fewer than three inner neighbours, one by one.
        let mut one = |x: usize| {
            let (a, b) = (x.saturating_sub(1).max(ilo), (x + 1).min(ihi));
            let (mut sum, mut wsum, mut min_age) = (0f32, 0f32, u16::MAX);
            for j in a..=b {
                sum += iw[j] * ig[j];
                wsum += iw[j];
                min_age = min_age.min(ia[j]);
            }
            (og[x], oa[x], ow[x]) = rule.apply(sum, wsum, min_age, z[x]);
        };
        let (s, e) = (*span.start(), *span.end());
        if ihi < ilo + 2 {
            (s..=e).for_each(&mut one);
            return;
        }
        (s..=ilo).chain(ihi..=e).for_each(&mut one);
        // The others: x in ilo+1..ihi, neighbours x-1, x, x+1 (in this order, as above).
        let m = ihi - ilo - 1;
        let (og, oa, ow, z) = (
            &mut og[ilo + 1..ihi],
            &mut oa[ilo + 1..ihi],
            &mut ow[ilo + 1..ihi],
            &z[ilo + 1..ihi],
        );
        let (g0, g1, g2) = (&ig[ilo..ihi - 1], &ig[ilo + 1..ihi], &ig[ilo + 2..=ihi]);
        let (a0, a1, a2) = (&ia[ilo..ihi - 1], &ia[ilo + 1..ihi], &ia[ilo + 2..=ihi]);
        let (w0, w1, w2) = (&iw[ilo..ihi - 1], &iw[ilo + 1..ihi], &iw[ilo + 2..=ihi]);
        for j in 0..m {
            let sum = 0.0 + w0[j] * g0[j] + w1[j] * g1[j] + w2[j] * g2[j];
            let wsum = 0.0 + w0[j] + w1[j] + w2[j];
            let min_age = a0[j].min(a1[j]).min(a2[j]);
            (og[j], oa[j], ow[j]) = rule.apply(sum, wsum, min_age, z[j]);
        }
    }
}

/// `⌊v⌋` for `v` clamped to `0..=lim` (NaN to 0), `lim < 2²³` (the grid's side), as an
/// integer and as a float, without a float-to-int cast (Rust's saturating casts do not
/// vectorise): adding 2²³ rounds to an integer, which the low mantissa bits then hold.
#[inline(always)]
fn floor_index(v: f32, lim: f32) -> (u32, f32) {
    const BIG: f32 = 8_388_608.0;
    let v = v.max(0.0).min(lim);
    let r = (v + BIG) - BIG;
    let f = if r > v { r - 1.0 } else { r };
    ((f + BIG).to_bits() - BIG.to_bits(), f)
}

/// What [`bin_block`] needs of the segmenter.
struct BinConsts {
    min_r2: f32,
    half: f32,
    inv: f32,
    nf: f32,
    n: u32,
}

/// [`bin_block`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn bin_avx2(k: &BinConsts, points: &[[f32; 3]], min_z: &mut [f32]) -> usize {
    bin_block(k, points, min_z)
}

/// The lowest return per cell into `min_z` (`n·n` cells and one for the rejected points),
/// a block of points at a time: their cells (branch-free, so that it vectorises), then the
/// minima. Returns the number of non-finite points.
#[inline(always)]
fn bin_block(k: &BinConsts, points: &[[f32; 3]], min_z: &mut [f32]) -> usize {
    let reject = k.n * k.n;
    let stride = reject as usize + 1;
    let mut cell = [0u32; BLOCK];
    let mut non_finite = 0usize;
    for pts in points.chunks(BLOCK) {
        let mut bad = 0u32;
        for (q, cell) in pts.iter().zip(cell.iter_mut()) {
            let (x, y, z) = (q[0], q[1], q[2]);
            bad += u32::from(!(x.is_finite() & y.is_finite() & z.is_finite()));
            let cx = x * k.inv + k.half;
            let cy = y * k.inv + k.half;
            // The comparisons are false for NaN (and for an infinite x or y).
            let inside = z.is_finite()
                & (x * x + y * y >= k.min_r2)
                & (cx >= 0.0)
                & (cy >= 0.0)
                & (cx < k.nf)
                & (cy < k.nf);
            let ((ix, _), (iy, _)) = (floor_index(cx, k.nf), floor_index(cy, k.nf));
            let i = iy.wrapping_mul(k.n).wrapping_add(ix);
            *cell = if inside { i } else { reject };
        }
        non_finite += bad as usize;
        // Consecutive points mostly fall in the same cell: LANES copies of the grid, point j
        // into copy j % LANES, so that the load-min-store chains through memory interleave.
        for (cells, zs) in cell.chunks_exact(LANES).zip(pts.chunks_exact(LANES)) {
            for (l, (i, q)) in cells.iter().zip(zs).enumerate() {
                if let Some(m) = min_z.get_mut(l * stride + *i as usize) {
                    let (z, v) = (q[2], *m);
                    *m = if z < v { z } else { v };
                }
            }
        }
        let tail = pts.len() / LANES * LANES;
        for (i, q) in cell[tail..pts.len()].iter().zip(&pts[tail..]) {
            if let Some(m) = min_z.get_mut(*i as usize) {
                let (z, v) = (q[2], *m);
                *m = if z < v { z } else { v };
            }
        }
    }
    non_finite
}

/// What [`classify_points`] needs of the segmenter.
struct ClassifyConsts {
    n: u32,
    half: f32,
    inv: f32,
    th: f32,
    min_r2: f32,
    lim: f32,
}

/// [`classify_points`] compiled for AVX2 (8 points at a time).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn classify_avx2(
    k: &ClassifyConsts,
    points: &[[f32; 3]],
    quad: &[[f32; 5]],
    height: &mut [f32],
    ground: &mut [bool],
) {
    classify_points(k, points, quad, height, ground)
}

/// Points per block of [`bin_block`] and [`classify_points`] (their scratch arrays stay in
/// L1).
const BLOCK: usize = 64;

/// Each point against the bilinear interpolation of its square `quad`, a block of points at
/// a time in three branch-free loops (so that the first and the last vectorise): cell and
/// position in it; the squares' corners; the interpolation and the threshold.
#[inline(always)]
fn classify_points(
    k: &ClassifyConsts,
    points: &[[f32; 3]],
    quad: &[[f32; 5]],
    height: &mut [f32],
    ground: &mut [bool],
) {
    let mut cell = [0u32; BLOCK];
    let (mut tx, mut ty) = ([0f32; BLOCK], [0f32; BLOCK]);
    let (mut ok, mut near) = ([false; BLOCK], [false; BLOCK]);
    let mut corner = [[0f32; BLOCK]; 5];
    for ((pts, height), ground) in points
        .chunks(BLOCK)
        .zip(height.chunks_mut(BLOCK))
        .zip(ground.chunks_mut(BLOCK))
    {
        let m = pts.len();
        for (j, q) in pts.iter().enumerate() {
            let (x, y, z) = (q[0], q[1], q[2]);
            // Bilinear interpolation between the four surrounding cell centres.
            let fx = x * k.inv + k.half;
            let fy = y * k.inv + k.half;
            // False for NaN; an infinite z would give a non-finite height.
            let inside = (fx >= 0.0) & (fy >= 0.0) & (fx < k.lim) & (fy < k.lim) & z.is_finite();
            let ((ix, x0), (iy, y0)) = (floor_index(fx, k.lim), floor_index(fy, k.lim));
            cell[j] = if inside {
                iy.wrapping_mul(k.n).wrapping_add(ix)
            } else {
                0
            };
            tx[j] = fx - x0;
            ty[j] = fy - y0;
            ok[j] = inside;
            near[j] = x * x + y * y < k.min_r2;
        }
        for (j, i) in cell[..m].iter().enumerate() {
            let q = quad.get(*i as usize).copied().unwrap_or_default();
            for (c, v) in corner.iter_mut().zip(q) {
                c[j] = v;
            }
        }
        let [ca, cb, cc, cd, cs] = &corner;
        for (j, (q, (height, ground))) in pts
            .iter()
            .zip(height.iter_mut().zip(ground.iter_mut()))
            .enumerate()
        {
            let (a, b, c, d) = (ca[j], cb[j], cc[j], cd[j]);
            // A step (curb) between the cells: no smoothing across it, the point is measured
            // against the ground of its own cell, i.e. the corner its half-cell quadrant is
            // nearest to (the formula below with tx, ty rounded to 0 or 1 gives exactly that
            // corner).
            let step = cs[j] != 0.0;
            let round = |t: f32| if t >= 0.5 { 1.0 } else { 0.0 };
            let tx = if step { round(tx[j]) } else { tx[j] };
            let ty = if step { round(ty[j]) } else { ty[j] };
            let gz = (a * (1.0 - tx) + b * tx) * (1.0 - ty) + (c * (1.0 - tx) + d * tx) * ty;
            let h = q[2] - gz;
            *height = if ok[j] { h } else { f32::NAN };
            *ground = ok[j] & (h < k.th) & !near[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The straightforward version (one grid, eight tested neighbours, per-point
    /// branches): the reference the fast passes must match bit for bit.
    fn reference(p: &GroundParams, points: &[[f32; 3]], seed: f32) -> (Vec<bool>, Vec<f32>) {
        let n = (2.0 * p.range / p.cell_size).ceil().max(3.0) as usize | 1;
        let (c, inv) = (n / 2, 1.0 / p.cell_size as f32);
        let min_r2 = (p.min_range * p.min_range) as f32;
        let mut min_z = vec![EMPTY; n * n];
        for q in points {
            if !q.iter().all(|v| v.is_finite()) || q[0] * q[0] + q[1] * q[1] < min_r2 {
                continue;
            }
            let (cx, cy) = (q[0] * inv + c as f32 + 0.5, q[1] * inv + c as f32 + 0.5);
            if cx >= 0.0 && cy >= 0.0 && cx < n as f32 && cy < n as f32 {
                let m = &mut min_z[cy as usize * n + cx as usize];
                *m = m.min(q[2]);
            }
        }
        let (slope_step, step) = ((p.max_slope * p.cell_size) as f32, p.max_step as f32);
        let (mut ground, mut age) = (vec![0f32; n * n], vec![0u16; n * n]);
        ground[c * n + c] = seed;
        age[c * n + c] = 1;
        let c = c as isize;
        for r in 1..=c {
            let mut ring = Vec::new();
            for x in (c - r)..=(c + r) {
                ring.extend([(x, c - r), (x, c + r)]);
            }
            for y in (c - r + 1)..(c + r) {
                ring.extend([(c - r, y), (c + r, y)]);
            }
            for (x, y) in ring {
                let (mut sum, mut wsum, mut min_age) = (0f32, 0f32, u16::MAX);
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
                    if (nx - c).abs().max((ny - c).abs()) >= r {
                        continue;
                    }
                    let j = (ny * n as isize + nx) as usize;
                    let w = 1.0 / (age[j] as usize * age[j] as usize) as f32;
                    sum += w * ground[j];
                    wsum += w;
                    min_age = min_age.min(age[j]);
                }
                let i = (y * n as isize + x) as usize;
                let pred = sum / wsum;
                let tol = step + slope_step * min_age as f32;
                let m = min_z[i];
                if m.is_finite() && m <= pred + tol && m >= pred - tol - slope_step {
                    (ground[i], age[i]) = (m, 1);
                } else {
                    (ground[i], age[i]) = (pred, (min_age + 1).min(MAX_AGE));
                }
            }
        }
        let half_step = 0.5 * step;
        let mut labels = (vec![false; points.len()], vec![f32::NAN; points.len()]);
        for (k, q) in points.iter().enumerate() {
            let (fx, fy) = (q[0] * inv + c as f32, q[1] * inv + c as f32);
            let lim = (n - 1) as f32;
            if !(q[2].is_finite() && fx >= 0.0 && fy >= 0.0 && fx < lim && fy < lim) {
                continue;
            }
            let (ix, iy) = (fx as usize, fy as usize);
            let (tx, ty) = (fx - ix as f32, fy - iy as f32);
            let i = iy * n + ix;
            let (a, b, cc, d) = (ground[i], ground[i + 1], ground[i + n], ground[i + n + 1]);
            let (lo, hi) = (a.min(b).min(cc.min(d)), a.max(b).max(cc.max(d)));
            let gz = if hi - lo > half_step {
                match (tx >= 0.5, ty >= 0.5) {
                    (false, false) => a,
                    (true, false) => b,
                    (false, true) => cc,
                    (true, true) => d,
                }
            } else {
                (a * (1.0 - tx) + b * tx) * (1.0 - ty) + (cc * (1.0 - tx) + d * tx) * ty
            };
            labels.1[k] = q[2] - gz;
            labels.0[k] =
                q[2] - gz < p.point_threshold as f32 && q[0] * q[0] + q[1] * q[1] >= min_r2;
        }
        labels
    }

    /// A bumpy, sloped scene with cars, walls, far, near and non-finite points.
    fn cloud() -> Vec<[f32; 3]> {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut pts = Vec::new();
        for k in 0..40_000 {
            let (a, d) = (rnd() * std::f32::consts::TAU, 0.5 + 95.0 * rnd() * rnd());
            let (x, y) = (d * a.cos(), d * a.sin());
            let ground =
                -1.7 + 0.04 * x + 0.3 * (0.2 * y).sin() + if x > 20.0 { 0.12 } else { 0.0 };
            let z = match k % 7 {
                0 => ground + 2.5 * rnd(),
                1 => ground + 0.05 * rnd() + if (y - 8.0).abs() < 1.0 { 1.5 } else { 0.0 },
                _ => ground + 0.08 * (rnd() - 0.5),
            };
            pts.push([x, y, z]);
        }
        pts.extend([
            [f32::NAN, 1.0, 0.0],
            [3.0, f32::INFINITY, 0.0],
            [5.0, 5.0, f32::NEG_INFINITY],
            [1e30, 0.0, -1.7],
            [79.7, -79.9, -1.0],
        ]);
        pts
    }

    #[test]
    fn ugv_ground_fast_passes_match_the_reference_bit_for_bit() {
        let pts = cloud();
        for params in [
            GroundParams::default(),
            GroundParams {
                cell_size: 0.5,
                range: 30.0,
                ..GroundParams::default()
            },
        ] {
            let (ground, height) = reference(&params, &pts, -1.7);
            let mut seg = GroundSegmenter::new(params);
            let mut out = GroundLabels::default();
            let avx2 = seg.avx2;
            for simd in [false, avx2] {
                seg.avx2 = simd;
                seg.segment(&pts, Some(1.7), &mut out);
                assert_eq!(out.non_finite, 3);
                assert_eq!(out.ground, ground, "avx2 {simd}");
                let bits = |h: &[f32]| h.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&out.height), bits(&height), "avx2 {simd}");
            }
            assert!(ground.iter().filter(|g| **g).count() > pts.len() / 3);
        }
    }
}
