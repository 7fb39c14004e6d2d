//! Tracker update with 100 live (confirmed) tracks: about 90 detections and 2 false
//! positives a frame, objects 2–4 m apart with some close pairs; the multiple-hypothesis
//! tracker (default config) against global nearest neighbour (`max_hypotheses = 1`), and the
//! object mapper's step on the 100 tracks. Run:
//! `cargo bench -p mapping --bench objects_tracker`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use mapping::objects::synth::Rng;
use mapping::objects::{
    AlwaysClear, MapperConfig, ObjectMapper, Observation, Tracker, TrackerConfig,
};
use semantic_map::{DeltaBatch, DeltaOp, Node, SemanticMap};

const LABELS: [&str; 4] = ["person", "chair", "car", "bottle"];

fn scene() -> Vec<(String, [f64; 3])> {
    let mut rng = Rng::new(42);
    (0..100)
        .map(|i| {
            let (gx, gy) = ((i % 10) as f64, (i / 10) as f64);
            let label = LABELS[i % LABELS.len()].to_string();
            let jitter = if i % 7 == 0 { 2.2 } else { rng.uniform() };
            (label, [gx * 3.0 + jitter, gy * 3.0 + rng.uniform(), 0.5])
        })
        .collect()
}

fn frames(scene: &[(String, [f64; 3])], n: usize, seed: u64) -> Vec<Vec<Observation>> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let mut f: Vec<Observation> = Vec::new();
            for (label, p) in scene {
                if rng.uniform() < 0.9 {
                    f.push(Observation {
                        label: label.clone(),
                        class: label.clone(),
                        score: 0.8,
                        point_in_map: p.map(|v| v + 0.1 * rng.normal()),
                        sigma: Some([0.1; 3]),
                    });
                }
            }
            for _ in 0..2 {
                f.push(Observation {
                    label: LABELS[(rng.uniform() * 4.0) as usize].into(),
                    class: String::new(),
                    score: 0.5,
                    point_in_map: [30.0 * rng.uniform(), 30.0 * rng.uniform(), 0.5],
                    sigma: Some([0.1; 3]),
                });
            }
            f
        })
        .collect()
}

fn warmed(config: TrackerConfig, frames: &[Vec<Observation>]) -> (Tracker, f64) {
    let labels: Vec<String> = LABELS.iter().map(|s| s.to_string()).collect();
    let mut t = Tracker::new(config, &labels).unwrap();
    let mut stamp = 0.0;
    for f in frames.iter().take(30) {
        stamp += 0.1;
        t.update(stamp, f).unwrap();
    }
    (t, stamp)
}

fn bench_tracker(c: &mut Criterion) {
    let scene = scene();
    let pool = frames(&scene, 256, 7);
    let obs_per_frame = pool.iter().map(Vec::len).sum::<usize>() as f64 / pool.len() as f64;
    let mut group = c.benchmark_group("tracker_update_100_live_tracks");
    for (name, config) in [
        ("mht_default", TrackerConfig::default()),
        (
            "gnn_1_hypothesis",
            TrackerConfig {
                max_hypotheses: 1,
                ..TrackerConfig::default()
            },
        ),
    ] {
        let (mut t, mut stamp) = warmed(config, &pool);
        eprintln!(
            "{name}: {} live confirmed tracks, {} tentative, {} hypotheses, {obs_per_frame:.1} observations/frame",
            t.tracks().len(),
            t.tentative().len(),
            t.hypothesis_count()
        );
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                stamp += 0.1;
                i += 1;
                black_box(t.update(stamp, &pool[i % pool.len()]).unwrap());
            })
        });
        eprintln!(
            "{name}: after the run {} confirmed tracks, {} hypotheses",
            t.tracks().len(),
            t.hypothesis_count()
        );
    }
    group.finish();

    // The object mapper's step on the 100 tracks (unchanged map; thresholds hold most back).
    let (mut t, mut stamp) = warmed(TrackerConfig::default(), &pool);
    let mut map = SemanticMap::new();
    let mut add = DeltaBatch::new("regions", 1, 0.0);
    add.ops.push(DeltaOp::AddNodes(
        (0..100)
            .map(|i| {
                Node::region(
                    format!("ground_{i}"),
                    (i % 10) as f64 * 3.0,
                    (i / 10) as f64 * 3.0,
                )
            })
            .collect(),
    ));
    map.apply(&add).unwrap();
    let mut mapper = ObjectMapper::new("jackal_1", 1, MapperConfig::default()).unwrap();
    let b = mapper
        .update(&map, &t.tracks(), stamp, &AlwaysClear)
        .unwrap()
        .unwrap();
    map.apply(&b).unwrap();
    // The mapper alone, on recorded track lists.
    let mut recorded = Vec::new();
    let mut t2 = t.clone();
    let mut s2 = stamp;
    for f in pool.iter().take(64) {
        s2 += 0.1;
        t2.update(s2, f).unwrap();
        recorded.push((s2, t2.tracks()));
    }
    let mut m2 = mapper.clone();
    let mut map2 = map.clone();
    let mut j = 0;
    let mut base = 0.0;
    c.bench_function("mapper_step_100_tracks", |b| {
        b.iter(|| {
            let (s, tracks) = &recorded[j % recorded.len()];
            j += 1;
            if j % recorded.len() == 0 {
                base += 10.0;
            }
            if let Some(batch) = m2.update(&map2, tracks, base + s, &AlwaysClear).unwrap() {
                map2.apply(&batch).unwrap();
            }
        })
    });
    let mut i = 0;
    c.bench_function("tracker_plus_mapper_step_100_tracks", |b| {
        b.iter(|| {
            stamp += 0.1;
            i += 1;
            t.update(stamp, &pool[i % pool.len()]).unwrap();
            if let Some(batch) = mapper
                .update(&map, &t.tracks(), stamp, &AlwaysClear)
                .unwrap()
            {
                map.apply(&batch).unwrap();
            }
        })
    });
}

criterion_group!(benches, bench_tracker);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
