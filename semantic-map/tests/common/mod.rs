//! Shared fixtures for the map-contract tests (the mapping tests use them too).
#![allow(dead_code)]

use std::path::PathBuf;

use semantic_map::{SemanticMap, parse_prior_map};

/// The paper's triage-mission prior map (appendix, condensed form).
pub const TRIAGE_PRIOR: &str = r#"{
  "regions": [
    {"name": "ground_1", "coords": [0, 0]},
    {"name": "ground_2", "coords": [0, 20]},
    {"name": "ground_3", "coords": [0, 45]},
    {"name": "terrain_1", "coords": [20, -20], "description": "in rough terrain"},
    {"name": "terrain_2", "coords": [6, -35]}
  ],
  "objects": [],
  "region_connections": [
    ["ground_1", "terrain_1"],
    ["terrain_1", "terrain_2"],
    ["ground_1", "ground_2"],
    ["ground_2", "ground_3"]
  ],
  "object_connections": [],
  "init_location": "ground_1"
}"#;

/// The triage prior as a map.
pub fn triage() -> SemanticMap {
    parse_prior_map(TRIAGE_PRIOR).expect("the paper's prior map parses")
}

/// A file in `../shared/data`, or `None` (printing a loud SKIPPED line naming the path).
/// With `SPINE_REQUIRE_DATA=1` (CI) a missing file fails the test instead.
pub fn shared(relative: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative);
    if path.exists() {
        return Some(path);
    }
    assert!(
        std::env::var("SPINE_REQUIRE_DATA").as_deref() != Ok("1"),
        "real data not found at {} (SPINE_REQUIRE_DATA=1)",
        path.display()
    );
    eprintln!("SKIPPED: real data not found at {}", path.display());
    None
}
