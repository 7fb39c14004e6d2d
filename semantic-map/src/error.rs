//! Errors of the semantic map and its deltas. Every message names the node, edge or entry.

use thiserror::Error;

use crate::node::NodeKind;

/// Why one map operation was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// A name that no node of the map has.
    #[error("unknown node \"{name}\"")]
    UnknownNode {
        /// The name asked for.
        name: String,
    },
    /// A name given twice where names must be unique.
    #[error("duplicate node name \"{name}\"")]
    DuplicateNode {
        /// The repeated name.
        name: String,
    },
    /// An edge between two objects: only region–region and object–region edges exist.
    #[error(
        "cannot connect {a_kind} \"{a}\" to {b_kind} \"{b}\": edges join region–region (traversable) or object–region (visibility)"
    )]
    WrongEdgeKind {
        /// First endpoint.
        a: String,
        /// Its kind.
        a_kind: NodeKind,
        /// Second endpoint.
        b: String,
        /// Its kind.
        b_kind: NodeKind,
    },
    /// An edge from a node to itself.
    #[error("cannot connect \"{name}\" to itself")]
    SelfLoop {
        /// The node.
        name: String,
    },
    /// A NaN or infinite number.
    #[error("node \"{name}\": {field} is not a finite number")]
    NonFinite {
        /// The node (or edge, as `a--b`).
        name: String,
        /// Which field.
        field: &'static str,
    },
    /// A name that breaks the naming rules.
    #[error("invalid name \"{name}\": {reason}")]
    InvalidName {
        /// The name.
        name: String,
        /// Which rule.
        reason: String,
    },
    /// A value outside its range.
    #[error("node \"{name}\": invalid {field}: {reason}")]
    InvalidValue {
        /// The node (or edge, as `a--b`).
        name: String,
        /// Which field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// An object where a region is required (robot locations, paths).
    #[error("\"{name}\" is an object, but {role} must be a region")]
    NotARegion {
        /// The node.
        name: String,
        /// What needed a region.
        role: &'static str,
    },
    /// Removing an edge that does not exist.
    #[error("no connection between \"{a}\" and \"{b}\"")]
    NoSuchConnection {
        /// First endpoint.
        a: String,
        /// Second endpoint.
        b: String,
    },
    /// Re-adding a name with another kind than it has.
    #[error("node \"{name}\" exists as {existing}; it cannot be re-added as {requested}")]
    KindConflict {
        /// The node.
        name: String,
        /// Its kind in the map.
        existing: NodeKind,
        /// The kind asked for.
        requested: NodeKind,
    },
}

/// Why a whole delta batch was refused: the first failing operation, located. The map is
/// unchanged when this is returned.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("batch {robot}#{seq}: ops[{op_index}] ({verb}){}: {error}", item_index.map(|i| format!("[{i}]")).unwrap_or_default())]
pub struct DeltaError {
    /// The robot that sent the batch.
    pub robot: String,
    /// The batch's sequence number.
    pub seq: u64,
    /// Index of the failing operation in the batch.
    pub op_index: usize,
    /// The operation's verb (`add_nodes`…).
    pub verb: &'static str,
    /// Index of the failing item within the operation, if it has a list.
    pub item_index: Option<usize>,
    /// What was wrong.
    pub error: Box<MapError>,
}
