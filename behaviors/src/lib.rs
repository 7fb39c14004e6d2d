//! The behavior catalog shared by planner and agent: typed calls with grounding and capability
//! arguments, parsed from and printed as the paper's call strings ([`call`]); the catalog's
//! signatures, docstrings and required capabilities ([`catalog`]); preconditions checked
//! against a map with planner-ready feedback ([`precondition`]); outcomes ([`outcome`]); and
//! the robots they talk about ([`team`]).

pub mod call;
pub mod catalog;
pub mod outcome;
pub mod precondition;
pub mod team;

pub use call::{BehaviorCall, ParseError, RobotSelector};
pub use catalog::{BehaviorSpec, catalog, render_behaviors};
pub use outcome::{FailureReason, Outcome};
pub use precondition::{Infeasible, check};
pub use team::{Capability, Platform, Robot};
