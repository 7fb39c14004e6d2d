//! Pairwise consistency of loop closures: the largest set of closures that all agree with
//! each other (a maximum clique of the "agrees with" graph), as in pairwise consistency
//! maximisation. A wrong closure (an alias of the place) rarely agrees with the right ones,
//! nor with other wrong ones of a different alias; the right closures of one revisit all
//! agree, so the largest set is theirs.

/// The largest set of items `0..n` that pairwise satisfy `agree` (symmetric; `agree(i, i)`
/// is not asked), sorted ascending. Exact (branch and bound over bit sets); among sets of
/// equal size, the one with the lowest first differing item. `n` is capped at 128 by the
/// caller's buffer; beyond that only the first 128 items are considered.
pub fn largest_consistent_set(n: usize, agree: impl Fn(usize, usize) -> bool) -> Vec<usize> {
    let n = n.min(128);
    let mut adj = vec![0u128; n];
    for i in 0..n {
        for j in i + 1..n {
            if agree(i, j) {
                adj[i] |= 1 << j;
                adj[j] |= 1 << i;
            }
        }
    }
    let all = if n == 128 {
        u128::MAX
    } else {
        (1u128 << n) - 1
    };
    let mut best = 0u128;
    grow(&adj, 0, all, &mut best);
    (0..n).filter(|&i| best & (1 << i) != 0).collect()
}

/// Extends clique `have` by members of `can` (each adjacent to all of `have`), keeping the
/// largest found in `best`.
fn grow(adj: &[u128], have: u128, mut can: u128, best: &mut u128) {
    if can == 0 {
        if have.count_ones() > best.count_ones() {
            *best = have;
        }
        return;
    }
    while can != 0 {
        // Even taking every candidate cannot beat the best: stop.
        if have.count_ones() + can.count_ones() <= best.count_ones() {
            return;
        }
        let v = can.trailing_zeros() as usize;
        can &= !(1 << v);
        grow(adj, have | (1 << v), can & adj[v], best);
    }
    if have.count_ones() > best.count_ones() {
        *best = have;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_agreeing_majority_wins_over_aliases() {
        // Offsets (m) of closures: five agree on 0.0, two aliases agree on 2.0, one on -3.
        let offsets: [f64; 8] = [0.0, 2.0, 0.05, -3.0, 0.02, 2.03, -0.04, 0.01];
        let set =
            largest_consistent_set(offsets.len(), |i, j| (offsets[i] - offsets[j]).abs() < 0.1);
        assert_eq!(set, vec![0, 2, 4, 6, 7]);
    }

    #[test]
    fn no_items_and_no_agreement() {
        assert!(largest_consistent_set(0, |_, _| true).is_empty());
        // Nothing agrees: a single closure is the largest set (the first).
        assert_eq!(largest_consistent_set(3, |_, _| false), vec![0]);
    }

    #[test]
    fn a_chain_is_not_a_clique() {
        // 0-1, 1-2, 2-3 agree but 0-2 does not: the largest set has two members.
        let set = largest_consistent_set(4, |i, j| i.abs_diff(j) == 1);
        assert_eq!(set.len(), 2);
    }
}
