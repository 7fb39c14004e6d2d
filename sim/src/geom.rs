//! Plane geometry on `[x, y]` points: polygon checks (area, simplicity, containment,
//! crossings) and the ray–prism intersection the sensors use.

/// A point in the plane, metres (east, north).
pub type P2 = [f64; 2];

/// Twice the signed area (positive for counter-clockwise vertex order).
pub fn signed_area2(poly: &[P2]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum()
}

/// The polygon's area, m².
pub fn area(poly: &[P2]) -> f64 {
    signed_area2(poly).abs() / 2.0
}

/// Cross product of `b - a` and `c - a`.
fn orient(a: P2, b: P2, c: P2) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// `true` when segments `ab` and `cd` cross at a single interior point of both (touching at an
/// endpoint or running along each other is not a crossing).
pub fn segments_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
    let eps = 1e-9;
    let d1 = orient(a, b, c);
    let d2 = orient(a, b, d);
    let d3 = orient(c, d, a);
    let d4 = orient(c, d, b);
    ((d1 > eps && d2 < -eps) || (d1 < -eps && d2 > eps))
        && ((d3 > eps && d4 < -eps) || (d3 < -eps && d4 > eps))
}

/// `true` when `p` lies strictly inside `poly` (even–odd rule; boundary points may go either
/// way).
pub fn point_in_polygon(p: P2, poly: &[P2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from `p` to segment `ab`.
pub fn point_segment_distance(p: P2, a: P2, b: P2) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - qx).powi(2) + (p[1] - qy).powi(2)).sqrt()
}

/// Distance from `p` to the polygon's boundary (0 inside is not implied; see
/// [`point_in_polygon`]).
pub fn point_boundary_distance(p: P2, poly: &[P2]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| point_segment_distance(p, poly[i], poly[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// The first pair of non-adjacent edges `(i, j)` that cross, if any: a polygon without one is
/// simple.
pub fn self_crossing(poly: &[P2]) -> Option<(usize, usize)> {
    let n = poly.len();
    for i in 0..n {
        for j in i + 1..n {
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue;
            }
            if segments_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

/// `true` when two polygons' edges cross somewhere.
pub fn polygons_cross(a: &[P2], b: &[P2]) -> bool {
    let (n, m) = (a.len(), b.len());
    (0..n).any(|i| (0..m).any(|j| segments_cross(a[i], a[(i + 1) % n], b[j], b[(j + 1) % m])))
}

/// Axis-aligned bounds `[min_x, min_y, max_x, max_y]`.
pub fn bbox(poly: &[P2]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in poly {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    }
    b
}

/// The four corners of a box of `length` (along `yaw`) × `width` centred at `c`.
pub fn box_corners(c: P2, length: f64, width: f64, yaw: f64) -> Vec<P2> {
    let (s, co) = yaw.sin_cos();
    let (hl, hw) = (length / 2.0, width / 2.0);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .iter()
        .map(|&(u, v)| [c[0] + u * co - v * s, c[1] + u * s + v * co])
        .collect()
}

/// A vertical prism: a polygon footprint extruded from `z0` to `z1`.
#[derive(Debug, Clone)]
pub struct Prism {
    /// Footprint, counter-clockwise or clockwise.
    pub poly: Vec<P2>,
    /// Bottom height, metres.
    pub z0: f64,
    /// Top height, metres.
    pub z1: f64,
    /// Footprint bounds.
    pub bbox: [f64; 4],
}

impl Prism {
    /// A prism over `poly` from `z0` to `z1`.
    pub fn new(poly: Vec<P2>, z0: f64, z1: f64) -> Self {
        let bbox = bbox(&poly);
        Prism { poly, z0, z1, bbox }
    }

    /// The distance along the unit ray `o + t d` (`t` in `[0, t_max]`) to where it first enters
    /// the prism, if it does.
    pub fn ray_hit(&self, o: [f64; 3], d: [f64; 3], t_max: f64) -> Option<f64> {
        let h2 = d[0] * d[0] + d[1] * d[1];
        // Horizontal intervals of t inside the footprint.
        let mut ts: [f64; 16] = [0.0; 16];
        let mut k = 0;
        let inside0 = point_in_polygon([o[0], o[1]], &self.poly);
        if h2 < 1e-12 {
            if !inside0 {
                return None;
            }
            return z_window(o[2], d[2], self.z0, self.z1, 0.0, t_max);
        }
        let n = self.poly.len();
        let mut extra: Vec<f64> = Vec::new();
        for i in 0..n {
            let (a, b) = (self.poly[i], self.poly[(i + 1) % n]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let den = d[0] * ey - d[1] * ex;
            if den.abs() < 1e-12 {
                continue;
            }
            let (wx, wy) = (a[0] - o[0], a[1] - o[1]);
            let t = (wx * ey - wy * ex) / den;
            let s = (wx * d[1] - wy * d[0]) / den;
            if (0.0..1.0).contains(&s) && t > 0.0 && t <= t_max {
                if k < ts.len() {
                    ts[k] = t;
                    k += 1;
                } else {
                    extra.push(t);
                }
            }
        }
        let mut all: Vec<f64>;
        let crossings: &mut [f64] = if extra.is_empty() {
            &mut ts[..k]
        } else {
            all = ts[..k].to_vec();
            all.extend(extra);
            &mut all
        };
        crossings.sort_by(f64::total_cmp);
        let mut start = if inside0 { Some(0.0) } else { None };
        for &t in crossings.iter() {
            match start {
                None => start = Some(t),
                Some(s) => {
                    if let Some(hit) = z_window(o[2], d[2], self.z0, self.z1, s, t) {
                        return Some(hit);
                    }
                    start = None;
                }
            }
        }
        if let Some(s) = start {
            return z_window(o[2], d[2], self.z0, self.z1, s, t_max);
        }
        None
    }
}

/// The first `t` in `[a, b]` where `z0 <= oz + t dz <= z1`.
fn z_window(oz: f64, dz: f64, z0: f64, z1: f64, a: f64, b: f64) -> Option<f64> {
    let (lo, hi) = if dz.abs() < 1e-12 {
        if oz >= z0 && oz <= z1 {
            (a, b)
        } else {
            return None;
        }
    } else {
        let (t0, t1) = ((z0 - oz) / dz, (z1 - oz) / dz);
        let (t0, t1) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
        (a.max(t0), b.min(t1))
    };
    (lo <= hi).then_some(lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64) -> Vec<P2> {
        vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]]
    }

    #[test]
    fn polygon_predicates() {
        let sq = square(0.0, 0.0, 2.0);
        assert_eq!(area(&sq), 4.0);
        assert!(point_in_polygon([1.0, 1.0], &sq));
        assert!(!point_in_polygon([3.0, 1.0], &sq));
        assert!(self_crossing(&sq).is_none());
        let bow = vec![[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]];
        assert!(self_crossing(&bow).is_some());
        assert!(polygons_cross(&sq, &square(1.0, 1.0, 2.0)));
        assert!(
            !polygons_cross(&sq, &square(2.0, 0.0, 2.0)),
            "sharing an edge"
        );
    }

    #[test]
    fn ray_hits_wall_and_roof() {
        let p = Prism::new(square(5.0, -1.0, 2.0), 0.0, 3.0);
        let t = p.ray_hit([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 50.0).unwrap();
        assert!((t - 5.0).abs() < 1e-9);
        // Over the roof: misses.
        assert!(p.ray_hit([0.0, 0.0, 4.0], [1.0, 0.0, 0.0], 50.0).is_none());
        // Straight down onto the roof.
        let t = p.ray_hit([6.0, 0.0, 10.0], [0.0, 0.0, -1.0], 50.0).unwrap();
        assert!((t - 7.0).abs() < 1e-9);
        // Out of range.
        assert!(p.ray_hit([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 4.0).is_none());
    }
}
