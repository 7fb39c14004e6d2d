#![allow(clippy::needless_range_loop)]
//! Rust YOLOX vs the Python onnxruntime reference (tests/fixtures/yolox_reference.py) on the
//! same model with the same pre/post-processing: boxes within 2 px, scores within 0.01.

mod common;

use std::process::Command;

use models::{DetectOptions, SessionOptions, Yolox, imaging::load_image};

fn python_reference(
    model: &str,
    image: &str,
    classes: &str,
    labels: &str,
) -> Option<serde_json::Value> {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/yolox_reference.py"
    );
    let out = match Command::new("python3")
        .args([script, model, image, classes, labels])
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            eprintln!("SKIP: python3 not runnable: {e}");
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            return None;
        }
    };
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        if err.contains("ModuleNotFoundError") {
            eprintln!(
                "SKIP: Python reference needs onnxruntime, numpy and pillow (scripts/setup.sh): {err}"
            );
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            return None;
        }
        panic!("reference script failed: {err}");
    }
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

fn compare(image_rel: &str, labels: &[&str], min_count: usize) {
    let (Some(dir), Some(img_path)) = (common::shared("models/yolox"), common::shared(image_rel))
    else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let model = dir.join("yolox_nano.onnx");
    let classes = dir.join("coco_classes.txt");
    let Some(py) = python_reference(
        model.to_str().unwrap(),
        img_path.to_str().unwrap(),
        classes.to_str().unwrap(),
        &labels.join(","),
    ) else {
        return;
    };
    let mut y = Yolox::load(&model, &classes, &SessionOptions::default()).unwrap();
    let idx: Vec<usize> = labels.iter().map(|l| y.class_index(l).unwrap()).collect();
    let img = load_image(&img_path).unwrap();
    let rs = y
        .detect_classes(&img, &idx, &DetectOptions::default())
        .unwrap();
    let py = py.as_array().unwrap();
    eprintln!(
        "{image_rel}: rust {} detections, python {}",
        rs.len(),
        py.len()
    );
    assert!(rs.len() >= min_count);
    assert_eq!(rs.len(), py.len(), "detection counts differ");
    let mut max_box = 0f32;
    let mut max_score = 0f32;
    for p in py {
        let pb: Vec<f32> = p["box_xyxy"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        let ps = p["score"].as_f64().unwrap() as f32;
        let pc = p["class"].as_str().unwrap();
        // Match by class and best box agreement.
        let best = rs
            .iter()
            .filter(|r| y.classes()[r.class] == pc)
            .map(|r| {
                (
                    r,
                    (0..4)
                        .map(|i| (r.box_xyxy[i] - pb[i]).abs())
                        .fold(0f32, f32::max),
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("python detection without a Rust counterpart");
        max_box = max_box.max(best.1);
        max_score = max_score.max((best.0.score - ps).abs());
    }
    eprintln!("max box difference {max_box:.4} px, max score difference {max_score:.6}");
    assert!(max_box <= 2.0, "boxes differ by {max_box} px");
    assert!(max_score <= 0.01, "scores differ by {max_score}");
}

#[test]
fn kitti_matches_python_onnxruntime() {
    compare("images/kitti_000008.png", &["car"], 6);
}

#[test]
fn tum_matches_python_onnxruntime() {
    compare(
        "rgbd/TUM_color.png",
        &["chair", "bottle", "diningtable", "tvmonitor", "cup"],
        3,
    );
}
