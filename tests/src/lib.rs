//! Cross-crate integration tests live in `tests/tests/`; this library holds shared fixtures.

use std::path::PathBuf;

/// The `../shared/data` folder beside the checkout, if present. Tests that need real data call
/// this and skip, loudly naming the missing path, when it returns `None`.
pub fn shared_data(relative: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("SKIPPED: real data not found at {}", path.display());
        None
    }
}
