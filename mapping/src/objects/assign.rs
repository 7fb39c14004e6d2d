//! Assignment solvers for data association: the Hungarian method (rectangular, rows ≤
//! columns, forbidden pairs) and Murty's k-best assignments on top of it, plus the k best
//! combinations of independent per-cluster solution lists.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

/// A forbidden pair in a cost matrix.
pub const FORBIDDEN: f64 = f64::INFINITY;

/// Stand-in for a forbidden cost inside the solver (kept finite so potentials stay finite).
const BIG: f64 = 1e12;

/// The cheapest complete assignment of rows to distinct columns: `(cost, column of each
/// row)`, or `None` when every complete assignment uses a forbidden pair. Needs rows ≤
/// columns; costs may be negative; [`FORBIDDEN`] (or any non-finite cost) marks a pair that
/// must not be used.
pub fn hungarian(cost: &[Vec<f64>]) -> Option<(f64, Vec<usize>)> {
    let n = cost.len();
    if n == 0 {
        return Some((0.0, Vec::new()));
    }
    let m = cost[0].len();
    if m < n || cost.iter().any(|r| r.len() != m) {
        return None;
    }
    let a = |i: usize, j: usize| {
        let c = cost[i][j];
        if c.is_finite() { c } else { BIG }
    };
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = a(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut cols = vec![0usize; n];
    for j in 1..=m {
        if p[j] != 0 {
            cols[p[j] - 1] = j - 1;
        }
    }
    let mut total = 0.0;
    for (i, &j) in cols.iter().enumerate() {
        let c = cost[i][j];
        if !c.is_finite() {
            return None;
        }
        total += c;
    }
    Some((total, cols))
}

struct Node {
    cost: f64,
    cols: Vec<usize>,
    forced: Vec<Option<usize>>,
    forbidden: Vec<(usize, usize)>,
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
    // Min-heap on cost, ties by the assignment for determinism.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .cost
            .total_cmp(&self.cost)
            .then_with(|| other.cols.cmp(&self.cols))
    }
}

fn solve_constrained(
    cost: &[Vec<f64>],
    forced: &[Option<usize>],
    forbidden: &[(usize, usize)],
) -> Option<(f64, Vec<usize>)> {
    let mut c = cost.to_vec();
    for &(r, col) in forbidden {
        c[r][col] = FORBIDDEN;
    }
    for (r, f) in forced.iter().enumerate() {
        if let Some(col) = *f {
            for (j, v) in c[r].iter_mut().enumerate() {
                if j != col {
                    *v = FORBIDDEN;
                }
            }
            for (i, row) in c.iter_mut().enumerate() {
                if i != r {
                    row[col] = FORBIDDEN;
                }
            }
        }
    }
    hungarian(&c)
}

/// Murty's algorithm: up to `k` cheapest distinct complete assignments, cheapest first.
pub fn murty(cost: &[Vec<f64>], k: usize) -> Vec<(f64, Vec<usize>)> {
    let n = cost.len();
    let mut out = Vec::new();
    if k == 0 {
        return out;
    }
    let Some((c0, cols0)) = hungarian(cost) else {
        return out;
    };
    let mut heap = BinaryHeap::new();
    heap.push(Node {
        cost: c0,
        cols: cols0,
        forced: vec![None; n],
        forbidden: Vec::new(),
    });
    while let Some(node) = heap.pop() {
        // Partition the node's space around its solution.
        let mut forced = node.forced.clone();
        for r in 0..n {
            if node.forced[r].is_some() {
                continue;
            }
            let mut forbidden = node.forbidden.clone();
            forbidden.push((r, node.cols[r]));
            if let Some((c, cols)) = solve_constrained(cost, &forced, &forbidden) {
                heap.push(Node {
                    cost: c,
                    cols,
                    forced: forced.clone(),
                    forbidden,
                });
            }
            forced[r] = Some(node.cols[r]);
        }
        out.push((node.cost, node.cols));
        if out.len() >= k {
            break;
        }
    }
    out
}

/// The `k` cheapest ways to pick one entry from each list (lists sorted cheapest first,
/// none empty): index vectors with their summed cost, cheapest first.
pub fn k_best_combinations(lists: &[Vec<f64>], k: usize) -> Vec<(f64, Vec<usize>)> {
    #[derive(PartialEq)]
    struct State(f64, Vec<usize>, usize);
    impl Eq for State {}
    impl PartialOrd for State {
        fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
            Some(self.cmp(other))
        }
    }
    impl Ord for State {
        fn cmp(&self, other: &Self) -> Ordering {
            other
                .0
                .total_cmp(&self.0)
                .then_with(|| other.1.cmp(&self.1))
        }
    }
    let mut out = Vec::new();
    if k == 0 || lists.iter().any(Vec::is_empty) {
        return out;
    }
    let start = vec![0usize; lists.len()];
    let c0: f64 = lists.iter().map(|l| l[0]).sum();
    let mut heap = BinaryHeap::new();
    let mut seen = HashSet::new();
    seen.insert(start.clone());
    heap.push(State(c0, start, 0));
    while let Some(State(c, idx, from)) = heap.pop() {
        for q in from..lists.len() {
            if idx[q] + 1 < lists[q].len() {
                let mut next = idx.clone();
                next[q] += 1;
                if seen.insert(next.clone()) {
                    let nc = c - lists[q][idx[q]] + lists[q][next[q]];
                    heap.push(State(nc, next, q));
                }
            }
        }
        out.push((c, idx));
        if out.len() >= k {
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(cost: &[Vec<f64>]) -> Vec<f64> {
        fn rec(cost: &[Vec<f64>], r: usize, used: &mut Vec<bool>, acc: f64, out: &mut Vec<f64>) {
            if r == cost.len() {
                out.push(acc);
                return;
            }
            for j in 0..cost[r].len() {
                if !used[j] && cost[r][j].is_finite() {
                    used[j] = true;
                    rec(cost, r + 1, used, acc + cost[r][j], out);
                    used[j] = false;
                }
            }
        }
        let mut out = Vec::new();
        rec(cost, 0, &mut vec![false; cost[0].len()], 0.0, &mut out);
        out.sort_by(f64::total_cmp);
        out
    }

    #[test]
    fn murty_matches_brute_force() {
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f64 / (1u64 << 31) as f64
        };
        for _ in 0..40 {
            let n = 1 + (rnd() * 3.0) as usize;
            let m = n + (rnd() * 3.0) as usize;
            let cost: Vec<Vec<f64>> = (0..n)
                .map(|_| {
                    (0..m)
                        .map(|_| {
                            if rnd() < 0.2 {
                                FORBIDDEN
                            } else {
                                rnd() * 10.0 - 5.0
                            }
                        })
                        .collect()
                })
                .collect();
            let all = brute(&cost);
            let got = murty(&cost, 6);
            assert_eq!(got.len(), all.len().min(6));
            for (g, b) in got.iter().zip(&all) {
                assert!((g.0 - b).abs() < 1e-9, "{cost:?}: {got:?} vs {all:?}");
            }
        }
    }

    #[test]
    fn combinations_are_the_k_cheapest() {
        let lists = vec![vec![0.0, 1.0, 5.0], vec![0.0, 0.5], vec![2.0]];
        let got = k_best_combinations(&lists, 4);
        let costs: Vec<f64> = got.iter().map(|g| g.0).collect();
        assert_eq!(costs, vec![2.0, 2.5, 3.0, 3.5]);
    }
}
