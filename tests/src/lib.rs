//! Cross-crate integration tests live in `tests/tests/`; this library holds shared fixtures.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The paper's triage mission (appendix "Real-World Multi-Robot Triage Mission").
pub const MISSION: &str = "I got reports of a chemical barrel near people around (45, 100) and terrain 1. Establish comms in a central northern location, map the area, and report findings. Use the Spot to map UAV-discovered regions.";
/// The paper's triage team.
pub const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `basestation` and `agent` binaries of this target folder, built first (a no-op when
/// they are up to date).
pub fn binaries() -> (PathBuf, PathBuf) {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    let cargo = option_env!("CARGO").unwrap_or("cargo");
    let status = Command::new(cargo)
        .args(["build", "-p", "basestation", "-p", "agent", "--bins"])
        .current_dir(repo())
        .status()
        .expect("running cargo build");
    assert!(status.success(), "building basestation and agent failed");
    let bin = |name: &str| dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    (bin("basestation"), bin("agent"))
}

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
