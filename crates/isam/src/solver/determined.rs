//! Which variables the factors determine by their structure: the test that keeps the
//! under-constrained error for truly unanchored parts of a problem.
//!
//! A pivot r_ii of R that is negligible against its column of A (|r_ii| ≤ τ‖A_i‖) usually means a
//! gauge freedom or a landmark seen too few times. But from a diverging iterate the columns of A
//! grow with the lever arms of the loop closures (a Pose2 between factor's Jacobian holds
//! R_iᵀ(t_j - t_i)), and a pivot of a pose that its odometry determines can fall below τ‖A_i‖.
//! The structural rule decides such cases:
//! - a variable with a factor of its own (a prior) whose whitened Jacobian block has full column
//!   rank is determined;
//! - a variable v of a factor whose other variables are all determined is determined when the
//!   factor's block for v, S·∂e/∂v, has full column rank (odometry from a determined pose, a
//!   Cartesian or range-bearing sighting from a determined pose).
//!
//! The closure of these two rules over the graph is computed by a queue over factors. It is
//! conservative: a variable that only several factors together determine (a landmark seen by two
//! bearings) is not marked, and the pivot test keeps the last word on it.

use super::system::FactorGraph;
use crate::error::Result;
use crate::values::Variable;

/// A block whose smallest singular value is at most this fraction of its largest is rank-deficient.
const RANK_TOLERANCE: f64 = 1e-12;

/// Whether a row-major `rows x cols` block has full column rank (by its singular values).
fn full_column_rank(block: &[f64], rows: usize, cols: usize) -> bool {
    if cols == 0 || rows < cols || block.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let m = nalgebra::DMatrix::from_row_slice(rows, cols, block);
    let singular = m.singular_values();
    let largest = singular.max();
    let smallest = singular.min();
    largest > 0.0 && smallest > RANK_TOLERANCE * largest
}

/// The closure of the rules of the module documentation, kept up to date as variables and factors
/// arrive ([`Determination::extend`]): the rules are monotone (a new factor can only determine more
/// variables), so each factor is looked at once, when it arrives or when all but one of its
/// variables have become determined. Derived state: rebuilt from the graph when the graph is
/// renumbered (removals) and never saved.
#[derive(Clone, Debug, Default)]
pub(crate) struct Determination {
    determined: Vec<bool>,
    /// Per variable, the factors on it.
    factors_of: Vec<Vec<usize>>,
    /// Per factor, how many of its variables are not determined yet.
    open: Vec<usize>,
}

impl Determination {
    /// Take in the variables and factors added to `graph` since the last call (Jacobians at
    /// `values`, one per variable) and propagate.
    pub(crate) fn extend(&mut self, graph: &FactorGraph, values: &[Variable]) -> Result<()> {
        self.determined.resize(graph.num_variables(), false);
        self.factors_of.resize(graph.num_variables(), Vec::new());
        let mut ready = Vec::new();
        for f in self.open.len()..graph.num_factors() {
            let vars = graph.factor_variables(f);
            for &v in vars {
                self.factors_of[v].push(f);
            }
            let open = vars.iter().filter(|&&v| !self.determined[v]).count();
            self.open.push(open);
            if open == 1 {
                ready.push(f);
            }
        }
        while let Some(f) = ready.pop() {
            let vars = graph.factor_variables(f);
            let Some(slot) = vars.iter().position(|&v| !self.determined[v]) else { continue };
            let v = vars[slot];
            let lin = graph.linearize(f, values)?;
            if !full_column_rank(&lin.blocks[slot], lin.rows, graph.kind(v).dim()) {
                continue;
            }
            self.determined[v] = true;
            for &g in &self.factors_of[v] {
                self.open[g] -= 1;
                if self.open[g] == 1 {
                    ready.push(g);
                }
            }
        }
        Ok(())
    }

    /// Whether variable `v` (by index) is determined, as of the last [`Determination::extend`].
    pub(crate) fn is_determined(&self, v: usize) -> bool {
        self.determined.get(v).copied().unwrap_or(false)
    }
}

/// For every variable (by index), whether the factors determine it by the rules of the module
/// documentation, with the Jacobians taken at `values` (one value per variable).
pub(crate) fn structurally_determined(graph: &FactorGraph, values: &[Variable]) -> Result<Vec<bool>> {
    let mut d = Determination::default();
    d.extend(graph, values)?;
    Ok(d.determined)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Bearing2, BetweenPose2, Prior};
    use crate::geometry::{Point2, Pose2};
    use crate::key::Key;
    use crate::noise::Gaussian;
    use crate::values::VariableKind;

    fn graph_with(prior: bool, bearings: usize) -> (FactorGraph, Vec<Variable>) {
        let mut g = FactorGraph::new();
        let noise = Gaussian::isotropic(3, 0.1).unwrap();
        let mut values = Vec::new();
        for i in 0..3 {
            g.add_variable(Key::pose(i), VariableKind::of::<Pose2>()).unwrap();
            // far from each other: the lever arms of a diverged iterate
            values.push(Variable::new(Pose2::new(1e6 * i as f64, -3e5 * i as f64, 0.7 * i as f64)));
        }
        g.add_variable(Key::landmark(0), VariableKind::of::<Point2>()).unwrap();
        values.push(Variable::new(Point2::new(5.0, 5.0)));
        if prior {
            g.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), noise.clone()).unwrap())).unwrap();
        }
        for i in 1..3 {
            g.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), Pose2::new(1.0, 0.0, 0.1), noise.clone()).unwrap()))
                .unwrap();
        }
        for i in 0..bearings {
            let bearing = Bearing2::new(Key::pose(i as u64), Key::landmark(0), 0.3, Gaussian::isotropic(1, 0.01).unwrap()).unwrap();
            g.add_factor(Box::new(bearing)).unwrap();
        }
        (g, values)
    }

    #[test]
    fn odometry_from_an_anchored_pose_determines_the_chain() {
        let (g, values) = graph_with(true, 0);
        assert_eq!(structurally_determined(&g, &values).unwrap(), vec![true, true, true, false]);
    }

    #[test]
    fn without_a_prior_nothing_is_determined() {
        let (g, values) = graph_with(false, 0);
        assert_eq!(structurally_determined(&g, &values).unwrap(), vec![false; 4]);
    }

    #[test]
    fn a_single_bearing_does_not_determine_a_landmark_and_two_are_left_to_the_pivot_test() {
        for bearings in [1, 2] {
            let (g, values) = graph_with(true, bearings);
            assert!(!structurally_determined(&g, &values).unwrap()[3], "{bearings} bearing(s)");
        }
    }

    #[test]
    fn extending_factor_by_factor_gives_the_closure_of_the_whole_graph() {
        let (g, values) = graph_with(true, 2);
        let whole = structurally_determined(&g, &values).unwrap();
        // the same factors arriving in reverse order, one at a time
        let mut partial = FactorGraph::new();
        for v in 0..g.num_variables() {
            partial.add_variable(g.key(v), g.kind(v)).unwrap();
        }
        let mut d = Determination::default();
        for f in (0..g.num_factors()).rev() {
            partial.add_factor(g.factor(f).clone_factor()).unwrap();
            d.extend(&partial, &values).unwrap();
        }
        assert_eq!((0..g.num_variables()).map(|v| d.is_determined(v)).collect::<Vec<_>>(), whole);
        assert_eq!(whole, vec![true, true, true, false]);
    }

    #[test]
    fn rank_of_small_blocks() {
        assert!(full_column_rank(&[1.0, 0.0, 0.0, 1e-3], 2, 2));
        assert!(!full_column_rank(&[1.0, 2.0, 2.0, 4.0], 2, 2));
        assert!(!full_column_rank(&[1.0, 2.0], 1, 2));
        assert!(!full_column_rank(&[f64::NAN, 0.0, 0.0, 1.0], 2, 2));
    }
}
