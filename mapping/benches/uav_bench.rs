//! UAV mapping benchmarks: time per 1300×1300 mask (skeleton graph, the paper's node,
//! distance transform, thinning) and per footprint (rendering the 640×480 camera view,
//! segmenting it with the mask backend, the road graph and the delta batch), for both
//! variants. Uses the real SpaceNet mask from `../shared/data/aerial/` when present,
//! otherwise a synthetic road grid of the same size (said on stderr).
//! Run: `bench/uav_bench.sh` (release).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group};
use mapping::uav::mask_backend::decode_mask;
use mapping::uav::paper::furthest_road_pixel;
use mapping::uav::skeleton::{SkeletonParams, skeleton_graph};
use mapping::uav::{BinaryMask, FlightConfig, MaskEncoding, MaskSegmenter, Variant, fly};
use models::LabelMap;

fn ortho() -> (Vec<u8>, LabelMap) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/aerial/spacenet_vegas_road_mask.tif");
    let mut labels = match std::fs::read(&path) {
        Ok(bytes) => {
            decode_mask(&bytes, "mask", MaskEncoding::Binary { class: 1 }).expect("real mask")
        }
        Err(_) => {
            eprintln!(
                "uav_bench: {} is absent; using a synthetic 1300×1300 road grid",
                path.display()
            );
            let labels = (0..1300 * 1300)
                .map(|i| {
                    let (x, y) = (i % 1300, i / 1300);
                    ((x % 400) < 12 || (y % 350) < 12) as u16
                })
                .collect();
            LabelMap {
                width: 1300,
                height: 1300,
                labels,
                classes: vec![],
            }
        }
    };
    labels.classes = vec!["background".into(), "road".into()];
    let grey = labels
        .labels
        .iter()
        .map(|&l| if l == 1 { 200 } else { 80 })
        .collect();
    (grey, labels)
}

fn bench_mask(c: &mut Criterion) {
    let (_, labels) = ortho();
    let road = BinaryMask::from_labels(&labels, 1);
    let others = BinaryMask {
        data: road.data.iter().map(|b| !b).collect(),
        ..road.clone()
    };
    let mut g = c.benchmark_group("uav_mask_1300x1300");
    g.sample_size(10);
    g.bench_function("skeleton_graph", |b| {
        b.iter(|| black_box(skeleton_graph(&road, 0.3, &SkeletonParams::default())))
    });
    g.bench_function("paper_node", |b| {
        b.iter(|| black_box(furthest_road_pixel(&road, &others, 50)))
    });
    g.bench_function("thinning", |b| b.iter(|| black_box(road.thinned())));
    g.bench_function("distance_transform", |b| {
        b.iter(|| black_box(others.distance_to_set()))
    });
    g.finish();
}

/// `cargo bench` passes `--bench`; under `cargo test` the bench is a smoke run with a small
/// camera (debug builds render slowly).
fn smoke() -> bool {
    !std::env::args().any(|a| a == "--bench")
}

fn bench_flight(c: &mut Criterion) {
    let (grey, labels) = ortho();
    let camera = if smoke() {
        mapping::uav::Intrinsics::from_hfov(160, 120, 60.0).unwrap()
    } else {
        mapping::uav::Intrinsics::from_hfov(640, 480, 60.0).unwrap()
    };
    let mut g = c.benchmark_group("uav_flight_120m");
    g.sample_size(10);
    for (name, variant) in [("skeleton", Variant::Skeleton), ("paper", Variant::Paper)] {
        let mut cfg = FlightConfig::new(0.3, 120.0, variant);
        cfg.camera = camera;
        let mut seg = MaskSegmenter::new(labels.classes.clone()).unwrap();
        let r = fly(&grey, &labels, &cfg, &mut seg).unwrap();
        let n = r.footprints.len() as f64;
        let t = r.timings;
        eprintln!(
            "uav_bench {name}: {} footprints; per footprint: render {:.2} ms, segment {:.2} ms, graph {:.2} ms, delta {:.2} ms",
            r.footprints.len(),
            t.render_s / n * 1e3,
            t.segment_s / n * 1e3,
            t.graph_s / n * 1e3,
            t.delta_s / n * 1e3
        );
        g.bench_function(
            format!("{name}_whole_flight_{}_footprints", r.footprints.len()),
            |b| {
                b.iter(|| {
                    let mut seg = MaskSegmenter::new(labels.classes.clone()).unwrap();
                    black_box(fly(&grey, &labels, &cfg, &mut seg).unwrap())
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, bench_mask, bench_flight);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
