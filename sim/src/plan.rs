//! Path planning on the terrain raster: a per-platform cost map (untraversable classes and
//! objects inflated by the footprint), 8-connected A* weighted by time (cell / speed), and
//! line-of-sight shortcutting.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::geom::{self, P2};
use crate::platform::Profile;
use crate::world::WorldSpec;

/// How far [`CostMap::plan`] moves an end the hazards' margin blocks, metres.
pub const SNAP_M: f64 = 1.5;

/// Seconds to cross one cell of each raster cell for one platform (`INFINITY`: blocked).
#[derive(Debug, Clone)]
pub struct CostMap {
    w: usize,
    h: usize,
    cell: f64,
    origin: P2,
    cost: Vec<f32>,
}

impl CostMap {
    /// The cost map of `profile` on `world`: cells closer than the footprint radius plus a
    /// margin to an untraversable cell or an object are blocked.
    pub fn new(world: &WorldSpec, profile: &Profile) -> CostMap {
        let (w, h) = world.raster_size();
        let cell = world.cell_size;
        let mut blocked = vec![false; w * h];
        let mut cost = vec![0f32; w * h];
        for cy in 0..h {
            for cx in 0..w {
                let k = cy * w + cx;
                let speed = profile.speed_on(world.cell_class(cx, cy));
                if speed <= 0.0 || world.cell_object(cx, cy).is_some() {
                    blocked[k] = true;
                } else {
                    cost[k] = (cell / speed) as f32;
                }
            }
        }
        // Euclidean distance (in cells, centre to centre) to the nearest blocked cell.
        let dist: Vec<f32> = raster::squared_distance_transform(|k| blocked[k], w, h)
            .into_iter()
            .map(f32::sqrt)
            .collect();
        let clear = (profile.radius + 0.2) / cell;
        for k in 0..w * h {
            if blocked[k] || (dist[k] as f64) < clear {
                cost[k] = f32::INFINITY;
            } else if (dist[k] as f64) < clear + 2.0 / cell {
                // Prefer keeping a couple of metres from obstacles.
                cost[k] *= 1.5;
            }
        }
        CostMap {
            w,
            h,
            cell,
            origin: world.bounds[0],
            cost,
        }
    }

    fn cell_of(&self, p: P2) -> Option<(usize, usize)> {
        let cx = ((p[0] - self.origin[0]) / self.cell).floor();
        let cy = ((p[1] - self.origin[1]) / self.cell).floor();
        if !(cx >= 0.0 && cy >= 0.0) {
            return None;
        }
        let (cx, cy) = (cx as usize, cy as usize);
        (cx < self.w && cy < self.h).then_some((cx, cy))
    }

    fn center(&self, cx: usize, cy: usize) -> P2 {
        [
            self.origin[0] + (cx as f64 + 0.5) * self.cell,
            self.origin[1] + (cy as f64 + 0.5) * self.cell,
        ]
    }

    /// `true` when the platform may stand at `p`.
    pub fn free(&self, p: P2) -> bool {
        self.cell_of(p)
            .is_some_and(|(cx, cy)| self.cost[cy * self.w + cx].is_finite())
    }

    /// The free cell centre nearest to `p` within `max_dist` metres (spiral search).
    pub fn nearest_free(&self, p: P2, max_dist: f64) -> Option<P2> {
        if self.free(p) {
            return Some(p);
        }
        let r = (max_dist / self.cell).ceil() as i64;
        let (px, py) = (
            ((p[0] - self.origin[0]) / self.cell).floor() as i64,
            ((p[1] - self.origin[1]) / self.cell).floor() as i64,
        );
        let mut best: Option<(i64, P2)> = None;
        for ring in 1..=r {
            for dy in -ring..=ring {
                for dx in -ring..=ring {
                    if dx.abs() != ring && dy.abs() != ring {
                        continue;
                    }
                    let (cx, cy) = (px + dx, py + dy);
                    if cx < 0 || cy < 0 || cx >= self.w as i64 || cy >= self.h as i64 {
                        continue;
                    }
                    if self.cost[cy as usize * self.w + cx as usize].is_finite() {
                        let d2 = dx * dx + dy * dy;
                        if best.is_none_or(|(b, _)| d2 < b) {
                            best = Some((d2, self.center(cx as usize, cy as usize)));
                        }
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|(_, c)| c)
    }

    /// The fastest path from `a` to `b` (both must be free), avoiding `extra` blocked
    /// polygons inflated by `inflate` metres; waypoints after shortcutting, `b` last. An end
    /// that only the inflated `extra` polygons block moves to the nearest passable cell
    /// within [`SNAP_M`] (then the path ends there, not at `b`).
    pub fn plan(&self, a: P2, b: P2, extra: &[&[P2]], inflate: f64) -> Option<Vec<P2>> {
        let (sa, sb) = (self.cell_of(a)?, self.cell_of(b)?);
        let idx = |c: (usize, usize)| c.1 * self.w + c.0;
        // Extra blocked cells (dynamic hazards).
        let mut extra_blocked = vec![false; 0];
        if !extra.is_empty() {
            extra_blocked = vec![false; self.w * self.h];
            for poly in extra {
                let bb = geom::bbox(poly);
                let lo = self
                    .cell_of([bb[0] - inflate, bb[1] - inflate])
                    .unwrap_or((0, 0));
                let hi = self
                    .cell_of([bb[2] + inflate, bb[3] + inflate])
                    .unwrap_or((self.w - 1, self.h - 1));
                for cy in lo.1..=hi.1.min(self.h - 1) {
                    for cx in lo.0..=hi.0.min(self.w - 1) {
                        let c = self.center(cx, cy);
                        if geom::point_in_polygon(c, poly)
                            || geom::point_boundary_distance(c, poly) < inflate
                        {
                            extra_blocked[cy * self.w + cx] = true;
                        }
                    }
                }
            }
        }
        let passable =
            |k: usize| self.cost[k].is_finite() && (extra_blocked.is_empty() || !extra_blocked[k]);
        // A robot (or goal) that a hazard's margin came to cover — a tree that fell next to
        // it — starts (ends) at the nearest passable cell within `SNAP_M`.
        let snap = |c: (usize, usize)| -> Option<(usize, usize)> {
            if passable(idx(c)) {
                return Some(c);
            }
            let r = (SNAP_M / self.cell).ceil() as i64;
            let mut best: Option<(i64, (usize, usize))> = None;
            for dy in -r..=r {
                for dx in -r..=r {
                    let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
                    if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
                        continue;
                    }
                    let d2 = dx * dx + dy * dy;
                    let cand = (x as usize, y as usize);
                    if d2 <= r * r && passable(idx(cand)) && best.is_none_or(|(b, _)| d2 < b) {
                        best = Some((d2, cand));
                    }
                }
            }
            best.map(|(_, c)| c)
        };
        let (start_cell, goal_cell) = (sa, sb);
        let (sa, sb) = (snap(sa)?, snap(sb)?);
        let end = if sb == goal_cell {
            b
        } else {
            self.center(sb.0, sb.1)
        };
        let cells = self.search(sa, sb, &passable, &mut |_, _| {})?;
        let pts: Vec<P2> = cells
            .iter()
            .map(|&k| self.center(k % self.w, k / self.w))
            .collect();
        // Shortcut: keep a waypoint only where the straight line would leave free cells of
        // similar cost.
        let clear = |p: P2, q: P2| {
            let len = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
            let n = (len / (self.cell * 0.5)).ceil().max(1.0) as usize;
            let c0 = self
                .cell_of(p)
                .map(|c| self.cost[idx(c)])
                .unwrap_or(f32::INFINITY);
            (0..=n).all(|i| {
                let t = i as f64 / n as f64;
                let m = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
                self.cell_of(m).is_some_and(|c| {
                    let k = idx(c);
                    passable(k) && self.cost[k] <= c0 * 1.01
                })
            })
        };
        let mut out = Vec::new();
        let mut i = 0;
        while i + 1 < pts.len() {
            let mut j = (i + 80).min(pts.len() - 1);
            while j > i + 1 && !clear(pts[i], pts[j]) {
                j -= 1;
            }
            out.push(pts[j]);
            i = j;
        }
        if let Some(last) = out.last_mut() {
            *last = end;
        } else {
            out.push(end);
        }
        if sa != start_cell {
            // Out of the margin first.
            out.insert(0, self.center(sa.0, sa.1));
        }
        Some(out)
    }

    /// The cheapest 8-connected cell path from `sa` to `sb` through `passable` cells (A*
    /// with the octile distance at the cheapest cell's cost, which never overestimates), as
    /// raster indices from `sa` to `sb`; `expanded` sees each cell the search expands, with
    /// its cost from `sa` then.
    fn search(
        &self,
        sa: (usize, usize),
        sb: (usize, usize),
        passable: &dyn Fn(usize) -> bool,
        expanded: &mut dyn FnMut(usize, f64),
    ) -> Option<Vec<usize>> {
        let idx = |c: (usize, usize)| c.1 * self.w + c.0;
        let min_cost = self
            .cost
            .iter()
            .copied()
            .filter(|c| c.is_finite())
            .fold(f32::INFINITY, f32::min) as f64;
        let hfun = |c: (usize, usize)| {
            let (dx, dy) = (
                (c.0 as f64 - sb.0 as f64).abs(),
                (c.1 as f64 - sb.1 as f64).abs(),
            );
            (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)) * min_cost
        };
        let mut g = vec![f64::INFINITY; self.w * self.h];
        let mut parent = vec![u32::MAX; self.w * self.h];
        let mut heap = BinaryHeap::new();
        g[idx(sa)] = 0.0;
        heap.push(Entry {
            f: hfun(sa),
            g: 0.0,
            k: idx(sa),
        });
        let goal = idx(sb);
        while let Some(Entry { g: gk, k, .. }) = heap.pop() {
            if k == goal {
                break;
            }
            // An entry pushed before the cell's cost last improved is stale: the cell was (or
            // will be) expanded at its better cost, and expanding it again changes nothing.
            if gk > g[k] {
                continue;
            }
            expanded(k, gk);
            let (cx, cy) = ((k % self.w) as i64, (k / self.w) as i64);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (nx, ny) = (cx + dx, cy + dy);
                if nx < 0 || ny < 0 || nx >= self.w as i64 || ny >= self.h as i64 {
                    continue;
                }
                let nk = ny as usize * self.w + nx as usize;
                if !passable(nk) {
                    continue;
                }
                let diag = dx != 0 && dy != 0;
                if diag
                    && (!passable(cy as usize * self.w + nx as usize)
                        || !passable(ny as usize * self.w + cx as usize))
                {
                    continue;
                }
                let step = 0.5
                    * (self.cost[k] + self.cost[nk]) as f64
                    * if diag { std::f64::consts::SQRT_2 } else { 1.0 };
                let ng = g[k] + step;
                if ng < g[nk] {
                    g[nk] = ng;
                    parent[nk] = k as u32;
                    heap.push(Entry {
                        f: ng + hfun((nx as usize, ny as usize)),
                        g: ng,
                        k: nk,
                    });
                }
            }
        }
        if !g[goal].is_finite() {
            return None;
        }
        let mut cells = vec![goal];
        let mut k = goal;
        while parent[k] != u32::MAX {
            k = parent[k] as usize;
            cells.push(k);
        }
        cells.reverse();
        Some(cells)
    }
}

/// A heap entry: cell `k` reached at cost `g`, ordered by the estimate `f` (lowest first,
/// ties by cell index).
struct Entry {
    f: f64,
    g: f64,
    k: usize,
}
impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then(o.k.cmp(&self.k))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use behaviors::Platform;

    /// Plain Dijkstra over the same 8-connected graph and step costs: the cheapest cost.
    fn dijkstra_cost(cm: &CostMap, sa: usize, goal: usize) -> f64 {
        let mut g = vec![f64::INFINITY; cm.w * cm.h];
        let mut done = vec![false; cm.w * cm.h];
        let mut heap = BinaryHeap::new();
        g[sa] = 0.0;
        heap.push(Entry {
            f: 0.0,
            g: 0.0,
            k: sa,
        });
        let ok = |k: usize| cm.cost[k].is_finite();
        while let Some(Entry { k, .. }) = heap.pop() {
            if std::mem::replace(&mut done[k], true) {
                continue;
            }
            if k == goal {
                break;
            }
            let (cx, cy) = ((k % cm.w) as i64, (k / cm.w) as i64);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (cx + dx, cy + dy);
                    if (dx, dy) == (0, 0)
                        || nx < 0
                        || ny < 0
                        || nx >= cm.w as i64
                        || ny >= cm.h as i64
                    {
                        continue;
                    }
                    let nk = ny as usize * cm.w + nx as usize;
                    let diag = dx != 0 && dy != 0;
                    if !ok(nk)
                        || (diag
                            && (!ok(cy as usize * cm.w + nx as usize)
                                || !ok(ny as usize * cm.w + cx as usize)))
                    {
                        continue;
                    }
                    let step = 0.5
                        * (cm.cost[k] + cm.cost[nk]) as f64
                        * if diag { std::f64::consts::SQRT_2 } else { 1.0 };
                    if g[k] + step < g[nk] {
                        g[nk] = g[k] + step;
                        heap.push(Entry {
                            f: g[nk],
                            g: g[nk],
                            k: nk,
                        });
                    }
                }
            }
        }
        g[goal]
    }

    fn path_cost(cm: &CostMap, cells: &[usize]) -> f64 {
        cells
            .windows(2)
            .map(|p| {
                let diag = p[0] % cm.w != p[1] % cm.w && p[0] / cm.w != p[1] / cm.w;
                0.5 * (cm.cost[p[0]] + cm.cost[p[1]]) as f64
                    * if diag { std::f64::consts::SQRT_2 } else { 1.0 }
            })
            .sum()
    }

    #[test]
    fn search_skips_stale_entries_and_finds_the_cheapest_path() {
        let world = WorldSpec::from_json(include_str!("../worlds/triage_park.json"), "triage_park")
            .unwrap();
        let cm = CostMap::new(&world, &Profile::of(Platform::Husky));
        let passable = |k: usize| cm.cost[k].is_finite();
        let mut ends: Vec<(usize, usize)> = world
            .tour
            .iter()
            .filter_map(|&p| cm.nearest_free(p, 10.0))
            .filter_map(|p| cm.cell_of(p))
            .collect();
        ends.dedup();
        assert!(ends.len() >= 4);
        let mut total = 0;
        for pair in ends.windows(2) {
            let (sa, sb) = (pair[0], pair[1]);
            // The cost each cell had when last expanded: a cell is expanded again only at a
            // lower cost (never for a stale heap entry).
            let mut last = vec![f64::INFINITY; cm.w * cm.h];
            let mut again = 0usize;
            let mut expansions = 0usize;
            let cells = cm
                .search(sa, sb, &passable, &mut |k, g| {
                    expansions += 1;
                    if g >= last[k] {
                        again += 1;
                    }
                    last[k] = g;
                })
                .expect("a path");
            assert_eq!(
                again, 0,
                "{sa:?} → {sb:?}: {again} expansions at no lower cost"
            );
            total += expansions;
            let (a, b) = (sa.1 * cm.w + sa.0, sb.1 * cm.w + sb.0);
            assert_eq!((cells[0], *cells.last().unwrap()), (a, b));
            let best = dijkstra_cost(&cm, a, b);
            let got = path_cost(&cm, &cells);
            assert!((got - best).abs() < 1e-9 * best.max(1.0), "{got} vs {best}");
        }
        assert!(total > 0);
    }
}
