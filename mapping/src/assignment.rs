//! Linear assignment, solved exactly: subtasks to robots (basestation), detections to tracks
//! (object tracking).
//!
//! The solver is the shortest-augmenting-path Hungarian method with potentials (the
//! Jonker–Volgenant family that scipy's `linear_sum_assignment` also uses), O(n²m), on
//! rectangular matrices in either orientation. `+∞` marks a forbidden pair (a robot lacking
//! the capability); NaN and `-∞` are errors, never a panic.

use thiserror::Error;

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
    // A forbidden pair costs more than any assignment of allowed pairs could.
    let big = (finite_max + 1.0) * (rows.max(cols) as f64 + 1.0) * 2.0;
    let cost = |r: usize, c: usize| {
        let x = costs[r][c];
        if x.is_finite() { x } else { big }
    };
    let transposed = rows > cols;
    let (n, m) = if transposed {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let at = |i: usize, j: usize| if transposed { cost(j, i) } else { cost(i, j) };
    let col_of_row = hungarian(n, m, at);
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

/// Hungarian method for n ≤ m: the column of each of the n rows.
fn hungarian(n: usize, m: usize, cost: impl Fn(usize, usize) -> f64) -> Vec<usize> {
    let inf = f64::INFINITY;
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1]; // p[j]: row (1-based) in column j; 0 = free
    let mut way = vec![0usize; m + 1];
    let mut minv = vec![inf; m + 1];
    let mut used = vec![false; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        minv.iter_mut().for_each(|x| *x = inf);
        used.iter_mut().for_each(|x| *x = false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = cost(i0 - 1, j - 1) - u[i0] - v[j];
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
    let mut col_of_row = vec![0usize; n];
    for j in 1..=m {
        if p[j] != 0 {
            col_of_row[p[j] - 1] = j - 1;
        }
    }
    col_of_row
}
