//! JPEG decoding as OpenCV/libjpeg-turbo does it: the six real 1600x900 nuScenes camera
//! JPEGs decode to exactly the pixels Pillow (libjpeg-turbo) gives, and YOLOX on them scores
//! like the Python onnxruntime reference that reads them with Pillow.

mod common;

use std::path::Path;
use std::process::Command;

use models::imaging::{decode_image, load_image};
use models::{DetectOptions, SessionOptions, Yolox};

/// Each `sensor_msgs/CompressedImage` JPEG payload in the file (by its CDR length prefix).
fn jpegs(bytes: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut i = 4;
    while let Some(off) = bytes[i..].windows(3).position(|w| w == [0xff, 0xd8, 0xff]) {
        let s = i + off;
        let n = u32::from_le_bytes(bytes[s - 4..s].try_into().unwrap()) as usize;
        if s + n <= bytes.len() && n > 4 && bytes[s + n - 2..s + n] == [0xff, 0xd9] {
            out.push(&bytes[s..s + n]);
            i = s + n;
        } else {
            i = s + 3;
        }
    }
    out
}

fn python_ok() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import PIL, numpy, onnxruntime"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("SKIP: python3 with pillow, numpy and onnxruntime (scripts/setup.sh) not found");
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: python3 with pillow, numpy and onnxruntime is required"
        );
    }
    ok
}

fn frames() -> Option<Vec<std::path::PathBuf>> {
    let bag = common::shared("bags/nuscenes_one_sweep_six_cameras.mcap")?;
    let bytes = std::fs::read(&bag).unwrap();
    let dir = std::env::temp_dir().join(format!("jpeg_vs_pillow_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files: Vec<_> = jpegs(&bytes)
        .iter()
        .enumerate()
        .map(|(k, j)| {
            let p = dir.join(format!("cam{k}.jpg"));
            std::fs::write(&p, j).unwrap();
            p
        })
        .collect();
    assert_eq!(files.len(), 6, "six camera JPEGs in {}", bag.display());
    Some(files)
}

#[test]
fn nuscenes_jpegs_decode_to_pillows_pixels() {
    let Some(files) = frames() else { return };
    if !python_ok() {
        return;
    }
    for f in &files {
        let ours = decode_image(&std::fs::read(f).unwrap(), f).unwrap();
        let out = Command::new("python3")
            .args([
                "-c",
                "import sys; from PIL import Image; sys.stdout.buffer.write(Image.open(sys.argv[1]).convert('RGB').tobytes())",
                f.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!((ours.width(), ours.height()), (1600, 900));
        let theirs = out.stdout;
        assert_eq!(theirs.len(), ours.as_raw().len());
        let diff = ours
            .as_raw()
            .iter()
            .zip(&theirs)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap_or(0);
        let differing = ours
            .as_raw()
            .iter()
            .zip(&theirs)
            .filter(|(a, b)| a != b)
            .count();
        eprintln!(
            "{}: max pixel difference to Pillow {diff}, {differing} values differ",
            f.display()
        );
        assert_eq!(diff, 0, "{} decodes unlike libjpeg-turbo", f.display());
    }
}

#[test]
fn yolox_scores_on_jpegs_match_the_python_reference() {
    let (Some(files), Some(dir)) = (frames(), common::shared("models/yolox")) else {
        return;
    };
    if !python_ok() || !common::runtime_ok() {
        return;
    }
    let model = dir.join("yolox_nano.onnx");
    let classes = dir.join("coco_classes.txt");
    let labels = ["car", "person", "truck", "bus", "bench", "bicycle"];
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/yolox_reference.py");
    let mut y = Yolox::load(&model, &classes, &SessionOptions::default()).unwrap();
    let idx: Vec<usize> = labels.iter().map(|l| y.class_index(l).unwrap()).collect();
    let opts = DetectOptions {
        min_score: 0.1,
        ..DetectOptions::default()
    };
    let mut compared = 0;
    let mut max_score = 0f32;
    for f in &files {
        let out = Command::new("python3")
            .arg(&script)
            .args([&model, f, &classes])
            .arg(labels.join(","))
            .args(["--min-score", "0.1"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let rs = y
            .detect_classes(&load_image(f).unwrap(), &idx, &opts)
            .unwrap();
        let py = py.as_array().unwrap();
        assert_eq!(
            rs.len(),
            py.len(),
            "{}: detection counts differ",
            f.display()
        );
        for p in py {
            let pb: Vec<f32> = p["box_xyxy"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap() as f32)
                .collect();
            let ps = p["score"].as_f64().unwrap() as f32;
            let best = rs
                .iter()
                .filter(|r| y.classes()[r.class] == p["class"].as_str().unwrap())
                .map(|r| {
                    (
                        r,
                        (0..4)
                            .map(|i| (r.box_xyxy[i] - pb[i]).abs())
                            .fold(0f32, f32::max),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a Python detection without a Rust counterpart");
            assert!(
                best.1 <= 0.01,
                "{}: boxes differ by {} px",
                f.display(),
                best.1
            );
            max_score = max_score.max((best.0.score - ps).abs());
            compared += 1;
        }
    }
    eprintln!("{compared} detections compared, max score difference {max_score:.7}");
    assert!(compared >= 5);
    assert!(max_score <= 1e-4, "scores differ by {max_score}");
}
