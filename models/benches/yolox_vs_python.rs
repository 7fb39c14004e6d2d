//! Side-by-side YOLOX frame latency (pre + inference + post on kitti_000008.png): this crate
//! against Python onnxruntime running the same pipeline (tests/fixtures/yolox_reference.py),
//! interleaved in rounds so machine load hits both alike.
//! Run: `cargo bench -p models --bench yolox_vs_python` (env ROUNDS, FRAMES).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use models::{DetectOptions, SessionOptions, Yolox, imaging::load_image};

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("../../shared/data/models/yolox");
    let img_path = root.join("../../shared/data/images/kitti_000008.png");
    if !dir.exists() || !img_path.exists() {
        eprintln!(
            "SKIP: {} or {} is missing",
            dir.display(),
            img_path.display()
        );
        return;
    }
    if let Err(e) = models::runtime::environment() {
        eprintln!("SKIP: {e}");
        return;
    }
    let rounds: usize = std::env::var("ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let frames: usize = std::env::var("FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    let mut y = Yolox::from_dir(&dir, &SessionOptions::default()).unwrap();
    let img = load_image(&img_path).unwrap();
    let car = [y.class_index("car").unwrap()];
    let opts = DetectOptions::default();
    for _ in 0..5 {
        y.detect_classes(&img, &car, &opts).unwrap();
    }
    let script = root.join("tests/fixtures/yolox_reference.py");
    let (mut best_rs, mut best_py) = (f64::MAX, f64::MAX);
    println!("round  rust_ms  python_ms  ratio");
    for r in 0..rounds {
        let t = Instant::now();
        for _ in 0..frames {
            std::hint::black_box(y.detect_classes(&img, &car, &opts).unwrap());
        }
        let rs = t.elapsed().as_secs_f64() * 1000.0 / frames as f64;
        let out = Command::new("python3")
            .arg(&script)
            .arg(dir.join("yolox_nano.onnx"))
            .arg(&img_path)
            .arg(dir.join("coco_classes.txt"))
            .arg("car")
            .args(["--bench", &frames.to_string()])
            .output();
        let py = match out {
            Ok(o) if o.status.success() => {
                let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
                v["mean_ms"].as_f64().unwrap()
            }
            Ok(o) => {
                eprintln!("SKIP python: {}", String::from_utf8_lossy(&o.stderr));
                f64::NAN
            }
            Err(e) => {
                eprintln!("SKIP python: {e}");
                f64::NAN
            }
        };
        best_rs = best_rs.min(rs);
        best_py = best_py.min(py);
        println!("{r:>5}  {rs:>7.2}  {py:>9.2}  {:>5.2}", rs / py);
    }
    println!(
        "best   {best_rs:>7.2}  {best_py:>9.2}  {:>5.2}",
        best_rs / best_py
    );
}
