//! Shared fixtures for the mapping tests: the map contract's own (one copy, in
//! `semantic-map/tests/common`).
#![allow(unused_imports)]

#[path = "../../../semantic-map/tests/common/mod.rs"]
mod contract;

pub use contract::*;
