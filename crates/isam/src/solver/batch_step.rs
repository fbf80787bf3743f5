//! One batch step of the incremental solver (paper IV-A/B), computed apart from the solver: every
//! factor relinearized at the estimate x̂ (the new x⁰), the variables reordered by block COLAMD with
//! the most recent pose last, A(x⁰)ᵀA(x⁰) = RᵀR refactored by block Cholesky, and δ = R⁻¹d solved
//! (eq. 9). The result is a pure function of the graph and the estimate, and the solver
//! commits it afterwards (or keeps its state when the guard rejects it).
//!
//! The guard of [`super::IsamParams::reject_worse_relinearizations`]: a Gauss-Newton step from the
//! relinearized point must not end above where it starts, F(x⁰ ⊕ δ) ≤ F(x⁰) (up to rounding), else
//! the step is not accepted and nothing of it is committed.

use super::batch::{add_column_norms, chi2_of, factor_system, last_poses, order, relinearize_all, retract_all, solve};
use super::params::Factorization;
use super::system::{placed_positions, FactorGraph};
use crate::error::Result;
use crate::factors::Linearization;
use crate::ordering::Ordering;
use crate::sparse::cholesky::Symbolic;
use crate::sparse::SqrtInformation;
use crate::values::Variable;
use std::time::Instant;

/// A relinearization is rejected only when its step raises the cost by more than this fraction:
/// at convergence the step is zero up to rounding, and the two sums of squares differ in their last
/// bits (1.7e-14 relative in a 30-pose case found by `finish_matches_batch_gauss_newton`, which a
/// strict comparison turned into a rejected final batch step).
const REJECTION_ROUNDING: f64 = 1e-12;

/// What a batch step computed, for the solver to commit.
#[derive(Debug)]
pub(super) struct BatchStep {
    /// The new linearization point x⁰ (the estimate the factors were linearized at), by variable.
    pub estimate: Vec<Variable>,
    /// The new elimination order.
    pub ordering: Ordering,
    /// R and d at the new x⁰ in the new order.
    pub r: SqrtInformation,
    /// δ = R⁻¹d, by scalar position.
    pub delta: Vec<f64>,
    /// (AᵀA)_ii by scalar position (empty when not accepted).
    pub column_norms_squared: Vec<f64>,
    /// Whether the step passed the guard (always, without it).
    pub accepted: bool,
    /// 1 if the numeric factorization split its elimination tree over two threads.
    pub two_thread_factorizations: usize,
    /// Seconds relinearizing, ordering, factorizing and solving.
    pub seconds: [f64; 4],
}

/// The batch step of `graph` at `estimate` (module docs), with the guard when `guard` is set;
/// `keep_last_poses` poses stay last in the ordering. `lins` lends its buffers (the previous batch step's linearizations) and holds
/// the new ones afterwards.
///
/// # Errors
/// A factor that cannot be linearized, or an under-constrained system (a vanishing pivot).
pub(super) fn compute(graph: &FactorGraph, estimate: Vec<Variable>, keep_last_poses: usize, guard: bool, lins: &mut Vec<Linearization>) -> Result<BatchStep> {
    let tl = Instant::now();
    relinearize_all(graph, &estimate, lins)?;
    let linearize = tl.elapsed().as_secs_f64();
    let to = Instant::now();
    let last = last_poses(graph, keep_last_poses);
    let ordering = order(graph, &last)?;
    let positions = placed_positions(graph, &ordering.position);
    let ordering_seconds = to.elapsed().as_secs_f64();
    let tf = Instant::now();
    let symbolic = Symbolic::new(&graph.dims_by_position(&ordering.order), positions.iter().map(|p| p.as_slice()));
    let r = factor_system(graph, &ordering, &symbolic, &positions, lins, &estimate, Factorization::Cholesky)?;
    let two_thread_factorizations = symbolic.two_thread_factorizations();
    let factor = tf.elapsed().as_secs_f64();
    let ts = Instant::now();
    let delta = solve(graph, &ordering, &r)?;
    let solve_seconds = ts.elapsed().as_secs_f64();
    let mut accepted = true;
    if guard {
        // at the estimate, where the factors were just linearized: without robust kernels their
        // rhs give the cost
        let before = if graph.has_robust_kernel() { graph.robust_cost(&estimate)? } else { chi2_of(lins) };
        let mut after = Vec::new();
        retract_all(&ordering, &r, &estimate, &delta, &mut after);
        let after = graph.robust_cost(&after).unwrap_or(f64::INFINITY);
        accepted = after <= before * (1.0 + REJECTION_ROUNDING);
    }
    let mut column_norms_squared = Vec::new();
    if accepted {
        column_norms_squared.resize(r.dim(), 0.0);
        for (pos, lin) in positions.iter().zip(lins.iter()) {
            add_column_norms(&mut column_norms_squared, &r, pos, lin);
        }
    }
    Ok(BatchStep {
        estimate,
        ordering,
        r,
        delta,
        column_norms_squared,
        accepted,
        two_thread_factorizations,
        seconds: [linearize, ordering_seconds, factor, solve_seconds],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;
    use nalgebra::{DMatrix, DVector};

    /// A 30-pose chain with loops, at dead reckoning perturbed by a wave (far from the optimum).
    fn problem() -> (FactorGraph, Vec<Variable>) {
        let graph = super::super::system::tests::chain_with_loops(30, 7);
        let estimate = (0..30).map(|i| Variable::from(Pose2::new(i as f64, 0.1 * i as f64 + 0.3 * (i as f64).sin(), 0.05 * i as f64))).collect();
        (graph, estimate)
    }

    /// Dense A and b of the linearizations, columns by variable (3 each).
    fn dense_system(graph: &FactorGraph, lins: &[Linearization]) -> (DMatrix<f64>, DVector<f64>) {
        let rows: usize = lins.iter().map(|l| l.rows).sum();
        let (mut a, mut b, mut at) = (DMatrix::zeros(rows, 3 * graph.num_variables()), DVector::zeros(rows), 0);
        for (f, lin) in lins.iter().enumerate() {
            for (&v, block) in graph.factor_variables(f).iter().zip(&lin.blocks) {
                for i in 0..lin.rows {
                    for j in 0..3 {
                        a[(at + i, 3 * v + j)] = block[i * 3 + j];
                    }
                }
            }
            for i in 0..lin.rows {
                b[at + i] = lin.rhs[i];
            }
            at += lin.rows;
        }
        (a, b)
    }

    #[test]
    fn a_batch_step_is_the_gauss_newton_step_of_the_relinearized_system() {
        let (graph, estimate) = problem();
        let mut lins = Vec::new();
        let step = compute(&graph, estimate, 1, true, &mut lins).unwrap();
        assert!(step.accepted, "a Gauss-Newton step from far off lowers the cost");
        assert_eq!(step.ordering.order.last(), Some(&29), "the most recent pose is last");
        // the oracle: the normal equations of the same linearization, by dense LU
        let (a, b) = dense_system(&graph, &lins);
        let oracle = (a.transpose() * &a).lu().solve(&(a.transpose() * &b)).unwrap();
        for v in 0..graph.num_variables() {
            let o = step.r.scalar_offset(step.ordering.position[v]);
            for j in 0..3 {
                assert!((step.delta[o + j] - oracle[3 * v + j]).abs() < 1e-9, "δ of variable {v}");
                let column = a.column(3 * v + j).norm_squared();
                assert!((step.column_norms_squared[o + j] - column).abs() <= 1e-12 * column, "column norm of variable {v}");
            }
        }
        assert_eq!(step.estimate.len(), 30);
    }

    #[test]
    fn the_guard_rejects_a_step_that_raises_the_cost_and_only_with_the_guard_on() {
        let (graph, estimate) = problem();
        // converge first: at the optimum the next step is zero up to rounding and is accepted
        let mut x = estimate;
        let mut lins = Vec::new();
        for _ in 0..10 {
            let step = compute(&graph, x, 1, true, &mut lins).unwrap();
            let mut next = Vec::new();
            retract_all(&step.ordering, &step.r, &step.estimate, &step.delta, &mut next);
            x = next;
        }
        assert!(compute(&graph, x.clone(), 1, true, &mut lins).unwrap().accepted);
        // a wrapped heading far off makes the linearization lie: Gauss-Newton overshoots
        x[15] = Variable::from(Pose2::new(15.0, 1.5, 3.0));
        x[16] = Variable::from(Pose2::new(16.0, 1.6, -3.0));
        let guarded = compute(&graph, x.clone(), 1, true, &mut lins).unwrap();
        let unguarded = compute(&graph, x.clone(), 1, false, &mut lins).unwrap();
        assert!(unguarded.accepted, "without the guard every step is taken");
        let before = graph.robust_cost(&x).unwrap();
        let mut after = Vec::new();
        retract_all(&unguarded.ordering, &unguarded.r, &unguarded.estimate, &unguarded.delta, &mut after);
        let after = graph.robust_cost(&after).unwrap();
        assert_eq!(guarded.accepted, after <= before * (1.0 + REJECTION_ROUNDING), "the guard compares the costs ({before} before, {after} after)");
        assert!(!guarded.accepted, "this step raises the cost from {before} to {after}");
        assert!(guarded.column_norms_squared.is_empty());
    }
}
