//! The nonlinear system: variables (dense indices) and factors with their variable indices.
//!
//! Both solvers keep values as `Vec<Variable>` indexed by variable index (insertion order); the
//! elimination [`crate::ordering::Ordering`] maps indices to positions in R.

use crate::error::{Error, Result};
use crate::factors::{chi2, linearize, Factor, Linearization};
use crate::key::{Key, KeyMap};
use crate::values::{Values, Variable, VariableKind};

/// Variables and factors of a least-squares problem (paper eq. 5).
#[derive(Debug, Default)]
pub struct FactorGraph {
    keys: Vec<Key>,
    index: KeyMap<usize>,
    kinds: Vec<VariableKind>,
    factors: Vec<Box<dyn Factor>>,
    factor_variables: Vec<Vec<usize>>,
}

impl FactorGraph {
    /// An empty graph.
    pub fn new() -> FactorGraph {
        FactorGraph::default()
    }
    /// Register a variable of `kind`; returns its index (an error if the key exists).
    pub fn add_variable(&mut self, key: Key, kind: VariableKind) -> Result<usize> {
        if self.index.contains_key(&key) {
            return Err(Error::Key { key: key, message: "is already a variable".into() });
        }
        let i = self.keys.len();
        self.index.insert(key, i);
        self.keys.push(key);
        self.kinds.push(kind);
        Ok(i)
    }
    /// Add a factor over registered variables; returns its index.
    pub fn add_factor(&mut self, factor: Box<dyn Factor>) -> Result<usize> {
        let mut vars = Vec::with_capacity(factor.keys().len());
        for &k in factor.keys() {
            let v = *self.index.get(&k).ok_or_else(|| Error::Key { key: k, message: format!("is used by factor {} but was never added as a variable", factor.name()),
            })?;
            if vars.contains(&v) {
                return Err(Error::InvalidInput(format!("factor {} lists variable {k} twice", factor.name())));
            }
            vars.push(v);
        }
        if factor.dim() == 0 {
            return Err(Error::InvalidInput(format!("factor {} has no rows", factor.name())));
        }
        self.factors.push(factor);
        self.factor_variables.push(vars);
        Ok(self.factors.len() - 1)
    }
    /// Number of variables.
    pub fn num_variables(&self) -> usize {
        self.keys.len()
    }
    /// Number of factors.
    pub fn num_factors(&self) -> usize {
        self.factors.len()
    }
    /// The key of variable `index`.
    pub fn key(&self, index: usize) -> Key {
        self.keys[index]
    }
    /// All keys by index.
    pub fn keys(&self) -> &[Key] {
        &self.keys
    }
    /// The index of `key`.
    pub fn index_of(&self, key: Key) -> Option<usize> {
        self.index.get(&key).copied()
    }
    /// The kind of variable `index`.
    pub fn kind(&self, index: usize) -> VariableKind {
        self.kinds[index]
    }
    /// Factor `f`.
    pub fn factor(&self, f: usize) -> &dyn Factor {
        self.factors[f].as_ref()
    }
    /// All factors, by factor index.
    pub fn factors(&self) -> &[Box<dyn Factor>] {
        &self.factors
    }
    /// Variable indices of factor `f`.
    pub fn factor_variables(&self, f: usize) -> &[usize] {
        &self.factor_variables[f]
    }
    /// Scalar dimension n.
    pub fn dim(&self) -> usize {
        self.kinds.iter().map(|k| k.dim()).sum()
    }
    /// Scalar measurement rows m.
    pub fn measurement_rows(&self) -> usize {
        self.factors.iter().map(|f| f.dim()).sum()
    }
    /// Linearize factor `f` at `values` (indexed by variable).
    pub fn linearize(&self, f: usize, values: &[Variable]) -> Result<Linearization> {
        let vars: Vec<&Variable> = self.factor_variables[f].iter().map(|&v| &values[v]).collect();
        linearize(self.factors[f].as_ref(), &vars)
    }
    /// chi2 = Σ ||S e||² over all factors at `values`.
    pub fn chi2(&self, values: &[Variable]) -> Result<f64> {
        let mut total = 0.0;
        let mut vars = Vec::new();
        for f in 0..self.factors.len() {
            vars.clear();
            vars.extend(self.factor_variables[f].iter().map(|&v| &values[v]));
            total += chi2(self.factors[f].as_ref(), &vars)?;
        }
        Ok(total)
    }
    /// Whether any factor has a robust kernel (then its linearized rows are reweighted, and their
    /// rhs do not give chi2).
    pub fn has_robust_kernel(&self) -> bool {
        self.factors.iter().any(|f| f.robust_kernel().is_some())
    }
    /// The robust cost Σ ρ(||S e||) over all factors at `values` (equal to [`FactorGraph::chi2`] when
    /// no factor has a robust kernel): what the dog leg and the relinearization guard compare.
    pub fn robust_cost(&self, values: &[Variable]) -> Result<f64> {
        let mut total = 0.0;
        let mut vars = Vec::new();
        for f in 0..self.factors.len() {
            vars.clear();
            vars.extend(self.factor_variables[f].iter().map(|&v| &values[v]));
            total += crate::factors::robust_chi2(self.factors[f].as_ref(), &vars)?;
        }
        Ok(total)
    }
    /// Values indexed by variable, from a [`Values`] map; an error names a missing or mistyped key.
    pub fn values_from(&self, values: &Values) -> Result<Vec<Variable>> {
        self.keys
            .iter()
            .zip(&self.kinds)
            .map(|(&k, &kind)| {
                let v = values.at(k)?;
                if v.kind() != kind {
                    return Err(Error::Key { key: k, message: format!("is a {}, value given is a {}", kind.name(), v.kind().name()) });
                }
                Ok(v.clone())
            })
            .collect()
    }
    /// A [`Values`] map from values indexed by variable.
    pub fn values_to(&self, values: &[Variable]) -> Values {
        let mut out = Values::new();
        for (k, v) in self.keys.iter().zip(values) {
            // keys are unique and values finite by construction
            let _ = out.insert(*k, v.clone());
        }
        out
    }
    /// Dimensions by position for an ordering.
    pub fn dims_by_position(&self, order: &[usize]) -> Vec<usize> {
        order.iter().map(|&v| self.kinds[v].dim()).collect()
    }
    /// The under-constrained error for a singular pivot at variable `index`, naming it and its
    /// neighbours in the graph.
    pub fn under_constrained(&self, index: usize, detail: String) -> Error {
        let mut variables = vec![self.keys[index]];
        let mut connected = 0usize;
        for (f, vars) in self.factor_variables.iter().enumerate() {
            if vars.contains(&index) {
                connected += self.factors[f].dim();
            }
        }
        let detail = format!(
            "{detail}; {} has dimension {} and {connected} measurement rows touch it — add a prior or more measurements",
            self.keys[index],
            self.kinds[index].dim()
        );
        variables.dedup();
        Error::UnderConstrained { variables, detail }
    }
    /// Keep only the variables and factors marked `true` (by index; the survivors keep their
    /// relative order and are renumbered). Every kept factor must use kept variables only: checked
    /// before anything changes, so an error leaves the graph as it was.
    pub(crate) fn retain(&mut self, keep_variable: &[bool], keep_factor: &[bool]) -> Result<()> {
        if keep_variable.len() != self.keys.len() || keep_factor.len() != self.factors.len() {
            return Err(Error::InvalidInput("retain: one flag per variable and per factor expected".into()));
        }
        for (f, vars) in self.factor_variables.iter().enumerate() {
            if let (true, Some(&v)) = (keep_factor[f], vars.iter().find(|&&v| !keep_variable[v])) {
                return Err(Error::InvalidInput(format!(
                    "factor {} would keep the removed variable {}",
                    self.factors[f].name(),
                    self.keys[v]
                )));
            }
        }
        let mut new_index = vec![usize::MAX; self.keys.len()];
        let mut next = 0;
        for (v, &keep) in keep_variable.iter().enumerate() {
            if keep {
                new_index[v] = next;
                next += 1;
            }
        }
        let mut flags = keep_variable.iter();
        self.keys.retain(|_| *flags.next().unwrap_or(&false));
        let mut flags = keep_variable.iter();
        self.kinds.retain(|_| *flags.next().unwrap_or(&false));
        self.index = self.keys.iter().enumerate().map(|(i, &k)| (k, i)).collect();
        let mut flags = keep_factor.iter();
        self.factors.retain(|_| *flags.next().unwrap_or(&false));
        let mut flags = keep_factor.iter();
        self.factor_variables.retain(|_| *flags.next().unwrap_or(&false));
        for vars in &mut self.factor_variables {
            for v in vars.iter_mut() {
                *v = new_index[*v];
            }
        }
        Ok(())
    }
    /// Factor patterns as variable-index slices.
    pub fn patterns(&self) -> impl Iterator<Item = &[usize]> + Clone {
        self.factor_variables.iter().map(|v| v.as_slice())
    }
}

/// Positions of each factor's variables under an ordering.
pub(crate) fn placed_positions(graph: &FactorGraph, position: &[usize]) -> Vec<Vec<usize>> {
    (0..graph.num_factors()).map(|f| graph.factor_variables(f).iter().map(|&v| position[v]).collect()).collect()
}


#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::factors::{BetweenPose2, Prior};
    use crate::geometry::Pose2;
    use crate::noise::Gaussian;

    fn chain(n: u64) -> FactorGraph {
        chain_with_loops(n, 0)
    }

    /// A chain of `n` Pose2 variables: a prior on the first, odometry between neighbours, and a
    /// loop closure from pose i - `loop_every` to pose i at every multiple of `loop_every` (0: none).
    pub(crate) fn chain_with_loops(n: u64, loop_every: u64) -> FactorGraph {
        let mut g = FactorGraph::new();
        let noise = Gaussian::isotropic(3, 0.1).unwrap();
        for i in 0..n {
            g.add_variable(Key::pose(i), VariableKind::of::<Pose2>()).unwrap();
        }
        g.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), noise.clone()).unwrap())).unwrap();
        for i in 1..n {
            g.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), Pose2::new(1.0, 0.1, 0.05), noise.clone()).unwrap())).unwrap();
            if loop_every > 0 && i % loop_every == 0 {
                let closure = Pose2::new(9.0, 1.0, 0.5);
                g.add_factor(Box::new(BetweenPose2::new(Key::pose(i - loop_every), Key::pose(i), closure, noise.clone()).unwrap())).unwrap();
            }
        }
        g
    }

    #[test]
    fn retain_renumbers_variables_and_factors() {
        let mut g = chain(4);
        // drop pose 1 and the two factors on it
        g.retain(&[true, false, true, true], &[true, false, false, true]).unwrap();
        assert_eq!(g.keys(), &[Key::pose(0), Key::pose(2), Key::pose(3)]);
        assert_eq!(g.index_of(Key::pose(3)), Some(2));
        assert_eq!(g.index_of(Key::pose(1)), None);
        assert_eq!(g.num_factors(), 2);
        assert_eq!(g.factor_variables(1), &[1, 2]);
        assert_eq!(g.factor(1).keys(), &[Key::pose(2), Key::pose(3)]);
    }

    #[test]
    fn retain_refuses_a_factor_on_a_removed_variable_and_changes_nothing() {
        let mut g = chain(3);
        let e = g.retain(&[true, false, true], &[true, true, true]).unwrap_err();
        assert!(e.to_string().contains("x1"), "{e}");
        assert_eq!(g.num_variables(), 3);
        assert_eq!(g.num_factors(), 3);
        assert_eq!(g.factor_variables(2), &[1, 2]);
    }
}
