//! Factors: the terms of the nonlinear least-squares objective (paper eq. 5).
//!
//! A factor with measurement noise S (upper-triangular square-root information, [`crate::noise`])
//! contributes ||S e(x)||² where e is its unwhitened error. Linearized at x⁰ with right perturbations
//! x = x⁰ ⊕ δ (paper eqs. 24-29, with the whitening of eq. 30) it gives block rows
//! `S J_k δ_k ≈ -S e(x⁰)`, i.e. rows of A and b of paper eq. 31.
//!
//! Implement [`Factor`] for your own measurement models: give the keys, the noise model and
//! [`Factor::error`] with analytic Jacobians; check them with [`crate::geometry::testing`].

mod between;
mod landmark;
mod prior;
pub mod robust;

pub use between::{BetweenPose2, BetweenPose3};
pub use robust::{Robust, RobustKernel};
pub use landmark::{Bearing2, PosePoint2, PosePoint3, RangeBearing2};
pub use prior::Prior;

use crate::error::{Error, Result};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::{Manifold, Variable};
use std::any::Any;
use std::fmt::Debug;

/// Gives the concrete type behind a `dyn` [`Factor`] (blanket-implemented for every type; see
/// [`downcast`]).
pub trait AsAny: Any {
    /// `self` as [`Any`].
    fn as_any(&self) -> &dyn Any;
}

impl<T: Any> AsAny for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// Copies a boxed factor (blanket-implemented for every `Factor + Clone`: derive `Clone` on your
/// factor type).
pub trait CloneFactor {
    /// A copy of `self`, boxed.
    fn clone_factor(&self) -> Box<dyn Factor>;
}

impl<T: Factor + Clone> CloneFactor for T {
    fn clone_factor(&self) -> Box<dyn Factor> {
        Box::new(self.clone())
    }
}

impl Clone for Box<dyn Factor> {
    fn clone(&self) -> Self {
        (**self).clone_factor()
    }
}

/// One term of the objective: a measurement function of some variables and its Gaussian noise.
///
/// Factor types are `Clone` ([`CloneFactor`]) so that datasets and graphs holding them can be
/// copied.
pub trait Factor: AsAny + CloneFactor + Debug + Send + Sync {
    /// The variables this factor depends on, in the order [`Factor::error`] receives them.
    fn keys(&self) -> &[Key];
    /// The noise model; its dimension is the factor's number of scalar rows.
    fn noise(&self) -> &Gaussian;
    /// The unwhitened error e(x) at `variables` (one per key, in key order). When `jacobians` is given
    /// (one matrix per key, row-major `dim x variable.dim()`, pre-sized), fill it with d e / d δ_k for
    /// right perturbations x_k ⊕ δ_k. An error if a variable has the wrong kind.
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>>;
    /// The factor's kind name, for messages and files ("BetweenPose2", ...). For a factor that can
    /// be saved ([`SaveFactor`]) it is [`SaveFactor::KIND`].
    fn name(&self) -> &str;
    /// Number of scalar rows.
    fn dim(&self) -> usize {
        self.noise().dim()
    }
    /// The robust kernel applied to this factor's whitened residual, if any ([`Robust`]); `None`
    /// (the default) is the plain squared cost.
    fn robust_kernel(&self) -> Option<RobustKernel> {
        None
    }
    /// Whether the factor is invariant under one rigid motion of all its variables (a relative
    /// measurement: between, landmark observations); the solver uses it to recognise parts of the
    /// graph that no prior anchors. Default `false` (nothing is assumed of user factors).
    fn is_relative(&self) -> bool {
        false
    }
    /// For a measurement of a landmark's position from a pose (keys: pose, landmark): the landmark
    /// back-projected from the pose's value `pose` and the measurement, with the Jacobians of the
    /// back-projection (paper eq. 18's J̄) with respect to the pose (right perturbation) and to the
    /// measurement. `None` (the default) when the factor is no such measurement or does not
    /// determine the landmark (a bearing alone); an error when `pose` has the wrong kind.
    fn back_projection(&self, pose: &Variable) -> Option<Result<BackProjection>> {
        let _ = pose;
        None
    }
    /// The initial value of this factor's variable `key` as the measurement determines it from
    /// the other variables' values (`known`): odometry composed onto the older pose, a landmark at
    /// its first sighting, a prior's value. Used to replay datasets by dead reckoning. The default
    /// back-projects a landmark ([`Factor::back_projection`]) when `key` is the second of two keys
    /// and the first is known; `None` where the measurement does not determine the variable.
    fn initial_value(&self, key: Key, known: &dyn Fn(Key) -> Option<Variable>) -> Option<Variable> {
        match self.keys() {
            [pose, landmark] if *landmark == key => self.back_projection(&known(*pose)?)?.ok().map(|b| b.landmark),
            _ => None,
        }
    }
    /// The factor inside a wrapper (such as [`Robust`]), or `None` for a factor that wraps nothing.
    fn inner(&self) -> Option<&dyn Factor> {
        None
    }
    /// Whether this factor's [`Factor::error`] may run on another thread beside other factors'
    /// (the batch linearizations split a large graph's factors over two threads,
    /// [`crate::sparse::parallel`]). Default `true`. A factor says `false` when its evaluation
    /// holds a global lock or must run on the caller's thread (thread-local state), and graphs
    /// holding it are linearized on one thread: a Python callback holds the interpreter's lock,
    /// and the exception it raises is kept for the calling thread.
    fn linearizes_concurrently(&self) -> bool {
        true
    }
}

/// A landmark back-projected from a pose and a measurement ([`Factor::back_projection`]).
#[derive(Clone, Debug)]
pub struct BackProjection {
    /// The landmark's position.
    pub landmark: Variable,
    /// d landmark / d pose (right perturbation), `landmark dim x pose dim`.
    pub pose_jacobian: nalgebra::DMatrix<f64>,
    /// d landmark / d measurement, `landmark dim x measurement dim`.
    pub measurement_jacobian: nalgebra::DMatrix<f64>,
}

/// The factor `factor` as a `F`, if it is one (a wrapper such as [`Robust`] is not looked through:
/// see [`Factor::inner`]).
pub fn downcast<F: Factor>(factor: &dyn Factor) -> Option<&F> {
    <dyn Factor as AsAny>::as_any(factor).downcast_ref::<F>()
}

/// What a saved factor consists of besides its keys and noise model: its measurement as numbers,
/// and a variable value where the measurement is one (a prior's value).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MeasurementRecord {
    /// The measurement's numbers (Pose2: x y cos θ sin θ; points: coordinates; bearing/range...).
    pub numbers: Vec<f64>,
    /// A measured value of a variable kind (a prior's value).
    pub value: Option<Variable>,
}

/// A factor type that can be saved and loaded (checkpoints, graph files): its stable kind name,
/// its measurement as a [`MeasurementRecord`], and the way back. Register the type with
/// [`crate::registry::register_factor`] to have it saved.
pub trait SaveFactor: Factor + Sized {
    /// The kind's stable name; [`Factor::name`] must return it.
    const KIND: &'static str;
    /// The measurement of this factor.
    fn measurement(&self) -> MeasurementRecord;
    /// The factor from its keys, its measurement and its noise model, validated as by its
    /// constructor.
    fn from_measurement(keys: &[Key], measurement: &MeasurementRecord, noise: Gaussian) -> Result<Self>;
}

/// The one variable value of a [`MeasurementRecord`] that `kind` needs.
pub(crate) fn record_value<'a>(kind: &str, m: &'a MeasurementRecord) -> Result<&'a Variable> {
    m.value.as_ref().ok_or_else(|| Error::InvalidInput(format!("a {kind} needs its measured value")))
}

/// Exactly `n` finite numbers of a [`MeasurementRecord`].
pub(crate) fn record_numbers<'a>(kind: &str, m: &'a MeasurementRecord, n: usize) -> Result<&'a [f64]> {
    if m.numbers.len() != n || m.numbers.iter().any(|x| !x.is_finite()) {
        return Err(Error::InvalidInput(format!("a {kind} measurement needs {n} finite numbers, got {:?}", m.numbers)));
    }
    Ok(&m.numbers)
}

/// Exactly `n` keys.
pub(crate) fn record_keys(kind: &str, keys: &[Key], n: usize) -> Result<()> {
    if keys.len() != n {
        return Err(Error::InvalidInput(format!("a {kind} needs {n} keys, got {}", keys.len())));
    }
    Ok(())
}

/// A factor linearized at a point: whitened Jacobian blocks and right-hand side (b = -S e). The
/// type lives in [`crate::sparse`] (rows and numbers only, so that sparse imports nothing above it).
pub use crate::sparse::LinearizedRows as Linearization;

/// The error e(x) = h(x) − z of `factor` at `variables` (and its Jacobians into `jacobians`, when
/// given), checked: an error whose length is not the noise model's dimension is an input error, and
/// an input error names the factor's variables (see [`Factor::error`]). What the solver evaluates.
pub fn evaluate(factor: &dyn Factor, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
    let e = factor.error(variables, jacobians).map_err(|e| naming_keys(factor, e))?;
    check_error_len(factor, &e).map_err(|e| naming_keys(factor, e))?;
    Ok(e)
}

/// Linearize a factor at `variables`: whitened Jacobians and -S e. Non-finite results are an error.
pub fn linearize(factor: &dyn Factor, variables: &[&Variable]) -> Result<Linearization> {
    let mut out = Linearization::default();
    linearize_into(factor, variables, &mut out)?;
    Ok(out)
}

/// [`linearize`] into `out`, reusing its buffers: relinearizing a factor into its previous
/// linearization (as every iteration of a batch optimization does) allocates nothing for the
/// Jacobian blocks and the rhs, whose sizes stay the same. On an error `out`'s values are
/// meaningless.
pub fn linearize_into(factor: &dyn Factor, variables: &[&Variable], out: &mut Linearization) -> Result<()> {
    let rows = factor.dim();
    out.rows = rows;
    out.blocks.resize_with(variables.len(), Vec::new);
    for (block, v) in out.blocks.iter_mut().zip(variables) {
        block.clear();
        block.resize(rows * v.dim(), 0.0);
    }
    let mut e = evaluate(factor, variables, Some(&mut out.blocks))?;
    let noise = factor.noise();
    noise.whiten_in_place(&mut e);
    for (block, v) in out.blocks.iter_mut().zip(variables) {
        noise.whiten_rows_in_place(block, v.dim());
    }
    if let Some(kernel) = factor.robust_kernel() {
        // IRLS: scale the whitened rows by sqrt(w(s)), s the whitened residual norm.
        let s = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        let sw = kernel.weight(s).sqrt();
        if sw != 1.0 {
            e.iter_mut().for_each(|x| *x *= sw);
            out.blocks.iter_mut().flatten().for_each(|x| *x *= sw);
        }
    }
    out.rhs.clear();
    out.rhs.extend(e.iter().map(|x| -x));
    if out.rhs.iter().chain(out.blocks.iter().flatten()).any(|x| !x.is_finite()) {
        return Err(Error::Numerical(format!(
            "factor {} on {} linearizes to non-finite values",
            factor.name(),
            key_list(factor)
        )));
    }
    Ok(())
}

/// The whitened squared error ||S e(x)||² of one factor.
pub fn chi2(factor: &dyn Factor, variables: &[&Variable]) -> Result<f64> {
    let mut e = evaluate(factor, variables, None)?;
    factor.noise().whiten_in_place(&mut e);
    Ok(e.iter().map(|x| x * x).sum())
}

/// The robust cost ρ(||S e(x)||) of one factor (its plain chi2 when it has no robust kernel).
pub fn robust_chi2(factor: &dyn Factor, variables: &[&Variable]) -> Result<f64> {
    let plain = chi2(factor, variables)?;
    Ok(match factor.robust_kernel() {
        Some(kernel) => kernel.cost(plain.sqrt()),
        None => plain,
    })
}

fn check_error_len(factor: &dyn Factor, e: &[f64]) -> Result<()> {
    if e.len() != factor.dim() {
        return Err(Error::InvalidInput(format!(
            "factor {} returned an error of length {} but its noise model has dimension {}",
            factor.name(),
            e.len(),
            factor.dim()
        )));
    }
    Ok(())
}

/// `x1, l2`: the factor's keys, for messages.
fn key_list(factor: &dyn Factor) -> String {
    factor.keys().iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", ")
}

/// An input error of `factor`'s evaluation with the factor's variables named (a factor's own
/// messages say which of its variables, by index, is wrong; among thousands of factors of a kind
/// the reader needs the keys).
fn naming_keys(factor: &dyn Factor, error: Error) -> Error {
    match error {
        Error::InvalidInput(message) => {
            let keys = key_list(factor);
            // (a custom factor's messages may name them already)
            if message.contains(&format!("on {keys}")) {
                Error::InvalidInput(message)
            } else {
                Error::InvalidInput(format!("{message} (the factor on {keys})"))
            }
        }
        other => other,
    }
}

/// Variable `index` of factor `factor` as a `T`, or an error naming both kinds.
pub(crate) fn typed<'a, T: Manifold>(factor: &str, index: usize, variables: &[&'a Variable]) -> Result<&'a T> {
    let got = variables.get(index).ok_or_else(|| {
        Error::InvalidInput(format!("factor {factor}: variable {index} is missing ({} given)", variables.len()))
    })?;
    got.get::<T>().ok_or_else(|| {
        Error::InvalidInput(format!("factor {factor}: variable {index} must be a {}, got a {}", T::KIND, got.kind().name()))
    })
}

pub(crate) fn check_noise_dim(factor: &str, noise: &Gaussian, want: usize) -> Result<()> {
    if noise.dim() != want {
        return Err(Error::InvalidInput(format!(
            "factor {factor} needs a noise model of dimension {want}, got {}",
            noise.dim()
        )));
    }
    Ok(())
}

/// Write a fixed-size nalgebra matrix into a row-major slice.
pub(crate) fn put<const R: usize, const C: usize>(dst: &mut [f64], m: &nalgebra::SMatrix<f64, R, C>) {
    for i in 0..R {
        for j in 0..C {
            dst[i * C + j] = m[(i, j)];
        }
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;

    /// A [`BetweenPose2`] altered for tests: its error one entry short (`short_error`), or
    /// evaluated on the caller's thread only (`concurrent` false).
    #[derive(Clone, Debug)]
    pub struct AlteredBetween {
        pub inner: BetweenPose2,
        pub short_error: bool,
        pub concurrent: bool,
    }

    impl Factor for AlteredBetween {
        fn keys(&self) -> &[Key] {
            self.inner.keys()
        }
        fn noise(&self) -> &Gaussian {
            self.inner.noise()
        }
        fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
            let mut e = self.inner.error(variables, jacobians)?;
            if self.short_error {
                e.pop();
            }
            Ok(e)
        }
        fn name(&self) -> &str {
            "AlteredBetween"
        }
        fn linearizes_concurrently(&self) -> bool {
            self.concurrent
        }
    }

    /// Check every Jacobian block of a factor against central differences.
    pub fn check_jacobians(factor: &dyn Factor, variables: &[Variable]) {
        let refs: Vec<&Variable> = variables.iter().collect();
        let rows = factor.dim();
        let mut blocks: Vec<Vec<f64>> = variables.iter().map(|v| vec![0.0; rows * v.dim()]).collect();
        factor.error(&refs, Some(&mut blocks)).unwrap();
        for (k, v) in variables.iter().enumerate() {
            let d = v.dim();
            let h = 1e-6;
            for c in 0..d {
                let mut plus = variables.to_vec();
                let mut minus = variables.to_vec();
                let mut delta = vec![0.0; d];
                delta[c] = h;
                plus[k] = v.retract(&delta);
                delta[c] = -h;
                minus[k] = v.retract(&delta);
                let ep = factor.error(&plus.iter().collect::<Vec<_>>(), None).unwrap();
                let em = factor.error(&minus.iter().collect::<Vec<_>>(), None).unwrap();
                for r in 0..rows {
                    let mut diff = ep[r] - em[r];
                    // angle errors may wrap between the two evaluations
                    if diff.abs() > std::f64::consts::PI {
                        diff -= diff.signum() * 2.0 * std::f64::consts::PI;
                    }
                    let num = diff / (2.0 * h);
                    let ana = blocks[k][r * d + c];
                    assert!(
                        (num - ana).abs() < 1e-6 * (1.0 + num.abs()),
                        "{}: d e[{r}] / d {k}[{c}]: analytic {ana} vs numerical {num}",
                        factor.name()
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::AlteredBetween;
    use super::*;
    use crate::geometry::{Point2, Pose2};

    #[test]
    fn evaluate_checks_the_error_and_names_the_factors_variables() {
        let noise = Gaussian::isotropic(3, 0.1).unwrap();
        let between = BetweenPose2::new(Key::pose(3), Key::pose(4), Pose2::new(1.0, 0.0, 0.0), noise).unwrap();
        let (a, b) = (Variable::new(Pose2::new(0.0, 0.0, 0.0)), Variable::new(Pose2::new(1.0, 0.5, 0.1)));
        let e = evaluate(&between, &[&a, &b], None).unwrap();
        assert_eq!(e, between.error(&[&a, &b], None).unwrap());
        let point = Variable::new(Point2::new(1.0, 2.0));
        let wrong = evaluate(&between, &[&a, &point], None).unwrap_err().to_string();
        assert!(wrong.contains("must be a Pose2, got a Point2") && wrong.ends_with("(the factor on x3, x4)"), "{wrong}");
        let short = evaluate(&AlteredBetween { inner: between, short_error: true, concurrent: true }, &[&a, &b], None).unwrap_err().to_string();
        assert!(short.contains("AlteredBetween returned an error of length 2 but its noise model has dimension 3"), "{short}");
        assert!(short.ends_with("(the factor on x3, x4)"), "{short}");
    }
}
