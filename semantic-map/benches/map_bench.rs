//! Benchmarks of the map contract: delta ops applied per second, shortest path and
//! nearest-region queries on a 10,000-region map, and encoded sizes (postcard, the body of
//! the protocol's wire messages, against JSON). Run: `cargo bench -p semantic-map` (or
//! `bench/map.sh`).
//!
//! The `apply` group runs twice: wall-clock time (`apply/…`) and this thread's CPU time
//! (`apply_cpu/…`, `CLOCK_THREAD_CPUTIME_ID`), which other processes on a shared machine do
//! not inflate.

use std::hint::black_box;

use criterion::measurement::{Measurement, WallTime};
use criterion::{BatchSize, Criterion, Throughput, criterion_group};
use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, NodeUpdate, SemanticMap};

#[path = "../../mapping/benches/common/cpu_time.rs"]
mod cpu_time;
use cpu_time::ThreadCpuTime;

const SIDE: usize = 100; // 100 × 100 = 10,000 regions

fn grid_name(i: usize, j: usize) -> String {
    format!("region_{i}_{j}")
}

/// A 4-connected grid of 10,000 regions, 2 m apart, with a little jitter.
fn grid_map() -> SemanticMap {
    let mut nodes = Vec::with_capacity(SIDE * SIDE);
    let mut connections = Vec::new();
    for i in 0..SIDE {
        for j in 0..SIDE {
            let jitter = ((i * 31 + j * 17) % 7) as f64 * 0.05;
            nodes.push(Node::region(
                grid_name(i, j),
                i as f64 * 2.0 + jitter,
                j as f64 * 2.0,
            ));
            if i + 1 < SIDE {
                connections.push(Connection::new(grid_name(i, j), grid_name(i + 1, j)));
            }
            if j + 1 < SIDE {
                connections.push(Connection::new(grid_name(i, j), grid_name(i, j + 1)));
            }
        }
    }
    let batch = DeltaBatch::new("bench", 1, 1.0)
        .with(DeltaOp::AddNodes(nodes))
        .with(DeltaOp::AddConnections(connections));
    let mut map = SemanticMap::new();
    map.apply(&batch).expect("grid applies");
    map
}

/// A typical object discovery as an agent sends it.
fn typical_batch() -> DeltaBatch {
    let mut person = Node::object("discovered_person_0", -3.2, 24.2);
    person.robot = Some("jackal_1".into());
    person.confidence = Some(0.87);
    person.first_seen = Some(1712.5);
    person.last_seen = Some(1712.5);
    person.description = Some("person lying on the ground".into());
    DeltaBatch::new("jackal_1", 42, 1712.5)
        .with(DeltaOp::AddNodes(vec![person]))
        .with(DeltaOp::AddConnections(vec![Connection::new(
            "discovered_person_0",
            "ground_2",
        )]))
        .with(DeltaOp::UpdateRobotLocation {
            robot: None,
            region: Some("ground_3".into()),
        })
}

fn bench_apply(c: &mut Criterion) {
    bench_apply_with(c, "apply");
}

fn bench_apply_cpu(c: &mut Criterion<ThreadCpuTime>) {
    bench_apply_with(c, "apply_cpu");
}

fn bench_apply_with<M: Measurement>(c: &mut Criterion<M>, group_name: &str) {
    let n = 10_000;
    let nodes: Vec<Node> = (0..n)
        .map(|i| Node::region(format!("r{i}"), i as f64, (i % 97) as f64))
        .collect();
    let add = DeltaBatch::new("bench", 1, 1.0).with(DeltaOp::AddNodes(nodes.clone()));
    let mut group = c.benchmark_group(group_name);
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("add_nodes_10k", |b| {
        b.iter_batched(
            SemanticMap::new,
            |mut map| {
                map.apply(black_box(&add)).unwrap();
                map
            },
            BatchSize::LargeInput,
        )
    });
    let mut base = SemanticMap::new();
    base.apply(&add).unwrap();
    let connect = DeltaBatch::new("bench", 2, 2.0).with(DeltaOp::AddConnections(
        (1..n)
            .map(|i| Connection::new(format!("r{}", i - 1), format!("r{i}")))
            .collect(),
    ));
    group.throughput(Throughput::Elements(n as u64 - 1));
    group.bench_function("add_connections_10k", |b| {
        b.iter_batched(
            || base.clone(),
            |mut map| {
                map.apply(black_box(&connect)).unwrap();
                map
            },
            BatchSize::LargeInput,
        )
    });
    let updates = DeltaBatch::new("bench", 2, 2.0).with(DeltaOp::UpdateNodeAttributes(
        (0..n)
            .map(|i| {
                let mut u = NodeUpdate {
                    name: format!("r{i}"),
                    ..Default::default()
                };
                u.attributes
                    .insert("visited".into(), Some(serde_json::json!(true)));
                u
            })
            .collect(),
    ));
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("update_node_attributes_10k", |b| {
        b.iter_batched(
            || base.clone(),
            |mut map| {
                map.apply(black_box(&updates)).unwrap();
                map
            },
            BatchSize::LargeInput,
        )
    });
    let moves: Vec<DeltaBatch> = (0..n as u64)
        .map(|i| {
            DeltaBatch::new("bench", i + 2, 2.0 + i as f64).with(DeltaOp::UpdateRobotLocation {
                robot: None,
                region: Some(format!("r{}", i % 100)),
            })
        })
        .collect();
    group.bench_function("update_robot_location_10k_batches", |b| {
        b.iter_batched(
            || base.clone(),
            |mut map| {
                for m in &moves {
                    map.apply(black_box(m)).unwrap();
                }
                map
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn bench_queries(c: &mut Criterion) {
    let map = grid_map();
    let pairs: Vec<(String, String)> = (0..64)
        .map(|k| {
            let a = grid_name((k * 37) % SIDE, (k * 11) % SIDE);
            let b = grid_name((k * 53 + 50) % SIDE, (k * 29 + 70) % SIDE);
            (a, b)
        })
        .collect();
    map.path_exists(&pairs[0].0, &pairs[0].1).unwrap(); // build the index once
    let mut group = c.benchmark_group("query_10k_regions");
    let mut k = 0;
    group.bench_function("shortest_path", |b| {
        b.iter(|| {
            k = (k + 1) % pairs.len();
            black_box(map.shortest_path(&pairs[k].0, &pairs[k].1).unwrap())
        })
    });
    // The far corners: the whole grid is searched.
    let (far_a, far_b) = (grid_name(0, 0), grid_name(SIDE - 1, SIDE - 1));
    group.bench_function("shortest_path_corner_to_corner", |b| {
        b.iter(|| black_box(map.shortest_path(&far_a, &far_b).unwrap()))
    });
    let mut q = 0u64;
    group.bench_function("nearest_region", |b| {
        b.iter(|| {
            q = q
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = (q >> 40) as f64 / (1u64 << 24) as f64 * 200.0;
            let y = ((q >> 16) & 0xffffff) as f64 / (1u64 << 24) as f64 * 200.0;
            black_box(map.nearest_region(x, y))
        })
    });
    group.bench_function("k_nearest_nodes_8", |b| {
        b.iter(|| black_box(map.k_nearest_nodes(101.3, 57.9, 8)))
    });
    group.bench_function("path_exists", |b| {
        b.iter(|| black_box(map.path_exists(&far_a, &far_b).unwrap()))
    });
    group.sample_size(20);
    group.bench_function("index_rebuild_after_change", |b| {
        b.iter_batched(
            || {
                let mut m = map.clone();
                let touch = DeltaBatch::new("bench", 2, 2.0)
                    .with(DeltaOp::AddNodes(vec![Node::region("extra", 1.0, 1.0)]));
                m.apply(&touch).unwrap();
                m
            },
            |m| black_box(m.path_exists(&far_a, &far_b).unwrap()),
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

/// The postcard body the protocol's messages carry (without its 2-byte header and envelope).
fn encode(batch: &DeltaBatch) -> Vec<u8> {
    postcard::to_allocvec(batch).unwrap()
}

fn bench_codec(c: &mut Criterion) {
    let batch = typical_batch();
    let bytes = encode(&batch);
    let mut group = c.benchmark_group("codec");
    group.bench_function("encode_typical_batch", |b| {
        b.iter(|| black_box(encode(black_box(&batch))))
    });
    group.bench_function("decode_typical_batch", |b| {
        b.iter(|| black_box(postcard::from_bytes::<DeltaBatch>(black_box(&bytes)).unwrap()))
    });
    group.finish();
}

/// Encoded sizes, printed as a table (criterion measures time, not bytes).
fn print_sizes() {
    let batch = typical_batch();
    let op = DeltaBatch {
        ops: vec![batch.ops[0].clone()],
        ..batch.clone()
    };
    println!("\nencoded sizes (bytes): postcard | JSON");
    for (name, b) in [
        ("one add_nodes op (1 node, all fields)", &op),
        (
            "typical batch (add_nodes + add_connections + update_robot_location)",
            &batch,
        ),
    ] {
        let json = serde_json::to_vec(b).unwrap().len();
        let wire_len = encode(b).len();
        println!(
            "  {name}: {wire_len} | {json} (postcard/JSON = {:.0}%)",
            100.0 * wire_len as f64 / json as f64
        );
    }
    let plain =
        DeltaBatch::new("jackal_1", 42, 1712.5).with(DeltaOp::AddNodes(vec![Node::object(
            "discovered_person_0",
            -3.2,
            24.2,
        )]));
    let json = serde_json::to_vec(&plain).unwrap().len();
    println!(
        "  paper-style add_nodes (name, type, coords only): {} | {json}",
        encode(&plain).len(),
    );
    let map = grid_map();
    let snap = postcard::to_allocvec(&semantic_map::MapSnapshot {
        seqs: Default::default(),
        map: map.clone(),
    })
    .unwrap();
    let prior = semantic_map::write_prior_map(&map).len();
    println!(
        "  10k-region grid: snapshot {} bytes | prior-map JSON {prior} bytes\n",
        snap.len()
    );
}

criterion_group!(benches, bench_apply, bench_queries, bench_codec);
criterion_group! {
    name = cpu_benches;
    config = Criterion::default().with_measurement(ThreadCpuTime(WallTime));
    targets = bench_apply_cpu
}

fn main() {
    print_sizes();
    benches();
    cpu_benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
}
