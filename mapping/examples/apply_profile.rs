//! Applies 10,000 nodes and 9,999 connections to an empty map, 30 times, and prints the
//! elementary delta ops per second (for profiling the apply path with perf).

use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, SemanticMap};

fn main() {
    let n = 10_000;
    let nodes: Vec<Node> = (0..n)
        .map(|i| Node::region(format!("r{i}"), i as f64, (i % 97) as f64))
        .collect();
    let add = DeltaBatch::new("bench", 1, 1.0).with(DeltaOp::AddNodes(nodes));
    let connect = DeltaBatch::new("bench", 2, 2.0).with(DeltaOp::AddConnections(
        (1..n)
            .map(|i| Connection::new(format!("r{}", i - 1), format!("r{i}")))
            .collect(),
    ));
    let start = std::time::Instant::now();
    let rounds = 30;
    for _ in 0..rounds {
        let mut map = SemanticMap::new();
        map.apply(&add).unwrap();
        map.apply(&connect).unwrap();
        std::hint::black_box(&map);
    }
    let ops = (2 * n - 1) * rounds;
    println!("{:.0} ops/s", ops as f64 / start.elapsed().as_secs_f64());
}
