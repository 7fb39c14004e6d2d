//! The semantic topological map: region and object nodes, the two edge kinds, robot
//! locations, and the versions that make merging edits from several robots deterministic.
//!
//! Mutation goes through [`crate::delta`] (batches of the paper's verbs, applied atomically);
//! this module holds the storage and the primitive, undoable edits.

use std::collections::{BTreeMap, HashMap};

/// Hash map with foldhash's fast hasher: the apply path hashes node names several times per op.
pub(crate) type FastMap<K, V> = HashMap<K, V, foldhash::fast::RandomState>;
use std::sync::{Arc, OnceLock};

use serde::{Deserialize, Serialize};

use crate::error::MapError;
use crate::index::GraphIndex;
use crate::node::{Node, NodeKind};
use crate::version::Version;

/// The two edge kinds of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EdgeKind {
    /// Region–region: the robot can drive between the two places.
    Traversable,
    /// Object–region: the object is visible (reachable for inspection) from the region.
    Visibility,
}

/// An edge's attributes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// Traversable (region–region) or visibility (object–region).
    pub kind: EdgeKind,
    /// Length in metres when given explicitly; otherwise the distance between the endpoints.
    #[serde(default)]
    pub length: Option<f64>,
    /// Optional traversal cost (unitless, ≥ 0).
    #[serde(default)]
    pub cost: Option<f64>,
    /// Optional terrain class along the edge (`road`, `grass`, `rough`…).
    #[serde(default)]
    pub terrain: Option<String>,
}

/// The key of an edge: region–region edges as (smaller name, larger name), object–region
/// edges as (object, region).
pub type EdgeKey = (String, String);

/// Per-field versions of a node (last writer wins per field).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct NodeVersions {
    pub added: Version,
    pub position: Version,
    pub label: Version,
    pub description: Version,
    pub confidence: Version,
    pub robot: Version,
    /// Versions of attribute keys, including deleted keys (absent from the node).
    pub attributes: BTreeMap<String, Version>,
}

impl NodeVersions {
    /// Versions of a node first written by `node` at `version`: fields it leaves out count
    /// as never written, so any later or earlier write of them wins.
    pub(crate) fn created(node: &Node, version: &Version) -> Self {
        let unless_absent = |present: bool| {
            if present {
                version.clone()
            } else {
                Version::prior()
            }
        };
        NodeVersions {
            added: version.clone(),
            position: version.clone(),
            label: version.clone(),
            description: unless_absent(node.description.is_some()),
            confidence: unless_absent(node.confidence.is_some()),
            robot: unless_absent(node.robot.is_some()),
            attributes: node
                .attributes
                .keys()
                .map(|k| (k.clone(), version.clone()))
                .collect(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct NodeEntry {
    pub node: Node,
    pub versions: NodeVersions,
    /// Names of the nodes joined to this one by an edge, sorted (derived from the edges; a
    /// sorted vector, since degrees are small).
    #[serde(skip)]
    pub neighbors: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct EdgeEntry {
    pub edge: Edge,
    pub version: Version,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct RobotEntry {
    pub region: Option<String>,
    pub version: Version,
}

/// One primitive edit, recorded so a failing batch can be rolled back.
pub(crate) enum Undo {
    Node(String, Option<Box<NodeEntry>>),
    NodeFields(String, Box<(Node, NodeVersions)>),
    NodePatch(String, Box<NodePatch>),
    Edge(EdgeKey, Option<EdgeEntry>),
    EdgeRemoved(EdgeKey, EdgeEntry),
    NodeTombstone(String, Option<Version>),
    EdgeTombstone(EdgeKey, Option<Version>),
    Robot(String, Option<RobotEntry>),
    Init(Option<String>),
    Clock(String, Option<f64>),
}

/// The node fields one update overwrote, with their old versions: a rollback record that
/// costs what the update touched, not a copy of the whole node.
#[derive(Debug, Default)]
pub(crate) struct NodePatch {
    pub position: Option<(crate::node::Position, Version)>,
    pub label: Option<(String, Version)>,
    pub description: Option<(Option<String>, Version)>,
    pub confidence: Option<(Option<f64>, Version)>,
    pub last_seen: Option<Option<f64>>,
    /// Attribute key, its old value and its old version (in the order written).
    pub attributes: Vec<(String, Option<serde_json::Value>, Option<Version>)>,
}

impl NodePatch {
    /// Puts back what the update overwrote.
    fn restore(self, node: &mut Node, versions: &mut NodeVersions) {
        for (key, value, version) in self.attributes.into_iter().rev() {
            match value {
                Some(value) => node.attributes.insert(key.clone(), value),
                None => node.attributes.remove(&key),
            };
            match version {
                Some(version) => versions.attributes.insert(key, version),
                None => versions.attributes.remove(&key),
            };
        }
        if let Some(t) = self.last_seen {
            node.last_seen = t;
        }
        if let Some((x, v)) = self.position {
            (node.position, versions.position) = (x, v);
        }
        if let Some((x, v)) = self.label {
            (node.label, versions.label) = (x, v);
        }
        if let Some((x, v)) = self.description {
            (node.description, versions.description) = (x, v);
        }
        if let Some((x, v)) = self.confidence {
            (node.confidence, versions.confidence) = (x, v);
        }
    }
}

/// The semantic map. Equality (`==`) compares content — nodes, edges, robot locations and
/// the initial location — and ignores versions and tombstones. Serde gives the full state
/// (versions and tombstones included, for snapshots); files use [`crate::prior`].
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(into = "MapState", try_from = "MapState")]
pub struct SemanticMap {
    // Hash maps for fast look-ups on the apply path; every public iteration is sorted by name.
    pub(crate) nodes: FastMap<String, NodeEntry>,
    pub(crate) edges: FastMap<EdgeKey, EdgeEntry>,
    pub(crate) node_tombstones: FastMap<String, Version>,
    pub(crate) edge_tombstones: FastMap<EdgeKey, Version>,
    pub(crate) robots: BTreeMap<String, RobotEntry>,
    pub(crate) init_location: Option<String>,
    /// Latest stamp applied per robot (stamps are clamped to be non-decreasing).
    pub(crate) clocks: BTreeMap<String, f64>,
    pub(crate) index: OnceLock<Arc<GraphIndex>>,
}

impl PartialEq for SemanticMap {
    fn eq(&self, other: &Self) -> bool {
        self.init_location == other.init_location
            && self.nodes.len() == other.nodes.len()
            && self.edges.len() == other.edges.len()
            && self
                .nodes
                .iter()
                .all(|(name, x)| other.nodes.get(name).is_some_and(|y| x.node == y.node))
            && self
                .edges
                .iter()
                .all(|(key, x)| other.edges.get(key).is_some_and(|y| x.edge == y.edge))
            && self.robot_locations() == other.robot_locations()
    }
}

impl SemanticMap {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// `true` when the map has no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The node called `name`.
    pub fn node(&self, name: &str) -> Option<&Node> {
        self.nodes.get(name).map(|entry| &entry.node)
    }

    /// `true` when a node called `name` exists.
    pub fn contains(&self, name: &str) -> bool {
        self.nodes.contains_key(name)
    }

    /// All nodes, ordered by name.
    pub fn nodes(&self) -> impl Iterator<Item = &Node> {
        let mut nodes: Vec<&Node> = self.nodes.values().map(|entry| &entry.node).collect();
        nodes.sort_unstable_by(|a, b| a.name.cmp(&b.name));
        nodes.into_iter()
    }

    /// Region nodes, ordered by name.
    pub fn regions(&self) -> impl Iterator<Item = &Node> {
        self.nodes().filter(|n| n.kind == NodeKind::Region)
    }

    /// Object nodes, ordered by name.
    pub fn objects(&self) -> impl Iterator<Item = &Node> {
        self.nodes().filter(|n| n.kind == NodeKind::Object)
    }

    /// All edges with their keys, ordered by key.
    pub fn edges(&self) -> impl Iterator<Item = (&EdgeKey, &Edge)> {
        let mut edges: Vec<(&EdgeKey, &Edge)> = self
            .edges
            .iter()
            .map(|(key, entry)| (key, &entry.edge))
            .collect();
        edges.sort_unstable_by(|a, b| a.0.cmp(b.0));
        edges.into_iter()
    }

    /// Region–region (traversable) edges.
    pub fn region_connections(&self) -> impl Iterator<Item = (&EdgeKey, &Edge)> {
        self.edges()
            .filter(|(_, e)| e.kind == EdgeKind::Traversable)
    }

    /// Object–region (visibility) edges, keyed (object, region).
    pub fn object_connections(&self) -> impl Iterator<Item = (&EdgeKey, &Edge)> {
        self.edges().filter(|(_, e)| e.kind == EdgeKind::Visibility)
    }

    /// The edge between `a` and `b`, in either order.
    pub fn edge(&self, a: &str, b: &str) -> Option<&Edge> {
        let key = self.edge_key(a, b).ok()?.0;
        self.edges.get(&key).map(|entry| &entry.edge)
    }

    /// Names of the nodes joined to `name` by an edge of either kind, ordered.
    pub fn neighbors(&self, name: &str) -> impl Iterator<Item = &str> {
        self.nodes
            .get(name)
            .into_iter()
            .flat_map(|entry| entry.neighbors.iter())
            .map(String::as_str)
    }

    /// The effective length of an edge: its explicit length, or the endpoints' distance.
    pub fn edge_length(&self, key: &EdgeKey, edge: &Edge) -> f64 {
        edge.length
            .unwrap_or_else(|| match (self.node(&key.0), self.node(&key.1)) {
                (Some(a), Some(b)) => a.position.distance(&b.position),
                _ => f64::INFINITY,
            })
    }

    /// Robot name → current region (`None`: unknown), ordered by robot.
    pub fn robot_locations(&self) -> BTreeMap<&str, Option<&str>> {
        self.robots
            .iter()
            .map(|(robot, entry)| (robot.as_str(), entry.region.as_deref()))
            .collect()
    }

    /// The region `robot` is at, if known.
    pub fn robot_location(&self, robot: &str) -> Option<&str> {
        self.robots.get(robot)?.region.as_deref()
    }

    /// The region where the team starts (the prior map's `init_location`).
    pub fn init_location(&self) -> Option<&str> {
        self.init_location.as_deref()
    }

    /// Sets the starting region; it must be an existing region.
    pub fn set_init_location(&mut self, region: Option<&str>) -> Result<(), MapError> {
        if let Some(region) = region {
            self.require_region(region, "init_location")?;
        }
        self.init_location = region.map(str::to_string);
        Ok(())
    }

    /// The cached derived index (CSR graph, k-d trees), built on first use after a change.
    pub(crate) fn index(&self) -> &GraphIndex {
        self.index.get_or_init(|| Arc::new(GraphIndex::build(self)))
    }

    pub(crate) fn invalidate(&mut self) {
        if self.index.get().is_some() {
            self.index = OnceLock::new();
        }
    }

    pub(crate) fn require_region(&self, name: &str, role: &'static str) -> Result<(), MapError> {
        match self.node(name) {
            None => Err(MapError::UnknownNode {
                name: name.to_string(),
            }),
            Some(node) if node.kind != NodeKind::Region => Err(MapError::NotARegion {
                name: name.to_string(),
                role,
            }),
            Some(_) => Ok(()),
        }
    }

    /// The key and kind of the edge between two existing nodes, or why there can be none.
    pub(crate) fn edge_key(&self, a: &str, b: &str) -> Result<(EdgeKey, EdgeKind), MapError> {
        let kind_of = |name: &str| {
            self.node(name)
                .map(|n| n.kind)
                .ok_or_else(|| MapError::UnknownNode {
                    name: name.to_string(),
                })
        };
        let (ka, kb) = (kind_of(a)?, kind_of(b)?);
        edge_key_for(a, ka, b, kb)
    }

    // ---- primitive edits; each records its inverse in `undo` ----

    pub(crate) fn put_node(&mut self, entry: NodeEntry, undo: &mut Vec<Undo>) {
        let name = entry.node.name.clone();
        let old = self.nodes.insert(name.clone(), entry);
        undo.push(Undo::Node(name, old.map(Box::new)));
    }

    pub(crate) fn take_node(&mut self, name: &str, undo: &mut Vec<Undo>) {
        if let Some(old) = self.nodes.remove(name) {
            undo.push(Undo::Node(name.to_string(), Some(Box::new(old))));
        }
    }

    /// The entry of `name` for editing its fields in place (not its neighbours); the old
    /// fields go to `undo`.
    pub(crate) fn edit_node(&mut self, name: &str, undo: &mut Vec<Undo>) -> Option<&mut NodeEntry> {
        let entry = self.nodes.get_mut(name)?;
        let backup = Box::new((entry.node.clone(), entry.versions.clone()));
        undo.push(Undo::NodeFields(name.to_string(), backup));
        Some(entry)
    }

    pub(crate) fn put_edge(&mut self, key: EdgeKey, entry: EdgeEntry, undo: &mut Vec<Undo>) {
        let old = self.edges.insert(key.clone(), entry);
        if old.is_none() {
            self.link(&key.0, &key.1);
        }
        undo.push(Undo::Edge(key, old));
    }

    pub(crate) fn take_edge(&mut self, key: &EdgeKey, undo: &mut Vec<Undo>) {
        if let Some(old) = self.edges.remove(key) {
            self.unlink(&key.0, &key.1);
            undo.push(Undo::EdgeRemoved(key.clone(), old));
        }
    }

    fn link(&mut self, a: &str, b: &str) {
        for (x, y) in [(a, b), (b, a)] {
            if let Some(entry) = self.nodes.get_mut(x)
                && let Err(at) = entry.neighbors.binary_search_by(|n| n.as_str().cmp(y))
            {
                entry.neighbors.insert(at, y.to_string());
            }
        }
    }

    fn unlink(&mut self, a: &str, b: &str) {
        for (x, y) in [(a, b), (b, a)] {
            if let Some(entry) = self.nodes.get_mut(x)
                && let Ok(at) = entry.neighbors.binary_search_by(|n| n.as_str().cmp(y))
            {
                entry.neighbors.remove(at);
            }
        }
    }

    pub(crate) fn set_node_tombstone(
        &mut self,
        name: &str,
        version: Version,
        undo: &mut Vec<Undo>,
    ) {
        let old = self.node_tombstones.insert(name.to_string(), version);
        undo.push(Undo::NodeTombstone(name.to_string(), old));
    }

    pub(crate) fn set_edge_tombstone(
        &mut self,
        key: &EdgeKey,
        version: Version,
        undo: &mut Vec<Undo>,
    ) {
        let old = self.edge_tombstones.insert(key.clone(), version);
        undo.push(Undo::EdgeTombstone(key.clone(), old));
    }

    pub(crate) fn set_robot(&mut self, robot: &str, entry: RobotEntry, undo: &mut Vec<Undo>) {
        let old = self.robots.insert(robot.to_string(), entry);
        undo.push(Undo::Robot(robot.to_string(), old));
    }

    pub(crate) fn set_init(&mut self, region: Option<String>, undo: &mut Vec<Undo>) {
        let old = std::mem::replace(&mut self.init_location, region);
        undo.push(Undo::Init(old));
    }

    pub(crate) fn set_clock(&mut self, robot: &str, stamp: f64, undo: &mut Vec<Undo>) {
        let old = self.clocks.insert(robot.to_string(), stamp);
        undo.push(Undo::Clock(robot.to_string(), old));
    }

    /// Reverts the edits recorded in `undo`, newest first.
    pub(crate) fn rollback(&mut self, undo: Vec<Undo>) {
        fn restore<K, V, M: MapLike<K, V>>(map: &mut M, key: K, old: Option<V>) {
            match old {
                Some(value) => map.put(key, value),
                None => map.drop_key(&key),
            }
        }
        for step in undo.into_iter().rev() {
            match step {
                Undo::Node(name, old) => restore(&mut self.nodes, name, old.map(|b| *b)),
                Undo::NodeFields(name, old) => {
                    if let Some(entry) = self.nodes.get_mut(&name) {
                        (entry.node, entry.versions) = *old;
                    }
                }
                Undo::NodePatch(name, patch) => {
                    if let Some(entry) = self.nodes.get_mut(&name) {
                        patch.restore(&mut entry.node, &mut entry.versions);
                    }
                }
                Undo::Edge(key, Some(old)) => {
                    self.edges.insert(key, old);
                }
                Undo::Edge(key, None) => {
                    self.edges.remove(&key);
                    self.unlink(&key.0, &key.1);
                }
                Undo::EdgeRemoved(key, old) => {
                    self.link(&key.0, &key.1);
                    self.edges.insert(key, old);
                }
                Undo::NodeTombstone(name, old) => restore(&mut self.node_tombstones, name, old),
                Undo::EdgeTombstone(key, old) => restore(&mut self.edge_tombstones, key, old),
                Undo::Robot(robot, old) => restore(&mut self.robots, robot, old),
                Undo::Init(old) => self.init_location = old,
                Undo::Clock(robot, old) => restore(&mut self.clocks, robot, old),
            }
        }
        self.invalidate();
    }
}

/// The edge key and kind for endpoints of the given kinds.
pub(crate) fn edge_key_for(
    a: &str,
    ka: NodeKind,
    b: &str,
    kb: NodeKind,
) -> Result<(EdgeKey, EdgeKind), MapError> {
    if a == b {
        return Err(MapError::SelfLoop {
            name: a.to_string(),
        });
    }
    match (ka, kb) {
        (NodeKind::Region, NodeKind::Region) => {
            let key = if a < b { (a, b) } else { (b, a) };
            Ok((
                (key.0.to_string(), key.1.to_string()),
                EdgeKind::Traversable,
            ))
        }
        (NodeKind::Object, NodeKind::Region) => {
            Ok(((a.to_string(), b.to_string()), EdgeKind::Visibility))
        }
        (NodeKind::Region, NodeKind::Object) => {
            Ok(((b.to_string(), a.to_string()), EdgeKind::Visibility))
        }
        (NodeKind::Object, NodeKind::Object) => Err(MapError::WrongEdgeKind {
            a: a.to_string(),
            a_kind: ka,
            b: b.to_string(),
            b_kind: kb,
        }),
    }
}

/// The serialised form of a [`SemanticMap`]: plain lists, checked when read back.
#[derive(Serialize, Deserialize)]
struct MapState {
    nodes: Vec<NodeEntry>,
    edges: Vec<(EdgeKey, EdgeEntry)>,
    node_tombstones: Vec<(String, Version)>,
    edge_tombstones: Vec<(EdgeKey, Version)>,
    robots: Vec<(String, RobotEntry)>,
    init_location: Option<String>,
    clocks: Vec<(String, f64)>,
}

fn sorted<K: Ord, V>(items: impl IntoIterator<Item = (K, V)>) -> Vec<(K, V)> {
    let mut items: Vec<(K, V)> = items.into_iter().collect();
    items.sort_unstable_by(|a, b| a.0.cmp(&b.0));
    items
}

impl From<SemanticMap> for MapState {
    fn from(map: SemanticMap) -> Self {
        MapState {
            nodes: sorted(map.nodes)
                .into_iter()
                .map(|(_, entry)| entry)
                .collect(),
            edges: sorted(map.edges),
            node_tombstones: sorted(map.node_tombstones),
            edge_tombstones: sorted(map.edge_tombstones),
            robots: map.robots.into_iter().collect(),
            init_location: map.init_location,
            clocks: map.clocks.into_iter().collect(),
        }
    }
}

impl TryFrom<MapState> for SemanticMap {
    type Error = MapError;

    fn try_from(state: MapState) -> Result<Self, MapError> {
        let mut map = SemanticMap::new();
        let mut undo = Vec::new();
        for entry in state.nodes {
            entry.node.validate()?;
            if map.nodes.contains_key(&entry.node.name) {
                return Err(MapError::DuplicateNode {
                    name: entry.node.name,
                });
            }
            map.put_node(entry, &mut undo);
        }
        for (key, entry) in state.edges {
            let (expected, kind) = map.edge_key(&key.0, &key.1)?;
            if expected != key || kind != entry.edge.kind {
                return Err(MapError::InvalidValue {
                    name: format!("{}--{}", key.0, key.1),
                    field: "edge",
                    reason: format!(
                        "stored as {:?} but its endpoints make it {kind:?}",
                        entry.edge.kind
                    ),
                });
            }
            map.put_edge(key, entry, &mut undo);
        }
        for (robot, entry) in &state.robots {
            crate::node::validate_name(robot)?;
            if let Some(region) = &entry.region {
                map.require_region(region, "a robot location")?;
            }
        }
        if let Some(region) = &state.init_location {
            map.require_region(region, "init_location")?;
        }
        map.node_tombstones = state.node_tombstones.into_iter().collect();
        map.edge_tombstones = state.edge_tombstones.into_iter().collect();
        map.robots = state.robots.into_iter().collect();
        map.init_location = state.init_location;
        map.clocks = state.clocks.into_iter().collect();
        Ok(map)
    }
}

/// The insert/remove pair `rollback` needs, for both map kinds the state uses.
trait MapLike<K, V> {
    fn put(&mut self, key: K, value: V);
    fn drop_key(&mut self, key: &K);
}

impl<K: Ord, V> MapLike<K, V> for BTreeMap<K, V> {
    fn put(&mut self, key: K, value: V) {
        self.insert(key, value);
    }
    fn drop_key(&mut self, key: &K) {
        self.remove(key);
    }
}

impl<K: Eq + std::hash::Hash, V, S: std::hash::BuildHasher> MapLike<K, V> for HashMap<K, V, S> {
    fn put(&mut self, key: K, value: V) {
        self.insert(key, value);
    }
    fn drop_key(&mut self, key: &K) {
        self.remove(key);
    }
}
