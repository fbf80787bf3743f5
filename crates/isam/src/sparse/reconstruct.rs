//! Dense views of R and d, the oracle of the tests: RᵀR must equal AᵀA and Rᵀd must equal Aᵀb for
//! all rows added so far (paper eq. 7: RᵀR = AᵀA); and R and d from dense ones.

use super::{BlockRow, SqrtInformation};
use crate::error::Error;
use nalgebra::{DMatrix, DVector};

impl SqrtInformation {
    /// R and d from a dense upper-triangular R (n x n) and d (n), the inverse of
    /// [`SqrtInformation::to_dense`] and [`SqrtInformation::rhs_dense`]; `dims[k]` is the dimension
    /// at position k (they sum to n). Block row k holds its diagonal block and each block to its
    /// right that has a nonzero entry. The accumulated residual is zero.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if the sizes disagree, an entry is not finite, or R has a nonzero
    /// entry below its diagonal.
    pub fn from_dense(r: &DMatrix<f64>, d: &DVector<f64>, dims: &[usize]) -> Result<SqrtInformation, Error> {
        let n: usize = dims.iter().sum();
        if r.nrows() != n || r.ncols() != n || d.len() != n {
            return Err(Error::InvalidInput(format!(
                "R is {} x {} and d has {} entries, but the dimensions sum to {n}",
                r.nrows(),
                r.ncols(),
                d.len()
            )));
        }
        if r.iter().chain(d.iter()).any(|v| !v.is_finite()) {
            return Err(Error::InvalidInput("R or d has a non-finite entry".into()));
        }
        if (0..n).any(|j| (j + 1..n).any(|i| r[(i, j)] != 0.0)) {
            return Err(Error::InvalidInput("R has a nonzero entry below its diagonal".into()));
        }
        let mut starts = Vec::with_capacity(dims.len() + 1);
        starts.push(0);
        for &dim in dims {
            starts.push(starts.last().unwrap() + dim);
        }
        let rows = (0..dims.len())
            .map(|k| {
                let rows = starts[k]..starts[k + 1];
                let nonzero = |c: usize| rows.clone().any(|i| (starts[c]..starts[c + 1]).any(|j| r[(i, j)] != 0.0));
                let cols: Vec<usize> = std::iter::once(k).chain((k + 1..dims.len()).filter(|&c| nonzero(c))).collect();
                let mut offsets = vec![0];
                for &c in &cols {
                    offsets.push(offsets.last().unwrap() + dims[c]);
                }
                let mut values = Vec::with_capacity(dims[k] * offsets.last().unwrap());
                for i in rows.clone() {
                    for &c in &cols {
                        values.extend((starts[c]..starts[c + 1]).map(|j| r[(i, j)]));
                    }
                }
                BlockRow { cols, offsets, values, rhs: rows.map(|i| d[i]).collect() }
            })
            .collect();
        Ok(SqrtInformation::from_checked_rows(rows))
    }

    /// R as a dense n x n matrix (positions in order).
    pub fn to_dense(&self) -> DMatrix<f64> {
        let n = self.dim();
        let mut r = DMatrix::zeros(n, n);
        for k in 0..self.len() {
            let row = self.row(k);
            let base = self.scalar_offset(k);
            for i in 0..row.dim() {
                let vals = row.row(i);
                for (b, &p) in row.cols.iter().enumerate() {
                    let ps = self.scalar_offset(p);
                    for c in 0..(row.offsets[b + 1] - row.offsets[b]) {
                        if b == 0 && c < i {
                            continue;
                        }
                        r[(base + i, ps + c)] = vals[row.offsets[b] + c];
                    }
                }
            }
        }
        r
    }
    /// d as a dense vector.
    pub fn rhs_dense(&self) -> DVector<f64> {
        let mut d = DVector::zeros(self.dim());
        for k in 0..self.len() {
            let base = self.scalar_offset(k);
            for (i, v) in self.row(k).rhs.iter().enumerate() {
                d[base + i] = *v;
            }
        }
        d
    }
    /// RᵀR, the information matrix.
    pub fn information_dense(&self) -> DMatrix<f64> {
        let r = self.to_dense();
        r.transpose() * r
    }
    /// Rᵀd.
    pub fn information_vector_dense(&self) -> DVector<f64> {
        self.to_dense().transpose() * self.rhs_dense()
    }
}
