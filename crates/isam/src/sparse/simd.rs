//! Runtime choice of the instruction set for the numeric kernels (back-substitution, Givens
//! rotations, block Cholesky).
//!
//! The release build targets baseline x86-64 (SSE2), so that one binary or wheel runs on any x86-64
//! machine. The kernels are also compiled for AVX2 + FMA, taken when the running CPU has both
//! (checked once, then cached by the standard library): four-wide instead of two-wide vectors
//! (Givens updates of Sphere2500 1.25x faster). Rust never contracts `a * b + c` into a fused
//! multiply-add by itself, so both builds do the same operations in the same order and give the
//! same results, bit for bit.

/// Whether the running CPU has AVX2 and FMA.
#[inline]
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::super::cholesky::{empty_rows, numeric_avx2, numeric_generic, symbolic, PlacedRows};
    use super::super::givens::{NewRows, Workspace};
    use super::super::{LinearizedRows as Linearization, SqrtInformation};

    /// A small deterministic generator (no dependency on the test crates' RNG).
    use crate::testing::Rng;

    /// Random factors over `n` variables of dimension 3: a chain plus random loops.
    fn random_factors(n: usize, rng: &mut Rng) -> Vec<(Vec<usize>, Linearization)> {
        let mut out = Vec::new();
        let mut add = |a: usize, b: Option<usize>, rng: &mut Rng| {
            let positions: Vec<usize> = std::iter::once(a).chain(b).collect();
            let blocks = positions.iter().map(|_| (0..9).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
            let rhs = (0..3).map(|_| rng.uniform(-1.0, 1.0)).collect();
            out.push((positions, Linearization { rows: 3, blocks, rhs }));
        };
        add(0, None, rng);
        for k in 1..n {
            add(k - 1, Some(k), rng);
            if k > 5 && rng.uniform(-1.0, 1.0) > 0.3 {
                let j = ((rng.uniform(-1.0, 1.0) + 1.0) * 0.5 * (k - 1) as f64) as usize;
                add(j.min(k - 1), Some(k), rng);
            }
        }
        out
    }

    fn same(a: &SqrtInformation, b: &SqrtInformation) -> bool {
        a.rows().iter().zip(b.rows()).all(|(x, y)| {
            x.cols == y.cols && x.values.iter().zip(&y.values).all(|(p, q)| p.to_bits() == q.to_bits()) && x.rhs.iter().zip(&y.rhs).all(|(p, q)| p.to_bits() == q.to_bits())
        })
    }

    /// Both builds of each kernel give the same bits, so results do not depend on the CPU.
    #[test]
    fn avx2_builds_equal_portable_builds_bit_for_bit() {
        if !super::has_avx2_fma() {
            eprintln!("skipped: this CPU has no AVX2 + FMA, so only the portable build runs");
            return;
        }
        let mut rng = Rng::new(42);
        let n = 300;
        let factors = random_factors(n, &mut rng);
        let dims = vec![3; n];
        // Givens: every factor eliminated into an empty R, by both builds.
        let (mut r_portable, mut r_avx2) = (SqrtInformation::with_dims(&dims), SqrtInformation::with_dims(&dims));
        let (mut ws1, mut ws2) = (Workspace::default(), Workspace::default());
        for (positions, lin) in &factors {
            let rows = NewRows { rows: lin.rows, blocks: positions.iter().zip(&lin.blocks).map(|(&p, b)| (p, b.as_slice())).collect(), rhs: &lin.rhs };
            let a = r_portable.add_rows_generic(std::slice::from_ref(&rows), &mut ws1);
            // SAFETY: the CPU has the features (checked above).
            let b = unsafe { r_avx2.add_rows_avx2(std::slice::from_ref(&rows), &mut ws2) };
            assert_eq!(a, b);
        }
        assert!(same(&r_portable, &r_avx2), "Givens builds differ");
        let r_portable = SqrtInformation::from_rows(r_portable.rows().to_vec());
        // Back-substitution.
        let (mut t1, mut t2) = (vec![0.0; r_portable.dim()], vec![0.0; r_portable.dim()]);
        r_portable.back_substitute_with(&mut t1, false).unwrap();
        r_portable.back_substitute_with(&mut t2, true).unwrap();
        assert!(t1.iter().zip(&t2).all(|(p, q)| p.to_bits() == q.to_bits()), "back-substitution builds differ");
        assert!(t1.iter().all(|v| v.is_finite()));
        // Block Cholesky.
        let placed: Vec<PlacedRows<'_>> = factors.iter().map(|(p, l)| PlacedRows { positions: p, linearization: l }).collect();
        let patterns = symbolic(n, factors.iter().map(|(p, _)| p.as_slice()));
        let mut c1 = SqrtInformation::from_checked_rows(empty_rows(&dims, patterns.clone()));
        numeric_generic(&mut c1, &placed, None, None, 1).unwrap();
        let mut c2 = SqrtInformation::from_checked_rows(empty_rows(&dims, patterns));
        // SAFETY: as above.
        unsafe { numeric_avx2(&mut c2, &placed, None, None, 1) }.unwrap();
        assert!(same(&c1, &c2), "Cholesky builds differ");
    }
}
