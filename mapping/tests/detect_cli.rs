//! `mapping detect`: the exact `--json` keys on real images (KITTI cars, TUM RGB-D chairs,
//! bottles and the table with 3D positions checked against the back-projected depth), and
//! bad input (empty labels, missing or undecodable files, missing models, bad intrinsics or
//! depth scale), each a clear error on stderr with exit code 1 (2 for usage errors).

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output};

use models::localize::DepthImage;
use serde_json::Value;

fn mapping(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mapping"))
        .args(args)
        .output()
        .expect("run mapping")
}

fn runtime_ok() -> bool {
    match models::runtime::environment() {
        Ok(_) => true,
        Err(e) => {
            eprintln!("SKIPPED: ONNX Runtime not available: {e}");
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            false
        }
    }
}

fn models_dir() -> Option<std::path::PathBuf> {
    common::shared("models/yolox/yolox_nano.onnx")?;
    common::shared("models/minilm/model_int8.onnx")?;
    common::shared("models")
}

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout.clone()).unwrap();
    assert_eq!(
        stdout.lines().count(),
        1,
        "exactly one JSON object: {stdout}"
    );
    serde_json::from_str(&stdout).unwrap()
}

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object().unwrap().keys().cloned().collect()
}

fn set(k: &[&str]) -> BTreeSet<String> {
    k.iter().map(|s| s.to_string()).collect()
}

#[test]
fn kitti_cars_with_the_exact_keys() {
    let (Some(img), Some(dir)) = (common::shared("images/kitti_000008.png"), models_dir()) else {
        return;
    };
    if !runtime_ok() {
        return;
    }
    let out = mapping(&[
        "detect",
        img.to_str().unwrap(),
        "--labels",
        "car",
        "--json",
        "--models-dir",
        dir.to_str().unwrap(),
    ]);
    let v = json_of(&out);
    assert_eq!(keys(&v), set(&["detections"]));
    let dets = v["detections"].as_array().unwrap();
    let strong = dets
        .iter()
        .filter(|d| d["score"].as_f64().unwrap() >= 0.4)
        .count();
    println!(
        "kitti_000008.png: {} cars, {strong} with score ≥ 0.4",
        dets.len()
    );
    assert!(strong >= 6, "{v}");
    for d in dets {
        assert_eq!(
            keys(d),
            set(&["label", "class", "score", "box_xyxy"]),
            "{d}"
        );
        assert_eq!(d["label"], "car");
        assert_eq!(d["class"], "car");
        let b: Vec<f64> = serde_json::from_value(d["box_xyxy"].clone()).unwrap();
        assert_eq!(b.len(), 4);
        assert!(b[0] < b[2] && b[1] < b[3] && b[0] >= 0.0 && b[2] <= 1242.0 && b[3] <= 375.0);
        assert!(
            d["score"].as_f64().unwrap() >= 0.35,
            "default --min-score 0.35"
        );
    }
    // Open vocabulary: "automobile" reaches the car class through MiniLM.
    let out = mapping(&[
        "detect",
        img.to_str().unwrap(),
        "--labels",
        "automobile,unicorn",
        "--json",
        "--min-score",
        "0.4",
        "--models-dir",
        dir.to_str().unwrap(),
    ]);
    let v = json_of(&out);
    let dets = v["detections"].as_array().unwrap();
    assert!(dets.len() >= 6, "{v}");
    assert!(
        dets.iter()
            .all(|d| d["label"] == "automobile" && d["class"] == "car")
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("not detectable") && stderr.contains("unicorn"),
        "{stderr}"
    );
}

#[test]
fn tum_rgbd_positions_match_the_depth() {
    let (Some(color), Some(depth), Some(dir)) = (
        common::shared("rgbd/TUM_color.png"),
        common::shared("rgbd/TUM_depth.png"),
        models_dir(),
    ) else {
        return;
    };
    if !runtime_ok() {
        return;
    }
    let out = mapping(&[
        "detect",
        color.to_str().unwrap(),
        "--labels",
        "chair,bottle,table",
        "--depth",
        depth.to_str().unwrap(),
        "--intrinsics",
        "525,525,319.5,239.5",
        "--depth-scale",
        "5000",
        "--min-score",
        "0.25",
        "--json",
        "--models-dir",
        dir.to_str().unwrap(),
    ]);
    let v = json_of(&out);
    assert_eq!(keys(&v), set(&["detections"]));
    let depth = DepthImage::load_png(Path::new(&depth), 1.0 / 5000.0).unwrap();
    let mut found = BTreeSet::new();
    for d in v["detections"].as_array().unwrap() {
        assert_eq!(
            keys(d),
            set(&["label", "class", "score", "box_xyxy", "position_camera"]),
            "{d}"
        );
        let label = d["label"].as_str().unwrap().to_string();
        let b: Vec<f64> = serde_json::from_value(d["box_xyxy"].clone()).unwrap();
        let p: [f64; 3] = serde_json::from_value(d["position_camera"].clone()).unwrap();
        // The point projects back into its box ...
        let (u, v) = (525.0 * p[0] / p[2] + 319.5, 525.0 * p[1] / p[2] + 239.5);
        assert!(
            u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3],
            "{label} at {p:?} projects to ({u:.0}, {v:.0}) outside {b:?}"
        );
        // ... and its depth is one the depth image has there (within 5 cm of some pixel
        // of the central part of the box, and no farther than the box median).
        let mut zs = Vec::new();
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        for y in (b[1] + 0.15 * h) as u32..(b[3] - 0.15 * h) as u32 {
            for x in (b[0] + 0.15 * w) as u32..(b[2] - 0.15 * w) as u32 {
                if let Some(z) = depth.at(x, y) {
                    zs.push(z as f64);
                }
            }
        }
        zs.sort_by(f64::total_cmp);
        let median = zs[zs.len() / 2];
        let close = zs.iter().filter(|z| (*z - p[2]).abs() < 0.05).count();
        println!(
            "{label:<7} score {:.2} position_camera ({:.2}, {:.2}, {:.2}) m, box depth median {median:.2} m, {close} px within 5 cm",
            d["score"].as_f64().unwrap(),
            p[0],
            p[1],
            p[2]
        );
        assert!(
            close >= 20,
            "{label}: only {close} depth pixels agree with z = {}",
            p[2]
        );
        assert!(
            p[2] <= median + 0.05,
            "{label}: z {} behind the box median {median}",
            p[2]
        );
        found.insert(label);
    }
    assert_eq!(found, set(&["chair", "bottle", "table"]));
}

#[test]
fn bad_input_is_a_clear_error() {
    let scratch = std::env::temp_dir().join(format!("detect-cli-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let garbage = scratch.join("garbage.png");
    std::fs::write(&garbage, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let empty_models = scratch.join("no-models");
    std::fs::create_dir_all(&empty_models).unwrap();
    let g = garbage.to_str().unwrap();
    let m = empty_models.to_str().unwrap();
    let missing = scratch.join("missing.png");
    let missing = missing.to_str().unwrap();
    let cases: Vec<(Vec<&str>, i32, Vec<&str>)> = vec![
        (vec![g, "--labels", " , ,"], 1, vec!["empty label set"]),
        (
            vec![missing, "--labels", "car"],
            1,
            vec!["missing.png", "could not be read"],
        ),
        (
            vec![g, "--labels", "car"],
            1,
            vec!["garbage.png", "could not be read or decoded"],
        ),
        (
            vec![g, "--labels", "car", "--min-score", "1.5"],
            1,
            vec!["min_score must be in 0..=1"],
        ),
        (
            vec![
                g,
                "--labels",
                "car",
                "--depth",
                g,
                "--intrinsics",
                "525,525,319.5",
            ],
            1,
            vec!["--intrinsics", "fx,fy,cx,cy"],
        ),
        (
            vec![
                g,
                "--labels",
                "car",
                "--depth",
                g,
                "--intrinsics",
                "1,1,1,1",
                "--depth-scale",
                "0",
            ],
            1,
            vec!["--depth-scale 0"],
        ),
        (
            vec![g, "--labels", "car", "--depth", g],
            2,
            vec!["--intrinsics"],
        ),
    ];
    for (args, code, wants) in cases {
        let mut all = vec!["detect"];
        all.extend(&args);
        let out = mapping(&all);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}: nothing on stdout");
        for want in wants {
            assert!(
                stderr.contains(want),
                "{args:?}: {stderr:?} should contain {want:?}"
            );
        }
    }
    // Missing models: the error names the path and how to get the model.
    if let Some(img) = common::shared("images/kitti_000008.png") {
        let out = mapping(&[
            "detect",
            img.to_str().unwrap(),
            "--labels",
            "car",
            "--models-dir",
            m,
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains("no-models/yolox"), "{stderr}");
        assert!(stderr.contains("not found"), "{stderr}");
        println!("missing model: {}", stderr.trim());
    }
}
