//! Variable orderings for the factorization (paper IV-A): block COLAMD over the variables.
//!
//! The pattern handed to COLAMD is the block pattern of A: one row per factor, one column per
//! variable, so the ordering works on blocks of variables as the paper prescribes (\[4\]). faer's COLAMD
//! does the work. Like iSAM 1.7's constrained COLAMD, the most recent pose can be kept last: the next
//! odometry row then only touches the bottom of R, and the last block column of the covariance
//! (paper V-B, eqs. 14-17) belongs to it.

use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;

/// An elimination order: `order[position] = variable` and `position[variable] = position`.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Ordering {
    /// Variable index at each position.
    pub order: Vec<usize>,
    /// Position of each variable index.
    pub position: Vec<usize>,
}

impl Ordering {
    /// The natural order 0..n.
    pub fn natural(n: usize) -> Ordering {
        Ordering { order: (0..n).collect(), position: (0..n).collect() }
    }
    /// From `order` (position -> variable); checks it is a permutation.
    pub fn from_order(order: Vec<usize>) -> Result<Ordering> {
        let n = order.len();
        let mut position = vec![usize::MAX; n];
        for (p, &v) in order.iter().enumerate() {
            if v >= n || position[v] != usize::MAX {
                return Err(Error::InvalidInput(format!("ordering is not a permutation (variable {v} at position {p})")));
            }
            position[v] = p;
        }
        Ok(Ordering { order, position })
    }
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.order.len()
    }
    /// Whether empty.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }
    /// Append a new variable at the end (paper III-B); returns its position.
    pub fn push(&mut self) -> usize {
        let v = self.order.len();
        self.order.push(v);
        self.position.push(v);
        v
    }
}

/// Block COLAMD over `num_variables` variables, from the variable indices of each factor.
/// `last` variables, if given, are placed at the end in the given order (constrained ordering).
pub fn colamd<'a>(
    num_variables: usize,
    factors: impl Iterator<Item = &'a [usize]> + Clone,
    last: &[usize],
) -> Result<Ordering> {
    let mut is_last = vec![false; num_variables];
    for &v in last {
        is_last[v] = true;
    }
    // Free variables get compact column numbers.
    let mut col_of = vec![usize::MAX; num_variables];
    let mut free = Vec::with_capacity(num_variables);
    for v in 0..num_variables {
        if !is_last[v] {
            col_of[v] = free.len();
            free.push(v);
        }
    }
    let ncols = free.len();
    // Column-major pattern: rows = factors.
    let mut counts = vec![0usize; ncols + 1];
    let mut nrows = 0usize;
    for vars in factors.clone() {
        let mut any = false;
        for &v in vars {
            if col_of[v] != usize::MAX {
                counts[col_of[v] + 1] += 1;
                any = true;
            }
        }
        if any {
            nrows += 1;
        }
    }
    for c in 0..ncols {
        counts[c + 1] += counts[c];
    }
    let col_ptr = counts.clone();
    let mut fill = counts;
    let mut row_idx = vec![0usize; col_ptr[ncols]];
    let mut row = 0usize;
    for vars in factors {
        let mut any = false;
        for &v in vars {
            let c = col_of[v];
            if c != usize::MAX {
                row_idx[fill[c]] = row;
                fill[c] += 1;
                any = true;
            }
        }
        if any {
            row += 1;
        }
    }
    // A factor touching a variable twice would give a duplicate row index; remove those.
    let mut clean_ptr = vec![0usize; ncols + 1];
    let mut clean_idx = Vec::with_capacity(row_idx.len());
    for c in 0..ncols {
        let seg = &mut row_idx[col_ptr[c]..col_ptr[c + 1]];
        seg.sort_unstable();
        let mut prev = usize::MAX;
        for &r in seg.iter() {
            if r != prev {
                clean_idx.push(r);
                prev = r;
            }
        }
        clean_ptr[c + 1] = clean_idx.len();
    }
    let mut order = Vec::with_capacity(num_variables);
    if ncols > 0 {
        let nrows = nrows.max(1);
        let pattern = SymbolicSparseColMatRef::new_checked(nrows, ncols, &clean_ptr, None, &clean_idx);
        let mut perm = vec![0usize; ncols];
        let mut perm_inv = vec![0usize; ncols];
        let req = faer::sparse::linalg::colamd::order_scratch::<usize>(nrows, ncols, clean_idx.len());
        let mut mem = MemBuffer::try_new(req)
            .map_err(|_| Error::Numerical("out of memory for the COLAMD ordering".into()))?;
        faer::sparse::linalg::colamd::order(
            &mut perm,
            &mut perm_inv,
            pattern,
            faer::sparse::linalg::colamd::Control::default(),
            MemStack::new(&mut mem),
        )
        .map_err(|e| Error::Numerical(format!("COLAMD failed: {e:?}")))?;
        order.extend(perm.iter().map(|&c| free[c]));
    }
    order.extend_from_slice(last);
    Ordering::from_order(order)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colamd_is_a_permutation_and_keeps_last() {
        // a chain with a loop closure and two landmarks
        let factors: Vec<Vec<usize>> = vec![vec![0], vec![0, 1], vec![1, 2], vec![2, 3], vec![3, 0], vec![1, 4], vec![3, 4], vec![2, 5]];
        let o = colamd(6, factors.iter().map(|f| f.as_slice()), &[3]).unwrap();
        assert_eq!(o.len(), 6);
        assert_eq!(*o.order.last().unwrap(), 3);
        for v in 0..6 {
            assert_eq!(o.order[o.position[v]], v);
        }
    }

    #[test]
    fn colamd_beats_a_bad_order_on_a_star() {
        // variable 0 connected to all others: eliminating it first fills everything
        let n = 30;
        let factors: Vec<Vec<usize>> = (1..n).map(|v| vec![0, v]).collect();
        let o = colamd(n, factors.iter().map(|f| f.as_slice()), &[]).unwrap();
        // the hub must not come first
        assert_ne!(o.order[0], 0);
    }
}
