//! Splitting a back-substitution over two threads along the elimination tree of R.
//!
//! Row K of R has nonzero blocks only at ancestors of K in the elimination tree (parent(K) = the
//! first block right of the diagonal), so θ_K depends on θ of its ancestors only. Two disjoint
//! subtrees can therefore be solved concurrently once every row outside them is solved. [`Split`]
//! walks down from the root along the heaviest child until a node's children can be packed into two
//! bins of comparable weight (weight = nonzeros); the rest is the sequential top part.

use super::SqrtInformation;

/// Below this many nonzeros a split does not pay for the thread hand-off.
pub const MIN_PARALLEL_NNZ: usize = 60_000;

/// Rows of R in the order they are solved: `top` first (descending), then `first` and `second`
/// concurrently (each descending).
#[derive(Clone, Debug, Default)]
pub struct Split {
    /// Rows solved before the split, in descending position.
    pub top: Vec<usize>,
    /// One set of subtrees, descending.
    pub first: Vec<usize>,
    /// The other set, descending.
    pub second: Vec<usize>,
}

impl Split {
    /// A balanced split, or `None` when R is small, the machine has one thread, or the tree has no
    /// branch that saves at least a quarter of the work.
    pub fn find(r: &SqrtInformation) -> Option<Split> {
        let n = r.len();
        if n < 64 || rayon::current_num_threads() < 2 {
            return None;
        }
        let total_nnz = r.nnz();
        if total_nnz < MIN_PARALLEL_NNZ {
            return None;
        }
        let parent: Vec<usize> = (0..n).map(|k| r.row(k).cols.get(1).copied().unwrap_or(usize::MAX)).collect();
        let mut weight: Vec<usize> = (0..n).map(|k| r.row(k).nnz()).collect();
        for k in 0..n {
            if parent[k] != usize::MAX {
                weight[parent[k]] += weight[k];
            }
        }
        // children lists in CSR form
        let mut count = vec![0usize; n + 1];
        for &p in &parent {
            if p != usize::MAX {
                count[p + 1] += 1;
            }
        }
        for k in 0..n {
            count[k + 1] += count[k];
        }
        let mut fill = count.clone();
        let mut children = vec![0usize; count[n]];
        for (k, &p) in parent.iter().enumerate() {
            if p != usize::MAX {
                children[fill[p]] = k;
                fill[p] += 1;
            }
        }
        // Several roots (a forest) behave like children of a virtual root.
        let roots: Vec<usize> = (0..n).filter(|&k| parent[k] == usize::MAX).collect();
        let mut candidates: Vec<usize> = roots;
        let mut path_nnz = 0usize;
        loop {
            candidates.sort_unstable_by_key(|&c| std::cmp::Reverse(weight[c]));
            let sum: usize = candidates.iter().map(|&c| weight[c]).sum();
            if candidates.len() >= 2 {
                // greedy two-bin packing
                let (mut a, mut b) = (0usize, 0usize);
                let mut bins = Vec::with_capacity(candidates.len());
                for &c in &candidates {
                    if a <= b {
                        a += weight[c];
                        bins.push(0u8);
                    } else {
                        b += weight[c];
                        bins.push(1u8);
                    }
                }
                let saved = a.min(b);
                if saved * 4 >= total_nnz {
                    return Split::build(r, &parent, &candidates, &bins);
                }
                if sum - weight[candidates[0]] > weight[candidates[0]] {
                    return None; // balanced already but small: nothing better below
                }
            }
            let Some(&heaviest) = candidates.first() else { return None };
            path_nnz += r.row(heaviest).nnz();
            if path_nnz * 2 > total_nnz {
                return None;
            }
            candidates = children[count[heaviest]..count[heaviest + 1]].to_vec();
            if candidates.is_empty() {
                return None;
            }
        }
    }

    /// The split for the chosen subtree roots, or `None` if some row of R has a block outside its
    /// ancestors (R's rows, which are public data, need not come from a factorization): the two
    /// threads could then touch the same θ.
    fn build(r: &SqrtInformation, parent: &[usize], subtree_roots: &[usize], bins: &[u8]) -> Option<Split> {
        let n = r.len();
        // bin of every row: inherited from the parent, descending (parents have larger positions)
        const TOP: u8 = 2;
        let mut bin = vec![TOP; n];
        for (&c, &b) in subtree_roots.iter().zip(bins) {
            bin[c] = b;
        }
        let mut split = Split::default();
        for k in (0..n).rev() {
            if bin[k] == TOP && parent[k] != usize::MAX {
                let inherited = bin[parent[k]];
                if inherited != TOP {
                    bin[k] = inherited;
                }
            }
            match bin[k] {
                0 => split.first.push(k),
                1 => split.second.push(k),
                _ => split.top.push(k),
            }
        }
        // Every block of a row must be solved before the row and not by the other thread: a top row
        // reads top rows only, a subtree row its own subtree or the top.
        for k in 0..n {
            for &j in &r.row(k).cols[1..] {
                let ok = j > k && (bin[j] == TOP || bin[j] == bin[k]) && (bin[k] != TOP || bin[j] == TOP);
                if !ok {
                    return None;
                }
            }
        }
        Some(split)
    }
}
