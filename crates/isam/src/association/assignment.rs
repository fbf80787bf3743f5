//! Minimum-cost assignment (linear sum assignment) of rows to columns, for data association
//! (paper V-A: each frame's measurements to landmarks, after Jonker and Volgenant \[16\]).
//!
//! Given an `n x m` cost matrix with n ≤ m, find distinct columns c(0), …, c(n−1) minimizing
//! Σ_i cost(i, c(i)). Entries may be `f64::INFINITY` (forbidden: outside the gate). This is the
//! shortest-augmenting-path algorithm with dual potentials u, v (reduced costs
//! cost(i, j) − u_i − v_j ≥ 0) that the Jonker-Volgenant method is built on: rows are added one at a
//! time and each is routed to a free column along a shortest alternating path by Dijkstra on the
//! reduced costs, O(n² m) in all. The result is exact (an optimal assignment), as tested against
//! brute force on random matrices.

use crate::error::{Error, Result};

/// The optimal assignment of the rows of `cost` (row-major, `rows x cols`, rows ≤ cols): the column
/// of each row, and the total cost. An error if the shape is wrong, an entry is NaN, or some row
/// cannot be assigned at finite cost (every completion uses a forbidden entry).
pub fn assign(cost: &[f64], rows: usize, cols: usize) -> Result<(Vec<usize>, f64)> {
    if cost.len() != rows * cols || rows > cols {
        return Err(Error::InvalidInput(format!(
            "assignment: a {rows} x {cols} problem needs rows <= cols and {} costs, got {}",
            rows * cols,
            cost.len()
        )));
    }
    if cost.iter().any(|c| c.is_nan() || *c == f64::NEG_INFINITY) {
        return Err(Error::InvalidInput("assignment: a cost is NaN or -inf".into()));
    }
    // columns no row can take (all forbidden) are dropped first: the search scans every column
    // once per augmentation, and a frame's cost matrix has a column per landmark of the map
    let open: Vec<usize> = (0..cols).filter(|&j| (0..rows).any(|i| cost[i * cols + j].is_finite())).collect();
    if open.len() < cols && open.len() >= rows {
        let compact: Vec<f64> = (0..rows).flat_map(|i| open.iter().map(move |&j| cost[i * cols + j])).collect();
        let (columns, total) = assign(&compact, rows, open.len())?;
        return Ok((columns.into_iter().map(|j| open[j]).collect(), total));
    }
    let at = |i: usize, j: usize| cost[i * cols + j];
    // 1-based potentials and matching as in the classic formulation: column 0 is a virtual start.
    let (mut u, mut v) = (vec![0.0f64; rows + 1], vec![0.0f64; cols + 1]);
    let mut row_of = vec![0usize; cols + 1]; // row_of[j] = row (1-based) matched to column j, 0 = free
    let mut way = vec![0usize; cols + 1];
    let mut min_to = vec![0.0f64; cols + 1];
    let mut used = vec![false; cols + 1];
    for i in 1..=rows {
        row_of[0] = i;
        let mut j0 = 0usize;
        min_to.iter_mut().for_each(|m| *m = f64::INFINITY);
        used.iter_mut().for_each(|u| *u = false);
        loop {
            used[j0] = true;
            let i0 = row_of[j0];
            let (mut delta, mut j1) = (f64::INFINITY, usize::MAX);
            for j in 1..=cols {
                if used[j] {
                    continue;
                }
                let reduced = at(i0 - 1, j - 1) - u[i0] - v[j];
                if reduced < min_to[j] {
                    min_to[j] = reduced;
                    way[j] = j0;
                }
                if min_to[j] < delta {
                    delta = min_to[j];
                    j1 = j;
                }
            }
            if j1 == usize::MAX || !delta.is_finite() {
                return Err(Error::InvalidInput(format!(
                    "assignment: row {} cannot be assigned at finite cost",
                    i - 1
                )));
            }
            for j in 0..=cols {
                if used[j] {
                    u[row_of[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if row_of[j0] == 0 {
                break;
            }
        }
        // augment along the path back to the virtual column
        loop {
            let j1 = way[j0];
            row_of[j0] = row_of[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut column = vec![0usize; rows];
    for j in 1..=cols {
        if row_of[j] > 0 {
            column[row_of[j] - 1] = j - 1;
        }
    }
    let total = column.iter().enumerate().map(|(i, &j)| at(i, j)).sum();
    Ok((column, total))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    /// The minimum over all injective maps rows -> columns, by enumeration.
    fn brute_force(cost: &[f64], rows: usize, cols: usize) -> f64 {
        fn go(cost: &[f64], rows: usize, cols: usize, i: usize, used: &mut Vec<bool>) -> f64 {
            if i == rows {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..cols {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[i * cols + j] + go(cost, rows, cols, i + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        go(cost, rows, cols, 0, &mut vec![false; cols])
    }

    #[test]
    fn optimal_on_random_rectangular_matrices_with_forbidden_entries() {
        let mut rng = Rng::new(3);
        for trial in 0..400 {
            let rows = 1 + rng.below(6);
            let cols = rows + rng.below(4);
            let forbid = if trial % 2 == 0 { 0.0 } else { 0.3 };
            let mut cost: Vec<f64> = (0..rows * cols)
                .map(|_| if rng.chance(forbid) { f64::INFINITY } else { rng.uniform(0.0, 10.0).round() / 2.0 })
                .collect();
            // keep a finite completion: the diagonal stays finite
            for i in 0..rows {
                if cost[i * cols + i].is_infinite() {
                    cost[i * cols + i] = 9.0;
                }
            }
            // and columns nobody may take, anywhere (dropped before the search)
            let extra = if trial % 3 == 0 { rng.below(3) } else { 0 };
            let wide = cols + extra;
            let mut padded = vec![f64::INFINITY; rows * wide];
            let shift = rng.below(extra + 1);
            for i in 0..rows {
                for j in 0..cols {
                    padded[i * wide + j + if j >= shift { extra } else { 0 }] = cost[i * cols + j];
                }
            }
            let (padded_column, padded_total) = assign(&padded, rows, wide).unwrap();
            assert!(padded_column.iter().all(|&j| (0..rows).any(|i| padded[i * wide + j].is_finite())), "a forbidden column taken");
            let (column, total) = assign(&cost, rows, cols).unwrap();
            assert!((padded_total - total).abs() < 1e-9, "trial {trial}: padded {padded_total} vs {total}");
            let mut seen = column.clone();
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(seen.len(), rows, "columns used twice: {column:?}");
            let want = brute_force(&cost, rows, cols);
            assert!((total - want).abs() < 1e-9, "trial {trial}: {total} vs brute force {want} ({rows}x{cols})");
        }
    }

    #[test]
    fn bad_shapes_and_infeasible_rows_are_errors() {
        assert!(assign(&[1.0, 2.0], 2, 1).is_err());
        assert!(assign(&[1.0], 1, 2).is_err());
        assert!(assign(&[f64::NAN, 1.0], 1, 2).is_err());
        let inf = f64::INFINITY;
        let e = assign(&[1.0, inf, 2.0, inf], 2, 2).unwrap_err();
        assert!(e.to_string().contains("row 1"), "{e}");
        assert_eq!(assign(&[], 0, 3).unwrap(), (vec![], 0.0));
    }
}
