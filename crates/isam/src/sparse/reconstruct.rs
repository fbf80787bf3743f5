//! Dense views of R and d, the oracle of the tests: RᵀR must equal AᵀA and Rᵀd must equal Aᵀb for
//! all rows added so far (paper eq. 7: RᵀR = AᵀA).

use super::SqrtInformation;
use nalgebra::{DMatrix, DVector};

impl SqrtInformation {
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
