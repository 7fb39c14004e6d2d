//! Map deltas: the paper's update verbs as typed operations, batched per robot and applied
//! atomically.
//!
//! # Merge rule (several robots editing one map)
//!
//! Every edit carries a version: the batch's stamp (clamped to be non-decreasing per robot)
//! and the robot's name, compared in that order. The rule is **last writer wins per field,
//! with tombstones for removals**:
//!
//! - *Same name from two robots* (`add_nodes`): the node exists once; each field (position,
//!   label, description, confidence, observing robot) and each attribute key keeps the value of
//!   the newest write; `first_seen` is the minimum of all writes and `last_seen` the maximum of
//!   all `last_seen` and `first_seen` writes (a node first seen at `t` was seen at `t`), so
//!   `first_seen ≤ last_seen` holds in every arrival order.
//!   Optional fields an add leaves out (`description`, `confidence`, `robot`) are not erased.
//! - *Racing attribute updates*: per key, the newest write wins; a `null` value deletes the key
//!   and the deletion is versioned like a write.
//! - *Remove vs add*: a removal at version `v` leaves a tombstone. Every edit of that node or
//!   its edges at a version `≤ v` is superseded (a no-op, counted in [`ApplyReport`]), in any
//!   arrival order. An `add_nodes` newer than the tombstone re-creates the node with only what
//!   was written after `v`. Removing a node drops its incident edges and clears the robot
//!   locations at it.
//! - *Edges*: last writer wins per edge; `remove_connections` leaves an edge tombstone.
//!   Referring to a node that only exists as a tombstone is superseded, never an error, so a
//!   batch racing a removal is not lost.
//! - *Robot locations*: last writer wins per robot; moving to a removed region records
//!   "unknown" (`None`).
//! - *One physical object seen by several robots*: each robot names its own object nodes, so
//!   the same car seen by a ground robot and a UAV is two nodes here. Object nodes of the same
//!   label from different sources (robots; the prior map is one source) within the gate
//!   ([`crate::same_object::SameObjectRule`], 1.5 m horizontally by default) are one object:
//!   [`SemanticMap::with_same_objects_merged`] gives the map with each such group as one node
//!   (nearest pairs first, at most one node per source in a group; named after the prior
//!   node, else one localised in 3-D, else the first seen; positioned by the members
//!   localised in 3-D; every member's visibility edges), and the names merged away as
//!   aliases. It is a function of the map's
//!   content, so it is as independent of arrival order as the map; robots keep editing their
//!   own names in the map ([`crate::same_object`]).
//!
//! Under this rule the merged map does not depend on the order in which batches of different
//! robots arrive, provided each batch only refers to nodes that exist in every order (prior
//! nodes, and nodes the same robot added earlier) — a batch that refers to a node another
//! robot adds is causally after that batch and is rejected with `unknown node` until it
//! arrives (see [`crate::replica`] for reordering). Not covered, documented: a node's kind is
//! fixed by its first add (re-adding it with the other kind is a [`MapError::KindConflict`]),
//! and robot locations racing a removal *and* a re-add of the same region.

use std::collections::BTreeMap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::{DeltaError, MapError};
use crate::map::{
    Edge, EdgeEntry, EdgeKey, NodeEntry, NodeVersions, RobotEntry, SemanticMap, Undo,
};
use crate::node::{Node, Position, label_from_name, validate_name};
use crate::version::Version;

/// A connection to add: two node names, and optional edge attributes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Connection {
    /// One endpoint.
    pub a: String,
    /// The other endpoint.
    pub b: String,
    /// Explicit length, metres (otherwise the endpoints' distance).
    #[serde(default)]
    pub length: Option<f64>,
    /// Traversal cost, ≥ 0.
    #[serde(default)]
    pub cost: Option<f64>,
    /// Terrain class along the edge.
    #[serde(default)]
    pub terrain: Option<String>,
}

impl Connection {
    /// A plain connection between `a` and `b`.
    pub fn new(a: impl Into<String>, b: impl Into<String>) -> Self {
        Connection {
            a: a.into(),
            b: b.into(),
            length: None,
            cost: None,
            terrain: None,
        }
    }
}

/// New values for some fields of an existing node (the paper's `update_node_attributes`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NodeUpdate {
    /// The node to update.
    pub name: String,
    /// New position.
    #[serde(default)]
    pub position: Option<Position>,
    /// New class label.
    #[serde(default)]
    pub label: Option<String>,
    /// New description.
    #[serde(default)]
    pub description: Option<String>,
    /// New confidence.
    #[serde(default)]
    pub confidence: Option<f64>,
    /// Seen again at this time.
    #[serde(default)]
    pub last_seen: Option<f64>,
    /// Attribute keys to set (`Some`) or delete (`None`; `null` in JSON).
    #[serde(default, with = "crate::json_attrs::patch")]
    pub attributes: BTreeMap<String, Option<serde_json::Value>>,
}

/// One map edit: the paper's mapping-API verbs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeltaOp {
    /// Add nodes (or refresh existing ones, see the merge rule).
    AddNodes(Vec<Node>),
    /// Remove nodes and their incident edges.
    RemoveNodes(Vec<String>),
    /// Add region–region or object–region connections.
    AddConnections(Vec<Connection>),
    /// Remove connections, given by their endpoints in either order.
    RemoveConnections(Vec<(String, String)>),
    /// Move a robot (the batch's robot when `robot` is `None`) to a region (`None`: unknown).
    UpdateRobotLocation {
        /// The robot; defaults to the batch's robot.
        #[serde(default)]
        robot: Option<String>,
        /// The region it is at now.
        region: Option<String>,
    },
    /// Update fields and attributes of existing nodes.
    UpdateNodeAttributes(Vec<NodeUpdate>),
    /// Nothing changed (a heartbeat).
    NoUpdates,
}

impl DeltaOp {
    /// The paper's verb for this operation.
    pub fn verb(&self) -> &'static str {
        match self {
            DeltaOp::AddNodes(_) => "add_nodes",
            DeltaOp::RemoveNodes(_) => "remove_nodes",
            DeltaOp::AddConnections(_) => "add_connections",
            DeltaOp::RemoveConnections(_) => "remove_connections",
            DeltaOp::UpdateRobotLocation { .. } => "update_robot_location",
            DeltaOp::UpdateNodeAttributes(_) => "update_node_attributes",
            DeltaOp::NoUpdates => "no_updates",
        }
    }

    /// Number of elementary edits (one per node, connection or update; one otherwise).
    pub fn len(&self) -> usize {
        match self {
            DeltaOp::AddNodes(v) => v.len(),
            DeltaOp::RemoveNodes(v) => v.len(),
            DeltaOp::AddConnections(v) => v.len(),
            DeltaOp::RemoveConnections(v) => v.len(),
            DeltaOp::UpdateNodeAttributes(v) => v.len(),
            DeltaOp::UpdateRobotLocation { .. } | DeltaOp::NoUpdates => 1,
        }
    }

    /// `true` for an operation with an empty list.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A batch of edits from one robot: applied all or nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeltaBatch {
    /// The sending robot (`jackal_1`, or `basestation`).
    pub robot: String,
    /// Per-robot sequence number, starting at 1, one more for each batch.
    pub seq: u64,
    /// Time of the batch, seconds.
    pub stamp: f64,
    /// The edits, in order.
    pub ops: Vec<DeltaOp>,
}

impl DeltaBatch {
    /// A batch with no operations yet.
    pub fn new(robot: impl Into<String>, seq: u64, stamp: f64) -> Self {
        DeltaBatch {
            robot: robot.into(),
            seq,
            stamp,
            ops: Vec::new(),
        }
    }

    /// Appends an operation (builder style).
    pub fn with(mut self, op: DeltaOp) -> Self {
        self.ops.push(op);
        self
    }

    /// Number of elementary edits in the batch.
    pub fn op_count(&self) -> usize {
        self.ops.iter().map(DeltaOp::len).sum()
    }
}

/// What applying a batch did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ApplyReport {
    /// Elementary edits that changed the map (or confirmed it).
    pub applied: usize,
    /// Elementary edits that lost to a newer write or a removal (no-ops by the merge rule).
    pub superseded: usize,
}

impl SemanticMap {
    /// Applies a batch atomically: on error nothing changes and the error names the failing
    /// operation and item. Sequence numbers are not checked here (see [`crate::replica`]).
    pub fn apply(&mut self, batch: &DeltaBatch) -> Result<ApplyReport, DeltaError> {
        let fail = |op_index: usize,
                    verb: &'static str,
                    item_index: Option<usize>,
                    error: MapError| DeltaError {
            robot: batch.robot.clone(),
            seq: batch.seq,
            op_index,
            verb,
            item_index,
            error: Box::new(error),
        };
        if let Err(error) = validate_name(&batch.robot) {
            return Err(fail(0, "batch", None, error));
        }
        if !batch.stamp.is_finite() {
            return Err(fail(
                0,
                "batch",
                None,
                MapError::NonFinite {
                    name: batch.robot.clone(),
                    field: "stamp",
                },
            ));
        }
        let mut undo = Vec::with_capacity(batch.op_count() + 1);
        let mut report = ApplyReport::default();
        let stamp = self
            .clocks
            .get(&batch.robot)
            .map_or(batch.stamp, |&last| last.max(batch.stamp));
        self.set_clock(&batch.robot, stamp, &mut undo);
        let version = Version {
            stamp,
            robot: Arc::from(batch.robot.as_str()),
        };
        for (op_index, op) in batch.ops.iter().enumerate() {
            if let Err((item, error)) =
                self.apply_op(op, &batch.robot, &version, &mut undo, &mut report)
            {
                self.rollback(undo);
                return Err(fail(op_index, op.verb(), item, error));
            }
        }
        self.invalidate();
        Ok(report)
    }

    /// Applies one op; on error returns the failing item's index (if the op has a list).
    fn apply_op(
        &mut self,
        op: &DeltaOp,
        robot: &str,
        v: &Version,
        undo: &mut Vec<Undo>,
        report: &mut ApplyReport,
    ) -> Result<(), (Option<usize>, MapError)> {
        let mut count = |changed: bool| {
            if changed {
                report.applied += 1
            } else {
                report.superseded += 1
            }
        };
        match op {
            DeltaOp::AddNodes(nodes) => {
                self.nodes.reserve(nodes.len());
                let mut seen = std::collections::HashSet::with_capacity(nodes.len());
                for (i, node) in nodes.iter().enumerate() {
                    if !seen.insert(node.name.as_str()) {
                        return Err((
                            Some(i),
                            MapError::DuplicateNode {
                                name: node.name.clone(),
                            },
                        ));
                    }
                    count(self.add_node(node, v, undo).map_err(|e| (Some(i), e))?);
                }
            }
            DeltaOp::RemoveNodes(names) => {
                for (i, name) in names.iter().enumerate() {
                    count(self.remove_node(name, v, undo).map_err(|e| (Some(i), e))?);
                }
            }
            DeltaOp::AddConnections(connections) => {
                self.edges.reserve(connections.len());
                for (i, c) in connections.iter().enumerate() {
                    count(self.add_connection(c, v, undo).map_err(|e| (Some(i), e))?);
                }
            }
            DeltaOp::RemoveConnections(pairs) => {
                for (i, (a, b)) in pairs.iter().enumerate() {
                    count(
                        self.remove_connection(a, b, v, undo)
                            .map_err(|e| (Some(i), e))?,
                    );
                }
            }
            DeltaOp::UpdateRobotLocation { robot: who, region } => {
                let who = who.as_deref().unwrap_or(robot);
                count(
                    self.update_robot_location(who, region.as_deref(), v, undo)
                        .map_err(|e| (None, e))?,
                );
            }
            DeltaOp::UpdateNodeAttributes(updates) => {
                for (i, update) in updates.iter().enumerate() {
                    count(
                        self.update_node(update, v, undo)
                            .map_err(|e| (Some(i), e))?,
                    );
                }
            }
            DeltaOp::NoUpdates => count(true),
        }
        Ok(())
    }

    fn tombstone_covers(&self, name: &str, v: &Version) -> bool {
        self.node_tombstones.get(name).is_some_and(|t| t > v)
    }

    fn add_node(
        &mut self,
        node: &Node,
        v: &Version,
        undo: &mut Vec<Undo>,
    ) -> Result<bool, MapError> {
        node.validate()?;
        if self.tombstone_covers(&node.name, v) {
            return Ok(false);
        }
        let mut fresh = node.clone();
        if fresh.label.is_empty() {
            fresh.label = label_from_name(&fresh.name);
        }
        fresh.last_seen = max_option(fresh.last_seen, fresh.first_seen);
        let Some(existing) = self.nodes.get(&node.name) else {
            let versions = NodeVersions::created(&fresh, v);
            self.put_node(
                NodeEntry {
                    node: fresh,
                    versions,
                    neighbors: Default::default(),
                },
                undo,
            );
            return Ok(true);
        };
        if existing.node.kind != node.kind {
            return Err(MapError::KindConflict {
                name: node.name.clone(),
                existing: existing.node.kind,
                requested: node.kind,
            });
        }
        let entry = self.edit_node(&node.name, undo).expect("checked above");
        let (n, ver) = (&mut entry.node, &mut entry.versions);
        let mut changed = false;
        let mut set = |slot_version: &mut Version, apply: &mut dyn FnMut()| {
            if v >= slot_version {
                *slot_version = v.clone();
                apply();
                changed = true;
            }
        };
        set(&mut ver.position, &mut || n.position = fresh.position);
        set(&mut ver.label, &mut || n.label = fresh.label.clone());
        if fresh.description.is_some() {
            set(&mut ver.description, &mut || {
                n.description = fresh.description.clone()
            });
        }
        if fresh.confidence.is_some() {
            set(&mut ver.confidence, &mut || n.confidence = fresh.confidence);
        }
        if fresh.robot.is_some() {
            set(&mut ver.robot, &mut || n.robot = fresh.robot.clone());
        }
        for (key, value) in &fresh.attributes {
            let newer = ver.attributes.get(key).is_none_or(|old| v >= old);
            if newer {
                ver.attributes.insert(key.clone(), v.clone());
                n.attributes.insert(key.clone(), value.clone());
                changed = true;
            }
        }
        n.first_seen = min_option(n.first_seen, fresh.first_seen);
        n.last_seen = max_option(n.last_seen, fresh.last_seen);
        if v > &ver.added {
            ver.added = v.clone();
        }
        Ok(changed)
    }

    fn remove_node(
        &mut self,
        name: &str,
        v: &Version,
        undo: &mut Vec<Undo>,
    ) -> Result<bool, MapError> {
        let tombstone = self.node_tombstones.get(name).cloned();
        let Some(added) = self.nodes.get(name).map(|e| e.versions.added.clone()) else {
            return match tombstone {
                Some(t) => {
                    if v > &t {
                        self.set_node_tombstone(name, v.clone(), undo);
                    }
                    Ok(false)
                }
                None => Err(MapError::UnknownNode {
                    name: name.to_string(),
                }),
            };
        };
        if tombstone.is_none_or(|t| v > &t) {
            self.set_node_tombstone(name, v.clone(), undo);
        }
        let incident: Vec<String> = self.neighbors(name).map(str::to_string).collect();
        if v >= &added {
            // Removed outright: the node, its edges, robot locations and init location at it.
            self.take_node(name, undo);
            for other in incident {
                let key = self.edge_key_lookup(name, &other);
                self.take_edge(&key, undo);
            }
            let robots: Vec<String> = self
                .robots
                .iter()
                .filter(|(_, r)| r.region.as_deref() == Some(name))
                .map(|(robot, _)| robot.clone())
                .collect();
            for robot in robots {
                let version = self.robots[&robot].version.clone();
                self.set_robot(
                    &robot,
                    RobotEntry {
                        region: None,
                        version,
                    },
                    undo,
                );
            }
            if self.init_location.as_deref() == Some(name) {
                self.set_init(None, undo);
            }
            return Ok(true);
        }
        // Re-added after this removal (a newer add arrived first): erase only what is older.
        let mut kept = self.nodes[name].clone();
        if &kept.versions.description <= v {
            kept.node.description = None;
        }
        if &kept.versions.confidence <= v {
            kept.node.confidence = None;
        }
        if &kept.versions.robot <= v {
            kept.node.robot = None;
        }
        let versions = &kept.versions.attributes;
        kept.node
            .attributes
            .retain(|key, _| versions.get(key).is_some_and(|kv| kv > v));
        self.put_node(kept, undo);
        for other in incident {
            let key = self.edge_key_lookup(name, &other);
            if self.edges.get(&key).is_some_and(|e| &e.version <= v) {
                self.take_edge(&key, undo);
            }
        }
        Ok(true)
    }

    /// The key of an existing edge between two adjacent nodes.
    fn edge_key_lookup(&self, a: &str, b: &str) -> EdgeKey {
        let key = (a.to_string(), b.to_string());
        if self.edges.contains_key(&key) {
            key
        } else {
            (b.to_string(), a.to_string())
        }
    }

    fn add_connection(
        &mut self,
        c: &Connection,
        v: &Version,
        undo: &mut Vec<Undo>,
    ) -> Result<bool, MapError> {
        let edge_name = || format!("{}--{}", c.a, c.b);
        for (field, value) in [("length", c.length), ("cost", c.cost)] {
            match value {
                Some(x) if !x.is_finite() => {
                    return Err(MapError::NonFinite {
                        name: edge_name(),
                        field,
                    });
                }
                Some(x) if x < 0.0 => {
                    return Err(MapError::InvalidValue {
                        name: edge_name(),
                        field,
                        reason: format!("{x} is negative"),
                    });
                }
                _ => {}
            }
        }
        let mut kinds = [crate::node::NodeKind::Region; 2];
        for (slot, name) in kinds.iter_mut().zip([&c.a, &c.b]) {
            match self.nodes.get(name) {
                Some(entry) => *slot = entry.node.kind,
                None if self.node_tombstones.contains_key(name.as_str()) => return Ok(false),
                None => return Err(MapError::UnknownNode { name: name.clone() }),
            }
        }
        if self.tombstone_covers(&c.a, v) || self.tombstone_covers(&c.b, v) {
            return Ok(false);
        }
        let (key, kind) = crate::map::edge_key_for(&c.a, kinds[0], &c.b, kinds[1])?;
        if self.edge_tombstones.get(&key).is_some_and(|t| t > v)
            || self.edges.get(&key).is_some_and(|e| &e.version > v)
        {
            return Ok(false);
        }
        let edge = Edge {
            kind,
            length: c.length,
            cost: c.cost,
            terrain: c.terrain.clone(),
        };
        self.put_edge(
            key,
            EdgeEntry {
                edge,
                version: v.clone(),
            },
            undo,
        );
        Ok(true)
    }

    fn remove_connection(
        &mut self,
        a: &str,
        b: &str,
        v: &Version,
        undo: &mut Vec<Undo>,
    ) -> Result<bool, MapError> {
        let endpoint_gone =
            |name: &str| !self.contains(name) && self.node_tombstones.contains_key(name);
        if endpoint_gone(a) || endpoint_gone(b) {
            return Ok(false);
        }
        let (key, _) = self.edge_key(a, b)?;
        match self.edges.get(&key) {
            Some(entry) if &entry.version <= v => {
                self.take_edge(&key, undo);
                self.set_edge_tombstone(&key, v.clone(), undo);
                Ok(true)
            }
            Some(_) => Ok(false),
            None => match self.edge_tombstones.get(&key) {
                Some(t) => {
                    if v > t {
                        self.set_edge_tombstone(&key, v.clone(), undo);
                    }
                    Ok(false)
                }
                None => Err(MapError::NoSuchConnection {
                    a: a.to_string(),
                    b: b.to_string(),
                }),
            },
        }
    }

    fn update_robot_location(
        &mut self,
        robot: &str,
        region: Option<&str>,
        v: &Version,
        undo: &mut Vec<Undo>,
    ) -> Result<bool, MapError> {
        validate_name(robot)?;
        let region = match region {
            Some(name) if !self.contains(name) && self.node_tombstones.contains_key(name) => None,
            Some(name) => {
                self.require_region(name, "a robot location")?;
                Some(name.to_string())
            }
            None => None,
        };
        if self.robots.get(robot).is_some_and(|r| &r.version > v) {
            return Ok(false);
        }
        self.set_robot(
            robot,
            RobotEntry {
                region,
                version: v.clone(),
            },
            undo,
        );
        Ok(true)
    }

    fn update_node(
        &mut self,
        u: &NodeUpdate,
        v: &Version,
        undo: &mut Vec<Undo>,
    ) -> Result<bool, MapError> {
        if !self.nodes.contains_key(&u.name) {
            if self.node_tombstones.contains_key(&u.name) {
                return Ok(false);
            }
            return Err(MapError::UnknownNode {
                name: u.name.clone(),
            });
        }
        if self.tombstone_covers(&u.name, v) {
            return Ok(false);
        }
        let nonfinite = |field| MapError::NonFinite {
            name: u.name.clone(),
            field,
        };
        if u.position.is_some_and(|p| !p.is_finite()) {
            return Err(nonfinite("position"));
        }
        if u.last_seen.is_some_and(|t| !t.is_finite()) {
            return Err(nonfinite("last_seen"));
        }
        if let Some(c) = u.confidence {
            if !c.is_finite() {
                return Err(nonfinite("confidence"));
            }
            if !(0.0..=1.0).contains(&c) {
                return Err(MapError::InvalidValue {
                    name: u.name.clone(),
                    field: "confidence",
                    reason: format!("{c} is outside [0, 1]"),
                });
            }
        }
        let entry = self.nodes.get_mut(&u.name).expect("checked above");
        let (n, ver) = (&mut entry.node, &mut entry.versions);
        let mut patch = crate::map::NodePatch::default();
        let mut changed = false;
        if let Some(p) = u.position
            && v >= &ver.position
        {
            let old_version = std::mem::replace(&mut ver.position, v.clone());
            patch.position = Some((std::mem::replace(&mut n.position, p), old_version));
            changed = true;
        }
        if let Some(label) = &u.label
            && v >= &ver.label
        {
            let old_version = std::mem::replace(&mut ver.label, v.clone());
            patch.label = Some((std::mem::replace(&mut n.label, label.clone()), old_version));
            changed = true;
        }
        if let Some(d) = &u.description
            && v >= &ver.description
        {
            let old_version = std::mem::replace(&mut ver.description, v.clone());
            let old = n.description.replace(d.clone());
            patch.description = Some((old, old_version));
            changed = true;
        }
        if let Some(c) = u.confidence
            && v >= &ver.confidence
        {
            let old_version = std::mem::replace(&mut ver.confidence, v.clone());
            patch.confidence = Some((n.confidence.replace(c), old_version));
            changed = true;
        }
        for (key, value) in &u.attributes {
            let old_version = ver.attributes.get(key);
            if old_version.is_none_or(|old| v >= old) {
                let old_version = ver.attributes.insert(key.clone(), v.clone());
                let old_value = match value {
                    Some(value) => n.attributes.insert(key.clone(), value.clone()),
                    None => n.attributes.remove(key),
                };
                patch.attributes.push((key.clone(), old_value, old_version));
                changed = true;
            }
        }
        if u.last_seen.is_some() {
            patch.last_seen = Some(n.last_seen);
            n.last_seen = max_option(n.last_seen, u.last_seen);
            changed = true;
        }
        if changed {
            undo.push(Undo::NodePatch(u.name.clone(), Box::new(patch)));
        }
        Ok(changed)
    }

    /// Adds a node outside any batch, with the prior map's version (used when loading priors).
    pub fn insert_prior_node(&mut self, node: Node) -> Result<(), MapError> {
        node.validate()?;
        if self.contains(&node.name) {
            return Err(MapError::DuplicateNode { name: node.name });
        }
        let mut undo = Vec::new();
        let version = Version::prior();
        let versions = NodeVersions::created(&node, &version);
        let mut node = node;
        if node.label.is_empty() {
            node.label = label_from_name(&node.name);
        }
        self.put_node(
            NodeEntry {
                node,
                versions,
                neighbors: Default::default(),
            },
            &mut undo,
        );
        self.invalidate();
        Ok(())
    }

    /// Adds an edge outside any batch, with the prior map's version (used when loading priors).
    pub fn insert_prior_edge(&mut self, c: &Connection) -> Result<(), MapError> {
        let mut undo = Vec::new();
        let (key, _) = self.edge_key(&c.a, &c.b)?;
        if self.edges.contains_key(&key) {
            return Err(MapError::InvalidValue {
                name: format!("{}--{}", c.a, c.b),
                field: "connection",
                reason: "listed twice".to_string(),
            });
        }
        let result = self.add_connection(c, &Version::prior(), &mut undo);
        self.invalidate();
        result.map(|_| ())
    }

    /// Sets a robot's location outside any batch, with the prior map's version.
    pub fn insert_prior_robot_location(
        &mut self,
        robot: &str,
        region: &str,
    ) -> Result<(), MapError> {
        let mut undo = Vec::new();
        self.update_robot_location(robot, Some(region), &Version::prior(), &mut undo)
            .map(|_| ())
    }
}

fn min_option(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn max_option(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    }
}
