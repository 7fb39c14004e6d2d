//! Linear assignment, solved exactly, for every part that pairs things: subtasks to robots
//! (the basestation's dispatch) and detections to tracks (the object tracker, which also
//! needs the k best assignments: [`murty`], [`k_best_combinations`]).
//!
//! The solver is the shortest-augmenting-path Hungarian method with potentials (the
//! Jonker–Volgenant family that scipy's `linear_sum_assignment` also uses), O(n²m), on
//! rectangular matrices in either orientation. `+∞` marks a forbidden pair (a robot lacking
//! the capability); NaN and `-∞` are errors, never a panic.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

use thiserror::Error;

/// A forbidden pair in a cost matrix.
pub const FORBIDDEN: f64 = f64::INFINITY;

/// Why a cost matrix could not be solved.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AssignmentError {
    /// Rows of different lengths.
    #[error("cost row {row} has {found} columns, expected {expected}")]
    Ragged {
        /// The row.
        row: usize,
        /// Its length.
        found: usize,
        /// The first row's length.
        expected: usize,
    },
    /// A NaN or −∞ cost.
    #[error("cost[{row}][{col}] is {value}; costs must be numbers or +inf (forbidden)")]
    BadCost {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// The value.
        value: f64,
    },
}

/// A solved assignment: for each row, its column (`None`: unassigned or only forbidden).
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Column of each row.
    pub row_to_col: Vec<Option<usize>>,
    /// Sum of the assigned (finite) costs.
    pub total: f64,
}

/// Minimum-cost assignment of rows to columns (each used at most once; as many pairs as
/// `min(rows, cols)` minus forbidden ones). Forbidden pairs (`+∞`) are never assigned.
pub fn solve(costs: &[Vec<f64>]) -> Result<Assignment, AssignmentError> {
    let rows = costs.len();
    let cols = costs.first().map_or(0, Vec::len);
    let mut finite_max: f64 = 0.0;
    for (r, row) in costs.iter().enumerate() {
        if row.len() != cols {
            return Err(AssignmentError::Ragged {
                row: r,
                found: row.len(),
                expected: cols,
            });
        }
        for (c, &x) in row.iter().enumerate() {
            if x.is_nan() || x == f64::NEG_INFINITY {
                return Err(AssignmentError::BadCost {
                    row: r,
                    col: c,
                    value: x,
                });
            }
            if x.is_finite() {
                finite_max = finite_max.max(x.abs());
            }
        }
    }
    if rows == 0 || cols == 0 {
        return Ok(Assignment {
            row_to_col: vec![None; rows],
            total: 0.0,
        });
    }
    // A forbidden pair costs more than any assignment of allowed pairs could. The solver
    // works on a flat row-major copy with n ≤ m (transposed when rows > cols).
    let big = (finite_max + 1.0) * (rows.max(cols) as f64 + 1.0) * 2.0;
    let transposed = rows > cols;
    let (n, m) = if transposed {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let mut flat = vec![0.0; n * m];
    for (r, row) in costs.iter().enumerate() {
        for (c, &x) in row.iter().enumerate() {
            let x = if x.is_finite() { x } else { big };
            let (i, j) = if transposed { (c, r) } else { (r, c) };
            flat[i * m + j] = x;
        }
    }
    let col_of_row = hungarian(n, m, &flat);
    let mut row_to_col = vec![None; rows];
    for (i, j) in col_of_row.into_iter().enumerate() {
        let (r, c) = if transposed { (j, i) } else { (i, j) };
        if costs[r][c].is_finite() {
            row_to_col[r] = Some(c);
        }
    }
    let total = row_to_col
        .iter()
        .enumerate()
        .filter_map(|(r, c)| c.map(|c| costs[r][c]))
        .sum();
    Ok(Assignment { row_to_col, total })
}

/// The cheapest complete assignment of rows to distinct columns: `(cost, column of each
/// row)`, or `None` when rows outnumber columns, the matrix is ragged or holds NaN/−∞, or
/// every complete assignment uses a forbidden pair ([`FORBIDDEN`]). Costs may be negative.
pub fn complete(cost: &[Vec<f64>]) -> Option<(f64, Vec<usize>)> {
    let cols = cost.first().map_or(0, Vec::len);
    if cost.len() > cols {
        return None;
    }
    let solved = solve(cost).ok()?;
    let row_to_col: Option<Vec<usize>> = solved.row_to_col.into_iter().collect();
    Some((solved.total, row_to_col?))
}

/// Shortest augmenting paths with dual potentials (Crouse, "On implementing 2D rectangular
/// assignment algorithms", 2016) for n ≤ m on a flat row-major `n × m` matrix of finite
/// costs: the column of each row. Each augmentation scans only the columns not yet on the
/// path, and the potentials are updated once per augmentation.
fn hungarian(n: usize, m: usize, cost: &[f64]) -> Vec<usize> {
    const FREE: usize = usize::MAX;
    /// Per-column state, kept together so the inner scan touches one cache line per column.
    #[derive(Clone, Copy)]
    struct Column {
        /// Dual potential.
        v: f64,
        /// Shortest reduced path length to this column in the current augmentation.
        shortest: f64,
        /// Row before this column on that path.
        path: usize,
        /// Row assigned to this column, or FREE.
        row: usize,
    }
    let mut u = vec![0.0; n];
    let mut col4row = vec![FREE; n];
    let mut cols = vec![
        Column {
            v: 0.0,
            shortest: f64::INFINITY,
            path: FREE,
            row: FREE,
        };
        m
    ];
    let mut remaining: Vec<usize> = Vec::with_capacity(m);
    let mut row_seen = vec![false; n];
    let mut col_seen = vec![false; m];
    for current in 0..n {
        for c in cols.iter_mut() {
            c.shortest = f64::INFINITY;
        }
        row_seen.fill(false);
        col_seen.fill(false);
        remaining.clear();
        remaining.extend((0..m).rev());
        let mut min_val = 0.0;
        let mut i = current;
        let sink = loop {
            row_seen[i] = true;
            let row = &cost[i * m..(i + 1) * m];
            let ui = u[i];
            let mut lowest = f64::INFINITY;
            let mut index = 0;
            debug_assert!(row.len() == m && cols.len() == m && remaining.iter().all(|&j| j < m));
            for (k, &j) in remaining.iter().enumerate() {
                // SAFETY: `remaining` only ever holds column indices 0..m (filled from 0..m,
                // then only shrunk by swap_remove), and both `row` and `cols` have length m.
                // Unchecked indexing here is what makes this scan as fast as scipy's C++.
                let (c, cost_ij) = unsafe { (cols.get_unchecked_mut(j), *row.get_unchecked(j)) };
                let reduced = min_val + cost_ij - ui - c.v;
                let mut shortest = c.shortest;
                if reduced < shortest {
                    c.path = i;
                    shortest = reduced;
                    c.shortest = reduced;
                }
                if shortest < lowest || (shortest == lowest && c.row == FREE) {
                    lowest = shortest;
                    index = k;
                }
            }
            min_val = lowest;
            let j = remaining.swap_remove(index);
            col_seen[j] = true;
            if cols[j].row == FREE {
                break j;
            }
            i = cols[j].row;
        };
        u[current] += min_val;
        for r in 0..n {
            if row_seen[r] && r != current {
                u[r] += min_val - cols[col4row[r]].shortest;
            }
        }
        for (c, seen) in cols.iter_mut().zip(&col_seen) {
            if *seen {
                c.v -= min_val - c.shortest;
            }
        }
        let mut j = sink;
        loop {
            let r = cols[j].path;
            cols[j].row = r;
            std::mem::swap(&mut col4row[r], &mut j);
            if r == current {
                break;
            }
        }
    }
    col4row
}

/// A subproblem of Murty's partition: its best assignment and the constraints that define it.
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
    complete(&c)
}

/// Murty's algorithm: up to `k` cheapest distinct complete assignments, cheapest first.
pub fn murty(cost: &[Vec<f64>], k: usize) -> Vec<(f64, Vec<usize>)> {
    let n = cost.len();
    let mut out = Vec::new();
    if k == 0 {
        return out;
    }
    let Some((c0, cols0)) = complete(cost) else {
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
