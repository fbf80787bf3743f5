//! Batch square-root SAM (paper II): order, linearize, factor, back-substitute, iterate.
//!
//! Each iteration linearizes every factor at the current values into A, b (paper eqs. 24-31), orders
//! the variables by block COLAMD (once per call: the pattern does not change), factors AᵀA = RᵀR with
//! Rᵀd = Aᵀb ([`crate::sparse::cholesky`]) and solves Rδ = d (eq. 9). Gauss-Newton takes δ;
//! Levenberg-Marquardt damps AᵀA + λ·diag(AᵀA) (λ by Nielsen's rule); Powell's dog leg blends δ
//! with the steepest-descent (Cauchy) step α·g, g = Aᵀb, α = |g|²/|Ag|², inside a trust region.
//! Each stops by a [`StopReason`]: a small decrease is convergence only for an undamped step whose
//! model also predicted little.

use super::params::{BatchParams, Factorization, Method};
use super::stats::{BatchStats, PhaseSeconds, StopReason};
use super::determined::structurally_determined;
use super::system::{placed_positions, FactorGraph};
use crate::error::{Error, Result};
use crate::factors::Linearization;
use crate::ordering::{colamd, Ordering};
use crate::sparse::cholesky::{Damping, PlacedRows, Symbolic};
use crate::sparse::SqrtInformation;
use crate::values::{Values, Variable};
use std::time::Instant;

/// Levenberg-Marquardt steps with λ at most this are Gauss-Newton steps for the convergence tests
/// (AᵀA + λ·diag(AᵀA) differs from AᵀA by at most 0.1 % on its diagonal).
const UNDAMPED_LAMBDA: f64 = 1e-3;
/// A relative decrease below tolerance counts as convergence when the model predicted at most this
/// many times the tolerance.
const PREDICTED_FACTOR: f64 = 10.0;
/// Levenberg-Marquardt damps with λ·clamp((AᵀA)_ii, these bounds).
const LM_MIN_DIAGONAL: f64 = 1e-6;
const LM_MAX_DIAGONAL: f64 = 1e32;

/// The outcome of a batch optimization.
#[derive(Debug, Clone)]
pub struct BatchResult {
    /// The optimized values.
    pub values: Values,
    /// What the optimizer did.
    pub stats: BatchStats,
    /// R and d of the last linearization: for Gauss-Newton at the values before the last step, for
    /// Levenberg-Marquardt and dog leg at the final values.
    pub sqrt_information: SqrtInformation,
    /// The elimination order of `sqrt_information`.
    pub ordering: Ordering,
}

/// Optimize `graph` from `initial` (which must hold a value for every variable of the graph).
pub fn optimize(graph: &FactorGraph, initial: &Values, params: &BatchParams) -> Result<BatchResult> {
    params.validate()?;
    let x = graph.values_from(initial)?;
    let last = last_poses(graph, params.keep_last_poses);
    let (x, stats, r, ordering) = optimize_indexed(graph, x, params, &last)?;
    Ok(BatchResult { values: graph.values_to(&x), stats, sqrt_information: r, ordering })
}

/// The indices of the `count` most recently added pose variables, oldest first.
pub(crate) fn last_poses(graph: &FactorGraph, count: usize) -> Vec<usize> {
    last_poses_among(graph, graph.num_variables(), count)
}

/// [`last_poses`] among the first `variables` variables (those in R, for a reordering that leaves
/// the pending ones out).
pub(crate) fn last_poses_among(graph: &FactorGraph, variables: usize, count: usize) -> Vec<usize> {
    let mut out: Vec<usize> = (0..variables).rev().filter(|&v| graph.key(v).is_pose()).take(count).collect();
    out.reverse();
    out
}

/// Block COLAMD ordering of the graph with `last` kept at the end.
pub(crate) fn order(graph: &FactorGraph, last: &[usize]) -> Result<Ordering> {
    colamd(graph.num_variables(), graph.patterns(), last)
}

/// Graphs with at least this many factors are linearized on two threads (when the setting allows
/// two, [`crate::sparse::parallel`], and every factor [`Factor::linearizes_concurrently`]):
/// starting the second thread costs about as much as linearizing a few hundred factors.
///
/// [`Factor::linearizes_concurrently`]: crate::factors::Factor::linearizes_concurrently
const MIN_FACTORS_FOR_TWO_THREADS: usize = 1000;

/// Linearize every factor at `x` into `lins`, reusing the buffers of the linearizations it holds
/// (those of the previous iteration or batch step: the same factors, so the same sizes): the
/// first half of the factors on this thread and the second on another when the graph is large
/// (each factor's linearization is the same on either thread). An error is the first factor's
/// that fails, as on one thread; `lins` then holds no meaningful values.
pub(crate) fn relinearize_all(graph: &FactorGraph, x: &[Variable], lins: &mut Vec<Linearization>) -> Result<()> {
    relinearize_all_on(graph, x, crate::sparse::parallel::threads(), lins)
}

/// [`relinearize_all`] on up to `threads` threads.
fn relinearize_all_on(graph: &FactorGraph, x: &[Variable], threads: usize, lins: &mut Vec<Linearization>) -> Result<()> {
    let n = graph.num_factors();
    lins.resize_with(n, Linearization::default);
    if splits_linearization(graph, threads) {
        let half = n / 2;
        let (first, second) = lins.split_at_mut(half);
        let (first, second) = crate::sparse::parallel::both(threads, || linearize_range(graph, x, 0, first), || linearize_range(graph, x, half, second));
        return first.and(second);
    }
    linearize_range(graph, x, 0, lins)
}

/// The linearizations of every factor at `x`, on up to `threads` threads (the tests' entry).
#[cfg(test)]
fn linearize_all_on(graph: &FactorGraph, x: &[Variable], threads: usize) -> Result<Vec<Linearization>> {
    let mut lins = Vec::new();
    relinearize_all_on(graph, x, threads, &mut lins)?;
    Ok(lins)
}

/// Whether [`relinearize_all`] on up to `threads` threads splits the factors of `graph` over two.
fn splits_linearization(graph: &FactorGraph, threads: usize) -> bool {
    let n = graph.num_factors();
    threads > 1 && n >= MIN_FACTORS_FOR_TWO_THREADS && (0..n).all(|f| graph.factor(f).linearizes_concurrently())
}

/// Linearize the factors `first..first + out.len()` at `x`, in order, into `out`.
fn linearize_range(graph: &FactorGraph, x: &[Variable], first: usize, out: &mut [Linearization]) -> Result<()> {
    let mut vars: Vec<&Variable> = Vec::new();
    for (f, lin) in (first..).zip(out.iter_mut()) {
        vars.clear();
        vars.extend(graph.factor_variables(f).iter().map(|&v| &x[v]));
        crate::factors::linearize_into(graph.factor(f), &vars, lin)?;
    }
    Ok(())
}

/// chi2 at `x` and, when it comes with them, the linearizations there (into `lins`, whose buffers
/// are reused; `true` when they are at `x`): without robust kernels the whitened rhs of each
/// factor is −S e, so Σ ||b_f||² is chi2 (eq. 3) and one evaluation of the errors serves both.
/// With a robust kernel (the rhs is reweighted) or a linearization that fails (non-finite), chi2
/// is evaluated on its own and `lins` are not at `x`.
fn chi2_and_linearization(graph: &FactorGraph, x: &[Variable], lins: &mut Vec<Linearization>) -> Result<(f64, bool)> {
    if !graph.has_robust_kernel() && relinearize_all(graph, x, lins).is_ok() {
        return Ok((chi2_of(lins), true));
    }
    Ok((graph.chi2(x)?, false))
}

/// Σ ||b_f||² of linearizations without robust kernels: chi2 at their point (b_f = −S e_f).
pub(crate) fn chi2_of(lins: &[Linearization]) -> f64 {
    lins.iter().map(|l| l.rhs.iter().map(|v| v * v).sum::<f64>()).sum()
}

/// The linearized system as the factorizations take it.
fn placed_rows<'a>(positions: &'a [Vec<usize>], lins: &'a [Linearization]) -> Vec<PlacedRows<'a>> {
    positions.iter().zip(lins).map(|(p, l)| PlacedRows { positions: p, linearization: l }).collect()
}

fn singular(graph: &FactorGraph, ordering: &Ordering, p: crate::sparse::solve::SingularPivot) -> crate::Error {
    graph.under_constrained(
        ordering.order[p.position],
        format!("pivot {} of its block is {:e} in the Cholesky factorization", p.row, p.pivot),
    )
}

/// Factor the linearized system (at `values`) under `ordering` by `method`. Block Cholesky squares
/// the condition number of A: where it meets a negligible pivot at a variable the factors determine
/// by structure ([`super::determined`]: its columns are merely large, as the lever arms of a
/// diverging iterate make them), R comes from QR of A instead. A negligible pivot of a variable
/// that is not determined is an under-constrained error naming it.
pub(crate) fn factor_system(
    graph: &FactorGraph,
    ordering: &Ordering,
    symbolic: &Symbolic,
    positions: &[Vec<usize>],
    lins: &[Linearization],
    values: &[Variable],
    method: Factorization,
) -> Result<SqrtInformation> {
    let placed = placed_rows(positions, lins);
    let mut determined = None;
    if method == Factorization::Cholesky {
        match symbolic.factor(&placed, None) {
            Ok(r) => return Ok(r),
            Err(p) => {
                let d = structurally_determined(graph, values)?;
                if !d[ordering.order[p.position]] {
                    return Err(singular(graph, ordering, p));
                }
                determined = Some(d);
            }
        }
    }
    let r = crate::sparse::qr::factor(&graph.dims_by_position(&ordering.order), &placed);
    // Givens rounding leaves tiny nonzero pivots where a column is dependent: compare each pivot
    // with its column of A, as the incremental solver does.
    let mut column_norms_squared = vec![0.0; r.dim()];
    for (pos, lin) in positions.iter().zip(lins) {
        add_column_norms(&mut column_norms_squared, &r, pos, lin);
    }
    for k in 0..r.len() {
        let row = r.row(k);
        for i in 0..row.dim() {
            let pivot = row.diag(i, i);
            let scale = column_norms_squared[r.scalar_offset(k) + i];
            if !(pivot * pivot > 1e-14 * scale) {
                let v = ordering.order[k];
                if pivot != 0.0 && determined.get_or_insert(structurally_determined(graph, values)?)[v] {
                    continue;
                }
                return Err(graph.under_constrained(
                    v,
                    format!("pivot {i} of its block in R (QR) is {pivot:e} against a column norm {:e}", scale.sqrt()),
                ));
            }
        }
    }
    Ok(r)
}

/// [`factor_system`] for damped systems (Levenberg-Marquardt): block Cholesky of AᵀA + λD.
fn factor_damped(
    graph: &FactorGraph,
    ordering: &Ordering,
    symbolic: &Symbolic,
    positions: &[Vec<usize>],
    lins: &[Linearization],
    damping: Damping,
) -> Result<SqrtInformation> {
    symbolic.factor(&placed_rows(positions, lins), Some(damping)).map_err(|p| singular(graph, ordering, p))
}

/// Accumulate the squared column norms of A, (AᵀA)_ii, of one linearized factor placed at
/// `positions`: the scale against which a pivot of R counts as negligible.
pub(crate) fn add_column_norms(norms: &mut [f64], r: &SqrtInformation, positions: &[usize], lin: &Linearization) {
    for (&p, block) in positions.iter().zip(&lin.blocks) {
        let (o, d) = (r.scalar_offset(p), r.block_dim(p));
        let column = &mut norms[o..o + d];
        for row in block.chunks_exact(d) {
            for (n, v) in column.iter_mut().zip(row) {
                *n += v * v;
            }
        }
    }
}

/// Back-substitute Rδ = d; a singular pivot is an under-constrained error.
pub(crate) fn solve(graph: &FactorGraph, ordering: &Ordering, r: &SqrtInformation) -> Result<Vec<f64>> {
    let mut delta = vec![0.0; r.dim()];
    r.back_substitute(&mut delta).map_err(|p| {
        graph.under_constrained(ordering.order[p.position], format!("pivot {} of its block in R is {:e}", p.row, p.pivot))
    })?;
    if let Some(i) = delta.iter().position(|v| !v.is_finite()) {
        return Err(Error::Numerical(format!("the solution has a non-finite entry at scalar position {i}")));
    }
    Ok(delta)
}

/// out = x ⊕ δ with δ in position order, reusing `out`'s values (one buffer per optimization).
pub(crate) fn retract_all(ordering: &Ordering, r: &SqrtInformation, x: &[Variable], delta: &[f64], out: &mut Vec<Variable>) {
    if out.len() != x.len() {
        *out = x.to_vec();
    }
    for (v, (value, target)) in x.iter().zip(out.iter_mut()).enumerate() {
        let o = r.scalar_offset(ordering.position[v]);
        target.retract_from(value, &delta[o..o + value.dim()]);
    }
}

/// A·v, per factor rows concatenated; v in position order.
fn jacobian_times(lins: &[Linearization], positions: &[Vec<usize>], r: &SqrtInformation, v: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for (lin, pos) in lins.iter().zip(positions) {
        for i in 0..lin.rows {
            let mut acc = 0.0;
            for (block, &p) in lin.blocks.iter().zip(pos) {
                let d = r.block_dim(p);
                let o = r.scalar_offset(p);
                for c in 0..d {
                    acc += block[i * d + c] * v[o + c];
                }
            }
            out.push(acc);
        }
    }
    out
}

/// Aᵀb in position order.
fn gradient(lins: &[Linearization], positions: &[Vec<usize>], r: &SqrtInformation) -> Vec<f64> {
    let mut g = vec![0.0; r.dim()];
    for (lin, pos) in lins.iter().zip(positions) {
        for (block, &p) in lin.blocks.iter().zip(pos) {
            let d = r.block_dim(p);
            let o = r.scalar_offset(p);
            for i in 0..lin.rows {
                for c in 0..d {
                    g[o + c] += block[i * d + c] * lin.rhs[i];
                }
            }
        }
    }
    g
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// `f()`, its seconds added to `phase`.
fn timed<T>(phase: &mut f64, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = f();
    *phase += start.elapsed().as_secs_f64();
    out
}

fn check_chi2(chi2: f64, what: &str) -> Result<f64> {
    if chi2.is_finite() {
        Ok(chi2)
    } else {
        Err(Error::Numerical(format!("chi2 became non-finite ({chi2}) {what}")))
    }
}

/// The optimization on index-ordered values. Returns values, stats, the last R and its ordering.
pub(crate) fn optimize_indexed(
    graph: &FactorGraph,
    mut x: Vec<Variable>,
    params: &BatchParams,
    last: &[usize],
) -> Result<(Vec<Variable>, BatchStats, SqrtInformation, Ordering)> {
    let start = Instant::now();
    let mut phases = PhaseSeconds::default();
    let ordering = timed(&mut phases.ordering, || order(graph, last))?;
    let positions = placed_positions(graph, &ordering.position);
    let symbolic = timed(&mut phases.factor, || Symbolic::new(&graph.dims_by_position(&ordering.order), positions.iter().map(|p| p.as_slice())));
    let mut lins = Vec::new();
    let (initial, linearized) = timed(&mut phases.linearize, || chi2_and_linearization(graph, &x, &mut lins))?;
    let mut chi2 = check_chi2(initial, "at the initial values")?;
    let mut stats = BatchStats { initial_chi2: chi2, ..Default::default() };
    if !linearized {
        timed(&mut phases.linearize, || relinearize_all(graph, &x, &mut lins))?;
    }
    let mut r = timed(&mut phases.factor, || factor_system(graph, &ordering, &symbolic, &positions, &lins, &x, params.factorization))?;
    // x ⊕ δ of each step, swapped with x when accepted
    let mut candidate: Vec<Variable> = Vec::new();
    // The convergence tests of an accepted step. A damped or trust-region-limited step (`full`
    // false) that barely lowers chi2 or barely moves says the damping holds it back, not that the
    // minimum is reached: only the absolute test applies to it.
    // A relative decrease below tolerance is convergence only when the model, too, predicted
    // little (`predicted`, the decrease the linearized model promised for the step): an actual
    // decrease far below a large prediction means the model is poor there, not that the minimum is
    // reached.
    let converged_by = |old: f64, new: f64, step: f64, full: bool, predicted: f64| -> Option<StopReason> {
        if new <= params.absolute_tolerance {
            Some(StopReason::AbsoluteTolerance)
        } else if full && (old - new).abs() <= params.relative_tolerance * old && predicted <= PREDICTED_FACTOR * params.relative_tolerance * old {
            Some(StopReason::RelativeDecrease)
        } else if full && step <= params.step_tolerance {
            Some(StopReason::StepSize)
        } else {
            None
        }
    };
    match params.method {
        Method::GaussNewton => {
            for _ in 0..params.max_iterations {
                let delta = timed(&mut phases.solve, || solve(graph, &ordering, &r))?;
                // the model's decrease for the Gauss-Newton step, ‖b‖² - ‖b - Aδ‖² = ‖d‖²
                let predicted: f64 = r.rhs().iter().map(|v| v * v).sum();
                retract_all(&ordering, &r, &x, &delta, &mut candidate);
                std::mem::swap(&mut x, &mut candidate);
                let (new, linearized) = timed(&mut phases.linearize, || chi2_and_linearization(graph, &x, &mut lins))?;
                let new = check_chi2(new, "after a Gauss-Newton step")?;
                stats.iterations += 1;
                stats.chi2_history.push(new);
                let done = converged_by(chi2, new, max_abs(&delta), true, predicted);
                chi2 = new;
                if let Some(reason) = done {
                    stats.stop_reason = reason;
                    break;
                }
                if !linearized {
                    timed(&mut phases.linearize, || relinearize_all(graph, &x, &mut lins))?;
                }
                symbolic.recycle(std::mem::take(&mut r));
                r = timed(&mut phases.factor, || factor_system(graph, &ordering, &symbolic, &positions, &lins, &x, params.factorization))?;
            }
        }
        Method::LevenbergMarquardt => {
            // Nielsen's λ update (Madsen, Nielsen, Tingleff 2004, "Methods for non-linear least
            // squares problems", 3.2): an accepted step scales λ by max(1/3, 1 - (2ρ - 1)³) with
            // ρ = actual / predicted decrease, a rejected one by ν, which doubles on each rejection
            // in a row (starting from `lambda_factor`).
            let mut lambda = params.lambda_initial;
            let mut nu = params.lambda_factor;
            let mut attempts = 0usize;
            let damping_diagonal = |lins: &[Linearization]| {
                let mut d = vec![0.0; r.dim()];
                for (pos, lin) in positions.iter().zip(lins) {
                    add_column_norms(&mut d, &r, pos, lin);
                }
                d.iter_mut().for_each(|v| *v = v.clamp(LM_MIN_DIAGONAL, LM_MAX_DIAGONAL));
                d
            };
            let mut g = gradient(&lins, &positions, &r);
            let mut diagonal = damping_diagonal(&lins);
            'outer: while stats.iterations < params.max_iterations {
                loop {
                    attempts += 1;
                    let damping = Damping { lambda, min_diagonal: LM_MIN_DIAGONAL, max_diagonal: LM_MAX_DIAGONAL };
                    let step = timed(&mut phases.factor, || factor_damped(graph, &ordering, &symbolic, &positions, &lins, damping))
                        .and_then(|rd| timed(&mut phases.solve, || solve(graph, &ordering, &rd)).map(|d| (rd, d)));
                    if let Ok((rd, delta)) = step {
                        retract_all(&ordering, &rd, &x, &delta, &mut candidate);
                        symbolic.recycle(rd);
                        let new = timed(&mut phases.linearize, || graph.chi2(&candidate))?;
                        // (AᵀA + λD)δ = Aᵀb gives the model's decrease 2δᵀg - δᵀAᵀAδ = δᵀ(g + λDδ)
                        let predicted: f64 = delta.iter().zip(&g).zip(&diagonal).map(|((d, g), h)| d * (g + lambda * h * d)).sum();
                        let rho = if predicted > 0.0 && new.is_finite() { (chi2 - new) / predicted } else { -1.0 };
                        if rho > 0.0 && new <= chi2 {
                            std::mem::swap(&mut x, &mut candidate);
                            stats.iterations += 1;
                            stats.chi2_history.push(new);
                            let done = converged_by(chi2, new, max_abs(&delta), lambda <= UNDAMPED_LAMBDA, predicted);
                            chi2 = new;
                            lambda = (lambda * (1.0 / 3.0f64).max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-15);
                            nu = params.lambda_factor;
                            timed(&mut phases.linearize, || relinearize_all(graph, &x, &mut lins))?;
                            if let Some(reason) = done {
                                stats.stop_reason = reason;
                                break 'outer;
                            }
                            g = gradient(&lins, &positions, &r);
                            diagonal = damping_diagonal(&lins);
                            break;
                        }
                    }
                    lambda *= nu;
                    nu *= 2.0;
                    if lambda > params.lambda_max || attempts > 10 * params.max_iterations {
                        stats.stop_reason = StopReason::NoDecrease; // no damping gives a decrease
                        break 'outer;
                    }
                }
            }
            r = timed(&mut phases.factor, || factor_system(graph, &ordering, &symbolic, &positions, &lins, &x, Factorization::Cholesky))?;
        }
        Method::DogLeg => {
            let mut radius = params.trust_region_initial;
            let mut attempts = 0usize;
            let mut g = gradient(&lins, &positions, &r);
            let mut gn = timed(&mut phases.solve, || solve(graph, &ordering, &r))?;
            while stats.iterations < params.max_iterations {
                attempts += 1;
                let g_norm = norm(&g);
                if g_norm == 0.0 {
                    stats.stop_reason = StopReason::ZeroGradient;
                    break;
                }
                let ag = jacobian_times(&lins, &positions, &r, &g);
                let alpha = g_norm * g_norm / ag.iter().map(|v| v * v).sum::<f64>().max(f64::MIN_POSITIVE);
                let gn_norm = norm(&gn);
                let radius_used = radius;
                let delta: Vec<f64> = if gn_norm <= radius {
                    gn.clone()
                } else if alpha * g_norm >= radius {
                    g.iter().map(|v| v * radius / g_norm).collect()
                } else {
                    let sd: Vec<f64> = g.iter().map(|v| v * alpha).collect();
                    let diff: Vec<f64> = gn.iter().zip(&sd).map(|(a, b)| a - b).collect();
                    let (a, b, c) = (
                        diff.iter().map(|v| v * v).sum::<f64>(),
                        2.0 * sd.iter().zip(&diff).map(|(s, d)| s * d).sum::<f64>(),
                        sd.iter().map(|v| v * v).sum::<f64>() - radius * radius,
                    );
                    let beta = (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a);
                    sd.iter().zip(&diff).map(|(s, d)| s + beta * d).collect()
                };
                // predicted decrease |b|² - |b - Aδ|² = 2 bᵀAδ - |Aδ|²
                let ad = jacobian_times(&lins, &positions, &r, &delta);
                let b: Vec<f64> = lins.iter().flat_map(|l| l.rhs.iter().copied()).collect();
                let predicted = 2.0 * b.iter().zip(&ad).map(|(x, y)| x * y).sum::<f64>() - ad.iter().map(|v| v * v).sum::<f64>();
                retract_all(&ordering, &r, &x, &delta, &mut candidate);
                let new = timed(&mut phases.linearize, || graph.chi2(&candidate))?;
                let rho = if predicted > 0.0 && new.is_finite() { (chi2 - new) / predicted } else { -1.0 };
                let step_norm = norm(&delta);
                if rho > 0.75 {
                    radius = radius.max(3.0 * step_norm);
                } else if rho < 0.25 {
                    radius = 0.5 * step_norm.min(radius);
                }
                if rho > 0.0 && new <= chi2 {
                    std::mem::swap(&mut x, &mut candidate);
                    stats.iterations += 1;
                    stats.chi2_history.push(new);
                    let done = converged_by(chi2, new, max_abs(&delta), gn_norm <= radius_used, predicted);
                    chi2 = new;
                    timed(&mut phases.linearize, || relinearize_all(graph, &x, &mut lins))?;
                    symbolic.recycle(std::mem::take(&mut r));
                    r = timed(&mut phases.factor, || factor_system(graph, &ordering, &symbolic, &positions, &lins, &x, params.factorization))?;
                    if let Some(reason) = done {
                        stats.stop_reason = reason;
                        break;
                    }
                    g = gradient(&lins, &positions, &r);
                    gn = timed(&mut phases.solve, || solve(graph, &ordering, &r))?;
                } else if radius < 1e-12 || attempts > 10 * params.max_iterations {
                    stats.stop_reason = StopReason::NoDecrease; // the trust region collapsed
                    break;
                }
            }
        }
    }
    stats.converged = stats.stop_reason.is_convergence();
    stats.final_chi2 = chi2;
    stats.nnz_r = r.nnz();
    stats.two_thread_factorizations = symbolic.two_thread_factorizations();
    stats.phase_seconds = phases;
    stats.seconds = start.elapsed().as_secs_f64();
    Ok((x, stats, r, ordering))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point2, Point3, Pose2};
    use crate::testing::Rng;

    /// A chain of `n` poses with a loop closure every 10, and random values.
    fn chain(n: u64) -> (FactorGraph, Vec<Variable>) {
        let mut rng = Rng::new(11);
        let g = super::super::system::tests::chain_with_loops(n, 10);
        let x = (0..n).map(|_| Variable::new(Pose2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0), rng.uniform(-3.0, 3.0)))).collect();
        (g, x)
    }

    #[test]
    fn two_threads_linearize_every_factor_as_one_does() {
        let (g, x) = chain(1500);
        assert!(splits_linearization(&g, 2) && !splits_linearization(&g, 1));
        let one = linearize_all_on(&g, &x, 1).unwrap();
        let two = linearize_all_on(&g, &x, 2).unwrap();
        assert_eq!(one.len(), g.num_factors());
        assert_eq!(one.len(), two.len());
        for (a, b) in one.iter().zip(&two) {
            assert_eq!((a.rows, &a.blocks, &a.rhs), (b.rows, &b.blocks, &b.rhs));
        }
    }

    #[test]
    fn relinearizing_into_old_buffers_gives_the_bits_of_a_fresh_linearization() {
        let (g, x) = chain(1500);
        let mut rng = Rng::new(5);
        let elsewhere: Vec<Variable> = x.iter().map(|_| Variable::new(Pose2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0), rng.uniform(-3.0, 3.0)))).collect();
        let fresh = linearize_all_on(&g, &x, 1).unwrap();
        for threads in [1, 2] {
            // buffers of another point, of as many factors, of fewer and of more
            for len in [g.num_factors(), 10, g.num_factors() + 7] {
                let mut lins = linearize_all_on(&g, &elsewhere, 1).unwrap();
                lins.truncate(len);
                while lins.len() < len {
                    lins.push(Linearization { rows: 1, blocks: vec![vec![f64::NAN; 2]], rhs: vec![f64::NAN] });
                }
                relinearize_all_on(&g, &x, threads, &mut lins).unwrap();
                assert_eq!(lins.len(), fresh.len());
                for (a, b) in lins.iter().zip(&fresh) {
                    let bits = |l: &Linearization| (l.rows, l.blocks.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(), l.rhs.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
                    assert_eq!(bits(a), bits(b), "{threads} threads, buffers of {len}");
                    assert_eq!(a.blocks.iter().map(Vec::len).collect::<Vec<_>>(), b.blocks.iter().map(Vec::len).collect::<Vec<_>>());
                }
            }
        }
    }

    #[test]
    fn one_factor_that_must_stay_on_the_callers_thread_keeps_the_graph_on_one() {
        use crate::factors::test_support::AlteredBetween;
        use crate::factors::{BetweenPose2, Factor, Robust, RobustKernel};
        use crate::key::Key;
        let noise = crate::noise::Gaussian::isotropic(3, 0.1).unwrap();
        // a between factor that must be evaluated on the caller's thread
        let caller_thread_only = || AlteredBetween {
            inner: BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(1.0, 0.0, 0.0), noise.clone()).unwrap(),
            short_error: false,
            concurrent: false,
        };
        for extra in [Box::new(caller_thread_only()) as Box<dyn Factor>, Box::new(Robust::new(Box::new(caller_thread_only()), RobustKernel::Huber(1.0)).unwrap())] {
            let (mut g, _) = chain(1500);
            assert!(splits_linearization(&g, 2));
            g.add_factor(extra).unwrap();
            assert!(!splits_linearization(&g, 2));
        }
    }

    #[test]
    fn the_error_of_a_split_linearization_is_the_first_failing_factors() {
        let (g, mut x) = chain(1500);
        // a landmark's value where a pose belongs: the factors on it cannot be linearized
        x[1200] = Variable::new(Point2::new(0.0, 0.0));
        let one = linearize_all_on(&g, &x, 1).unwrap_err().to_string();
        assert_eq!(linearize_all_on(&g, &x, 2).unwrap_err().to_string(), one);
        // a failure in the first half as well (of another kind, to tell the two apart): that one is
        // reported, on one thread or two
        x[100] = Variable::new(Point3::new(0.0, 0.0, 0.0));
        let first = linearize_all_on(&g, &x, 1).unwrap_err().to_string();
        assert_ne!(first, one, "{first}");
        // (the message names the factor's variables)
        assert!(one.contains("must be a Pose2, got a Point2") && one.contains("the factor on x1199, x1200"), "{one}");
        assert!(first.contains("got a Point3") && first.contains("the factor on x99, x100"), "{first}");
        assert_eq!(linearize_all_on(&g, &x, 2).unwrap_err().to_string(), first);
    }
}
