//! The basestation: map aggregation, subtask generation, validation, assignment and
//! refinement (the paper's three stages). It runs no perception: only the common map and the
//! planner.

pub mod demo;
pub mod dispatch;
pub mod event_log;
pub mod live;
pub mod llm;
pub mod mission;
pub mod offline;
pub mod plan;
pub mod planner;
pub mod prompt;
pub mod report;
pub mod suite;
pub mod team;
pub mod validate;
