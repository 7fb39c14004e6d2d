//! The 2D occupancy grid in the odometry frame: log-odds cells in square tiles created on
//! demand, at most `max_tiles` of them (the farthest from the robot are dropped first), so
//! memory stays bounded on long runs. Obstacles come from hits, free space from ray casting,
//! and unknown is everything never observed.
//!
//! A *traversed* layer (one bit a cell) marks the cells the robot's footprint covered at a
//! pose it physically occupied: those cells are free whatever later hits say (the robot's
//! body was there; Nav2's footprint clearing). Odometry drift between two passes otherwise
//! draws a copy of a wall across a doorway the robot drove through. The log-odds are kept
//! as they are ([`OccupancyGrid::value`]); only the state ([`OccupancyGrid::state`], the
//! windows, the counts) applies the override, and [`OccupancyGrid::traversed_counts`] says
//! how many occupied cells it overrides.

use std::collections::HashMap;

/// Log-odds added for a hit (two hits make a cell occupied, so one stray return does not).
pub const HIT: i8 = 9;
/// Log-odds added for a ray passing through.
pub const MISS: i8 = -3;
/// Clamp of the log-odds (how much contrary evidence it takes to flip a cell).
pub const CLAMP: i8 = 60;
/// Above this a cell is occupied.
pub const OCCUPIED_ABOVE: i8 = 12;
/// Below this a cell is free.
pub const FREE_BELOW: i8 = -6;

/// What a cell is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellState {
    /// Never (or not conclusively) observed.
    Unknown,
    /// Observed free.
    Free,
    /// Observed occupied.
    Occupied,
}

/// State of a log-odds value.
pub fn state_of(v: i8) -> CellState {
    if v > OCCUPIED_ABOVE {
        CellState::Occupied
    } else if v < FREE_BELOW {
        CellState::Free
    } else {
        CellState::Unknown
    }
}

#[derive(Debug, Clone)]
struct Tile {
    key: (i32, i32),
    cells: Vec<i8>,
    /// Traversed bits, one per cell (`local / 64`, bit `local % 64`).
    traversed: Vec<u64>,
}

impl Tile {
    #[inline]
    fn traversed(&self, local: usize) -> bool {
        self.traversed[local >> 6] >> (local & 63) & 1 == 1
    }

    /// State of cell `local`, the traversed layer applied.
    #[inline]
    fn state(&self, local: usize) -> CellState {
        if self.traversed(local) {
            CellState::Free
        } else {
            state_of(self.cells[local])
        }
    }
}

/// A tiled log-odds occupancy grid.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    cell: f64,
    shift: u32,
    max_tiles: usize,
    tiles: Vec<Tile>,
    index: HashMap<(i32, i32), usize>,
    evicted: usize,
}

impl OccupancyGrid {
    /// A grid of `cell`-metre cells in tiles of `tile_cells` (rounded up to a power of two)
    /// cells a side, holding at most `max_tiles` tiles.
    pub fn new(cell: f64, tile_cells: usize, max_tiles: usize) -> Self {
        let side = tile_cells.max(8).next_power_of_two();
        OccupancyGrid {
            cell,
            shift: side.trailing_zeros(),
            max_tiles: max_tiles.max(4),
            tiles: Vec::new(),
            index: HashMap::new(),
            evicted: 0,
        }
    }

    /// Cell size, metres.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// Tile side, cells.
    pub fn tile_side(&self) -> usize {
        1 << self.shift
    }

    /// Tiles in memory.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// Tiles dropped so far to respect `max_tiles`.
    pub fn evicted_tiles(&self) -> usize {
        self.evicted
    }

    /// Bytes held by the cells (log-odds and traversed bits).
    pub fn memory_bytes(&self) -> usize {
        let n = 1usize << (2 * self.shift);
        self.tiles.len() * (n + n.div_ceil(64) * 8)
    }

    /// The cell holding point (x, y).
    pub fn cell_of(&self, x: f64, y: f64) -> (i32, i32) {
        (
            (x / self.cell).floor() as i32,
            (y / self.cell).floor() as i32,
        )
    }

    /// Centre of cell `c`, metres.
    pub fn center_of(&self, c: (i32, i32)) -> (f64, f64) {
        (
            (c.0 as f64 + 0.5) * self.cell,
            (c.1 as f64 + 0.5) * self.cell,
        )
    }

    #[inline]
    fn split(&self, c: (i32, i32)) -> ((i32, i32), usize) {
        let mask = (1i32 << self.shift) - 1;
        let key = (c.0 >> self.shift, c.1 >> self.shift);
        let local = ((c.1 & mask) as usize) << self.shift | (c.0 & mask) as usize;
        (key, local)
    }

    fn tile_mut(&mut self, key: (i32, i32)) -> usize {
        if let Some(&i) = self.index.get(&key) {
            return i;
        }
        let n = 1usize << (2 * self.shift);
        self.tiles.push(Tile {
            key,
            cells: vec![0; n],
            traversed: vec![0; n.div_ceil(64)],
        });
        let i = self.tiles.len() - 1;
        self.index.insert(key, i);
        i
    }

    /// Log-odds of cell `c` (0 when its tile is not in memory).
    pub fn value(&self, c: (i32, i32)) -> i8 {
        let (key, local) = self.split(c);
        self.index
            .get(&key)
            .map_or(0, |&i| self.tiles[i].cells[local])
    }

    /// State of cell `c`: free where the robot's footprint was (traversed), else from its
    /// log-odds.
    pub fn state(&self, c: (i32, i32)) -> CellState {
        let (key, local) = self.split(c);
        self.index
            .get(&key)
            .map_or(CellState::Unknown, |&i| self.tiles[i].state(local))
    }

    /// `true` when the robot's footprint covered cell `c` at some pose.
    pub fn is_traversed(&self, c: (i32, i32)) -> bool {
        let (key, local) = self.split(c);
        self.index
            .get(&key)
            .is_some_and(|&i| self.tiles[i].traversed(local))
    }

    /// Marks cell `c` traversed (the robot's body covered it): free from now on, whatever
    /// later hits add to its log-odds.
    pub fn mark_traversed(&mut self, c: (i32, i32)) {
        let (key, local) = self.split(c);
        let t = self.tile_mut(key);
        self.tiles[t].traversed[local >> 6] |= 1 << (local & 63);
    }

    /// Counts of (traversed cells, traversed cells whose log-odds alone would make them
    /// occupied) in memory: how many cells the traversed layer overrides.
    pub fn traversed_counts(&self) -> (usize, usize) {
        let mut all = 0;
        let mut over = 0;
        for t in &self.tiles {
            for (w, &bits) in t.traversed.iter().enumerate() {
                if bits == 0 {
                    continue;
                }
                for b in 0..64 {
                    if bits >> b & 1 == 1 {
                        all += 1;
                        if state_of(t.cells[w * 64 + b]) == CellState::Occupied {
                            over += 1;
                        }
                    }
                }
            }
        }
        (all, over)
    }

    /// State of cell `c` from its log-odds alone (the traversed layer ignored).
    pub fn raw_state(&self, c: (i32, i32)) -> CellState {
        state_of(self.value(c))
    }

    /// State of the cell holding (x, y).
    pub fn state_at(&self, x: f64, y: f64) -> CellState {
        self.state(self.cell_of(x, y))
    }

    /// Adds `delta` to cell `c`, clamped.
    pub fn update(&mut self, c: (i32, i32), delta: i8) {
        let (key, local) = self.split(c);
        let t = self.tile_mut(key);
        let v = &mut self.tiles[t].cells[local];
        *v = v.saturating_add(delta).clamp(-CLAMP, CLAMP);
    }

    /// Sets cell `c` to at most `v` (the robot's own footprint is free, whatever was drawn).
    pub fn force_free(&mut self, c: (i32, i32), v: i8) {
        let (key, local) = self.split(c);
        let t = self.tile_mut(key);
        let cell = &mut self.tiles[t].cells[local];
        *cell = (*cell).min(v);
    }

    /// Casts a ray from `from` to `to` (metres): every cell on the way gets a miss; the end
    /// cell a hit when `hit`, else a miss. Bresenham over cells, one tile lookup per tile
    /// crossed.
    pub fn cast(&mut self, from: (f64, f64), to: (f64, f64), hit: bool) {
        let a = self.cell_of(from.0, from.1);
        let b = self.cell_of(to.0, to.1);
        let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
        let (sx, sy) = (
            if a.0 < b.0 { 1 } else { -1 },
            if a.1 < b.1 { 1 } else { -1 },
        );
        let mut err = dx + dy;
        let (mut x, mut y) = a;
        let mut last_key = (i32::MIN, i32::MIN);
        let mut t = 0usize;
        loop {
            let at_end = x == b.0 && y == b.1;
            let (key, local) = self.split((x, y));
            if key != last_key {
                t = self.tile_mut(key);
                last_key = key;
            }
            let delta = if at_end && hit { HIT } else { MISS };
            let v = &mut self.tiles[t].cells[local];
            *v = v.saturating_add(delta).clamp(-CLAMP, CLAMP);
            if at_end {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// Drops the tiles farthest from (x, y) until at most `max_tiles` remain.
    pub fn evict_far_from(&mut self, x: f64, y: f64) {
        if self.tiles.len() <= self.max_tiles {
            return;
        }
        let (rx, ry) = self.cell_of(x, y);
        let (kx, ky) = (rx >> self.shift, ry >> self.shift);
        let keep = self.max_tiles * 9 / 10;
        self.tiles.sort_by_key(|t| {
            let (dx, dy) = ((t.key.0 - kx) as i64, (t.key.1 - ky) as i64);
            dx * dx + dy * dy
        });
        self.evicted += self.tiles.len() - keep;
        self.tiles.truncate(keep);
        self.index.clear();
        for (i, t) in self.tiles.iter().enumerate() {
            self.index.insert(t.key, i);
        }
    }

    /// The cell bounds `(min, max)` of the tiles in memory (inclusive), or `None` when empty.
    pub fn bounds(&self) -> Option<((i32, i32), (i32, i32))> {
        let side = 1i32 << self.shift;
        let mut it = self.tiles.iter().map(|t| t.key);
        let first = it.next()?;
        let (mut lo, mut hi) = (first, first);
        for k in it {
            lo = (lo.0.min(k.0), lo.1.min(k.1));
            hi = (hi.0.max(k.0), hi.1.max(k.1));
        }
        Some((
            (lo.0 * side, lo.1 * side),
            ((hi.0 + 1) * side - 1, (hi.1 + 1) * side - 1),
        ))
    }

    /// Counts of (free, occupied) cells in memory.
    pub fn counts(&self) -> (usize, usize) {
        let mut f = 0;
        let mut o = 0;
        for t in &self.tiles {
            for local in 0..t.cells.len() {
                match t.state(local) {
                    CellState::Free => f += 1,
                    CellState::Occupied => o += 1,
                    CellState::Unknown => {}
                }
            }
        }
        (f, o)
    }

    /// Copies the states of the `w × h` cells from `origin` into a [`LocalView`] and computes
    /// each cell's clearance (distance to the nearest occupied cell's edge).
    pub fn view(&self, origin: (i32, i32), w: usize, h: usize) -> LocalView {
        let state = self.states(origin, w, h);
        let clearance = distance_transform(&state, w, h, self.cell);
        let not_free: Vec<CellState> = state
            .iter()
            .map(|s| {
                if *s == CellState::Free {
                    CellState::Free
                } else {
                    CellState::Occupied
                }
            })
            .collect();
        let clearance_known = distance_transform(&not_free, w, h, self.cell);
        LocalView {
            origin,
            w,
            h,
            cell: self.cell,
            state,
            clearance,
            clearance_known,
        }
    }

    /// Scan-matching likelihood of the `w × h` cells from `origin`: `exp(-d² / 2σ²)` of
    /// each cell's distance `d` to the nearest occupied cell, σ one cell.
    pub fn likelihood(&self, origin: (i32, i32), w: usize, h: usize) -> Vec<f32> {
        let state = self.states(origin, w, h);
        let d = distance_transform(&state, w, h, self.cell);
        let k = 1.0 / (2.0 * (self.cell * self.cell) as f32);
        d.iter()
            .map(|&d| {
                // Back to the centre distance (the transform takes half a cell off).
                let dc = d + 0.5 * self.cell as f32;
                if d.is_finite() {
                    (-dc * dc * k).exp()
                } else {
                    0.0
                }
            })
            .collect()
    }

    fn states(&self, origin: (i32, i32), w: usize, h: usize) -> Vec<CellState> {
        let mut state = vec![CellState::Unknown; w * h];
        let mut last_key = (i32::MIN, i32::MIN);
        let mut tile: Option<usize> = None;
        for j in 0..h {
            for i in 0..w {
                let c = (origin.0 + i as i32, origin.1 + j as i32);
                let (key, local) = self.split(c);
                if key != last_key {
                    tile = self.index.get(&key).copied();
                    last_key = key;
                }
                if let Some(t) = tile {
                    state[j * w + i] = self.tiles[t].state(local);
                }
            }
        }
        state
    }
}

/// A window of the grid with clearances, for region placement and edge checks.
#[derive(Debug, Clone)]
pub struct LocalView {
    /// Cell of the window's (0, 0).
    pub origin: (i32, i32),
    /// Width, cells.
    pub w: usize,
    /// Height, cells.
    pub h: usize,
    /// Cell size, metres.
    pub cell: f64,
    /// Cell states, row-major.
    pub state: Vec<CellState>,
    /// Distance from each cell centre to the nearest occupied cell's edge, metres
    /// (infinite when the window holds none).
    pub clearance: Vec<f32>,
    /// Distance from each cell centre to the nearest cell that is not observed free
    /// (occupied or unknown), metres: clearance in space known to be free.
    pub clearance_known: Vec<f32>,
}

impl LocalView {
    /// Window index of the cell holding (x, y), if inside.
    pub fn index_of(&self, x: f64, y: f64) -> Option<usize> {
        let cx = (x / self.cell).floor() as i64 - self.origin.0 as i64;
        let cy = (y / self.cell).floor() as i64 - self.origin.1 as i64;
        (cx >= 0 && cy >= 0 && (cx as usize) < self.w && (cy as usize) < self.h)
            .then(|| cy as usize * self.w + cx as usize)
    }

    /// Centre of window cell `i`, metres.
    pub fn center(&self, i: usize) -> (f64, f64) {
        let (cx, cy) = (
            (i % self.w) as i32 + self.origin.0,
            (i / self.w) as i32 + self.origin.1,
        );
        ((cx as f64 + 0.5) * self.cell, (cy as f64 + 0.5) * self.cell)
    }

    /// `true` when (x, y) is at least `margin` metres inside the window.
    pub fn inside(&self, x: f64, y: f64, margin: f64) -> bool {
        let x0 = self.origin.0 as f64 * self.cell + margin;
        let y0 = self.origin.1 as f64 * self.cell + margin;
        let x1 = (self.origin.0 as f64 + self.w as f64) * self.cell - margin;
        let y1 = (self.origin.1 as f64 + self.h as f64) * self.cell - margin;
        x >= x0 && x <= x1 && y >= y0 && y <= y1
    }

    /// Clearance at (x, y) (0 outside the window).
    pub fn clearance_at(&self, x: f64, y: f64) -> f64 {
        self.index_of(x, y)
            .map_or(0.0, |i| self.clearance[i] as f64)
    }

    /// State at (x, y) (unknown outside the window).
    pub fn state_at(&self, x: f64, y: f64) -> CellState {
        self.index_of(x, y)
            .map_or(CellState::Unknown, |i| self.state[i])
    }

    /// `true` when the straight segment a–b keeps `radius` clear of every occupied cell,
    /// or (with `known`) of every cell not observed free. Sampled at a third of a
    /// cell; a segment leaving the window is not clear.
    pub fn segment_clear(&self, a: (f64, f64), b: (f64, f64), radius: f64, known: bool) -> bool {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = ((len / (self.cell / 3.0)).ceil() as usize).max(1);
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            let Some(i) = self.index_of(x, y) else {
                return false;
            };
            let c = if known {
                self.clearance_known[i]
            } else {
                self.clearance[i]
            };
            if (c as f64) < radius || self.state[i] == CellState::Occupied {
                return false;
            }
            if known && self.state[i] != CellState::Free {
                return false;
            }
        }
        true
    }
}

/// Exact Euclidean distance transform ([`raster::squared_distance_transform`]) to occupied
/// cells, in metres from each cell centre to the nearest occupied cell's edge (centre distance
/// less half a cell); infinite when the window holds no occupied cell.
pub fn distance_transform(state: &[CellState], w: usize, h: usize, cell: f64) -> Vec<f32> {
    let c = cell as f32;
    raster::squared_distance_transform(|i| state[i] == CellState::Occupied, w, h)
        .into_iter()
        .map(|d2| {
            if d2.is_infinite() {
                f32::INFINITY
            } else {
                (d2.sqrt() * c - 0.5 * c).max(0.0)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    // The transform by its definition: every cell against every occupied cell. Squared
    // distances between cells are integers, exact in f32 at these sizes, so the result must
    // equal the fast transform bit for bit.
    fn brute_force(state: &[CellState], w: usize, h: usize, cell: f64) -> Vec<f32> {
        let occupied: Vec<(usize, usize)> = (0..w * h)
            .filter(|&i| state[i] == CellState::Occupied)
            .map(|i| (i % w, i / w))
            .collect();
        let c = cell as f32;
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let d2 = occupied
                    .iter()
                    .map(|&(ox, oy)| (x.abs_diff(ox).pow(2) + y.abs_diff(oy).pow(2)) as f32)
                    .fold(f32::INFINITY, f32::min);
                if d2.is_infinite() {
                    f32::INFINITY
                } else {
                    (d2.sqrt() * c - 0.5 * c).max(0.0)
                }
            })
            .collect()
    }

    #[test]
    fn distance_transform_equals_the_brute_force_one_bit_for_bit() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for case in 0..300 {
            let (w, h) = (1 + (next() % 90) as usize, 1 + (next() % 90) as usize);
            let occupied = next() % 30;
            let state: Vec<CellState> = (0..w * h)
                .map(|_| match next() % 100 {
                    r if r < occupied => CellState::Occupied,
                    r if r < 60 => CellState::Free,
                    _ => CellState::Unknown,
                })
                .collect();
            let cell = [0.05, 0.1, 0.25][case % 3];
            let (new, old) = (
                distance_transform(&state, w, h, cell),
                brute_force(&state, w, h, cell),
            );
            let same = new
                .iter()
                .zip(&old)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same && new.len() == old.len(), "case {case}: {w} × {h}");
        }
    }
}
