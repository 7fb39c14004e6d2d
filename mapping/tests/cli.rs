//! The `mapping` command: `map-info` on good and bad files.

mod common;

use std::process::Command;

fn mapping() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mapping"))
}

#[test]
fn map_info_json_has_exactly_the_documented_keys() {
    let dir = std::env::temp_dir().join(format!("map-info-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("triage.json");
    std::fs::write(&file, common::TRIAGE_PRIOR).unwrap();
    let out = mapping()
        .args(["map-info", file.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        stdout.lines().count(),
        1,
        "exactly one JSON object: {stdout}"
    );
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    for (key, value) in [
        ("regions", serde_json::json!(5)),
        ("objects", serde_json::json!(0)),
        ("region_connections", serde_json::json!(4)),
        ("object_connections", serde_json::json!(0)),
        ("components", serde_json::json!(1)),
        ("robot_location", serde_json::json!("ground_1")),
    ] {
        assert_eq!(report[key], value, "{key}");
    }
}

#[test]
fn map_info_on_real_priors() {
    for (file, components) in [
        ("priors/perch.json", 1),
        ("priors/graph_1.json", 1),
        ("priors/outdoor_perch.json", 6),
    ] {
        let Some(path) = common::shared(file) else {
            continue;
        };
        let out = mapping()
            .args(["map-info", path.to_str().unwrap(), "--json"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{file}");
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["components"], components, "{file}");
    }
}

#[test]
fn map_info_on_a_bad_file_exits_1_with_the_error_on_stderr() {
    let dir = std::env::temp_dir().join(format!("map-info-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.json");
    std::fs::write(&file, r#"{"regions": [{"name": "a", "coords": [0, 0]}], "region_connections": [["a", "sidewalk_9"]]}"#).unwrap();
    let out = mapping()
        .args(["map-info", file.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("region_connections[0]: unknown node \"sidewalk_9\""),
        "{stderr}"
    );
    let missing = mapping()
        .args(["map-info", "/nonexistent/map.json"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/map.json: cannot read")
    );
}
