//! The checks of a free-space map against the path that built it: coverage of the driven
//! path, connectivity along it, edges through occupied cells, and node growth with explored
//! area rather than time.

use std::collections::HashMap;

use serde::Serialize;

use super::grid::{CellState, OccupancyGrid};
use super::mapper::PathSample;
use semantic_map::map::SemanticMap;
use semantic_map::query::Connectivity;

/// What [`evaluate`] measured.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MapEvaluation {
    /// Region nodes.
    pub regions: usize,
    /// Region–region edges.
    pub edges: usize,
    /// Connected components over the regions.
    pub components: usize,
    /// Path samples checked.
    pub path_samples: usize,
    /// Largest distance from a path sample to its nearest region, m.
    pub max_pose_to_region: f64,
    /// Path samples farther than `limit` (2 × spacing) from every region.
    pub poses_beyond_limit: usize,
    /// The limit used, m.
    pub limit: f64,
    /// Consecutive path samples (1 m apart) whose nearest regions are not connected.
    pub path_breaks: usize,
    /// Of `path_breaks`, those where the driven path between the two samples itself crosses
    /// an occupied cell of the final grid (a wall drawn across where the robot drove, by
    /// drift): no edge can join the two regions there without crossing that cell.
    pub path_breaks_across_occupied: usize,
    /// Consecutive pairs checked.
    pub path_pairs: usize,
    /// Edges whose segment crosses an occupied cell of the final grid.
    pub edges_through_occupied: usize,
    /// Edges whose segment crosses a cell that the log-odds alone call occupied, the
    /// traversed layer ignored (such a cell lies where the robot's footprint was).
    pub edges_through_raw_occupied: usize,
    /// Cells the robot's footprint covered (the traversed layer, free whatever hits say).
    pub traversed_cells: usize,
    /// Of `traversed_cells`, those whose log-odds alone would make them occupied: the cells
    /// the traversed layer overrides.
    pub traversed_overriding_occupied: usize,
    /// Observed free area, m².
    pub free_area_m2: f64,
    /// Nodes placed while the robot was within 1 m of where it had been 60 s or more before
    /// (re-driving known ground), among the nodes still in the map.
    pub nodes_added_on_revisits: usize,
    /// Path length driven on revisits, m.
    pub revisit_length_m: f64,
    /// Path length, m.
    pub path_length_m: f64,
}

/// Evaluates `map` (the published map) against `path` and `grid`; `spacing` is the profile's.
pub fn evaluate(
    map: &SemanticMap,
    grid: &OccupancyGrid,
    path: &[PathSample],
    spacing: f64,
) -> MapEvaluation {
    let mut ev = MapEvaluation {
        regions: map.regions().count(),
        edges: map.region_connections().count(),
        limit: 2.0 * spacing,
        ..Default::default()
    };
    let comps = map.components(Connectivity::Traversable);
    let mut comp_of: HashMap<&str, usize> = HashMap::new();
    for (i, c) in comps.iter().enumerate() {
        for n in c {
            if map
                .node(n)
                .is_some_and(|n| n.kind == semantic_map::NodeKind::Region)
            {
                comp_of.insert(n.as_str(), i);
            }
        }
    }
    ev.components = comp_of
        .values()
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let mut nearest: Vec<Option<String>> = Vec::with_capacity(path.len());
    for s in path {
        // The nearest region the pose sees (no occupied cell between), else the nearest.
        let visible = map
            .k_nearest_nodes(s.pos.0, s.pos.1, 8)
            .into_iter()
            .filter(|(n, _)| n.kind == semantic_map::NodeKind::Region)
            .find(|(n, _)| !crosses_occupied(grid, s.pos, (n.position.x, n.position.y)));
        match visible.or_else(|| map.nearest_region(s.pos.0, s.pos.1)) {
            Some((n, d)) => {
                ev.max_pose_to_region = ev.max_pose_to_region.max(d);
                if d > ev.limit {
                    ev.poses_beyond_limit += 1;
                }
                nearest.push(Some(n.name.clone()));
            }
            None => {
                ev.poses_beyond_limit += 1;
                nearest.push(None);
            }
        }
    }
    ev.path_samples = path.len();
    // Consecutive samples about 1 m apart.
    let mut last: Option<usize> = None;
    for (i, s) in path.iter().enumerate() {
        if i > 0 {
            let p = path[i - 1].pos;
            ev.path_length_m += (s.pos.0 - p.0).hypot(s.pos.1 - p.1);
        }
        match last {
            None => last = Some(i),
            Some(j) => {
                let q = path[j].pos;
                if (s.pos.0 - q.0).hypot(s.pos.1 - q.1) >= 1.0 {
                    ev.path_pairs += 1;
                    let same = match (&nearest[i], &nearest[j]) {
                        (Some(a), Some(b)) => comp_of.get(a.as_str()) == comp_of.get(b.as_str()),
                        _ => false,
                    };
                    if !same {
                        ev.path_breaks += 1;
                        if path[j..=i]
                            .windows(2)
                            .any(|w| crosses_occupied(grid, w[0].pos, w[1].pos))
                        {
                            ev.path_breaks_across_occupied += 1;
                        }
                    }
                    last = Some(i);
                }
            }
        }
    }
    // Edges through occupied cells (sampled at a third of a cell).
    let c = grid.cell_size();
    for ((a, b), _) in map.region_connections() {
        let (Some(a), Some(b)) = (map.node(a), map.node(b)) else {
            continue;
        };
        if crosses_occupied(
            grid,
            (a.position.x, a.position.y),
            (b.position.x, b.position.y),
        ) {
            ev.edges_through_occupied += 1;
        }
        if crosses(
            grid,
            (a.position.x, a.position.y),
            (b.position.x, b.position.y),
            true,
        ) {
            ev.edges_through_raw_occupied += 1;
        }
    }
    (ev.traversed_cells, ev.traversed_overriding_occupied) = grid.traversed_counts();
    ev.free_area_m2 = grid.counts().0 as f64 * c * c;
    // Revisits: path samples within 1 m of a sample at least 60 s older.
    let bucket = 1.0;
    let key = |p: (f64, f64)| ((p.0 / bucket).floor() as i64, (p.1 / bucket).floor() as i64);
    let mut seen: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let mut revisit = vec![false; path.len()];
    for (i, s) in path.iter().enumerate() {
        let k = key(s.pos);
        'outer: for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some(v) = seen.get(&(k.0 + dx, k.1 + dy)) {
                    for &j in v {
                        let q = path[j];
                        if s.stamp - q.stamp >= 60.0
                            && (s.pos.0 - q.pos.0).hypot(s.pos.1 - q.pos.1) <= 1.0
                        {
                            revisit[i] = true;
                            break 'outer;
                        }
                    }
                }
            }
        }
        seen.entry(k).or_default().push(i);
        if i > 0 && revisit[i] {
            let p = path[i - 1].pos;
            ev.revisit_length_m += (s.pos.0 - p.0).hypot(s.pos.1 - p.1);
        }
    }
    for n in map.regions() {
        let Some(t) = n.first_seen else { continue };
        let i = path.partition_point(|s| s.stamp <= t).saturating_sub(1);
        if path.get(i).is_some_and(|s| (t - s.stamp).abs() < 2.0) && revisit[i] {
            ev.nodes_added_on_revisits += 1;
        }
    }
    ev
}

/// `true` when the segment a–b (sampled at a third of a cell) crosses an occupied cell
/// (traversed cells are free).
pub fn crosses_occupied(grid: &OccupancyGrid, a: (f64, f64), b: (f64, f64)) -> bool {
    crosses(grid, a, b, false)
}

/// `crosses_occupied`, or with `raw` by the log-odds alone (the traversed layer ignored).
fn crosses(grid: &OccupancyGrid, a: (f64, f64), b: (f64, f64), raw: bool) -> bool {
    let c = grid.cell_size();
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let steps = ((len / (c / 3.0)).ceil() as usize).max(1);
    (0..=steps).any(|k| {
        let t = k as f64 / steps as f64;
        let cell = grid.cell_of(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        let s = if raw {
            grid.raw_state(cell)
        } else {
            grid.state(cell)
        };
        s == CellState::Occupied
    })
}
