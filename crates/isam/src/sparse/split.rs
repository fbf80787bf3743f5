//! A two-way split of the elimination tree, for the numeric Cholesky on two threads (beyond the
//! paper; its batch steps, section IV-A, are the factorization this speeds up).
//!
//! The pattern of block row K of R holds only ancestors of K in the elimination tree (the parent of
//! K is the first block right of its diagonal). So the rows of two disjoint subtrees never update
//! each other: each subtree can be eliminated on its own thread, as far as its updates stay inside
//! it. What is left, the *top* of the tree above the subtrees, is eliminated afterwards in
//! position order, receiving the subtrees' updates to it in that same order
//! ([`super::cholesky`]). Every entry of R then sees the same operations in the same order as in
//! one pass: the result is the same, bit for bit, on one thread or two.
//!
//! The split: starting from the roots, the heaviest subtree on the frontier is opened (its root
//! moves to the top, its children join the frontier) while it is heavier than half the frontier;
//! of all the frontiers met, the one with the shortest estimated span (top + larger bin) is kept,
//! and its subtrees are dealt into two bins, heaviest first, each into the lighter bin. A row's
//! work is estimated by its flops: d·w(w+1)/2 for its Schur updates, d²·w for its triangular
//! solve and d³ for its diagonal block (d its dimension, w the panel width right of the diagonal).

use std::collections::BinaryHeap;

/// Which part of the tree each block row belongs to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct TreeSplit {
    /// Per position: [`TOP`], or the bin (1 or 2) of its subtree.
    owner: Vec<u8>,
    /// The positions of each bin, ascending.
    members: [Vec<usize>; 2],
}

/// [`TreeSplit`]'s owner of a row of the top part.
pub(crate) const TOP: u8 = 0;

/// Below this many estimated flops a factorization stays on one thread. Measured on this
/// project's datasets (`split` on and off, alternating): sphere2500's numeric phase (about 1.9e8)
/// runs 1.8x faster on two threads, while Victoria Park's (1.4e6, rows of a few scalars, bound by
/// memory) ran slower, its rows moving between the cores' caches. Between the two, Manhattan's and
/// city trees' final systems (2D, above 4e6) split: batch Gauss-Newton 1.12x and 1.07x faster
/// (median of 8 alternating rounds against a threshold of 2e7, faster in 6 and 7 of them), their
/// incremental runs unchanged within the noise (factor phase 1.79 s both ways on city trees).
const MIN_WORK: f64 = 4e6;
/// A split must promise at least this speedup.
const MIN_SPEEDUP: f64 = 1.2;
/// At most this many subtrees are opened while looking for the split.
const MAX_OPENED: usize = 4096;

impl TreeSplit {
    /// The split of the tree of R's row patterns (`patterns[k]` the block pattern of row k,
    /// starting with k, ascending) and dimensions `dims`, or `None` when two threads would not pay.
    pub(crate) fn plan<P: AsRef<[usize]>>(dims: &[usize], patterns: &[P]) -> Option<TreeSplit> {
        TreeSplit::plan_above(dims, patterns, MIN_WORK)
    }

    /// [`TreeSplit::plan`] for factorizations of at least `min_work` estimated flops.
    pub(crate) fn plan_above<P: AsRef<[usize]>>(dims: &[usize], patterns: &[P], min_work: f64) -> Option<TreeSplit> {
        let n = patterns.len();
        let mut work = vec![0.0f64; n];
        let mut parent = vec![usize::MAX; n];
        for (k, pattern) in patterns.iter().map(AsRef::as_ref).enumerate() {
            let d = dims[k] as f64;
            let w = pattern.iter().skip(1).map(|&p| dims[p]).sum::<usize>() as f64;
            work[k] = d * w * (w + 1.0) / 2.0 + d * d * w + d * d * d;
            if let Some(&p) = pattern.get(1) {
                parent[k] = p;
            }
        }
        let total: f64 = work.iter().sum();
        if total < min_work || n < 2 {
            return None;
        }
        let mut subtree = work.clone();
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
        for k in 0..n {
            if parent[k] != usize::MAX {
                assert!(parent[k] > k, "a row's pattern must lie right of its diagonal");
                subtree[parent[k]] += subtree[k];
                children[parent[k]].push(k);
            }
        }
        // Open the heaviest subtree while it is more than half the frontier.
        let key = |k: usize| (subtree[k].to_bits(), k); // non-negative floats order as their bits
        let mut frontier: BinaryHeap<(u64, usize)> = (0..n).filter(|&k| parent[k] == usize::MAX).map(key).collect();
        let mut frontier_work: f64 = frontier.iter().map(|&(_, k)| subtree[k]).sum();
        let (mut top_work, mut opened) = (0.0, Vec::new());
        let span = |top: f64, heaviest: f64, all: f64| top + heaviest.max(all / 2.0);
        let mut best = (span(0.0, frontier.peek().map_or(0.0, |&(_, k)| subtree[k]), frontier_work), 0);
        while let Some(&(_, h)) = frontier.peek() {
            if subtree[h] <= frontier_work / 2.0 || opened.len() == MAX_OPENED {
                break;
            }
            frontier.pop();
            opened.push(h);
            top_work += work[h];
            frontier_work -= work[h];
            frontier.extend(children[h].iter().map(|&c| key(c)));
            let heaviest = frontier.peek().map_or(0.0, |&(_, k)| subtree[k]);
            let s = span(top_work, heaviest, frontier_work);
            if s < best.0 {
                best = (s, opened.len());
            }
        }
        // The frontier of the best prefix: the children of its opened rows and the unopened roots.
        let mut owner = vec![u8::MAX; n];
        for &h in &opened[..best.1] {
            owner[h] = TOP;
        }
        let mut roots: Vec<usize> = (0..n).filter(|&k| owner[k] != TOP && (parent[k] == usize::MAX || owner[parent[k]] == TOP)).collect();
        roots.sort_by(|&a, &b| subtree[b].total_cmp(&subtree[a]).then(a.cmp(&b)));
        let mut bins = [0.0f64; 2];
        for &k in &roots {
            let b = if bins[0] <= bins[1] { 0 } else { 1 };
            bins[b] += subtree[k];
            owner[k] = b as u8 + 1;
        }
        let top: f64 = opened[..best.1].iter().map(|&h| work[h]).sum();
        if total / (top + bins[0].max(bins[1])) < MIN_SPEEDUP {
            return None;
        }
        // Everything else belongs to its parent's subtree (parents come later in the ordering).
        for k in (0..n).rev() {
            if owner[k] == u8::MAX {
                owner[k] = owner[parent[k]];
            }
        }
        let members = [1u8, 2].map(|b| (0..n).filter(|&k| owner[k] == b).collect());
        Some(TreeSplit { owner, members })
    }

    /// A split given by its owners (tests: a top that is not the last positions).
    #[cfg(test)]
    pub(crate) fn from_owner(owner: Vec<u8>) -> TreeSplit {
        let members = [1u8, 2].map(|b| (0..owner.len()).filter(|&k| owner[k] == b).collect());
        TreeSplit { owner, members }
    }

    /// The part position `k` belongs to: [`TOP`], 1 or 2.
    pub(crate) fn owner(&self, k: usize) -> u8 {
        self.owner[k]
    }

    /// The positions of bin `bin` (1 or 2), ascending.
    pub(crate) fn members(&self, bin: u8) -> &[usize] {
        &self.members[bin as usize - 1]
    }

    /// The first position of the top when the top is the last positions (`start..`) and the
    /// subtrees the ones before: then each top row receives all the subtrees' updates before any of
    /// the top's.
    pub(crate) fn top_start(&self) -> Option<usize> {
        let start = self.owner.iter().position(|&o| o == TOP)?;
        self.owner[start..].iter().all(|&o| o == TOP).then_some(start)
    }

    /// Number of positions.
    pub(crate) fn len(&self) -> usize {
        self.owner.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Row patterns of a tree given by parents: each row holds all its ancestors.
    fn patterns_of(parent: &[Option<usize>]) -> Vec<Vec<usize>> {
        (0..parent.len())
            .map(|k| {
                let mut p = vec![k];
                let mut a = parent[k];
                while let Some(x) = a {
                    p.push(x);
                    a = parent[x];
                }
                p
            })
            .collect()
    }

    #[test]
    fn two_equal_chains_under_a_root_go_to_two_bins_and_the_root_on_top() {
        // positions 0..40 and 40..80 are two chains, both children of 80 (the root)
        let n = 81;
        let parent: Vec<Option<usize>> = (0..n).map(|k| if k == 80 { None } else if k == 39 || k == 79 { Some(80) } else { Some(k + 1) }).collect();
        let dims = vec![6; n];
        let split = TreeSplit::plan_above(&dims, &patterns_of(&parent), 0.0).expect("a balanced tree splits");
        assert_eq!(split.owner(80), TOP);
        let (a, b) = (split.owner(0), split.owner(40));
        assert!(a != TOP && b != TOP && a != b);
        assert!((0..40).all(|k| split.owner(k) == a) && (40..80).all(|k| split.owner(k) == b));
        assert_eq!(split.members(a), (0..40).collect::<Vec<_>>().as_slice());
        assert_eq!(split.len(), n);
    }

    #[test]
    fn a_single_chain_or_a_small_tree_does_not_split() {
        let n = 200;
        let chain: Vec<Option<usize>> = (0..n).map(|k| if k + 1 < n { Some(k + 1) } else { None }).collect();
        assert_eq!(TreeSplit::plan_above(&vec![6; n], &patterns_of(&chain), 0.0), None);
        let small: Vec<Option<usize>> = vec![Some(2), Some(2), None];
        assert_eq!(TreeSplit::plan(&[3, 3, 3], &patterns_of(&small)), None);
    }

    #[test]
    fn every_subtree_row_has_its_ancestors_in_its_bin_or_on_top() {
        // a random tree: each row's parent a random later row
        let mut rng = crate::testing::Rng::new(7);
        let n = 600;
        let parent: Vec<Option<usize>> = (0..n).map(|k| if k + 1 == n { None } else { Some(k + 1 + (rng.uniform(0.0, 1.0) * ((n - k - 1).min(5)) as f64) as usize) }).collect();
        let patterns = patterns_of(&parent);
        let Some(split) = TreeSplit::plan_above(&vec![3; n], &patterns, 0.0) else { panic!("random bushy tree should split") };
        for (k, p) in patterns.iter().enumerate() {
            let o = split.owner(k);
            if o == TOP {
                // the top is closed upwards
                assert!(p.iter().all(|&a| split.owner(a) == TOP));
            } else {
                // a prefix of the pattern in the row's bin, the rest on top
                let inside = p.iter().take_while(|&&a| split.owner(a) == o).count();
                assert!(p[inside..].iter().all(|&a| split.owner(a) == TOP), "row {k}");
            }
        }
        assert!(!split.members(1).is_empty() && !split.members(2).is_empty());
    }
}
