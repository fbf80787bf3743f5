//! Where a block row's blocks sit in a wider pattern that contains them: the runs of consecutive
//! blocks that stay consecutive there, each one contiguous span of columns in both panels. The
//! Givens updates copy rows into a grown pattern by them (fill-in, paper III-B), and the batch
//! Cholesky sends its Schur updates H_IJ −= R_KIᵀ R_KJ (paper II-B) to the target row by them.

/// The runs of the blocks `from_block..` of a row laid out by (`from_cols`, `from_offsets`) in the
/// layout (`to_cols`, `to_offsets`), whose pattern contains them: (source start, source end,
/// destination start) in columns, ascending.
#[inline(always)]
pub(super) fn runs<'a>(from_cols: &'a [usize], from_offsets: &'a [usize], from_block: usize, to_cols: &'a [usize], to_offsets: &'a [usize]) -> Runs<'a> {
    Runs { from_cols, from_offsets, to_cols, to_offsets, b: from_block, t: 0 }
}

/// The iterator of [`runs`].
pub(super) struct Runs<'a> {
    from_cols: &'a [usize],
    from_offsets: &'a [usize],
    to_cols: &'a [usize],
    to_offsets: &'a [usize],
    /// The next block of the source, and where the search for it in the destination starts.
    b: usize,
    t: usize,
}

impl Iterator for Runs<'_> {
    type Item = (usize, usize, usize);
    #[inline(always)]
    fn next(&mut self) -> Option<(usize, usize, usize)> {
        let (nb, (mut b, mut t)) = (self.from_cols.len(), (self.b, self.t));
        if b >= nb {
            return None;
        }
        while self.to_cols[t] != self.from_cols[b] {
            t += 1;
        }
        let (run_start, target_start) = (b, t);
        while b + 1 < nb && t + 1 < self.to_cols.len() && self.to_cols[t + 1] == self.from_cols[b + 1] {
            b += 1;
            t += 1;
        }
        (self.b, self.t) = (b + 1, t + 1);
        Some((self.from_offsets[run_start], self.from_offsets[b + 1], self.to_offsets[target_start]))
    }
}
