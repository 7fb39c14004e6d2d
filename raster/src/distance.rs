//! The exact Euclidean distance transform of Felzenszwalb and Huttenlocher ("Distance
//! Transforms of Sampled Functions", 2012): the squared distance from every cell to the nearest
//! source cell, as the lower envelope of parabolas, one pass over the columns and one over
//! the rows, linear in the number of cells.

/// Marks cells without a source in the working buffer; any squared distance on a raster that
/// fits in memory is far below half of it.
const INF: f32 = 1e20;

/// Squared Euclidean distance, in cells², from the centre of every cell of the `w × h` raster
/// to the centre of the nearest cell where `is_source` holds (0 on a source); infinite
/// everywhere when there is none. Squared distances are integers, exact in `f32` below 2²⁴
/// (distances up to 4096 cells).
pub fn squared_distance_transform(
    is_source: impl Fn(usize) -> bool,
    w: usize,
    h: usize,
) -> Vec<f32> {
    let mut f: Vec<f32> = (0..w * h)
        .map(|i| if is_source(i) { 0.0 } else { INF })
        .collect();
    let n = w.max(h);
    let mut d = vec![0f32; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0f32; n + 1];
    let mut line = vec![0f32; n];
    // Columns then rows.
    for x in 0..w {
        for y in 0..h {
            line[y] = f[y * w + x];
        }
        dt1(&line[..h], &mut d[..h], &mut v, &mut z);
        for y in 0..h {
            f[y * w + x] = d[y];
        }
    }
    for y in 0..h {
        line[..w].copy_from_slice(&f[y * w..(y + 1) * w]);
        dt1(&line[..w], &mut d[..w], &mut v, &mut z);
        f[y * w..(y + 1) * w].copy_from_slice(&d[..w]);
    }
    for d2 in &mut f {
        if *d2 >= INF / 2.0 {
            *d2 = f32::INFINITY;
        }
    }
    f
}

/// One line of the squared distance transform: `d[q] = min_p (q - p)² + f[p]` over the
/// finite sources `p` (`f[p] < INF / 2`; the others can never be nearest); all `INF` when the
/// line has none. `v` and `z` are scratch: the envelope's parabolas and their boundaries.
fn dt1(f: &[f32], d: &mut [f32], v: &mut [usize], z: &mut [f32]) {
    let n = f.len();
    let mut k = usize::MAX;
    for q in 0..n {
        if f[q] >= INF / 2.0 {
            continue;
        }
        if k == usize::MAX {
            k = 0;
            v[0] = q;
            z[0] = f32::NEG_INFINITY;
            z[1] = f32::INFINITY;
            continue;
        }
        let fq = f[q] + (q * q) as f32;
        loop {
            let p = v[k];
            let s = (fq - (f[p] + (p * p) as f32)) / (2.0 * (q as f32 - p as f32));
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0: the new parabola replaces the first one.
                v[0] = q;
                z[0] = f32::NEG_INFINITY;
                z[1] = f32::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f32::INFINITY;
            break;
        }
    }
    if k == usize::MAX {
        d[..n].fill(INF);
        return;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let p = v[k];
        let diff = q as f32 - p as f32;
        *dq = diff * diff + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift64*), so failures reproduce.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
    }

    fn brute_force(src: &[bool], w: usize, h: usize) -> Vec<f32> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (0..w * h)
                    .filter(|&j| src[j])
                    .map(|j| {
                        let (dx, dy) = ((j % w) as i64 - x, (j / w) as i64 - y);
                        (dx * dx + dy * dy) as f32
                    })
                    .fold(f32::INFINITY, f32::min)
            })
            .collect()
    }

    #[test]
    fn equals_brute_force_on_random_rasters() {
        let mut rng = Rng(0x0d15_7a9c);
        for case in 0..200 {
            let (w, h) = (
                1 + (rng.next() % 40) as usize,
                1 + (rng.next() % 40) as usize,
            );
            // From almost empty to almost full.
            let density = rng.next() % 100;
            let src: Vec<bool> = (0..w * h).map(|_| rng.next() % 100 < density).collect();
            let got = squared_distance_transform(|i| src[i], w, h);
            assert_eq!(got, brute_force(&src, w, h), "case {case}: {w} × {h}");
        }
    }

    #[test]
    fn no_source_is_infinite_everywhere_and_empty_rasters_are_empty() {
        let d = squared_distance_transform(|_| false, 7, 3);
        assert!(d.iter().all(|v| v.is_infinite() && *v > 0.0));
        assert!(squared_distance_transform(|_| true, 0, 5).is_empty());
        assert!(squared_distance_transform(|_| true, 5, 0).is_empty());
    }

    #[test]
    fn far_corner_of_a_large_raster_is_exact() {
        let (w, h) = (2000, 1500);
        let d = squared_distance_transform(|i| i == 0, w, h);
        let far = (w - 1) * (w - 1) + (h - 1) * (h - 1);
        assert_eq!(d[w * h - 1], far as f32);
        assert_eq!(d[w - 1], ((w - 1) * (w - 1)) as f32);
    }
}
