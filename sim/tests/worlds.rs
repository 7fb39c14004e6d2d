//! World files: the built-ins load, and every bad world is rejected with the offending entry
//! named (never a panic), through the library and the `sim` binary.

use std::process::Command;

use serde_json::{Value, json};
use sim::{SimError, TerrainClass, WorldSpec};

fn base() -> Value {
    json!({
        "name": "t",
        "description": "test",
        "bounds": [[0, 0], [40, 40]],
        "cell_size": 0.5,
        "terrain": [
            {"name": "road_a", "class": "road", "polygon": [[0, 0], [40, 0], [40, 4], [0, 4]]},
            {"name": "house", "class": "building", "height": 5.0, "polygon": [[10, 10], [20, 10], [20, 20], [10, 20]]}
        ],
        "objects": [
            {"name": "barrel_1", "label": "chemical barrel", "position": [30, 30], "size": [0.6, 0.6, 0.9]}
        ],
        "hazards": [],
        "start": {"position": [2, 2], "yaw": 0.0}
    })
}

fn load(v: &Value) -> Result<WorldSpec, SimError> {
    WorldSpec::from_json(&v.to_string(), "test.json")
}

#[test]
fn builtin_worlds_have_road_rough_buildings_the_mission_objects_and_a_hazard() {
    let names: Vec<String> = sim::builtin_worlds().into_iter().map(|(n, _)| n).collect();
    assert!(names.contains(&"triage_park".to_string()) && names.contains(&"yard".to_string()));
    for name in &names {
        let w = WorldSpec::builtin(name).unwrap();
        let classes: Vec<TerrainClass> = w.areas.iter().map(|a| a.class).collect();
        for c in [
            TerrainClass::Road,
            TerrainClass::Rough,
            TerrainClass::Building,
        ] {
            assert!(classes.contains(&c), "{name} lacks {c}");
        }
        let labels = w.labels();
        for l in ["car", "person", "chemical barrel"] {
            assert!(labels.iter().any(|x| x == l), "{name} lacks a {l}");
        }
        assert!(!w.hazards.is_empty(), "{name} has no dynamic hazard");
    }
    // The triage park matches the paper's prior map.
    let w = WorldSpec::builtin("triage_park").unwrap();
    assert_eq!(
        w.terrain_at(20.0, -20.0),
        Some(TerrainClass::Rough),
        "terrain_1"
    );
    assert_eq!(
        w.terrain_at(6.0, -35.0),
        Some(TerrainClass::Rough),
        "terrain_2"
    );
    for (x, y) in [(0.0, 0.0), (0.0, 20.0), (0.0, 45.0)] {
        assert_eq!(
            w.terrain_at(x, y),
            Some(TerrainClass::Road),
            "ground at ({x}, {y})"
        );
    }
    let barrel = w.object("chemical_barrel_1").unwrap();
    assert!((barrel.position[0] - 45.0).hypot(barrel.position[1] - 100.0) < 5.0);
    assert_eq!(barrel.attributes["condition"], "leaking");
}

#[test]
fn bad_worlds_are_rejected_naming_the_entry() {
    type Edit = fn(&mut Value);
    let cases: Vec<(&str, Edit, &[&str])> = vec![
        (
            "overlapping polygons",
            |v| {
                v["terrain"].as_array_mut().unwrap().push(json!(
                    {"name": "lawn", "class": "grass", "polygon": [[15, 15], [25, 15], [25, 25], [15, 25]]}))
            },
            &["terrain[2] \"lawn\"", "overlaps terrain[1] \"house\""],
        ),
        (
            "polygon inside another",
            |v| {
                v["terrain"].as_array_mut().unwrap().push(json!(
                    {"name": "yard_1", "class": "grass", "polygon": [[12, 12], [14, 12], [14, 14], [12, 14]]}))
            },
            &["terrain[2] \"yard_1\"", "overlaps"],
        ),
        (
            "identical polygons",
            |v| {
                v["terrain"].as_array_mut().unwrap().push(json!(
                    {"name": "dup", "class": "road", "polygon": [[0, 0], [40, 0], [40, 4], [0, 4]]}))
            },
            &["terrain[2] \"dup\"", "overlaps terrain[0] \"road_a\""],
        ),
        (
            "self-intersecting polygon",
            |v| v["terrain"][1]["polygon"] = json!([[10, 10], [20, 20], [20, 10], [10, 20]]),
            &["terrain[1] \"house\"", "not simple"],
        ),
        (
            "two vertices",
            |v| v["terrain"][0]["polygon"] = json!([[0, 0], [40, 0]]),
            &["terrain[0] \"road_a\"", "at least 3 vertices"],
        ),
        (
            "zero area",
            |v| v["terrain"][0]["polygon"] = json!([[0, 0], [10, 0], [20, 0]]),
            &["terrain[0] \"road_a\"", "zero area"],
        ),
        (
            "vertex outside the bounds",
            |v| v["terrain"][0]["polygon"] = json!([[0, 0], [45, 0], [40, 4], [0, 4]]),
            &[
                "terrain[0] \"road_a\"",
                "vertex 1",
                "outside the world bounds",
            ],
        ),
        (
            "unknown terrain class",
            |v| v["terrain"][0]["class"] = json!("lava"),
            &["terrain[0] \"road_a\"", "unknown terrain class \"lava\""],
        ),
        (
            "building without height",
            |v| {
                v["terrain"][1].as_object_mut().unwrap().remove("height");
            },
            &["terrain[1] \"house\"", "needs a height"],
        ),
        (
            "negative building height",
            |v| v["terrain"][1]["height"] = json!(-3.0),
            &["terrain[1] \"house\"", "height"],
        ),
        (
            "object inside a building",
            |v| v["objects"][0]["position"] = json!([15, 15]),
            &[
                "objects[0] \"barrel_1\"",
                "inside building terrain[1] \"house\"",
            ],
        ),
        (
            "object straddling a wall",
            |v| {
                v["objects"][0]["position"] = json!([9.8, 15]);
                v["objects"][0]["size"] = json!([1.0, 1.0, 1.0]);
            },
            &["objects[0] \"barrel_1\"", "inside building"],
        ),
        (
            "object outside the bounds",
            |v| v["objects"][0]["position"] = json!([50, 30]),
            &["objects[0] \"barrel_1\"", "inside the world bounds"],
        ),
        (
            "object with zero size",
            |v| v["objects"][0]["size"] = json!([0.6, 0.0, 0.9]),
            &["objects[0] \"barrel_1\"", "size"],
        ),
        (
            "object name with a space",
            |v| v["objects"][0]["name"] = json!("bad name"),
            &["objects[0] \"bad name\""],
        ),
        (
            "duplicate names",
            |v| v["objects"][0]["name"] = json!("house"),
            &[
                "objects[0] \"house\"",
                "already used by terrain[1] \"house\"",
            ],
        ),
        (
            "hazard ending before it starts",
            |v| {
                v["hazards"] = json!([{"name": "debris", "polygon": [[30, 0], [32, 0], [32, 4], [30, 4]],
                    "height": 1.0, "from": 20.0, "until": 5.0}])
            },
            &["hazards[0] \"debris\"", "until"],
        ),
        (
            "start inside a building",
            |v| v["start"]["position"] = json!([15, 15]),
            &["start", "building"],
        ),
        (
            "start inside an object",
            |v| v["start"]["position"] = json!([30, 30]),
            &["start", "object \"barrel_1\""],
        ),
        (
            "tour point outside",
            |v| v["tour"] = json!([[5, 5], [100, 5]]),
            &["tour[1]", "outside"],
        ),
        (
            "tour for an unknown platform",
            |v| v["tours"] = json!({"tank": [[5, 5]]}),
            &["tours.tank", "not a platform"],
        ),
        (
            "inverted bounds",
            |v| v["bounds"] = json!([[40, 40], [0, 0]]),
            &["bounds"],
        ),
        (
            "bad default terrain",
            |v| v["default_terrain"] = json!("building"),
            &["default_terrain", "ground class"],
        ),
        (
            "unknown field",
            |v| v["terrain"][0]["colour"] = json!("red"),
            &["not a world file", "colour"],
        ),
    ];
    assert!(cases.len() >= 20);
    load(&base()).expect("the base world is valid");
    for (what, edit, needles) in cases {
        let mut v = base();
        edit(&mut v);
        let err = match load(&v) {
            Ok(_) => panic!("{what}: accepted"),
            Err(e) => e.to_string(),
        };
        for n in needles {
            assert!(
                err.contains(n),
                "{what}: error {err:?} does not mention {n:?}"
            );
        }
        assert!(err.starts_with("test.json:"), "{what}: {err}");
    }
    for text in ["", "{", "[]", "{\"name\": 3}", "null"] {
        let err = WorldSpec::from_json(text, "junk.json")
            .unwrap_err()
            .to_string();
        assert!(err.contains("junk.json: not a world file"), "{err}");
    }
    let err = WorldSpec::load("no_such_world").unwrap_err().to_string();
    assert!(
        err.contains("unknown world \"no_such_world\"") && err.contains("triage_park"),
        "{err}"
    );
}

#[test]
fn cli_lists_worlds_and_rejects_bad_files() {
    let exe = env!("CARGO_BIN_EXE_sim");
    let out = Command::new(exe).arg("worlds").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() >= 2);
    for l in &lines {
        let (name, desc) = l.split_once('\t').expect("name, tab, description");
        assert!(!name.is_empty() && !desc.is_empty());
    }
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    let mut v = base();
    v["terrain"][0]["class"] = json!("lava");
    std::fs::write(&bad, v.to_string()).unwrap();
    for args in [
        vec![
            "truth",
            "--world",
            bad.to_str().unwrap(),
            "--out",
            "/dev/null",
        ],
        vec![
            "record",
            "--world",
            bad.to_str().unwrap(),
            "--robot",
            "jackal",
            "--duration",
            "1",
            "--out",
            "/dev/null",
        ],
    ] {
        let out = Command::new(exe).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("terrain[0] \"road_a\": unknown terrain class \"lava\""),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = Command::new(exe)
        .args([
            "record",
            "--world",
            "yard",
            "--robot",
            "tank",
            "--duration",
            "1",
            "--out",
            "/dev/null",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown robot \"tank\""));
}
