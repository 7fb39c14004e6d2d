//! The map contract of SPINE-HT, shared by every robot and the basestation: region and object
//! nodes, the two edge kinds and robot locations ([`map`], [`node`]); the paper's update verbs
//! as atomic, mergeable delta batches and the merge rule ([`delta`]); a replica fed by several
//! robots' streams, with snapshots ([`replica`]); one node per physical object across robots
//! ([`same_object`]); the delta between two maps ([`diff`]);
//! prior-map JSON, which is also the map file format ([`prior`]); graph and spatial queries
//! ([`query`]); and the planner's text form of a map or batch ([`render`]).
//!
//! Pure data and algorithms: no I/O beyond reading and writing a map file, no network, no
//! perception. How a map travels (framing, versions) belongs to `protocol`; how it is built from
//! sensors belongs to `mapping`.

pub mod delta;
pub mod diff;
pub mod error;
mod index;
pub mod json_attrs;
pub mod map;
pub mod node;
pub mod prior;
pub mod query;
pub mod render;
pub mod replica;
pub mod same_object;
pub mod version;

pub use delta::{ApplyReport, Connection, DeltaBatch, DeltaOp, NodeUpdate};
pub use error::{DeltaError, MapError};
pub use map::{Edge, EdgeKind, SemanticMap};
pub use node::{Node, NodeKind, Position};
pub use prior::{PriorMapError, parse_prior_map, read_prior_map_file, write_prior_map};
pub use query::{ClosestPair, Connectivity, Path};
pub use replica::{MapReplica, MapSnapshot, Receipt};
pub use same_object::{ObjectMerge, SameObjectRule};
