//! Removing factors and variables from the incremental solver (iSAM 1.7's `remove_factor` /
//! `remove_node`).
//!
//! A removal is queued and takes effect at the next [`Isam::update`] (or [`Isam::batch_step`] /
//! [`Isam::finish`]): the factor graph is rebuilt without the removed factors and variables (removing
//! a variable removes every factor on it), the linearization point becomes the current estimate of
//! the remaining variables, and that update is a batch step (relinearize, reorder, refactor). Rows
//! cannot be taken out of R by Givens rotations, so refactoring is the exact way to forget them.
//! Until the batch step succeeds, every update is a batch step.

use super::Isam;
use crate::error::{Error, Result};
use crate::key::Key;
use crate::ordering::Ordering;
use crate::sparse::SqrtInformation;
use std::collections::{BTreeSet, HashSet};

/// The handle of a factor added to an [`Isam`], returned by [`Isam::add_factor`]. Handles are never
/// reused, and stay valid when other factors are removed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct FactorId(pub u64);

impl std::fmt::Display for FactorId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "factor #{}", self.0)
    }
}

/// Factors and variables queued for removal.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct PendingRemovals {
    pub factors: BTreeSet<FactorId>,
    pub variables: Vec<Key>,
}

impl PendingRemovals {
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty() && self.variables.is_empty()
    }
}

impl Isam {
    /// The handles of the current factors, by factor index (the order of [`Isam::graph`]).
    pub fn factor_ids(&self) -> &[FactorId] {
        &self.problem.factor_ids
    }

    /// The handle of the factor at `index` in [`Isam::graph`], if there is one.
    pub fn factor_id(&self, index: usize) -> Option<FactorId> {
        self.problem.factor_ids.get(index).copied()
    }

    /// Queue the factor `id` for removal; it leaves the problem at the next update, which is then a
    /// batch step. An error if no current factor has this handle or it is already queued.
    pub fn remove_factor(&mut self, id: FactorId) -> Result<()> {
        if !self.problem.factor_ids.contains(&id) {
            return Err(Error::InvalidInput(format!("{id} is not a factor of the problem (never added, or already removed)")));
        }
        if !self.pending.removals.factors.insert(id) {
            return Err(Error::InvalidInput(format!("{id} is already queued for removal")));
        }
        Ok(())
    }

    /// Queue the variable `key` and every factor on it for removal; they leave the problem at the next
    /// update, which is then a batch step. Variables that only the removed factors constrained become
    /// under-constrained (reported by that update).
    pub fn remove_variable(&mut self, key: Key) -> Result<()> {
        if self.problem.graph.index_of(key).is_none() {
            return Err(Error::key(key, "is not a variable of the problem"));
        }
        if self.pending.removals.variables.contains(&key) {
            return Err(Error::key(key, "is already queued for removal"));
        }
        self.pending.removals.variables.push(key);
        Ok(())
    }

    /// Whether removals are queued for the next update.
    pub fn has_pending_removals(&self) -> bool {
        !self.pending.removals.is_empty()
    }

    /// Rebuild the graph without the queued factors and variables. The estimate of the remaining
    /// variables is unchanged; R is left empty and the next batch step refactors it.
    pub(super) fn apply_removals(&mut self) -> Result<bool> {
        if self.pending.removals.is_empty() {
            return Ok(false);
        }
        // Everything that can fail comes first: an error leaves the solver and the queue as they
        // were.
        let removed_vars: HashSet<usize> =
            self.pending.removals.variables.iter().filter_map(|&k| self.problem.graph.index_of(k)).collect();
        let estimate = self.estimate_vec()?;
        let keep_factor: Vec<bool> = (0..self.problem.graph.num_factors())
            .map(|f| {
                !self.pending.removals.factors.contains(&self.problem.factor_ids[f])
                    && !self.problem.graph.factor_variables(f).iter().any(|v| removed_vars.contains(v))
            })
            .collect();
        let keep_variable: Vec<bool> = (0..self.problem.graph.num_variables()).map(|v| !removed_vars.contains(&v)).collect();
        self.problem.graph.retain(&keep_variable, &keep_factor)?;
        // the graph is renumbered: the structural determination starts again when needed
        self.structure = Default::default();
        self.pending.removals = PendingRemovals::default();
        let linpoint: Vec<_> = estimate.into_iter().zip(&keep_variable).filter(|(_, &keep)| keep).map(|(x, _)| x).collect();
        let factor_ids: Vec<FactorId> = self.problem.factor_ids.iter().zip(&keep_factor).filter(|(_, &keep)| keep).map(|(&id, _)| id).collect();
        let new_graph = &self.problem.graph;
        let dims: Vec<usize> = (0..new_graph.num_variables()).map(|v| new_graph.kind(v).dim()).collect();
        self.problem.linpoint = linpoint;
        self.pending.linearizations.clear();
        self.problem.factor_ids = factor_ids;
        self.linear.r = SqrtInformation::with_dims(&dims);
        self.linear.ordering = Ordering::natural(dims.len());
        self.linear.delta = vec![0.0; self.linear.r.dim()];
        self.linear.column_norms_squared = vec![0.0; self.linear.r.dim()];
        self.pending.variables = self.problem.graph.num_variables();
        self.pending.factors = 0;
        self.linear.solved = false;
        self.linear.forget_partial_solution();
        // (R is empty until the batch step: nothing kept of the old numbering)
        self.linearized_factors = 0;
        self.linear.lowest_touched = 0;
        self.linear.partials_since_batch = 0;
        self.pending.needs_batch = true;
        Ok(true)
    }
}

impl Isam {
    /// Variables of the connected components of the factor graph that no unary factor (prior)
    /// anchors, sorted; and whether every factor of those components is a built-in relative
    /// measurement (invariant under a rigid motion of the whole component), which makes them
    /// certainly gauge free.
    fn unanchored_components(&self) -> (Vec<Key>, bool) {
        let n = self.problem.graph.num_variables();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(parent: &mut [usize], mut v: usize) -> usize {
            while parent[v] != v {
                parent[v] = parent[parent[v]];
                v = parent[v];
            }
            v
        }
        let mut anchored = vec![false; n];
        for f in 0..self.problem.graph.num_factors() {
            let vars = self.problem.graph.factor_variables(f);
            if vars.len() == 1 {
                anchored[vars[0]] = true;
            }
            for w in vars.windows(2) {
                let (a, b) = (find(&mut parent, w[0]), find(&mut parent, w[1]));
                parent[a] = b;
            }
        }
        let mut root_anchored = vec![false; n];
        for v in 0..n {
            if anchored[v] {
                let r = find(&mut parent, v);
                root_anchored[r] = true;
            }
        }
        let free: Vec<bool> = (0..n).map(|v| !root_anchored[find(&mut parent, v)]).collect();
        let certain = (0..self.problem.graph.num_factors()).all(|f| {
            let vars = self.problem.graph.factor_variables(f);
            !free[vars[0]] || self.problem.graph.factor(f).is_relative()
        });
        let mut keys: Vec<Key> = (0..n).filter(|&v| free[v]).map(|v| self.problem.graph.key(v)).collect();
        keys.sort();
        (keys, certain)
    }

    /// Before a batch step: a component without a prior whose factors are all built-in relative
    /// measurements is gauge free. The batch Cholesky may not see it (rounding leaves its pivots
    /// small but nonzero), so it is reported from the structure.
    pub(super) fn check_gauge(&self) -> Result<()> {
        let (free, certain) = self.unanchored_components();
        if free.is_empty() || !certain {
            return Ok(());
        }
        Err(Error::UnderConstrained {
            variables: free.iter().take(50).copied().collect(),
            detail: format!(
                "{} variable(s){} form parts of the graph that no prior anchors and whose measurements are all relative: the whole part can move freely (add a prior)",
                free.len(),
                if free.len() > 50 { format!(" ({} not listed)", free.len() - 50) } else { String::new() }
            ),
        })
    }

    /// Add to an under-constrained error the variables of every connected component of the factor
    /// graph that no unary factor (prior) anchors: a disconnected part is then named in full, not
    /// only by the variable whose pivot vanished.
    pub(super) fn explain_under_constrained(&self, e: Error) -> Error {
        let Error::UnderConstrained { mut variables, mut detail } = e else { return e };
        let (free, _) = self.unanchored_components();
        if free.is_empty() || detail.contains("no prior anchors") {
            return Error::UnderConstrained { variables, detail };
        }
        let total = free.len();
        for &k in free.iter().take(50) {
            if !variables.contains(&k) {
                variables.push(k);
            }
        }
        let more = if total > 50 { format!(" and {} more", total - 50) } else { String::new() };
        detail.push_str(&format!(
            "; {total} variable(s){more} belong to parts of the graph that no prior anchors (gauge free)"
        ));
        Error::UnderConstrained { variables, detail }
    }
}
