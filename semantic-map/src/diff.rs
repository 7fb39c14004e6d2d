//! Diff: the minimal batch that turns one map into another (pipelines publish so).

use std::collections::BTreeMap;

use crate::delta::{Connection, DeltaBatch, DeltaOp, NodeUpdate};
use crate::map::SemanticMap;
use crate::node::Node;

/// The changes of a node that `update_node_attributes` can express, or `None` when the node
/// must be removed and re-added (kind, robot or first_seen changed, a field cleared,
/// last_seen moved back).
fn node_update(old: &Node, new: &Node) -> Option<Option<NodeUpdate>> {
    let cleared = |o: bool, n: bool| o && !n;
    if old.kind != new.kind
        || old.robot != new.robot
        || old.first_seen != new.first_seen
        || cleared(old.description.is_some(), new.description.is_some())
        || cleared(old.confidence.is_some(), new.confidence.is_some())
        || cleared(old.last_seen.is_some(), new.last_seen.is_some())
        || matches!((old.last_seen, new.last_seen), (Some(o), Some(n)) if n < o)
    {
        return None;
    }
    let mut update = NodeUpdate {
        name: new.name.clone(),
        ..NodeUpdate::default()
    };
    if old.position != new.position {
        update.position = Some(new.position);
    }
    if old.label != new.label {
        update.label = Some(new.label.clone());
    }
    if old.description != new.description {
        update.description = new.description.clone();
    }
    if old.confidence != new.confidence {
        update.confidence = new.confidence;
    }
    if old.last_seen != new.last_seen {
        update.last_seen = new.last_seen;
    }
    for (key, value) in &new.attributes {
        if old.attributes.get(key) != Some(value) {
            update.attributes.insert(key.clone(), Some(value.clone()));
        }
    }
    for key in old.attributes.keys() {
        if !new.attributes.contains_key(key) {
            update.attributes.insert(key.clone(), None);
        }
    }
    let unchanged = update
        == NodeUpdate {
            name: new.name.clone(),
            ..NodeUpdate::default()
        };
    Some((!unchanged).then_some(update))
}

/// The batch from `robot` (with `seq` and `stamp`) that turns `old` into `new`: applied to
/// `old` with a stamp newer than any edit in it, it yields a map equal to `new`. It holds
/// `no_updates` when the maps are equal. The initial location is not part of deltas.
pub fn diff(old: &SemanticMap, new: &SemanticMap, robot: &str, seq: u64, stamp: f64) -> DeltaBatch {
    let mut removed = Vec::new();
    let mut added = Vec::new();
    let mut updates = Vec::new();
    let mut recreated = std::collections::BTreeSet::new();
    for node in old.nodes() {
        if !new.contains(&node.name) {
            removed.push(node.name.clone());
        }
    }
    for node in new.nodes() {
        match old.node(&node.name) {
            None => added.push(node.clone()),
            Some(before) => match node_update(before, node) {
                Some(Some(update)) => updates.push(update),
                Some(None) => {}
                None => {
                    removed.push(node.name.clone());
                    added.push(node.clone());
                    recreated.insert(node.name.as_str());
                }
            },
        }
    }
    let gone = |name: &str| !new.contains(name) || recreated.contains(name);
    let mut edge_removals = Vec::new();
    for (key, _) in old.edges() {
        if new.edge(&key.0, &key.1).is_none() && !gone(&key.0) && !gone(&key.1) {
            edge_removals.push(key.clone());
        }
    }
    let mut connections = Vec::new();
    for (key, edge) in new.edges() {
        let fresh = recreated.contains(key.0.as_str()) || recreated.contains(key.1.as_str());
        if fresh || old.edge(&key.0, &key.1) != Some(edge) {
            connections.push(Connection {
                a: key.0.clone(),
                b: key.1.clone(),
                length: edge.length,
                cost: edge.cost,
                terrain: edge.terrain.clone(),
            });
        }
    }
    let old_robots = old.robot_locations();
    let mut moves: BTreeMap<&str, Option<&str>> = BTreeMap::new();
    for (robot_name, region) in new.robot_locations() {
        let before = old_robots.get(robot_name).copied().flatten();
        let cleared_by_removal = before.is_some_and(gone);
        let before = if cleared_by_removal { None } else { before };
        if before != region || !old_robots.contains_key(robot_name) {
            moves.insert(robot_name, region);
        }
    }
    let mut batch = DeltaBatch::new(robot, seq, stamp);
    if !removed.is_empty() {
        batch.ops.push(DeltaOp::RemoveNodes(removed));
    }
    if !added.is_empty() {
        batch.ops.push(DeltaOp::AddNodes(added));
    }
    if !updates.is_empty() {
        batch.ops.push(DeltaOp::UpdateNodeAttributes(updates));
    }
    if !edge_removals.is_empty() {
        batch.ops.push(DeltaOp::RemoveConnections(edge_removals));
    }
    if !connections.is_empty() {
        batch.ops.push(DeltaOp::AddConnections(connections));
    }
    for (robot_name, region) in moves {
        batch.ops.push(DeltaOp::UpdateRobotLocation {
            robot: Some(robot_name.to_string()),
            region: region.map(str::to_string),
        });
    }
    if batch.ops.is_empty() {
        batch.ops.push(DeltaOp::NoUpdates);
    }
    batch
}
