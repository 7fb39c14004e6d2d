//! `mapping bag-info` end to end: the real binary on the shared bags, on truncated and
//! corrupted copies (exit code 2, still a report), and on a zero-length file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn shared(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/bags")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("SKIP: real bag {} is missing", p.display());
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        None
    }
}

/// The `mapping` binary next to this test's binary (target/debug), built if missing.
fn mapping_bin() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.parent()?;
    let bin = dir.join(format!("mapping{}", std::env::consts::EXE_SUFFIX));
    if !bin.exists() {
        let cargo = option_env!("CARGO").unwrap_or("cargo");
        let _ = Command::new(cargo)
            .args(["build", "-p", "mapping", "--bin", "mapping"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status();
    }
    if bin.exists() {
        Some(bin)
    } else {
        eprintln!("SKIP: mapping binary not found at {}", bin.display());
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        None
    }
}

fn bag_info(bin: &Path, bag: &Path) -> (i32, serde_json::Value) {
    let out = Command::new(bin)
        .arg("bag-info")
        .arg(bag)
        .arg("--json")
        .output()
        .unwrap();
    let code = out.status.code().unwrap_or(-1);
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| {
        panic!(
            "exit {code}: not one JSON object ({e}): {text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (code, v)
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bags_cli_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn clean_bags_report_and_exit_0() {
    let Some(bin) = mapping_bin() else { return };
    for (name, msgs, dur) in [
        ("aces.mcap", 22123, 1365.520099),
        ("fr079.mcap", 14803, 1061.488527),
        ("kitti_00_000000-000005.mcap", 19, 0.5),
        ("nuscenes_one_sweep_six_cameras.mcap", 7, 0.043107),
    ] {
        let Some(p) = shared(name) else { continue };
        let (code, v) = bag_info(&bin, &p);
        assert_eq!(code, 0, "{name}: {v}");
        assert_eq!(v["errors"], serde_json::json!([]));
        let total: u64 = v["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["count"].as_u64().unwrap())
            .sum();
        assert_eq!(total, msgs);
        assert!(v["topics"][0]["name"].is_string() && v["topics"][0]["type"].is_string());
        assert!(
            (v["duration_s"].as_f64().unwrap() - dur).abs() < 1e-6,
            "{name}: {}",
            v["duration_s"]
        );
    }
}

#[test]
fn damaged_bags_report_and_exit_2() {
    let Some(bin) = mapping_bin() else { return };
    let Some(p) = shared("aces.mcap") else { return };
    let full = std::fs::read(&p).unwrap();
    let dir = temp_dir("damaged");
    // truncated
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 2 / 3]).unwrap();
    let (code, v) = bag_info(&bin, &cut);
    assert_eq!(code, 2, "{v}");
    assert!(
        v["topics"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t["name"] == "/scan" && t["count"].as_u64().unwrap() > 3000),
        "{v}"
    );
    assert!(
        v["errors"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e.as_str().unwrap().contains("offset")),
        "{v}"
    );
    // corrupted record lengths: a flipped byte in the first chunk's length field
    let mut bad = full.clone();
    bad[8 + 9 + 30] ^= 0x7f; // inside the header record or the first chunk header
    bad[full.len() / 2] ^= 0xff;
    let flip = dir.join("flip.mcap");
    std::fs::write(&flip, &bad).unwrap();
    let out = Command::new(&bin)
        .arg("bag-info")
        .arg(&flip)
        .output()
        .unwrap();
    assert!(
        matches!(out.status.code(), Some(0) | Some(2)),
        "no panic: {:?}",
        out.status
    );
    // zero-length
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let (code, v) = bag_info(&bin, &empty);
    assert_eq!(code, 2);
    assert!(v["errors"][0].as_str().unwrap().contains("empty"), "{v}");
    // text mode also exits 2 and lists the problems
    let out = Command::new(&bin)
        .arg("bag-info")
        .arg(&cut)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stdout).contains("Problems:"));
    std::fs::remove_dir_all(&dir).ok();
}
