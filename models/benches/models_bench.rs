//! Latency of the YOLOX frame (pre + inference + post) and of MiniLM text embedding, on the
//! real models in ../shared/data. Skips (with a message) when the data or ONNX Runtime is
//! missing. Run: `cargo bench -p models --bench models_bench`.

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use models::{
    DetectOptions, MiniLmEmbedder, SessionOptions, TextEmbedder, Yolox, imaging::load_image,
};

fn shared(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("SKIP: {} is missing", p.display());
        None
    }
}

fn bench(c: &mut Criterion) {
    if let Err(e) = models::runtime::environment() {
        eprintln!("SKIP: {e}");
        return;
    }
    if let (Some(dir), Some(img)) = (shared("models/yolox"), shared("images/kitti_000008.png")) {
        let mut y = Yolox::from_dir(&dir, &SessionOptions::default()).unwrap();
        let img = load_image(&img).unwrap();
        let car = [y.class_index("car").unwrap()];
        let opts = DetectOptions::default();
        c.bench_function("yolox_frame_kitti_1242x375", |b| {
            b.iter(|| y.detect_classes(&img, &car, &opts).unwrap())
        });
        c.bench_function("yolox_preprocess_kitti", |b| {
            b.iter(|| y.preprocess(&img).unwrap())
        });
        let (data, lb) = y.preprocess(&img).unwrap();
        let raw = y.infer(data.clone()).unwrap();
        let mut wanted = vec![false; y.classes().len()];
        wanted[car[0]] = true;
        c.bench_function("yolox_postprocess_kitti", |b| {
            b.iter(|| {
                y.postprocess(&raw, &lb, (img.width(), img.height()), &wanted, &opts)
                    .unwrap()
            })
        });
        c.bench_function("yolox_inference_only", |b| {
            b.iter(|| y.infer(data.clone()).unwrap())
        });
    }
    if let Some(dir) = shared("models/minilm") {
        let mut e = MiniLmEmbedder::from_dir(&dir, &SessionOptions::default()).unwrap();
        c.bench_function("minilm_embed_1_label", |b| {
            b.iter(|| e.embed(&["parked car"]).unwrap())
        });
        let ten = [
            "car",
            "person",
            "chair",
            "bottle",
            "dining table",
            "traffic cone",
            "backpack",
            "fire extinguisher",
            "office chair",
            "potted plant",
        ];
        c.bench_function("minilm_embed_10_labels", |b| {
            b.iter(|| e.embed(&ten).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
