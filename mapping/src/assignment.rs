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
