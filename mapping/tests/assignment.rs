//! The assignment solver against brute force, and on awkward inputs.

use mapping::assignment::{AssignmentError, solve};
use proptest::prelude::*;

/// Minimum total over all injective maps of the smaller side into the larger (forbidden = ∞).
fn brute_force(costs: &[Vec<f64>]) -> (usize, f64) {
    let rows = costs.len();
    let cols = costs.first().map_or(0, Vec::len);
    fn go(
        costs: &[Vec<f64>],
        r: usize,
        used: &mut Vec<bool>,
        pairs: usize,
        total: f64,
        best: &mut (usize, f64),
    ) {
        if r == costs.len() {
            if pairs > best.0 || pairs == best.0 && total < best.1 - 1e-9 {
                *best = (pairs, total);
            }
            return;
        }
        // Row r unassigned.
        go(costs, r + 1, used, pairs, total, best);
        for c in 0..used.len() {
            if !used[c] && costs[r][c].is_finite() {
                used[c] = true;
                go(costs, r + 1, used, pairs + 1, total + costs[r][c], best);
                used[c] = false;
            }
        }
    }
    let mut best = (0, 0.0);
    go(costs, 0, &mut vec![false; cols], 0, 0.0, &mut best);
    let _ = rows;
    best
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]
    #[test]
    fn matches_brute_force(rows in 0usize..6, cols in 0usize..6, seed in prop::collection::vec((0u32..100, 0u8..8), 36)) {
        let costs: Vec<Vec<f64>> = (0..rows)
            .map(|r| (0..cols).map(|c| {
                let (x, f) = seed[r * 6 + c];
                if f == 0 { f64::INFINITY } else { x as f64 }
            }).collect())
            .collect();
        let solved = solve(&costs).unwrap();
        let pairs = solved.row_to_col.iter().flatten().count();
        let (best_pairs, best_total) = brute_force(&costs);
        prop_assert_eq!(pairs, best_pairs, "as many pairs as possible");
        prop_assert!((solved.total - best_total).abs() < 1e-6, "total {} vs optimum {}", solved.total, best_total);
        let mut cols_used: Vec<usize> = solved.row_to_col.iter().flatten().copied().collect();
        cols_used.sort();
        cols_used.dedup();
        prop_assert_eq!(cols_used.len(), pairs, "each column once");
    }
}

#[test]
fn bad_costs_are_errors_not_panics() {
    assert!(matches!(
        solve(&[vec![1.0, f64::NAN]]),
        Err(AssignmentError::BadCost { row: 0, col: 1, .. })
    ));
    assert!(matches!(
        solve(&[vec![1.0], vec![1.0, 2.0]]),
        Err(AssignmentError::Ragged { row: 1, .. })
    ));
    assert!(solve(&[vec![f64::NEG_INFINITY]]).is_err());
    assert_eq!(solve(&[]).unwrap().row_to_col, Vec::<Option<usize>>::new());
    // More rows than columns (more robots than subtasks): idle rows stay unassigned.
    let solved = solve(&[vec![5.0], vec![1.0], vec![3.0]]).unwrap();
    assert_eq!(solved.row_to_col, vec![None, Some(0), None]);
    // Only forbidden pairs: nothing assigned.
    assert_eq!(
        solve(&[vec![f64::INFINITY]]).unwrap().row_to_col,
        vec![None]
    );
}
