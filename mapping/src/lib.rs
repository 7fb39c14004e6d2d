//! The semantic topological map of SPINE-HT and everything that reads or changes it: region
//! and object nodes, the two edge kinds, robot locations ([`map`]); the paper's update verbs
//! as atomic, mergeable delta batches ([`delta`], [`replica`], [`diff`]); prior-map JSON
//! ([`prior`]); graph and spatial queries ([`query`]); the planner's text form ([`render`]);
//! the binary wire encoding ([`wire`]); and exact linear assignment ([`assignment`]). Pure
//! algorithms on plain data: no network.

pub mod assignment;
pub mod delta;
pub mod diff;
pub mod error;
mod index;
pub mod json_attrs;
pub mod map;
pub mod node;
pub mod objects;
pub mod prior;
pub mod query;
pub mod render;
pub mod replica;
pub mod uav;
pub mod ugv;
pub mod version;
pub mod viz;
pub mod wire;

pub use delta::{ApplyReport, Connection, DeltaBatch, DeltaOp, NodeUpdate};
pub use error::{DeltaError, MapError};
pub use map::{Edge, EdgeKind, SemanticMap};
pub use node::{Node, NodeKind, Position};
pub use prior::{PriorMapError, parse_prior_map, read_prior_map_file, write_prior_map};
pub use query::{ClosestPair, Connectivity, Path};
pub use replica::{MapReplica, Receipt};
pub use wire::{MapMessage, MapSnapshot, WireError};
