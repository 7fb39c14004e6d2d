//! Graph queries for planner and behaviors: shortest paths, reachability, components, the
//! closest pair between components, and spatial look-ups.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::MapError;
use crate::map::{EdgeKind, SemanticMap};
use crate::node::{Node, NodeKind};

/// A path through region nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Region names from start to goal, both included.
    pub regions: Vec<String>,
    /// Sum of edge lengths, metres.
    pub length: f64,
}

/// The closest pair of nodes between two components.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosestPair {
    /// The node in the first component.
    pub from: String,
    /// The node in the second component.
    pub to: String,
    /// Their horizontal distance, metres.
    pub distance: f64,
}

/// Which edges connect nodes for a component query.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connectivity {
    /// Both edge kinds (what `map-info` counts).
    AllEdges,
    /// Region–region edges only (what a ground robot can drive).
    Traversable,
}

#[derive(PartialEq)]
struct Frontier {
    cost: f64,
    node: u32,
}

impl Eq for Frontier {}

impl PartialOrd for Frontier {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Frontier {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .cost
            .total_cmp(&self.cost)
            .then_with(|| other.node.cmp(&self.node))
    }
}

impl SemanticMap {
    fn region_id(&self, name: &str, role: &'static str) -> Result<u32, MapError> {
        self.require_region(name, role)?;
        Ok(self.index().id(name).expect("index holds every node"))
    }

    /// The shortest path by edge length between two regions over traversable edges, or
    /// `None` when they are not connected.
    pub fn shortest_path(&self, from: &str, to: &str) -> Result<Option<Path>, MapError> {
        let start = self.region_id(from, "a path's start")?;
        let goal = self.region_id(to, "a path's goal")?;
        let index = self.index();
        if index.region_component[start as usize] != index.region_component[goal as usize] {
            return Ok(None);
        }
        let n = index.names.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![u32::MAX; n];
        let mut heap = BinaryHeap::new();
        dist[start as usize] = 0.0;
        heap.push(Frontier {
            cost: 0.0,
            node: start,
        });
        while let Some(Frontier { cost, node }) = heap.pop() {
            if node == goal {
                break;
            }
            if cost > dist[node as usize] {
                continue;
            }
            for (next, length) in index.traversable.neighbors(node) {
                let candidate = cost + length;
                if candidate < dist[next as usize] {
                    dist[next as usize] = candidate;
                    prev[next as usize] = node;
                    heap.push(Frontier {
                        cost: candidate,
                        node: next,
                    });
                }
            }
        }
        if !dist[goal as usize].is_finite() {
            return Ok(None);
        }
        let mut regions = vec![index.names[goal as usize].clone()];
        let mut at = goal;
        while at != start {
            at = prev[at as usize];
            regions.push(index.names[at as usize].clone());
        }
        regions.reverse();
        Ok(Some(Path {
            regions,
            length: dist[goal as usize],
        }))
    }

    /// `true` when a traversable path joins the two regions.
    pub fn path_exists(&self, from: &str, to: &str) -> Result<bool, MapError> {
        let start = self.region_id(from, "a path's start")?;
        let goal = self.region_id(to, "a path's goal")?;
        let index = self.index();
        Ok(index.region_component[start as usize] == index.region_component[goal as usize])
    }

    /// Connected components, each a sorted list of node names; largest first, ties by first
    /// name. With [`Connectivity::Traversable`] only regions are listed.
    pub fn components(&self, connectivity: Connectivity) -> Vec<Vec<String>> {
        let index = self.index();
        let labels = match connectivity {
            Connectivity::AllEdges => &index.component,
            Connectivity::Traversable => &index.region_component,
        };
        let count = labels.iter().copied().max().map_or(0, |m| m as usize + 1);
        let mut groups: Vec<Vec<String>> = vec![Vec::new(); count];
        for (i, &label) in labels.iter().enumerate() {
            if connectivity == Connectivity::Traversable && index.kinds[i] != NodeKind::Region {
                continue;
            }
            groups[label as usize].push(index.names[i].clone());
        }
        groups.retain(|g| !g.is_empty());
        groups.sort_by(|a, b| b.len().cmp(&a.len()).then_with(|| a[0].cmp(&b[0])));
        groups
    }

    /// Number of connected components over all nodes and both edge kinds.
    pub fn component_count(&self) -> usize {
        let index = self.index();
        index
            .component
            .iter()
            .copied()
            .max()
            .map_or(0, |m| m as usize + 1)
    }

    /// The regions a ground robot at `region` can reach (its traversable component), sorted.
    pub fn reachable_regions(&self, region: &str) -> Result<Vec<String>, MapError> {
        let start = self.region_id(region, "the start")?;
        let index = self.index();
        let label = index.region_component[start as usize];
        Ok((0..index.names.len())
            .filter(|&i| index.region_component[i] == label && index.kinds[i] == NodeKind::Region)
            .map(|i| index.names[i].clone())
            .collect())
    }

    /// The closest pair of nodes between two sets of node names (e.g. two components),
    /// by horizontal distance. Unknown names are an error; `None` when either set is empty.
    pub fn closest_pair(
        &self,
        a: &[String],
        b: &[String],
    ) -> Result<Option<ClosestPair>, MapError> {
        let index = self.index();
        let ids = |names: &[String]| -> Result<Vec<u32>, MapError> {
            names
                .iter()
                .map(|n| {
                    index
                        .id(n)
                        .ok_or_else(|| MapError::UnknownNode { name: n.clone() })
                })
                .collect()
        };
        let (ids_a, ids_b) = (ids(a)?, ids(b)?);
        if ids_a.is_empty() || ids_b.is_empty() {
            return Ok(None);
        }
        // Build a small k-d tree over the smaller set, query it with each of the larger.
        let (small, large, swapped) = if ids_a.len() <= ids_b.len() {
            (&ids_a, &ids_b, false)
        } else {
            (&ids_b, &ids_a, true)
        };
        let points: Vec<[f64; 2]> = small.iter().map(|&i| index.points[i as usize]).collect();
        let tree = kiddo::ImmutableKdTree::<f64, 2>::new_from_slice(&points);
        let mut best: Option<(u32, u32, f64)> = None;
        for &q in large {
            let (s, d2) = match &tree {
                Ok(tree) => {
                    let hit = tree
                        .query(&index.points[q as usize])
                        .nearest_one::<kiddo::SquaredEuclidean<f64>>()
                        .execute();
                    (small[hit.item as usize], hit.distance)
                }
                Err(_) => small
                    .iter()
                    .map(|&s| (s, dist2(index.points[s as usize], index.points[q as usize])))
                    .min_by(|x, y| x.1.total_cmp(&y.1))
                    .expect("non-empty"),
            };
            let better = best.is_none_or(|(bs, bq, bd)| d2 < bd || d2 == bd && (s, q) < (bs, bq));
            if better {
                best = Some((s, q, d2));
            }
        }
        Ok(best.map(|(s, q, d2)| {
            let (from, to) = if swapped { (q, s) } else { (s, q) };
            ClosestPair {
                from: index.names[from as usize].clone(),
                to: index.names[to as usize].clone(),
                distance: d2.sqrt(),
            }
        }))
    }

    /// For a goal the robot at `from` cannot reach: the region of its own component closest
    /// to the goal's component, and the goal-side region (the paper's validator feedback
    /// "closest reachable node … try explore_to_node"). `None` when a path exists.
    pub fn closest_reachable(
        &self,
        from: &str,
        goal: &str,
    ) -> Result<Option<ClosestPair>, MapError> {
        if self.path_exists(from, goal)? {
            return Ok(None);
        }
        let mine = self.reachable_regions(from)?;
        let theirs = self.reachable_regions(goal)?;
        self.closest_pair(&mine, &theirs)
    }

    /// The region nearest to (x, y), with its distance.
    pub fn nearest_region(&self, x: f64, y: f64) -> Option<(&Node, f64)> {
        let index = self.index();
        let (i, d) = index.regions.as_ref()?.nearest([x, y]);
        Some((self.node(&index.names[i as usize])?, d))
    }

    /// The `k` nodes (either kind) nearest to (x, y), nearest first, with distances.
    pub fn k_nearest_nodes(&self, x: f64, y: f64, k: usize) -> Vec<(&Node, f64)> {
        let index = self.index();
        let Some(tree) = index.all.as_ref() else {
            return Vec::new();
        };
        tree.nearest_n([x, y], k)
            .into_iter()
            .filter_map(|(i, d)| Some((self.node(&index.names[i as usize])?, d)))
            .collect()
    }

    /// Regions within `radius` metres of (x, y), nearest first, with distances.
    pub fn regions_within(&self, x: f64, y: f64, radius: f64) -> Vec<(&Node, f64)> {
        let index = self.index();
        let Some(tree) = index.regions.as_ref() else {
            return Vec::new();
        };
        if radius.is_nan() || radius < 0.0 {
            return Vec::new();
        }
        tree.within([x, y], radius)
            .into_iter()
            .filter_map(|(i, d)| Some((self.node(&index.names[i as usize])?, d)))
            .collect()
    }

    /// Objects with a visibility edge to `region`, ordered by name.
    pub fn objects_visible_from(&self, region: &str) -> Result<Vec<&Node>, MapError> {
        self.require_region(region, "the viewpoint")?;
        Ok(self
            .neighbors(region)
            .filter_map(|n| self.node(n))
            .filter(|n| n.kind == NodeKind::Object)
            .collect())
    }

    /// Regions from which `object` is visible, ordered by name.
    pub fn regions_seeing(&self, object: &str) -> Result<Vec<&Node>, MapError> {
        match self.node(object) {
            None => Err(MapError::UnknownNode {
                name: object.to_string(),
            }),
            Some(node) if node.kind != NodeKind::Object => Err(MapError::InvalidValue {
                name: object.to_string(),
                field: "type",
                reason: "is a region, not an object".to_string(),
            }),
            Some(_) => Ok(self
                .neighbors(object)
                .filter(|n| {
                    self.edge(object, n)
                        .is_some_and(|e| e.kind == EdgeKind::Visibility)
                })
                .filter_map(|n| self.node(n))
                .collect()),
        }
    }
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}
