//! Products with R: y = R v and y = Rᵀ v, and the right-hand side d, for trust-region steps
//! (Powell's dog leg needs the model's gradient Rᵀ(d - Rδ) and the curvature ‖R g‖² along it).
//!
//! Each costs one pass over R's nonzeros. Only the upper triangle of each diagonal block is read.

use super::SqrtInformation;

impl SqrtInformation {
    /// The scalar positions of row `k`'s off-diagonal panel columns: R's θ index when it is
    /// current, else built into `buffer`.
    fn off_diagonal_columns<'a>(&'a self, k: usize, buffer: &'a mut Vec<u32>) -> &'a [u32] {
        match self.theta_index(k) {
            Some(index) => index,
            None => {
                *buffer = self.compute_theta_index(k);
                buffer
            }
        }
    }

    /// y = R v (length n, scalar position order).
    ///
    /// # Panics
    /// If `v` or `y` does not have length n.
    pub fn multiply(&self, v: &[f64], y: &mut [f64]) {
        assert!(v.len() == self.dim() && y.len() == self.dim(), "R v needs vectors of R's dimension");
        // the back-substitution's kernels for the common rows, this loop for the others
        let mut done = vec![false; self.len()];
        self.multiply_indexed(v, y, &mut done);
        let mut buffer = Vec::new();
        for (k, row) in self.rows().iter().enumerate() {
            let d = row.dim();
            if d == 0 || done[k] {
                continue;
            }
            let w = row.values.len() / d;
            let base = self.scalar_offset(k);
            let columns = self.off_diagonal_columns(k, &mut buffer);
            let own = &v[base..base + d];
            for i in 0..d {
                let r = &row.values[i * w..(i + 1) * w];
                // the diagonal block from the diagonal on, then the blocks to the right
                let mut acc: f64 = r[i..d].iter().zip(&own[i..]).map(|(a, b)| a * b).sum();
                acc += r[d..].iter().zip(columns).map(|(a, &c)| a * v[c as usize]).sum::<f64>();
                y[base + i] = acc;
            }
        }
    }

    /// y = Rᵀ v (length n, scalar position order).
    ///
    /// # Panics
    /// If `v` or `y` does not have length n.
    pub fn multiply_transpose(&self, v: &[f64], y: &mut [f64]) {
        assert!(v.len() == self.dim() && y.len() == self.dim(), "Rᵀ v needs vectors of R's dimension");
        y.fill(0.0);
        let mut buffer = Vec::new();
        for (k, row) in self.rows().iter().enumerate() {
            let d = row.dim();
            if d == 0 {
                continue;
            }
            let w = row.values.len() / d;
            let base = self.scalar_offset(k);
            let columns = self.off_diagonal_columns(k, &mut buffer);
            for i in 0..d {
                let vi = v[base + i];
                if vi == 0.0 {
                    continue;
                }
                let r = &row.values[i * w..(i + 1) * w];
                for c in i..d {
                    y[base + c] += r[c] * vi;
                }
                for (a, &c) in r[d..].iter().zip(columns) {
                    y[c as usize] += a * vi;
                }
            }
        }
    }

    /// The right-hand side d (length n, scalar position order).
    pub fn rhs(&self) -> Vec<f64> {
        self.rows().iter().flat_map(|row| row.rhs.iter().copied()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::LinearizedRows;
    use crate::testing::Rng;

    /// A random R over blocks of dimensions 3, 2, 3, 1 with a dense oracle.
    fn random_r(seed: u64) -> (SqrtInformation, nalgebra::DMatrix<f64>, Vec<f64>) {
        let mut rng = Rng::new(seed);
        let dims = [3usize, 2, 3, 1];
        let n: usize = dims.iter().sum();
        let mut system = Vec::new();
        for _ in 0..8 {
            let a = (rng.unit() * 4.0) as usize % 4;
            let b = (a + 1 + (rng.unit() * 3.0) as usize % 3) % 4;
            let positions = if a < b { vec![a, b] } else { vec![b, a] };
            let rows = 3;
            let blocks = positions.iter().map(|&p| (0..rows * dims[p]).map(|_| rng.unit() - 0.5).collect()).collect();
            let rhs = (0..rows).map(|_| rng.unit()).collect();
            system.push((positions, LinearizedRows { rows, blocks, rhs }));
        }
        let r = SqrtInformation::qr(&dims, &system);
        let mut dense = nalgebra::DMatrix::zeros(n, n);
        for block in r.blocks() {
            let (ro, co) = (r.scalar_offset(block.row_position()), r.scalar_offset(block.col_position()));
            for i in 0..block.rows() {
                for j in 0..block.cols() {
                    if block.row_position() != block.col_position() || j >= i {
                        dense[(ro + i, co + j)] = block.get(i, j);
                    }
                }
            }
        }
        let v = (0..n).map(|_| rng.unit() - 0.5).collect();
        (r, dense, v)
    }

    #[test]
    fn products_match_the_dense_matrix() {
        for seed in 1..20 {
            let (r, dense, v) = random_r(seed);
            let n = r.dim();
            let (mut y, mut yt) = (vec![0.0; n], vec![0.0; n]);
            r.multiply(&v, &mut y);
            r.multiply_transpose(&v, &mut yt);
            // the fast path (the back-substitution's kernels, rows of dimension 2 and 3 here) is
            // the one compared for most rows
            let mut done = vec![false; r.len()];
            r.multiply_indexed(&v, &mut vec![0.0; n], &mut done);
            assert!(done.iter().filter(|&&d| d).count() >= 2, "seed {seed}: {done:?}");
            let vv = nalgebra::DVector::from_vec(v.clone());
            let (want, want_t) = (&dense * &vv, dense.transpose() * &vv);
            for i in 0..n {
                assert!((y[i] - want[i]).abs() < 1e-12, "seed {seed} R v [{i}]");
                assert!((yt[i] - want_t[i]).abs() < 1e-12, "seed {seed} Rᵀ v [{i}]");
            }
            // d = R θ for the back-substituted θ
            let mut theta = vec![0.0; n];
            if r.back_substitute(&mut theta).is_ok() {
                r.multiply(&theta, &mut y);
                for (a, b) in y.iter().zip(r.rhs()) {
                    assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "seed {seed}: R R⁻¹d = d");
                }
            }
        }
    }
}
