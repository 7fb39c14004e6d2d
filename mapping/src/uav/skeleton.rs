//! The full road skeleton of an image (every segment and junction) and its merge across
//! overlapping images into one graph.
//!
//! Per image: close small gaps, fill small holes, drop small blobs, thin (Zhang–Suen), trace the one-pixel
//! skeleton into junction/end nodes and pixel paths, prune short spurs, contract very short
//! edges between junctions, then simplify each path (Douglas–Peucker) and cut it into
//! segments of at most `spacing_m`. The simplified chords stay within `simplify_m` of the
//! skeleton, which lies inside the road mask, so edges stay on the road.
//!
//! Merge: every new vertex snaps to the nearest graph node within `merge_radius_m` (its
//! position becomes the running mean), otherwise it becomes a new node; a new edge is added
//! unless the graph already joins its ends by a short path (no duplicate triangles).

use std::collections::{BTreeMap, VecDeque};

use super::Result;
use super::geo::Georegistration;
use super::graph::{RoadGraph, RoadNode, RoadNodeKind, dist, point_segment_distance};
use super::raster::BinaryMask;

/// Settings of the skeleton variant (metres unless noted).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkeletonParams {
    /// Closing radius in pixels before thinning.
    pub close_px: u8,
    /// Road blobs smaller than this area are dropped, m².
    pub min_area_m2: f64,
    /// Holes in the road smaller than this are filled before thinning (segmentation
    /// dropouts; a hole would otherwise become a loop), m².
    pub max_hole_m2: f64,
    /// Dead-end branches shorter than this are pruned (unless they reach the image border).
    pub spur_m: f64,
    /// Edges between junctions shorter than this are contracted.
    pub contract_m: f64,
    /// Douglas–Peucker tolerance.
    pub simplify_m: f64,
    /// Longest edge.
    pub spacing_m: f64,
    /// A new vertex merges into a node this close.
    pub merge_radius_m: f64,
    /// Nodes closer than this (pixels) to the image border count as border nodes.
    pub border_px: f64,
}

impl Default for SkeletonParams {
    fn default() -> Self {
        SkeletonParams {
            close_px: 1,
            min_area_m2: 15.0,
            max_hole_m2: 40.0,
            spur_m: 8.0,
            contract_m: 3.0,
            simplify_m: 0.6,
            spacing_m: 6.0,
            merge_radius_m: 4.5,
            border_px: 3.0,
        }
    }
}

/// A skeleton graph in image pixels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageGraph {
    /// Vertex positions, continuous pixel coordinates.
    pub vertices: Vec<[f64; 2]>,
    /// Vertex kinds.
    pub kinds: Vec<RoadNodeKind>,
    /// Edges (vertex index pairs).
    pub edges: Vec<(usize, usize)>,
}

struct PixEdge {
    a: usize,
    b: usize,
    path: Vec<[f64; 2]>,
}

fn path_length(p: &[[f64; 2]]) -> f64 {
    p.windows(2).map(|w| dist(w[0], w[1])).sum()
}

/// Extracts the skeleton graph of a road mask; `m_per_px` converts the metre settings.
pub fn skeleton_graph(road: &BinaryMask, m_per_px: f64, params: &SkeletonParams) -> ImageGraph {
    let min_area = (params.min_area_m2 / (m_per_px * m_per_px)).ceil() as usize;
    let max_hole = (params.max_hole_m2 / (m_per_px * m_per_px)) as usize;
    let skel = Skeleton(
        road.closed(params.close_px)
            .with_holes_filled(max_hole)
            .without_small_components(min_area.max(1))
            .thinned(),
    );
    let px = |m: f64| m / m_per_px;
    let mut graph = skel.trace();
    graph.drop_short_loops(px(params.spur_m));
    let (w, h) = (skel.0.width as f64, skel.0.height as f64);
    let near_border = |p: [f64; 2]| {
        p[0] < params.border_px
            || p[1] < params.border_px
            || p[0] > w - params.border_px
            || p[1] > h - params.border_px
    };
    graph.prune_spurs(px(params.spur_m), near_border);
    graph.contract_junctions(px(params.contract_m));
    graph.join_through_degree_two();
    graph.into_image_graph(px(params.simplify_m), px(params.spacing_m))
}

/// A thinned road mask: one-pixel-wide lines.
struct Skeleton(BinaryMask);

impl Skeleton {
    fn width(&self) -> i64 {
        self.0.width as i64
    }

    /// The skeleton pixels among the 8 neighbours of pixel `i` (the first `n` of the array).
    fn neighbours(&self, i: usize) -> ([usize; 8], usize) {
        let w = self.width();
        let (x, y) = ((i as i64) % w, (i as i64) / w);
        let mut out = [usize::MAX; 8];
        let mut n = 0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                if (dx, dy) != (0, 0) && self.0.get(x + dx, y + dy) {
                    out[n] = ((y + dy) * w + x + dx) as usize;
                    n += 1;
                }
            }
        }
        (out, n)
    }

    /// The centre of pixel `i`, continuous pixel coordinates.
    fn centre(&self, i: usize) -> [f64; 2] {
        let w = self.width();
        [(i as i64 % w) as f64 + 0.5, (i as i64 / w) as f64 + 0.5]
    }

    /// The pixel graph: node pixels (neighbour count other than 2) clustered 8-connected into
    /// nodes at their clusters' centroids, and the pixel paths between them as edges; a pure
    /// loop gets one of its pixels as a node.
    fn trace(&self) -> PixGraph {
        let len = self.0.data.len();
        let on: Vec<usize> = (0..len).filter(|&i| self.0.data[i]).collect();
        let mut node_pixel = vec![false; len];
        for &i in &on {
            node_pixel[i] = self.neighbours(i).1 != 2;
        }
        let mut tracer = Tracer {
            cluster: vec![usize::MAX; len],
            clusters: Vec::new(),
            visited: vec![false; len],
            edges: Vec::new(),
        };
        for &i in &on {
            if node_pixel[i] && tracer.cluster[i] == usize::MAX {
                tracer.cluster_from(self, i, &node_pixel);
            }
        }
        for c in 0..tracer.clusters.len() {
            tracer.trace_from(self, c);
        }
        for &i in &on {
            if !tracer.visited[i] && tracer.cluster[i] == usize::MAX {
                let c = tracer.clusters.len();
                tracer.cluster[i] = c;
                tracer.clusters.push(vec![i]);
                tracer.visited[i] = true;
                tracer.trace_from(self, c);
            }
        }
        let pos: Vec<[f64; 2]> = tracer
            .clusters
            .iter()
            .map(|m| {
                let n = m.len() as f64;
                let s = m.iter().fold([0.0, 0.0], |s, &i| {
                    let c = self.centre(i);
                    [s[0] + c[0], s[1] + c[1]]
                });
                [s[0] / n, s[1] / n]
            })
            .collect();
        let edges = tracer
            .edges
            .into_iter()
            .map(|mut e| {
                e.path.insert(0, pos[e.a]);
                e.path.push(pos[e.b]);
                Some(e)
            })
            .collect();
        PixGraph { pos, edges }
    }
}

/// The state of tracing a skeleton: node clusters, visited path pixels, edges found.
struct Tracer {
    /// Cluster of each node pixel (`usize::MAX`: not a node pixel).
    cluster: Vec<usize>,
    /// Member pixels of each cluster.
    clusters: Vec<Vec<usize>>,
    /// Path pixels already on an edge.
    visited: Vec<bool>,
    /// Edges between clusters, paths without their end nodes.
    edges: Vec<PixEdge>,
}

impl Tracer {
    /// Grows a new cluster from node pixel `start` over 8-connected node pixels.
    fn cluster_from(&mut self, skel: &Skeleton, start: usize, node_pixel: &[bool]) {
        let c = self.clusters.len();
        let mut members = vec![start];
        self.cluster[start] = c;
        let mut k = 0;
        while k < members.len() {
            let (nb, n) = skel.neighbours(members[k]);
            k += 1;
            for &j in &nb[..n] {
                if node_pixel[j] && self.cluster[j] == usize::MAX {
                    self.cluster[j] = c;
                    members.push(j);
                }
            }
        }
        self.clusters.push(members);
    }

    /// Follows every unvisited path leaving cluster `c` to the cluster it ends at.
    fn trace_from(&mut self, skel: &Skeleton, c: usize) {
        for pi in 0..self.clusters[c].len() {
            let p = self.clusters[c][pi];
            let (nb, n) = skel.neighbours(p);
            for &q in &nb[..n] {
                if self.cluster[q] != usize::MAX || self.visited[q] {
                    continue;
                }
                self.visited[q] = true;
                let mut path = vec![skel.centre(q)];
                if let Some(e) = self.follow(skel, p, q, &mut path) {
                    self.edges.push(PixEdge { a: c, b: e, path });
                }
            }
        }
    }

    /// Walks the path from `prev` → `cur` until it meets a cluster (returned) or stops.
    fn follow(
        &mut self,
        skel: &Skeleton,
        mut prev: usize,
        mut cur: usize,
        path: &mut Vec<[f64; 2]>,
    ) -> Option<usize> {
        loop {
            let (nb, n) = skel.neighbours(cur);
            let mut next = None;
            let mut end = None;
            for &r in &nb[..n] {
                if r == prev {
                    continue;
                }
                if self.cluster[r] != usize::MAX {
                    end = Some(self.cluster[r]);
                } else if !self.visited[r] {
                    next = Some(r);
                }
            }
            if end.is_some() {
                return end;
            }
            let r = next?;
            self.visited[r] = true;
            path.push(skel.centre(r));
            prev = cur;
            cur = r;
        }
    }
}

/// The road graph in pixels while it is cleaned: node positions and edges (`None`: removed).
struct PixGraph {
    pos: Vec<[f64; 2]>,
    edges: Vec<Option<PixEdge>>,
}

impl PixGraph {
    fn degrees(&self) -> Vec<usize> {
        let mut d = vec![0usize; self.pos.len()];
        for e in self.edges.iter().flatten() {
            d[e.a] += 1;
            d[e.b] += 1;
        }
        d
    }

    /// Drops loops from a node back to itself shorter than `spur` pixels.
    fn drop_short_loops(&mut self, spur: f64) {
        for slot in self.edges.iter_mut() {
            if slot
                .as_ref()
                .is_some_and(|e| e.a == e.b && path_length(&e.path) < spur)
            {
                *slot = None;
            }
        }
        self.edges.retain(Option::is_some);
    }

    /// Prunes spurs (dead-end branches off a junction, shorter than `spur` pixels, not ending
    /// near the border) and isolated short pieces, up to three rounds.
    fn prune_spurs(&mut self, spur: f64, near_border: impl Fn([f64; 2]) -> bool) {
        for _ in 0..3 {
            let d = self.degrees();
            let mut changed = false;
            for slot in self.edges.iter_mut() {
                let Some(e) = slot else { continue };
                if path_length(&e.path) >= spur || e.a == e.b {
                    continue;
                }
                let dead = |n: usize| d[n] == 1 && !near_border(self.pos[n]);
                let spur = (dead(e.a) && d[e.b] >= 3) || (dead(e.b) && d[e.a] >= 3);
                let isolated = d[e.a] == 1 && d[e.b] == 1;
                if spur || isolated {
                    *slot = None;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    }

    /// Contracts edges shorter than `contract` pixels between two junctions (one junction
    /// split in two by thinning) into one node at their midpoint.
    fn contract_junctions(&mut self, contract: f64) {
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut parent: Vec<usize> = (0..self.pos.len()).collect();
        let d = self.degrees();
        let pos = &mut self.pos;
        for slot in self.edges.iter_mut() {
            let Some(e) = slot else { continue };
            if e.a != e.b && d[e.a] >= 3 && d[e.b] >= 3 && path_length(&e.path) < contract {
                let (ra, rb) = (find(&mut parent, e.a), find(&mut parent, e.b));
                if ra != rb {
                    let m = [
                        (pos[ra][0] + pos[rb][0]) / 2.0,
                        (pos[ra][1] + pos[rb][1]) / 2.0,
                    ];
                    parent[rb] = ra;
                    pos[ra] = m;
                }
                *slot = None;
            }
        }
        for e in self.edges.iter_mut().flatten() {
            e.a = find(&mut parent, e.a);
            e.b = find(&mut parent, e.b);
            e.path[0] = pos[e.a];
            *e.path.last_mut().expect("path has ends") = pos[e.b];
        }
    }

    /// Joins the two paths through every node of degree 2 into one edge.
    fn join_through_degree_two(&mut self) {
        loop {
            let d = self.degrees();
            let mut at: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
            for (k, e) in self.edges.iter().enumerate() {
                if let Some(e) = e {
                    at.entry(e.a).or_default().push(k);
                    at.entry(e.b).or_default().push(k);
                }
            }
            let Some((&n, ks)) = at
                .iter()
                .find(|(n, ks)| d[**n] == 2 && ks.len() == 2 && ks[0] != ks[1])
            else {
                break;
            };
            let (k1, k2) = (ks[0], ks[1]);
            let mut e1 = self.edges[k1].take().expect("live edge");
            let mut e2 = self.edges[k2].take().expect("live edge");
            if e1.b != n {
                e1.path.reverse();
                std::mem::swap(&mut e1.a, &mut e1.b);
            }
            if e2.a != n {
                e2.path.reverse();
                std::mem::swap(&mut e2.a, &mut e2.b);
            }
            e1.path.extend_from_slice(&e2.path[1..]);
            self.edges[k1] = Some(PixEdge {
                a: e1.a,
                b: e2.b,
                path: e1.path,
            });
        }
    }

    /// The live nodes, with each edge's path simplified (tolerance `simplify` pixels) and cut
    /// into pieces of at most `spacing` pixels.
    fn into_image_graph(self, simplify_px: f64, spacing: f64) -> ImageGraph {
        let d = self.degrees();
        let mut out = ImageGraph::default();
        let mut id = vec![usize::MAX; self.pos.len()];
        let mut vertex = |out: &mut ImageGraph, n: usize| {
            if id[n] == usize::MAX {
                id[n] = out.vertices.len();
                out.vertices.push(self.pos[n]);
                out.kinds.push(match d[n] {
                    0 | 1 => RoadNodeKind::End,
                    2 => RoadNodeKind::Road,
                    _ => RoadNodeKind::Junction,
                });
            }
            id[n]
        };
        for e in self.edges.iter().flatten() {
            let a = vertex(&mut out, e.a);
            let b = vertex(&mut out, e.b);
            let simplified = simplify(&e.path, simplify_px);
            let mut chain = vec![a];
            for seg in simplified.windows(2) {
                let n = (dist(seg[0], seg[1]) / spacing).ceil().max(1.0) as usize;
                for k in 1..=n {
                    let t = k as f64 / n as f64;
                    let p = [
                        seg[0][0] + t * (seg[1][0] - seg[0][0]),
                        seg[0][1] + t * (seg[1][1] - seg[0][1]),
                    ];
                    chain.push(out.vertices.len());
                    out.vertices.push(p);
                    out.kinds.push(RoadNodeKind::Road);
                }
            }
            // The chain's last vertex is the end node itself: replace the interpolated copy.
            out.vertices.pop();
            out.kinds.pop();
            *chain.last_mut().expect("chain") = b;
            for pair in chain.windows(2) {
                if pair[0] != pair[1] {
                    out.edges.push((pair[0], pair[1]));
                }
            }
        }
        out
    }
}

/// Douglas–Peucker simplification (a closed path keeps its farthest point).
pub fn simplify(path: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    if path.len() <= 2 {
        return path.to_vec();
    }
    let mut keep = vec![false; path.len()];
    keep[0] = true;
    keep[path.len() - 1] = true;
    if dist(path[0], path[path.len() - 1]) < 1e-9 {
        let far = (1..path.len() - 1)
            .max_by(|&a, &b| dist(path[0], path[a]).total_cmp(&dist(path[0], path[b])))
            .expect("interior point");
        keep[far] = true;
    }
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let kept: Vec<usize> = (0..path.len()).filter(|&i| keep[i]).collect();
    for w in kept.windows(2) {
        stack.push((w[0], w[1]));
    }
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (k, d) = (a + 1..b)
            .map(|k| (k, point_segment_distance(path[k], path[a], path[b])))
            .max_by(|x, y| x.1.total_cmp(&y.1))
            .expect("interior point");
        if d > tol {
            keep[k] = true;
            stack.push((a, k));
            stack.push((k, b));
        }
    }
    (0..path.len())
        .filter(|&i| keep[i])
        .map(|i| path[i])
        .collect()
}

/// The merged skeleton graph across images.
#[derive(Debug, Clone, Default)]
pub struct SkeletonGraph {
    /// The graph so far.
    pub graph: RoadGraph,
    /// Settings.
    pub params: SkeletonParams,
    sums: Vec<[f64; 2]>,
}

impl SkeletonGraph {
    /// An empty graph with these settings.
    pub fn new(params: SkeletonParams) -> Self {
        SkeletonGraph {
            params,
            ..Default::default()
        }
    }

    /// Extracts the skeleton of one image's road mask, georegisters it and merges it.
    /// Returns the number of vertices in the image's graph.
    pub fn add_image(
        &mut self,
        what: &str,
        footprint: usize,
        road: &BinaryMask,
        geo: &Georegistration,
    ) -> Result<usize> {
        road.check_size(what, geo.intrinsics.width, geo.intrinsics.height)?;
        let m_per_px = geo
            .intrinsics
            .ground_sample_distance(geo.pose.position_enu.z - geo.ground_z);
        let g = skeleton_graph(road, m_per_px, &self.params);
        let enu: Vec<[f64; 2]> = g
            .vertices
            .iter()
            .map(|&p| geo.ground_from_pixel(what, p))
            .collect::<Result<_>>()?;
        self.merge(footprint, &enu, &g.kinds, &g.edges);
        Ok(enu.len())
    }

    /// Merges an ENU graph (vertices, kinds, edges) into the graph.
    pub fn merge(
        &mut self,
        footprint: usize,
        vertices: &[[f64; 2]],
        kinds: &[RoadNodeKind],
        edges: &[(usize, usize)],
    ) {
        let r = self.params.merge_radius_m;
        let existing = self.graph.nodes.len();
        let mut map = vec![usize::MAX; vertices.len()];
        // Junctions first, so they claim their nodes.
        let mut order: Vec<usize> = (0..vertices.len()).collect();
        order.sort_by_key(|&i| kinds[i] != RoadNodeKind::Junction);
        for i in order {
            let p = vertices[i];
            let hit = self.graph.nodes[..existing]
                .iter()
                .enumerate()
                .map(|(k, n)| (k, dist(n.xy, p)))
                .filter(|&(_, d)| d <= r)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match hit {
                Some((k, _)) => {
                    map[i] = k;
                    let n = &mut self.graph.nodes[k];
                    n.observations += 1;
                    self.sums[k][0] += p[0];
                    self.sums[k][1] += p[1];
                    n.xy = [
                        self.sums[k][0] / n.observations as f64,
                        self.sums[k][1] / n.observations as f64,
                    ];
                    n.kind = match (n.kind, kinds[i]) {
                        (RoadNodeKind::Junction, _) | (_, RoadNodeKind::Junction) => {
                            RoadNodeKind::Junction
                        }
                        (RoadNodeKind::Road, _) | (_, RoadNodeKind::Road) => RoadNodeKind::Road,
                        _ => RoadNodeKind::End,
                    };
                }
                None => {
                    map[i] = self.graph.nodes.len();
                    self.graph.nodes.push(RoadNode {
                        xy: p,
                        kind: kinds[i],
                        observations: 1,
                        first_footprint: footprint,
                    });
                    self.sums.push(p);
                }
            }
        }
        for &(a, b) in edges {
            let (a, b) = (map[a], map[b]);
            if a == b || self.graph.edges.contains(&(a.min(b), a.max(b))) {
                continue;
            }
            let direct = dist(self.graph.nodes[a].xy, self.graph.nodes[b].xy);
            if self.short_path(a, b, 3, 1.5 * direct + 2.0) {
                continue;
            }
            self.graph.connect(a, b);
        }
    }

    /// Whether `a` and `b` are joined by a path of at most `hops` edges and `max_len` metres.
    fn short_path(&self, a: usize, b: usize, hops: usize, max_len: f64) -> bool {
        let mut adj: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for &(x, y) in &self.graph.edges {
            adj.entry(x).or_default().push(y);
            adj.entry(y).or_default().push(x);
        }
        let mut queue = VecDeque::from([(a, 0usize, 0.0f64)]);
        while let Some((n, k, len)) = queue.pop_front() {
            if n == b {
                return true;
            }
            if k == hops {
                continue;
            }
            for &m in adj.get(&n).map(Vec::as_slice).unwrap_or(&[]) {
                let l = len + dist(self.graph.nodes[n].xy, self.graph.nodes[m].xy);
                if l <= max_len {
                    queue.push_back((m, k + 1, l));
                }
            }
        }
        false
    }
}
