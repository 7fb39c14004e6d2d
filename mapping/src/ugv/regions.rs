//! Region placement: a sparse graph over free space, grown as the robot moves.
//!
//! Nodes sit on the ridge of the clearance field (the cells farther from obstacles than
//! their neighbours: a discrete generalised Voronoi diagram), every `node_spacing` metres,
//! plus a node wherever the robot is farther than `node_spacing` from every node, so the
//! driven path is always covered. An edge joins two nodes only when the straight segment
//! keeps `footprint_radius` clear of every occupied cell and crosses observed free space;
//! edges that a shorter two-hop path already covers are left out. When later evidence
//! contradicts a node (it is now occupied or too close to an obstacle) it moves to the
//! clearest cell nearby, or is removed; an edge that is no longer clear is removed.
//! Node ids (and so names) never change.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet, VecDeque};

use super::grid::{CellState, LocalView};

/// Nodes older than this (s) mark their surroundings as explored.
const EXPLORED_AGE: f64 = 30.0;
/// Around explored nodes the graph tolerates gaps up to this many spacings before it adds a
/// node (drift moves the robot and the ridge a little against old nodes; re-driving a
/// corridor must not fill it with nodes at exactly the spacing).
const EXPLORED_GAP: f64 = 1.5;
/// Nodes a breadth-first search visits, online, to find whether two nodes are joined.
pub const LOCAL_SEARCH: usize = 64;

/// A region node of the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Stable id (the name is derived from it).
    pub id: u32,
    /// Position in the odometry frame, metres.
    pub pos: (f64, f64),
    /// Time it was placed, seconds.
    pub first_seen: f64,
    /// `true` when placed on the driven path rather than on the clearance ridge.
    pub on_path: bool,
}

/// Placement and edge settings (from the robot profile).
#[derive(Debug, Clone, Copy)]
pub struct PlacementParams {
    /// Footprint radius, metres.
    pub radius: f64,
    /// Node spacing, metres.
    pub spacing: f64,
    /// Nodes are placed at most this far from the robot.
    pub place_range: f64,
}

impl PlacementParams {
    /// Longest edge considered.
    pub fn edge_range(&self) -> f64 {
        2.0 * self.spacing
    }
}

/// What one update changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateStats {
    /// Nodes placed.
    pub added: usize,
    /// Nodes moved.
    pub moved: usize,
    /// Nodes removed.
    pub removed: usize,
    /// Edges added.
    pub edges_added: usize,
    /// Edges removed.
    pub edges_removed: usize,
}

/// The region graph.
#[derive(Debug, Clone, Default)]
pub struct RegionGraph {
    nodes: BTreeMap<u32, Region>,
    adj: HashMap<u32, BTreeSet<u32>>,
    /// Edges the robot drove along (`(smaller, larger)`): they need only half the radius.
    driven: HashSet<(u32, u32)>,
    buckets: HashMap<(i32, i32), Vec<u32>>,
    bucket: f64,
    next_id: u32,
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

impl RegionGraph {
    /// An empty graph whose spatial buckets are `bucket` metres wide.
    pub fn new(bucket: f64) -> Self {
        RegionGraph {
            bucket,
            ..Default::default()
        }
    }

    /// Nodes by id.
    pub fn nodes(&self) -> &BTreeMap<u32, Region> {
        &self.nodes
    }

    /// Edges as `(smaller id, larger id)`, sorted.
    pub fn edges(&self) -> BTreeSet<(u32, u32)> {
        let mut out = BTreeSet::new();
        for (&a, ns) in &self.adj {
            for &b in ns {
                if a < b {
                    out.insert((a, b));
                }
            }
        }
        out
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.adj.values().map(BTreeSet::len).sum::<usize>() / 2
    }

    /// `true` when a and b are joined.
    pub fn has_edge(&self, a: u32, b: u32) -> bool {
        self.adj.get(&a).is_some_and(|s| s.contains(&b))
    }

    /// `true` when a path of edges joins `a` and `b`, found visiting at most `limit` nodes
    /// (so `false` may mean "not found nearby").
    pub fn connected(&self, a: u32, b: u32, limit: usize) -> bool {
        if a == b {
            return true;
        }
        let mut seen = HashSet::from([a]);
        let mut queue = VecDeque::from([a]);
        while let Some(n) = queue.pop_front() {
            for &m in self.adj.get(&n).into_iter().flatten() {
                if m == b {
                    return true;
                }
                if seen.len() >= limit {
                    return false;
                }
                if seen.insert(m) {
                    queue.push_back(m);
                }
            }
        }
        false
    }

    /// `true` when a node placed at least `EXPLORED_AGE` before `stamp` lies within
    /// `EXPLORED_GAP` × spacing of `q`: the area was mapped before.
    fn explored(&self, q: (f64, f64), stamp: f64, p: &PlacementParams) -> bool {
        self.within(q, EXPLORED_GAP * p.spacing)
            .iter()
            .any(|(id, _)| self.nodes[id].first_seen <= stamp - EXPLORED_AGE)
    }

    fn key(&self, p: (f64, f64)) -> (i32, i32) {
        (
            (p.0 / self.bucket).floor() as i32,
            (p.1 / self.bucket).floor() as i32,
        )
    }

    /// Ids of nodes within `r` of `p`, with distances.
    pub fn within(&self, p: (f64, f64), r: f64) -> Vec<(u32, f64)> {
        let k = (r / self.bucket).ceil() as i32;
        let c = self.key(p);
        let mut out = Vec::new();
        for dy in -k..=k {
            for dx in -k..=k {
                if let Some(ids) = self.buckets.get(&(c.0 + dx, c.1 + dy)) {
                    for &id in ids {
                        let d = dist(self.nodes[&id].pos, p);
                        if d <= r {
                            out.push((id, d));
                        }
                    }
                }
            }
        }
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        out
    }

    /// The node nearest `p` within `r`.
    pub fn nearest(&self, p: (f64, f64), r: f64) -> Option<(u32, f64)> {
        self.within(p, r).into_iter().next()
    }

    fn insert(&mut self, pos: (f64, f64), stamp: f64, on_path: bool) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        self.nodes.insert(
            id,
            Region {
                id,
                pos,
                first_seen: stamp,
                on_path,
            },
        );
        let k = self.key(pos);
        self.buckets.entry(k).or_default().push(id);
        id
    }

    fn unbucket(&mut self, id: u32) {
        let k = self.key(self.nodes[&id].pos);
        if let Some(v) = self.buckets.get_mut(&k) {
            v.retain(|&x| x != id);
            if v.is_empty() {
                self.buckets.remove(&k);
            }
        }
    }

    fn remove(&mut self, id: u32) -> usize {
        self.unbucket(id);
        self.nodes.remove(&id);
        let ns = self.adj.remove(&id).unwrap_or_default();
        for n in &ns {
            self.driven.remove(&(id.min(*n), id.max(*n)));
            if let Some(s) = self.adj.get_mut(n) {
                s.remove(&id);
            }
        }
        ns.len()
    }

    fn move_to(&mut self, id: u32, pos: (f64, f64)) {
        self.unbucket(id);
        if let Some(n) = self.nodes.get_mut(&id) {
            n.pos = pos;
        }
        let k = self.key(pos);
        self.buckets.entry(k).or_default().push(id);
    }

    fn link(&mut self, a: u32, b: u32) {
        self.adj.entry(a).or_default().insert(b);
        self.adj.entry(b).or_default().insert(a);
    }

    fn link_driven(&mut self, a: u32, b: u32) {
        self.link(a, b);
        self.driven.insert((a.min(b), a.max(b)));
    }

    fn unlink(&mut self, a: u32, b: u32) {
        self.driven.remove(&(a.min(b), a.max(b)));
        if let Some(s) = self.adj.get_mut(&a) {
            s.remove(&b);
        }
        if let Some(s) = self.adj.get_mut(&b) {
            s.remove(&a);
        }
    }

    /// `true` when a two-hop path a–c–b exists no longer than `factor` × |ab|.
    fn detour(&self, a: u32, b: u32, factor: f64) -> bool {
        let (pa, pb) = (self.nodes[&a].pos, self.nodes[&b].pos);
        let direct = dist(pa, pb);
        let Some(na) = self.adj.get(&a) else {
            return false;
        };
        let Some(nb) = self.adj.get(&b) else {
            return false;
        };
        na.intersection(nb).any(|c| {
            let pc = self.nodes[c].pos;
            dist(pa, pc) + dist(pc, pb) <= factor * direct
        })
    }

    /// Clearance an edge keeps: the footprint radius, half of it along the driven path (the
    /// robot went there). Edges are added with half a cell more and removed below half a
    /// cell less, so grid noise at the threshold does not toggle them.
    fn edge_radius(&self, a: u32, b: u32, p: &PlacementParams) -> f64 {
        if self.driven.contains(&(a.min(b), a.max(b)))
            || self.nodes[&a].on_path && self.nodes[&b].on_path
        {
            0.5 * p.radius
        } else {
            p.radius
        }
    }

    /// Moves nodes to new positions (after the poses they were placed from were optimised).
    /// Returns how many moved.
    pub fn relocate(&mut self, moves: &[(u32, (f64, f64))]) -> usize {
        let mut n = 0;
        for &(id, pos) in moves {
            if self.nodes.get(&id).is_some_and(|r| r.pos != pos) {
                self.move_to(id, pos);
                n += 1;
            }
        }
        n
    }

    /// Merges nodes closer than `radius` whose segment `view` shows clear (two visits of one
    /// place, brought together by a loop closure): the older node stays, takes the younger's
    /// edges and, when either was on the driven path, that mark; the younger goes. Returns
    /// `(kept, removed)` pairs.
    pub fn merge_close(
        &mut self,
        view: &LocalView,
        radius: f64,
        clearance: f64,
        st: &mut UpdateStats,
    ) -> Vec<(u32, u32)> {
        self.merge_within(view, radius, clearance, 0.0, st)
    }

    /// Merges, as [`RegionGraph::merge_close`] does, the nodes placed on different visits
    /// (at least `EXPLORED_AGE` apart) that lie closer than `radius`: placement keeps nodes
    /// of one visit about a spacing apart, so a node of a later visit that close to an older
    /// one doubles it — the later visit was placed against a map that a loop closure has
    /// since corrected (a revisited corridor's second chain).
    pub fn merge_revisits(
        &mut self,
        view: &LocalView,
        radius: f64,
        clearance: f64,
        st: &mut UpdateStats,
    ) -> Vec<(u32, u32)> {
        self.merge_within(view, radius, clearance, EXPLORED_AGE, st)
    }

    /// Merges nodes closer than `radius`, placed at least `age_gap` s apart, whose segment
    /// keeps `clearance` (see [`RegionGraph::merge_close`]).
    fn merge_within(
        &mut self,
        view: &LocalView,
        radius: f64,
        clearance: f64,
        age_gap: f64,
        st: &mut UpdateStats,
    ) -> Vec<(u32, u32)> {
        let mut merged = Vec::new();
        let ids: Vec<u32> = self.nodes.keys().copied().collect();
        for id in ids {
            let Some(me) = self.nodes.get(&id).copied() else {
                continue;
            };
            let partner = self
                .within(me.pos, radius)
                .into_iter()
                .filter(|&(o, _)| o != id)
                .map(|(o, _)| self.nodes[&o])
                .find(|o| {
                    (o.first_seen - me.first_seen).abs() >= age_gap
                        && view.segment_clear(me.pos, o.pos, clearance, false)
                });
            let Some(other) = partner else {
                continue;
            };
            let (keep, gone) = if (other.first_seen, other.id) < (me.first_seen, me.id) {
                (other, me)
            } else {
                (me, other)
            };
            let neighbours: Vec<u32> = self
                .adj
                .get(&gone.id)
                .map(|s| s.iter().copied().collect())
                .unwrap_or_default();
            for n in neighbours {
                if n == keep.id || self.has_edge(keep.id, n) {
                    continue;
                }
                if self.driven.contains(&(gone.id.min(n), gone.id.max(n))) {
                    self.link_driven(keep.id, n);
                } else {
                    self.link(keep.id, n);
                }
                st.edges_added += 1;
            }
            if gone.on_path
                && let Some(k) = self.nodes.get_mut(&keep.id)
            {
                k.on_path = true;
            }
            st.edges_removed += self.remove(gone.id);
            st.removed += 1;
            merged.push((keep.id, gone.id));
        }
        merged
    }

    /// Rounds every node's position to `1 / per_metre` (the published precision: 100 for
    /// 1 cm), so that checks against the grid see the positions as published.
    pub fn round_positions(&mut self, per_metre: f64) {
        let ids: Vec<u32> = self.nodes.keys().copied().collect();
        let round = |v: f64| (v * per_metre).round() / per_metre;
        for id in ids {
            let pos = self.nodes[&id].pos;
            let r = (round(pos.0), round(pos.1));
            if r != pos {
                self.move_to(id, r);
            }
        }
    }

    /// The nearest node within `r` of `p` that `p` sees (no occupied cell between them).
    pub fn nearest_visible(&self, view: &LocalView, p: (f64, f64), r: f64) -> Option<u32> {
        self.within(p, r)
            .into_iter()
            .find(|&(id, _)| view.segment_clear(p, self.nodes[&id].pos, 0.0, false))
            .map(|(id, _)| id)
    }

    /// The clearest free cell within `r` of `p` with clearance ≥ `need`, if any.
    fn clearest_near(view: &LocalView, p: (f64, f64), r: f64, need: f64) -> Option<(f64, f64)> {
        let k = (r / view.cell).ceil() as i64;
        let ci = view.index_of(p.0, p.1)?;
        let (cx, cy) = ((ci % view.w) as i64, (ci / view.w) as i64);
        let mut best: Option<(f32, usize)> = None;
        for dy in -k..=k {
            for dx in -k..=k {
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x as usize >= view.w || y as usize >= view.h {
                    continue;
                }
                if ((dx * dx + dy * dy) as f64).sqrt() * view.cell > r {
                    continue;
                }
                let i = y as usize * view.w + x as usize;
                if view.state[i] != CellState::Free || (view.clearance[i] as f64) < need {
                    continue;
                }
                if best.is_none_or(|(c, _)| view.clearance[i] > c) {
                    best = Some((view.clearance[i], i));
                }
            }
        }
        best.map(|(_, i)| view.center(i))
    }

    /// Moves or removes the nodes among `ids` that `view` now contradicts, and removes their
    /// edges that are no longer clear (only where the window holds the whole footprint).
    /// `relaxed` (the final pass over the whole map, where old evidence is least sure) only
    /// removes nodes in occupied cells and edges crossing occupied cells.
    pub fn check(
        &mut self,
        view: &LocalView,
        ids: &[u32],
        p: &PlacementParams,
        relaxed: bool,
        st: &mut UpdateStats,
    ) {
        let margin = p.radius + 2.0 * view.cell;
        // 1. Contradicted nodes move to the clearest cell nearby, or go.
        for id in ids {
            if !self.nodes.contains_key(id) {
                continue;
            }
            let pos = self.nodes[id].pos;
            if !view.inside(pos.0, pos.1, margin + p.spacing / 2.0) {
                continue;
            }
            // A node on the driven path was reachable: it tolerates a closer obstacle.
            let need = if self.nodes[id].on_path {
                0.5 * p.radius
            } else {
                p.radius - 0.5 * view.cell
            };
            let need = if relaxed { 0.0 } else { need };
            let bad = view.state_at(pos.0, pos.1) == CellState::Occupied
                || view.clearance_at(pos.0, pos.1) < need;
            if !bad {
                continue;
            }
            match Self::clearest_near(view, pos, p.spacing / 2.0, p.radius) {
                Some(q) if self.within(q, p.spacing / 2.0).iter().all(|(o, _)| o == id) => {
                    self.move_to(*id, q);
                    st.moved += 1;
                }
                _ => {
                    // Its neighbours are joined directly where clear, so a removal does not
                    // cut the graph.
                    let ns: Vec<u32> = self
                        .adj
                        .get(id)
                        .map(|s| s.iter().copied().collect())
                        .unwrap_or_default();
                    st.edges_removed += self.remove(*id);
                    st.removed += 1;
                    for (i, &a) in ns.iter().enumerate() {
                        for &b in &ns[i + 1..] {
                            let (pa, pb) = (self.nodes[&a].pos, self.nodes[&b].pos);
                            if !self.has_edge(a, b)
                                && dist(pa, pb) <= p.edge_range() * 1.5
                                && view.segment_clear(pa, pb, self.edge_radius(a, b, p), false)
                            {
                                self.link(a, b);
                                st.edges_added += 1;
                            }
                        }
                    }
                }
            }
        }
        // 2. Edges near the robot that are no longer clear go.
        let local: std::collections::HashSet<u32> = ids
            .iter()
            .copied()
            .filter(|id| self.nodes.contains_key(id))
            .collect();
        for &a in ids {
            if !self.nodes.contains_key(&a) {
                continue;
            }
            let ns: Vec<u32> = self
                .adj
                .get(&a)
                .map(|s| s.iter().copied().collect())
                .unwrap_or_default();
            for b in ns {
                if b < a && local.contains(&b) {
                    continue; // checked from b
                }
                let (pa, pb) = (self.nodes[&a].pos, self.nodes[&b].pos);
                if !(view.inside(pa.0, pa.1, margin) && view.inside(pb.0, pb.1, margin)) {
                    continue;
                }
                let keep = if relaxed {
                    0.0
                } else {
                    self.edge_radius(a, b, p) - 0.5 * view.cell
                };
                if !view.segment_clear(pa, pb, keep, false) {
                    self.unlink(a, b);
                    st.edges_removed += 1;
                }
            }
        }
        // 3. Nodes left without edges: ridge nodes go; path nodes rejoin the nearest node
        // they see clearly.
        for &id in ids {
            let Some(n) = self.nodes.get(&id).copied() else {
                continue;
            };
            if self.adj.get(&id).is_some_and(|s| !s.is_empty())
                || !view.inside(n.pos.0, n.pos.1, margin)
            {
                continue;
            }
            if !n.on_path {
                self.remove(id);
                st.removed += 1;
                continue;
            }
            let near = self.within(n.pos, p.edge_range());
            for (o, _) in near {
                if o != id
                    && view.segment_clear(
                        n.pos,
                        self.nodes[&o].pos,
                        self.edge_radius(id, o, p),
                        false,
                    )
                {
                    self.link(id, o);
                    st.edges_added += 1;
                    break;
                }
            }
        }
    }

    /// Joins `a` and `b` (the robot drove from near one to near the other): directly when
    /// the chord keeps half the radius clear of occupied cells; else, unless a path of edges
    /// already joins them (searched over `limit` nodes), through the node that sees both so
    /// with the shortest detour, else through a new path node at one of `via` (places the
    /// robot was, nearest first), else through two of them. Where half the radius is not clear, the same is tried with `min_clear`
    /// (the final pass: drift leaves walls closer to the driven path than the robot's
    /// radius). Returns the node added at a `via` place.
    #[allow(clippy::too_many_arguments)]
    fn join_driven(
        &mut self,
        view: &LocalView,
        a: u32,
        b: u32,
        via: &[(f64, f64)],
        stamp: f64,
        limit: usize,
        min_clear: f64,
        p: &PlacementParams,
        st: &mut UpdateStats,
    ) -> Option<u32> {
        if a == b || !self.nodes.contains_key(&a) || !self.nodes.contains_key(&b) {
            return None;
        }
        if self.has_edge(a, b) {
            // The robot drove along an existing edge: it is now a driven edge.
            self.driven.insert((a.min(b), a.max(b)));
            return None;
        }
        let (pa, pb) = (self.nodes[&a].pos, self.nodes[&b].pos);
        let half = 0.5 * p.radius;
        if view.segment_clear(pa, pb, half, false) {
            self.link_driven(a, b);
            st.edges_added += 1;
            return None;
        }
        if self.connected(a, b, limit) {
            return None;
        }
        for r in [half, min_clear.min(half)] {
            let clear = |x: (f64, f64), y: (f64, f64)| view.segment_clear(x, y, r, false);
            if r < half && clear(pa, pb) {
                self.link_driven(a, b);
                st.edges_added += 1;
                return None;
            }
            let mid = ((pa.0 + pb.0) / 2.0, (pa.1 + pb.1) / 2.0);
            let best = self
                .within(mid, p.edge_range())
                .into_iter()
                .filter(|&(m, _)| m != a && m != b)
                .map(|(m, _)| (m, self.nodes[&m].pos))
                .filter(|&(m, pm)| {
                    (self.has_edge(a, m) || clear(pa, pm)) && (self.has_edge(m, b) || clear(pm, pb))
                })
                .min_by(|x, y| {
                    let cost = |q: (f64, f64)| dist(pa, q) + dist(q, pb);
                    cost(x.1).total_cmp(&cost(y.1)).then(x.0.cmp(&y.0))
                });
            if let Some((m, _)) = best {
                for (u, v) in [(a, m), (m, b)] {
                    if !self.has_edge(u, v) {
                        self.link_driven(u, v);
                        st.edges_added += 1;
                    }
                }
                return None;
            }
            for &v in via {
                if view.state_at(v.0, v.1) == CellState::Occupied
                    || self.nearest(v, p.spacing / 4.0).is_some()
                    || !clear(pa, v)
                    || !clear(v, pb)
                {
                    continue;
                }
                let m = self.insert(v, stamp, true);
                st.added += 1;
                self.link_driven(a, m);
                self.link_driven(m, b);
                st.edges_added += 2;
                return Some(m);
            }
            // Two places of the driven path: one that sees `a`, one that sees `b`, and
            // each other.
            let free = |v: &(f64, f64)| {
                view.state_at(v.0, v.1) != CellState::Occupied
                    && self.nearest(*v, p.spacing / 4.0).is_none()
            };
            let from_a: Vec<(f64, f64)> = via
                .iter()
                .filter(|v| free(v) && clear(pa, **v))
                .copied()
                .collect();
            let to_b: Vec<(f64, f64)> = via
                .iter()
                .filter(|v| free(v) && clear(**v, pb))
                .copied()
                .collect();
            let pair = from_a.iter().find_map(|&u| {
                to_b.iter()
                    .find(|&&w| dist(u, w) >= p.spacing / 4.0 && clear(u, w))
                    .map(|&w| (u, w))
            });
            if let Some((u, w)) = pair {
                let mu = self.insert(u, stamp, true);
                let mw = self.insert(w, stamp, true);
                st.added += 2;
                self.link_driven(a, mu);
                self.link_driven(mu, mw);
                self.link_driven(mw, b);
                st.edges_added += 3;
                return Some(mw);
            }
            if min_clear >= half {
                break;
            }
        }
        None
    }

    /// The region a place on the driven path belongs to: the nearest node it sees within
    /// 2 × spacing, else the nearest within 2 × spacing.
    fn node_of(&self, view: &LocalView, q: (f64, f64), p: &PlacementParams) -> Option<u32> {
        let near = self.within(q, p.edge_range());
        near.iter()
            .find(|&&(id, _)| view.segment_clear(q, self.nodes[&id].pos, 0.0, false))
            .or(near.first())
            .map(|&(id, _)| id)
    }

    /// A path node for the place `q` that sees no node nearby: at `q`, or else at the nearest
    /// cell (on a two-cell lattice, within spacing) that `q` sees, joined by a driven edge to
    /// the nearest node it reaches with half the radius (else `min_clear`) clear. Placed only
    /// where it joins the graph: an unreachable node would only split it.
    fn cover(
        &mut self,
        view: &LocalView,
        q: (f64, f64),
        stamp: f64,
        min_clear: f64,
        p: &PlacementParams,
        st: &mut UpdateStats,
    ) -> Option<u32> {
        let ci = view.index_of(q.0, q.1)?;
        let (cx, cy) = ((ci % view.w) as i64, (ci / view.w) as i64);
        let k = (p.spacing / view.cell).ceil() as i64;
        let mut cands: Vec<(i64, usize)> = Vec::new();
        for dy in (-k..=k).step_by(2) {
            for dx in (-k..=k).step_by(2) {
                let (x, y) = (cx + dx, cy + dy);
                let d2 = dx * dx + dy * dy;
                if x < 0 || y < 0 || x as usize >= view.w || y as usize >= view.h || d2 > k * k {
                    continue;
                }
                let i = y as usize * view.w + x as usize;
                if view.state[i] != CellState::Occupied {
                    cands.push((d2, i));
                }
            }
        }
        cands.sort_unstable();
        let radii = [0.5 * p.radius, min_clear.min(0.5 * p.radius)];
        for (d2, i) in cands {
            let c = if d2 == 0 { q } else { view.center(i) };
            if d2 > 0 && !view.segment_clear(q, c, 0.0, false) {
                continue;
            }
            let near = self.within(c, p.edge_range());
            for r in radii {
                if let Some(&(o, _)) = near
                    .iter()
                    .find(|&&(o, _)| view.segment_clear(c, self.nodes[&o].pos, r, false))
                {
                    let id = self.insert(c, stamp, true);
                    st.added += 1;
                    self.link_driven(id, o);
                    st.edges_added += 1;
                    return Some(id);
                }
            }
        }
        None
    }

    /// Keeps the driven path `path` (`(x, y, stamp)`, consecutive samples) covered and
    /// connected in `view`: a sample that sees no node within `EXPLORED_GAP` × spacing gets
    /// a path node (joined to the nearest node it reaches with half the radius clear), and
    /// the regions of consecutive samples are joined where no path of edges (searched over
    /// `limit` nodes) joins them yet (see `join_driven`; `min_clear` is the least clearance
    /// such a driven edge may keep). Samples outside the view are skipped.
    pub fn repair_path(
        &mut self,
        view: &LocalView,
        path: &[(f64, f64, f64)],
        limit: usize,
        min_clear: f64,
        p: &PlacementParams,
        st: &mut UpdateStats,
    ) {
        let margin = p.radius + 2.0 * view.cell;
        let mut last: Option<((f64, f64), u32)> = None;
        for (k, &(x, y, stamp)) in path.iter().enumerate() {
            let q = (x, y);
            if !view.inside(x, y, margin) {
                last = None;
                continue;
            }
            if self
                .nearest_visible(view, q, EXPLORED_GAP * p.spacing)
                .is_none()
            {
                self.cover(view, q, stamp, min_clear, p, st);
            }
            let Some(n) = self.node_of(view, q, p) else {
                last = None;
                continue;
            };
            if let Some((lq, ln)) = last
                && ln != n
            {
                // Places the robot was around here (±2 m of path), nearest first.
                let mut via = vec![lq, q];
                for d in 1..=20 {
                    for i in [k.checked_sub(d + 1), k.checked_add(d)]
                        .into_iter()
                        .flatten()
                    {
                        if let Some(s) = path.get(i) {
                            via.push((s.0, s.1));
                        }
                    }
                }
                self.join_driven(view, ln, n, &via, stamp, limit, min_clear, p, st);
            }
            last = Some((q, n));
        }
    }

    /// Joins the graph's components where two nodes of different components within edge
    /// range have a straight segment that keeps the edge clearance (the radius, half of it
    /// between path nodes; + half a cell) from occupied cells, shortest first. For the
    /// final pass over the whole map.
    pub fn join_components(&mut self, view: &LocalView, p: &PlacementParams, st: &mut UpdateStats) {
        let mut comp: HashMap<u32, u32> = HashMap::new();
        for &start in self.nodes.keys() {
            if comp.contains_key(&start) {
                continue;
            }
            comp.insert(start, start);
            let mut queue = VecDeque::from([start]);
            while let Some(n) = queue.pop_front() {
                for &m in self.adj.get(&n).into_iter().flatten() {
                    if let std::collections::hash_map::Entry::Vacant(e) = comp.entry(m) {
                        e.insert(start);
                        queue.push_back(m);
                    }
                }
            }
        }
        let mut pairs = Vec::new();
        for (&a, n) in &self.nodes {
            for (b, d) in self.within(n.pos, p.edge_range()) {
                if b > a && comp[&a] != comp[&b] {
                    pairs.push((d, a, b));
                }
            }
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        for (_, a, b) in pairs {
            let (ca, cb) = (comp[&a], comp[&b]);
            if ca == cb {
                continue;
            }
            let (pa, pb) = (self.nodes[&a].pos, self.nodes[&b].pos);
            if !view.segment_clear(pa, pb, self.edge_radius(a, b, p) + 0.5 * view.cell, false) {
                continue;
            }
            self.link(a, b);
            st.edges_added += 1;
            for c in comp.values_mut() {
                if *c == cb {
                    *c = ca;
                }
            }
        }
    }

    /// Removes the components that hold no node of the driven path (ridge nodes seen across
    /// a wall or through a window, that no clear segment joins to where the robot was: no
    /// route reaches them). For the final pass, after `join_components`. Returns the
    /// number of nodes removed.
    pub fn prune_islands(&mut self, st: &mut UpdateStats) -> usize {
        let mut seen: HashSet<u32> = HashSet::new();
        let mut drop = Vec::new();
        let ids: Vec<u32> = self.nodes.keys().copied().collect();
        for start in ids {
            if !seen.insert(start) {
                continue;
            }
            let mut comp = vec![start];
            let mut queue = VecDeque::from([start]);
            while let Some(n) = queue.pop_front() {
                for &m in self.adj.get(&n).into_iter().flatten() {
                    if seen.insert(m) {
                        comp.push(m);
                        queue.push_back(m);
                    }
                }
            }
            if !comp.iter().any(|id| self.nodes[id].on_path) {
                drop.extend(comp);
            }
        }
        for &id in &drop {
            st.edges_removed += self.remove(id);
            st.removed += 1;
        }
        drop.len()
    }

    /// One update around the robot at `robot` (odometry frame) with the grid window `view`.
    /// `revisit`: the robot re-drives ground it drove before (what it sees now it saw then),
    /// so no ridge node is placed and the robot's node may be any node it sees within
    /// `EXPLORED_GAP` × spacing. Returns the change counts and the id of the robot's node.
    pub fn update(
        &mut self,
        view: &LocalView,
        robot: (f64, f64),
        stamp: f64,
        prev_robot_node: Option<u32>,
        revisit: bool,
        p: &PlacementParams,
    ) -> (UpdateStats, Option<u32>) {
        let mut st = UpdateStats::default();
        let margin = p.radius + 2.0 * view.cell;
        let half = 0.5 * (view.w.max(view.h) as f64) * view.cell * std::f64::consts::SQRT_2;
        let ids: Vec<u32> = self
            .within(robot, half)
            .into_iter()
            .map(|(id, _)| id)
            .collect();
        self.check(view, &ids, p, false, &mut st);
        // 3. The robot's own node: the nearest it sees within spacing (or, in explored
        // areas, an old node within `EXPLORED_GAP` × spacing), else a new one where it is.
        let mut robot_node = self.nearest_visible(view, robot, p.spacing).or_else(|| {
            self.nearest_visible(view, robot, EXPLORED_GAP * p.spacing)
                .filter(|id| revisit || self.nodes[id].first_seen <= stamp - EXPLORED_AGE)
        });
        if robot_node.is_none() && view.inside(robot.0, robot.1, margin) {
            robot_node = Some(self.insert(robot, stamp, true));
            st.added += 1;
        }
        // 4. Ridge cells of the clearance field near the robot, clearest first.
        let mut cands: Vec<(f32, usize)> = Vec::new();
        let r_cells = (p.place_range / view.cell).ceil() as i64;
        if let Some(ci) = view.index_of(robot.0, robot.1).filter(|_| !revisit) {
            let (cx, cy) = ((ci % view.w) as i64, (ci / view.w) as i64);
            for y in (cy - r_cells).max(1)..=(cy + r_cells).min(view.h as i64 - 2) {
                for x in (cx - r_cells).max(1)..=(cx + r_cells).min(view.w as i64 - 2) {
                    let i = y as usize * view.w + x as usize;
                    let c = view.clearance_known[i];
                    if view.state[i] != CellState::Free
                        || !c.is_finite()
                        || (c as f64) < p.radius + view.cell
                    {
                        continue;
                    }
                    let (dx, dy) = (x - cx, y - cy);
                    if ((dx * dx + dy * dy) as f64).sqrt() * view.cell > p.place_range {
                        continue;
                    }
                    let w = view.w as i64;
                    let ridge = [(-1, 0), (1, 0), (0, -1), (0, 1)]
                        .iter()
                        .filter(|(ox, oy)| {
                            view.clearance_known[((y + oy) * w + x + ox) as usize] > c
                        })
                        .count()
                        <= 1;
                    if ridge {
                        cands.push((c, i));
                    }
                }
            }
        }
        cands.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for (_, i) in cands {
            let q = view.center(i);
            // Only in a gap of the graph (wider in explored areas), and where it can join the
            // graph: a clear segment to a node in edge range.
            if self.nearest(q, p.spacing).is_none()
                && !self.explored(q, stamp, p)
                && self.within(q, p.edge_range()).iter().any(|&(o, _)| {
                    view.segment_clear(q, self.nodes[&o].pos, p.radius + 0.5 * view.cell, true)
                })
            {
                self.insert(q, stamp, false);
                st.added += 1;
            }
        }
        // 5. Edges among nearby nodes, shortest first, where clear and not already covered.
        let near: Vec<u32> = self
            .within(robot, p.place_range + p.spacing)
            .into_iter()
            .map(|(id, _)| id)
            .collect();
        let mut pairs = Vec::new();
        for &a in &near {
            let pa = self.nodes[&a].pos;
            for (b, d) in self.within(pa, p.edge_range()) {
                if b > a && !self.has_edge(a, b) {
                    pairs.push((d, a, b));
                }
            }
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        for (_, a, b) in pairs {
            let (pa, pb) = (self.nodes[&a].pos, self.nodes[&b].pos);
            if !(view.inside(pa.0, pa.1, margin) && view.inside(pb.0, pb.1, margin)) {
                continue;
            }
            if self.detour(a, b, 1.3)
                || !view.segment_clear(pa, pb, p.radius + 0.5 * view.cell, true)
            {
                continue;
            }
            self.link(a, b);
            st.edges_added += 1;
        }
        // 6. The driven path stays connected: previous node to this one (the robot just
        // drove between them), through a node where the robot is when the chord is blocked.
        if let (Some(prev), Some(cur)) = (prev_robot_node, robot_node)
            && self.nodes.contains_key(&prev)
            && let Some(mid) = self.join_driven(
                view,
                prev,
                cur,
                &[robot],
                stamp,
                LOCAL_SEARCH,
                0.5 * p.radius,
                p,
                &mut st,
            )
        {
            robot_node = Some(mid);
        }
        (st, robot_node)
    }
}

/// Regions per visited cell: the number of `regions`, the number of `cell`-metre squares
/// the driven `path` passes through, and the regions lying in those squares divided by that
/// number (a corridor mapped twice over shows as a higher figure).
pub fn regions_per_visited_cell(
    regions: &[(f64, f64)],
    path: &[(f64, f64)],
    cell: f64,
) -> (usize, usize, f64) {
    let key = |p: &(f64, f64)| ((p.0 / cell).floor() as i64, (p.1 / cell).floor() as i64);
    let visited: HashSet<(i64, i64)> = path.iter().map(key).collect();
    let inside = regions.iter().filter(|r| visited.contains(&key(r))).count();
    let per = if visited.is_empty() {
        0.0
    } else {
        inside as f64 / visited.len() as f64
    };
    (regions.len(), visited.len(), per)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ugv::grid::OccupancyGrid;

    /// A view of a free 12 × 4 m room (cells of 0.1 m) with a wall across it at x = 8 m.
    fn room() -> LocalView {
        let mut g = OccupancyGrid::new(0.1, 64, 64);
        for y in -20..20 {
            for x in (-20..100).filter(|&x| x != 80) {
                g.force_free((x, y), -20);
            }
        }
        // The wall: beams that end on it, until its cells are occupied.
        for _ in 0..20 {
            for y in -20..20 {
                let y = y as f64 * 0.1 + 0.05;
                g.cast((7.05, y), (8.05, y), true);
            }
        }
        assert_eq!(g.state((80, 0)), crate::ugv::grid::CellState::Occupied);
        let (lo, hi) = g.bounds().unwrap();
        g.view(lo, (hi.0 - lo.0 + 1) as usize, (hi.1 - lo.1 + 1) as usize)
    }

    #[test]
    fn nodes_of_a_later_visit_merge_into_the_older_ones_they_double() {
        let view = room();
        let mut g = RegionGraph::new(2.0);
        // The first visit: a chain 2 m apart.
        let a = g.insert((0.0, 0.0), 0.0, true);
        let b = g.insert((2.0, 0.0), 1.0, true);
        let c = g.insert((4.0, 0.0), 2.0, true);
        let w = g.insert((7.5, 0.0), 3.0, true);
        g.link_driven(a, b);
        g.link_driven(b, c);
        // The second visit, placed against a map the loop closure has since corrected.
        let a2 = g.insert((0.5, 0.3), 100.0, true);
        let b2 = g.insert((3.0, 0.6), 101.0, true);
        let far = g.insert((5.0, 1.8), 102.0, false);
        // Behind the wall, 1 m from `w`: not the same place.
        let behind = g.insert((8.5, 0.0), 103.0, false);
        g.link(a2, b2);
        g.link(b2, far);
        let mut st = UpdateStats::default();
        let merged = g.merge_revisits(&view, 1.8, 0.15, &mut st);
        assert_eq!(merged, vec![(a, a2), (b, b2)], "{:?}", g.nodes());
        for kept in [far, w, behind] {
            assert!(g.nodes().contains_key(&kept), "{kept} was merged");
        }
        // The kept nodes took the edges of the merged ones.
        assert!(g.has_edge(b, far), "{:?}", g.edges());
        assert!(g.has_edge(a, b) && g.has_edge(b, c));
        // Nodes of one visit never merge, however close.
        let mut g = RegionGraph::new(2.0);
        g.insert((0.0, 0.0), 0.0, true);
        g.insert((1.0, 0.0), 5.0, true);
        assert!(g.merge_revisits(&view, 1.8, 0.15, &mut st).is_empty());
    }
}
