//! Shared helpers for the integration tests: locating ../shared/data and skipping loudly.
#![allow(dead_code)]

use std::path::PathBuf;

/// Path of `../shared/data/<rel>` relative to the workspace, or `None` (with a loud message
/// naming the missing path) when it is absent.
pub fn shared(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "SKIP: test data {} is missing (../shared/data not laid out here)",
            p.display()
        );
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        None
    }
}

/// Whether ONNX Runtime can be loaded; prints why not when it cannot.
pub fn runtime_ok() -> bool {
    match models::runtime::environment() {
        Ok(_) => true,
        Err(e) => {
            eprintln!("SKIP: {e}");
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            false
        }
    }
}

/// A scratch folder under target/ for generated fixtures.
pub fn scratch(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::create_dir_all(&p).expect("create scratch dir");
    p
}
