//! Determinism: the same seed gives byte-identical bags (library and CLI); another seed does
//! not.

use std::process::Command;

use behaviors::team::Platform;
use sim::{RecordOptions, WorldSpec};

fn rec(platform: Platform, seed: u64, path: &std::path::Path, secs: f64) -> Vec<u8> {
    let opts = RecordOptions {
        platform,
        duration: secs,
        seed,
        drift: 1.0,
    };
    sim::record(WorldSpec::builtin("yard").unwrap(), &opts, path).unwrap();
    std::fs::read(path).unwrap()
}

#[test]
fn same_seed_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    for (platform, secs) in [
        (Platform::Spot, 4.0),
        (Platform::Uav, 4.0),
        (Platform::Jackal, 1.5),
    ] {
        let a = rec(platform, 42, &dir.path().join("a.mcap"), secs);
        let b = rec(platform, 42, &dir.path().join("b.mcap"), secs);
        let c = rec(platform, 43, &dir.path().join("c.mcap"), secs);
        assert!(a.len() > 10_000);
        assert!(a == b, "{platform}: same seed, different bytes");
        assert!(a != c, "{platform}: another seed, same bytes");
    }
}

#[test]
fn cli_same_seed_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let p = dir.path().join(name);
        let st = Command::new(env!("CARGO_BIN_EXE_sim"))
            .args([
                "record",
                "--world",
                "yard",
                "--robot",
                "husky",
                "--duration",
                "1.5",
            ])
            .args(["--seed", "9", "--out", p.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        std::fs::read(p).unwrap()
    };
    assert!(run("x.mcap") == run("y.mcap"));
}
