//! Partial reordering steps (beyond the paper: its batch steps, section IV-B, relinearize,
//! reorder and refactor all of R every time).
//!
//! The Givens updates (eqs. 10-11) fill in only the rows they touch: those from the lowest
//! position a new measurement row reached down to the bottom of R. The rows above it are as the
//! last reordering left them. With [`super::IsamParams::partial_reorders`] = N, the next N batch
//! steps that the schedule asks for after each full one are partial: the variables from that
//! lowest touched position on are reordered by block COLAMD (the most recent pose last, as in
//! batch steps, paper IV-A) over the pattern of their Schur complement, and their rows are
//! refactored from it (`sparse`'s `reorder` module), at the same linearization point x⁰. No
//! factor is relinearized; the system, and so its solution, are what they were up to rounding,
//! only with less fill-in. The (N+1)-th is a full batch step again, which relinearizes. The rows
//! of the factors touching the reordered part are their linearizations at x⁰: those of the last
//! batch step and of the Givens updates since, kept (or computed again, the same numbers, when
//! they were not).
//!
//! What it saves against a full batch step: the relinearization of every factor, and with it the
//! cost evaluations of the relinearization guard; the ordering and factorization of the rows
//! above the lowest touched one. On Victoria Park and Manhattan (`bench/results.md`, session 19)
//! the lowest touched position lies anywhere from 15% to 97% of the way down R.

use super::params::Method;
use super::stats::UpdateStats;
use super::Isam;
use crate::error::Result;
use crate::sparse::cholesky::PlacedRows;
use crate::sparse::reorder::move_blocks;
use std::time::Instant;

impl Isam {
    /// Whether partial reordering steps are on for this solver (Gauss-Newton only).
    pub(super) fn partial_reorders_on(&self) -> bool {
        self.params.partial_reorders > 0 && self.params.method == Method::GaussNewton
    }

    /// Whether a batch step that the schedule asks for now may be a partial reordering step:
    /// after the first batch step (before it the linearization point is the initial guess), and
    /// fewer than `partial_reorders` since the last one.
    pub(super) fn partial_reorder_due(&self) -> bool {
        self.partial_reorders_on()
            && self.counters.batch_steps > 0
            && self.linear.partials_since_batch < self.params.partial_reorders
            && !self.pending.needs_batch
            && self.pending.removals.is_empty()
    }

    /// The linearizations at x⁰ of the first `factors` factors in `batch_linearizations`: those
    /// kept, and the rest computed.
    fn linearizations_at_linearization_point(&mut self, factors: usize) -> Result<()> {
        let lins = &mut self.batch_linearizations;
        lins.truncate(self.linearized_factors.min(lins.len()));
        for f in lins.len()..factors {
            lins.push(self.problem.graph.linearize(f, &self.problem.linpoint)?);
        }
        self.linearized_factors = factors;
        Ok(())
    }

    /// A partial reordering step of R from the lowest row touched since the last reordering
    /// (module docs), before this step's new variables and factors are added. `false` when fewer
    /// than two rows would be reordered, or when their Schur complement lost positive
    /// definiteness to rounding (R is unchanged: the caller takes a full batch step).
    pub(super) fn partial_reorder(&mut self, stats: &mut UpdateStats) -> Result<bool> {
        let n = self.linear.r.len();
        // the rows above the lowest one a Givens update touched are as the last reordering left them
        let first = self.linear.lowest_touched.min(n);
        let bottom = n - first;
        if bottom < 2 {
            return Ok(false);
        }
        let in_r = self.pending.factors;
        let tl = Instant::now();
        self.linearizations_at_linearization_point(in_r)?;
        stats.seconds_linearize += tl.elapsed().as_secs_f64();
        let to = Instant::now();
        let graph = &self.problem.graph;
        let position = &self.linear.ordering.position;
        // the factors that touch the bottom, with their positions
        let touching: Vec<(usize, Vec<usize>)> = (0..in_r)
            .filter(|&f| graph.factor_variables(f).iter().any(|&v| position[v] >= first))
            .map(|f| (f, graph.factor_variables(f).iter().map(|&v| position[v]).collect()))
            .collect();
        // The pattern of the bottom's Schur complement for COLAMD, positions from `first`: the
        // bottom parts of the top rows whose parent is in the bottom (they cover those of the
        // other top rows, `parts_entering`; one row per clique, no row inside another's), and the
        // factors within the bottom (a factor that also touches the top lies in the pattern of
        // the top row of its first position).
        let r = &self.linear.r;
        let mut pattern: Vec<Vec<usize>> = r.parts_entering(first).map(|part| part.iter().map(|&c| c - first).collect()).collect();
        for (_, positions) in touching.iter().filter(|(_, positions)| positions.iter().all(|&p| p >= first)) {
            pattern.push(positions.iter().map(|&p| p - first).collect());
        }
        let last: Vec<usize> = super::batch::last_poses_among(graph, self.pending.variables, self.params.keep_last_poses)
            .into_iter()
            .map(|v| position[v])
            .filter(|&p| p >= first)
            .map(|p| p - first)
            .collect();
        let local = crate::ordering::colamd(bottom, pattern.iter().map(|p| p.as_slice()), &last)?;
        let order: Vec<usize> = local.order.iter().map(|&l| first + l).collect();
        stats.seconds_ordering += to.elapsed().as_secs_f64();
        let tf = Instant::now();
        let moved: Vec<(usize, usize)> = order.iter().map(|&p| (r.scalar_offset(p), r.block_dim(p))).collect();
        let first_scalar = r.scalar_offset(first);
        let placed: Vec<PlacedRows> = touching.iter().map(|(f, positions)| PlacedRows { positions, linearization: &self.batch_linearizations[*f] }).collect();
        let reordered = self.linear.r.reorder_bottom(first, &order, &placed);
        stats.seconds_factor += tf.elapsed().as_secs_f64();
        if reordered.is_err() {
            return Ok(false);
        }
        // The ordering, δ, the column norms and the change tracking move with the blocks.
        let linear = &mut self.linear;
        let old_order = linear.ordering.order[first..].to_vec();
        for (i, &p) in order.iter().enumerate() {
            let v = old_order[p - first];
            linear.ordering.order[first + i] = v;
            linear.ordering.position[v] = first + i;
        }
        move_blocks(&mut linear.delta, first_scalar, &moved);
        move_blocks(&mut linear.column_norms_squared, first_scalar, &moved);
        linear.changes.reorder_bottom(first, first_scalar, &moved);
        // (the bottom's θ is solved again against its new rows: not by the new-variables rule)
        linear.solved_positions = 0;
        linear.solved = false;
        linear.restart_schedule();
        linear.lowest_touched = n;
        linear.partials_since_batch += 1;
        self.counters.partial_reorders += 1;
        stats.partial_reorder = true;
        Ok(true)
    }
}
