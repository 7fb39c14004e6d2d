//! One node per physical object across robots: the last clause of the merge rule
//! ([`crate::delta`]).
//!
//! Each robot names the objects it maps itself (`jackal_1_b1_car_0`, `uav_1_b1_car_0_from_uav`),
//! so the same car seen by a ground robot and a UAV arrives as two object nodes. Object nodes
//! of the same label observed by different sources (the node's `robot`; prior-map nodes are
//! one source) whose horizontal distance is within the gate are **one object**. Pairs are
//! taken nearest first (ties by name); a pair joins two groups only when no source is in
//! both, so a group holds at most one node per source: a robot's own tracker has already
//! decided that two of its nodes are two objects. The merged node:
//!
//! - is named after the group's *canonical* member: the prior-map node if there is one, else
//!   a member localised in 3-D (a ground robot's, which can drive to it), else any member;
//!   the first seen (earliest `first_seen`) of those, ties by name;
//! - stands where the members that carry a height (localised in 3-D, e.g. from depth) are,
//!   averaged, else where all members are, averaged;
//! - keeps the canonical member's label and robot; the canonical description, else the first
//!   member's that has one; the highest confidence; the earliest `first_seen` and the latest
//!   `last_seen`; every attribute (the canonical member's value on a clash), plus
//!   `merged_from` (the member names) and `observed_by` (their sources);
//! - has every visibility edge of its members, re-attached to it (the canonical member's
//!   edge, else the first member's, where two go to one region).
//!
//! The merged map is a function of the map's content only, so it does not depend on the
//! order in which batches arrived, just as the map does not. It is a view: robots keep
//! editing their own node names in the map it comes from ([`ObjectMerge::resolve`] gives the
//! merged node of any name).

use std::collections::{BTreeMap, BTreeSet};

use crate::map::{EdgeEntry, SemanticMap};
use crate::node::{Node, Position};

/// The parameters of the same-object rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SameObjectRule {
    /// Largest horizontal distance between two nodes of one object, metres (default 1.5: the
    /// object tracker's 99 % gate, √11.34 σ, for two estimates of σ = 0.3 m each).
    pub gate_m: f64,
}

impl Default for SameObjectRule {
    fn default() -> Self {
        SameObjectRule { gate_m: 1.5 }
    }
}

/// A map with each group of same-object nodes merged into one node.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectMerge {
    /// The merged map.
    pub map: SemanticMap,
    /// Each merged group, canonical member first, then the others by name.
    pub groups: Vec<Vec<String>>,
    /// Every merged-away name → the name of the node that stands for it.
    pub aliases: BTreeMap<String, String>,
}

impl ObjectMerge {
    /// The name of the merged node standing for `name` (`name` itself when not merged away).
    pub fn resolve<'a>(&'a self, name: &'a str) -> &'a str {
        self.aliases.get(name).map_or(name, String::as_str)
    }
}

/// The source of an object node: the robot that observed it, or `""` for the prior map.
fn source(node: &Node) -> &str {
    node.robot.as_deref().unwrap_or("")
}

fn same_label(a: &Node, b: &Node) -> bool {
    a.label.trim().eq_ignore_ascii_case(b.label.trim())
}

/// Union-find over object indices, each root holding its group's sources.
struct Groups {
    parent: Vec<usize>,
    sources: Vec<BTreeSet<String>>,
}

impl Groups {
    fn new(objects: &[&Node]) -> Self {
        Groups {
            parent: (0..objects.len()).collect(),
            sources: objects
                .iter()
                .map(|n| BTreeSet::from([source(n).to_string()]))
                .collect(),
        }
    }

    fn root(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    /// Joins the groups of `a` and `b` unless they share a source.
    fn join(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra == rb || !self.sources[ra].is_disjoint(&self.sources[rb]) {
            return;
        }
        let (keep, gone) = (ra.min(rb), ra.max(rb));
        let moved = std::mem::take(&mut self.sources[gone]);
        self.sources[keep].extend(moved);
        self.parent[gone] = keep;
    }
}

/// Candidate pairs: same label, different sources, within the gate; nearest first.
fn candidate_pairs(objects: &[&Node], gate: f64) -> Vec<(f64, usize, usize)> {
    // Sweep along x: only nodes within the gate in x can be within it horizontally.
    let mut by_x: Vec<usize> = (0..objects.len()).collect();
    by_x.sort_by(|&a, &b| objects[a].position.x.total_cmp(&objects[b].position.x));
    let mut pairs = Vec::new();
    for (k, &a) in by_x.iter().enumerate() {
        for &b in &by_x[k + 1..] {
            let (na, nb) = (objects[a], objects[b]);
            if nb.position.x - na.position.x > gate {
                break;
            }
            if source(na) == source(nb) || !same_label(na, nb) {
                continue;
            }
            let d = na.position.distance_xy(&nb.position);
            if d <= gate {
                pairs.push((d, a.min(b), a.max(b)));
            }
        }
    }
    // `objects` is ordered by name, so index order is name order.
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    pairs
}

/// The canonical member first (the prior node, else one localised in 3-D, else any; the
/// first seen of those, ties by name), then the others by name.
fn order_group(members: &mut [&Node]) {
    members.sort_by(|a, b| a.name.cmp(&b.name));
    let rank = |n: &Node| {
        (
            n.robot.is_some(),
            n.position.z.is_none(),
            n.first_seen.unwrap_or(f64::INFINITY),
        )
    };
    let canonical = (0..members.len())
        .min_by(|&i, &j| {
            let (ri, rj) = (rank(members[i]), rank(members[j]));
            (ri.0, ri.1)
                .cmp(&(rj.0, rj.1))
                .then(ri.2.total_cmp(&rj.2))
                .then(i.cmp(&j))
        })
        .expect("a group has members");
    members[..=canonical].rotate_right(1);
}

/// The merged node of a group (canonical member first).
fn merged_node(members: &[&Node]) -> Node {
    let canonical = members[0];
    let mut node = canonical.clone();
    let with_height: Vec<&&Node> = members.iter().filter(|n| n.position.z.is_some()).collect();
    let located: Vec<&Node> = if with_height.is_empty() {
        members.to_vec()
    } else {
        with_height.into_iter().copied().collect()
    };
    let n = located.len() as f64;
    let mean = |f: &dyn Fn(&Node) -> f64| located.iter().map(|m| f(m)).sum::<f64>() / n;
    node.position = Position {
        x: mean(&|m| m.position.x),
        y: mean(&|m| m.position.y),
        z: located
            .iter()
            .all(|m| m.position.z.is_some())
            .then(|| mean(&|m| m.position.z.unwrap_or(0.0))),
    };
    node.description = members.iter().find_map(|m| m.description.clone());
    node.confidence = members
        .iter()
        .filter_map(|m| m.confidence)
        .max_by(f64::total_cmp);
    node.first_seen = members
        .iter()
        .filter_map(|m| m.first_seen)
        .min_by(f64::total_cmp);
    node.last_seen = members
        .iter()
        .filter_map(|m| m.last_seen)
        .max_by(f64::total_cmp);
    for m in &members[1..] {
        for (k, v) in &m.attributes {
            node.attributes
                .entry(k.clone())
                .or_insert_with(|| v.clone());
        }
    }
    let names: Vec<&str> = members.iter().map(|m| m.name.as_str()).collect();
    let sources: BTreeSet<&str> = members.iter().map(|m| source(m)).collect();
    node.attributes
        .insert("merged_from".into(), serde_json::json!(names));
    node.attributes.insert(
        "observed_by".into(),
        serde_json::json!(
            sources
                .into_iter()
                .filter(|s| !s.is_empty())
                .collect::<Vec<_>>()
        ),
    );
    node
}

impl SemanticMap {
    /// Groups of object nodes that are one physical object by the same-object rule (see
    /// [`crate::same_object`]): groups of two or more, canonical member first.
    pub fn same_object_groups(&self, rule: &SameObjectRule) -> Vec<Vec<String>> {
        let objects: Vec<&Node> = self.objects().collect();
        let gate = if rule.gate_m.is_finite() {
            rule.gate_m.max(0.0)
        } else {
            0.0
        };
        let mut groups = Groups::new(&objects);
        for (_, a, b) in candidate_pairs(&objects, gate) {
            groups.join(a, b);
        }
        let mut by_root: BTreeMap<usize, Vec<&Node>> = BTreeMap::new();
        for (i, node) in objects.iter().enumerate() {
            by_root.entry(groups.root(i)).or_default().push(node);
        }
        let mut out: Vec<Vec<String>> = by_root
            .into_values()
            .filter(|g| g.len() > 1)
            .map(|mut g| {
                order_group(&mut g);
                g.iter().map(|n| n.name.clone()).collect()
            })
            .collect();
        out.sort();
        out
    }

    /// This map with each same-object group as one node (see [`crate::same_object`]).
    pub fn with_same_objects_merged(&self, rule: &SameObjectRule) -> ObjectMerge {
        let groups = self.same_object_groups(rule);
        let mut map = self.clone();
        let mut aliases = BTreeMap::new();
        let mut undo = Vec::new();
        for group in &groups {
            let members: Vec<&Node> = group.iter().filter_map(|n| self.node(n)).collect();
            let merged = merged_node(&members);
            let canonical = &group[0];
            // Visibility edges of every member, canonical first: the first to a region stays.
            let mut edges: BTreeMap<String, EdgeEntry> = BTreeMap::new();
            for name in group {
                for region in self.neighbors(name) {
                    let key = (name.clone(), region.to_string());
                    if let Some(entry) = self.edges.get(&key) {
                        edges
                            .entry(region.to_string())
                            .or_insert_with(|| entry.clone());
                    }
                }
            }
            for name in &group[1..] {
                for region in self.neighbors(name) {
                    map.take_edge(&(name.clone(), region.to_string()), &mut undo);
                }
                map.take_node(name, &mut undo);
                aliases.insert(name.clone(), canonical.clone());
            }
            if let Some(entry) = map.edit_node(canonical, &mut undo) {
                entry.node = merged;
            }
            for (region, entry) in edges {
                map.put_edge((canonical.clone(), region), entry, &mut undo);
            }
        }
        map.invalidate();
        ObjectMerge {
            map,
            groups,
            aliases,
        }
    }
}
