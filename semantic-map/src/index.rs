//! The derived, cached index behind the graph queries: nodes numbered in name order, CSR
//! adjacency, connected components and k-d trees (kiddo). Rebuilt lazily after a change.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::map::{EdgeKind, SemanticMap};
use crate::node::NodeKind;

/// A k-d tree over some nodes, with the node index of each tree item.
pub(crate) struct PointTree {
    tree: ImmutableKdTree<f64, 2>,
    nodes: Vec<u32>,
}

impl PointTree {
    fn build(points: &[[f64; 2]], nodes: Vec<u32>) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let tree = ImmutableKdTree::new_from_slice(points).ok()?;
        Some(PointTree { tree, nodes })
    }

    /// Nearest node index and its distance.
    pub(crate) fn nearest(&self, point: [f64; 2]) -> (u32, f64) {
        let hit = self
            .tree
            .query(&point)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        (self.nodes[hit.item as usize], hit.distance.sqrt())
    }

    /// The `k` nearest node indices with distances, nearest first.
    pub(crate) fn nearest_n(&self, point: [f64; 2], k: usize) -> Vec<(u32, f64)> {
        let Some(k) = std::num::NonZeroUsize::new(k) else {
            return Vec::new();
        };
        self.tree
            .query(&point)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute()
            .into_iter()
            .map(|hit| (self.nodes[hit.item as usize], hit.distance.sqrt()))
            .collect()
    }

    /// Node indices within `radius`, with distances, nearest first.
    pub(crate) fn within(&self, point: [f64; 2], radius: f64) -> Vec<(u32, f64)> {
        let mut hits: Vec<(u32, f64)> = self
            .tree
            .query(&point)
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .execute()
            .into_iter()
            .map(|hit| (self.nodes[hit.item as usize], hit.distance.sqrt()))
            .collect();
        hits.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        hits
    }
}

/// Compressed sparse rows: the neighbours of node `i` are `targets[offsets[i]..offsets[i+1]]`.
pub(crate) struct Csr {
    pub offsets: Vec<u32>,
    pub targets: Vec<u32>,
    pub weights: Vec<f64>,
}

impl Csr {
    fn build(n: usize, mut arcs: Vec<(u32, u32, f64)>) -> Self {
        arcs.sort_by_key(|a| (a.0, a.1));
        let mut offsets = vec![0u32; n + 1];
        for &(from, _, _) in &arcs {
            offsets[from as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        Csr {
            offsets,
            targets: arcs.iter().map(|a| a.1).collect(),
            weights: arcs.iter().map(|a| a.2).collect(),
        }
    }

    /// Neighbours and weights of node `i`.
    pub(crate) fn neighbors(&self, i: u32) -> impl Iterator<Item = (u32, f64)> + '_ {
        let range = self.offsets[i as usize] as usize..self.offsets[i as usize + 1] as usize;
        self.targets[range.clone()]
            .iter()
            .copied()
            .zip(self.weights[range].iter().copied())
    }
}

/// Everything the queries need, numbered by node name order.
pub(crate) struct GraphIndex {
    pub names: Vec<String>,
    pub kinds: Vec<NodeKind>,
    pub points: Vec<[f64; 2]>,
    /// Traversable (region–region) edges, weighted by length.
    pub traversable: Csr,
    /// Component id per node over both edge kinds (ids in order of first member).
    pub component: Vec<u32>,
    /// Component id per node over traversable edges only.
    pub region_component: Vec<u32>,
    pub regions: Option<PointTree>,
    pub all: Option<PointTree>,
}

impl GraphIndex {
    pub(crate) fn build(map: &SemanticMap) -> Self {
        let mut entries: Vec<&crate::map::NodeEntry> = map.nodes.values().collect();
        entries.sort_unstable_by(|a, b| a.node.name.cmp(&b.node.name));
        let names: Vec<String> = entries.iter().map(|e| e.node.name.clone()).collect();
        let kinds: Vec<NodeKind> = entries.iter().map(|e| e.node.kind).collect();
        let points: Vec<[f64; 2]> = entries
            .iter()
            .map(|e| [e.node.position.x, e.node.position.y])
            .collect();
        let id = |name: &str| names.binary_search_by(|n| n.as_str().cmp(name)).ok();
        let n = names.len();
        let mut arcs = Vec::new();
        let mut all_pairs = Vec::with_capacity(map.edges.len());
        for (key, entry) in &map.edges {
            let (Some(a), Some(b)) = (id(&key.0), id(&key.1)) else {
                continue;
            };
            let (a, b) = (a as u32, b as u32);
            all_pairs.push((a, b));
            if entry.edge.kind == EdgeKind::Traversable {
                let length = map.edge_length(key, &entry.edge);
                arcs.push((a, b, length));
                arcs.push((b, a, length));
            }
        }
        let traversable = Csr::build(n, arcs.clone());
        let component = components(n, all_pairs.iter().copied());
        let region_component = components(n, arcs.iter().map(|a| (a.0, a.1)));
        let region_ids: Vec<u32> = (0..n as u32)
            .filter(|&i| kinds[i as usize] == NodeKind::Region)
            .collect();
        let region_points: Vec<[f64; 2]> = region_ids.iter().map(|&i| points[i as usize]).collect();
        let regions = PointTree::build(&region_points, region_ids);
        let all = PointTree::build(&points, (0..n as u32).collect());
        GraphIndex {
            names,
            kinds,
            points,
            traversable,
            component,
            region_component,
            regions,
            all,
        }
    }

    /// The index of a node name.
    pub(crate) fn id(&self, name: &str) -> Option<u32> {
        self.names
            .binary_search_by(|n| n.as_str().cmp(name))
            .ok()
            .map(|i| i as u32)
    }
}

/// Union-find labelling; component ids are assigned in order of each component's first node.
fn components(n: usize, pairs: impl Iterator<Item = (u32, u32)>) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let grand = parent[parent[x as usize] as usize];
            parent[x as usize] = grand;
            x = grand;
        }
        x
    }
    for (a, b) in pairs {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            parent[hi as usize] = lo;
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut next = 0;
    let mut out = vec![0u32; n];
    for i in 0..n as u32 {
        let root = find(&mut parent, i);
        if label[root as usize] == u32::MAX {
            label[root as usize] = next;
            next += 1;
        }
        out[i as usize] = label[root as usize];
    }
    out
}

impl std::fmt::Debug for GraphIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphIndex")
            .field("nodes", &self.names.len())
            .field("traversable_arcs", &self.traversable.targets.len())
            .finish_non_exhaustive()
    }
}
