//! Optimal assignment of subtasks to robots: the exact rectangular solver lives in
//! [`mapping::assignment`] (shared with the object tracker's data association).

pub use mapping::assignment::{Assignment, AssignmentError, solve};
