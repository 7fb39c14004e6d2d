//! 200×200 assignment, side by side with scipy's `linear_sum_assignment` on the same matrix
//! (run `bench/assignment.sh`, which also runs the Python side).

use std::hint::black_box;

use criterion::measurement::{Measurement, WallTime};
use criterion::{Criterion, criterion_group, criterion_main};
use mapping::assignment::solve;

#[path = "common/cpu_time.rs"]
mod cpu_time;
use cpu_time::ThreadCpuTime;

/// The same deterministic matrix the Python side builds: (i·7919 + j·104729) mod 1000.
pub fn matrix(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| ((i * 7919 + j * 104_729 + (i * j) % 97) % 1000) as f64)
                .collect()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    bench_with(c, "");
    let total = solve(&matrix(200)).unwrap().total;
    println!("200x200 optimum total: {total}");
}

fn bench_cpu(c: &mut Criterion<ThreadCpuTime>) {
    bench_with(c, "cpu_");
}

fn bench_with<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    for n in [50, 200] {
        let costs = matrix(n);
        c.bench_function(&format!("{prefix}assignment_{n}x{n}"), |b| {
            b.iter(|| black_box(solve(black_box(&costs)).unwrap()))
        });
    }
}

criterion_group!(benches, bench);
criterion_group! {
    name = cpu_benches;
    config = Criterion::default().with_measurement(ThreadCpuTime(WallTime));
    targets = bench_cpu
}
criterion_main!(benches, cpu_benches);
