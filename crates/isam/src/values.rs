//! Variables and their values: the estimate and the linearization point are both [`Values`].
//!
//! A variable is one block column of the measurement Jacobian A (paper eq. 6). Its type is any
//! [`Manifold`]: a dimension d (the width of its block column), a chart `retract` / `local` in which
//! the solver's perturbations δ live (x = x⁰ ⊕ δ, paper eqs. 24-29), and a stable kind name under
//! which it is saved. The built-in kinds are [`Pose2`] (d = 3, tangent x y θ), [`Point2`] (2),
//! [`Pose3`] (6, tangent vx vy vz wx wy wz: translation first) and [`Point3`] (3); see
//! [`crate::geometry`] for their charts. A type defined outside this crate implements [`Manifold`]
//! and works wherever the built-in ones do: in [`Values`], in factors, in batch and incremental
//! solves and in covariance queries; registered with [`crate::registry::register_variable`] it is
//! saved in checkpoints and graph files as well.
//!
//! [`Variable`] holds one value of any kind (type-erased); [`Variable::get`] gives the typed value
//! back. [`VariableKind`] identifies the type and carries its name and dimension.

use crate::error::{Error, Result};
use crate::geometry::{LieGroup, Point2, Point3, Pose2, Pose3, Rot2, Rot3};
use crate::key::{Key, KeyMap};
use std::any::{Any, TypeId};
use std::fmt;

/// A variable type: a smooth manifold with the solver's chart (paper Appendix, eqs. 24-29).
///
/// Contract (checked for the built-in kinds by the tests, and worth checking for yours with
/// [`crate::geometry::testing`]-style numerical tests):
/// - `x.retract(&[0; DIM]) == x` and `x.local(&x.retract(δ)) ≈ δ` for small δ;
/// - `local(self, other)` is the chart coordinate of `other` around `self` (so a factor's error
///   `e = local(z, h(x))` and its Jacobian with respect to right perturbations x ⊕ δ are consistent);
/// - [`Manifold::to_saved`] and [`Manifold::from_saved`] round-trip bit for bit (checkpoints rely
///   on this for runs that continue identically), and `from_saved` refuses numbers that are not a
///   value (wrong count, non-finite, a non-orthonormal rotation, ...).
pub trait Manifold: Clone + fmt::Debug + PartialEq + Send + Sync + 'static {
    /// A stable name for this kind, written into checkpoints and graph files ("Pose2"). Must be
    /// unique among the registered kinds.
    const KIND: &'static str;
    /// Dimension of the tangent space (the block column's width).
    const DIM: usize;
    /// x ⊕ δ in the solver's chart; `delta.len() == DIM`.
    fn retract(&self, delta: &[f64]) -> Self;
    /// The tangent vector δ with `self ⊕ δ = other`.
    fn local(&self, other: &Self) -> Vec<f64>;
    /// The numbers that determine the value exactly, for saving.
    fn to_saved(&self) -> Vec<f64>;
    /// The value from [`Manifold::to_saved`]'s numbers; an error if they are not a value.
    fn from_saved(numbers: &[f64]) -> Result<Self>;
    /// Plain coordinates for display and trajectory files (default: [`Manifold::to_saved`]).
    fn coordinates(&self) -> Vec<f64> {
        self.to_saved()
    }
    /// d local(self, x ⊕ δ) / dδ at δ = 0, row-major `DIM x DIM`: the Jacobian of a prior at
    /// `self` on the variable `x`. The default differentiates numerically (central differences,
    /// accurate to about 1e-9 relative); override it with the analytic form where one is known
    /// (for a vector space it is the identity).
    fn local_jacobian(&self, x: &Self) -> Vec<f64> {
        let n = Self::DIM;
        let h = 1e-6;
        let mut jac = vec![0.0; n * n];
        let mut delta = vec![0.0; n];
        for c in 0..n {
            delta[c] = h;
            let plus = self.local(&x.retract(&delta));
            delta[c] = -h;
            let minus = self.local(&x.retract(&delta));
            delta[c] = 0.0;
            for r in 0..n {
                jac[r * n + c] = (plus[r] - minus[r]) / (2.0 * h);
            }
        }
        jac
    }
}

/// The kind of a variable: its type, name ([`Manifold::KIND`]) and dimension.
#[derive(Clone, Copy)]
pub struct VariableKind {
    type_id: TypeId,
    name: &'static str,
    dim: usize,
}

impl VariableKind {
    /// The kind of the variable type `T`.
    pub fn of<T: Manifold>() -> VariableKind {
        VariableKind { type_id: TypeId::of::<T>(), name: T::KIND, dim: T::DIM }
    }
    /// Scalar dimension of the variable's tangent space.
    pub const fn dim(self) -> usize {
        self.dim
    }
    /// The kind's stable name ([`Manifold::KIND`]).
    pub const fn name(self) -> &'static str {
        self.name
    }
    /// Whether this is the kind of the type with `type_id`.
    pub(crate) fn is_type(self, type_id: TypeId) -> bool {
        self.type_id == type_id
    }
    /// Whether this is the kind of `T`.
    pub fn is<T: Manifold>(self) -> bool {
        self.type_id == TypeId::of::<T>()
    }
}

impl PartialEq for VariableKind {
    fn eq(&self, other: &Self) -> bool {
        self.type_id == other.type_id
    }
}
impl Eq for VariableKind {}
impl std::hash::Hash for VariableKind {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.type_id.hash(state)
    }
}
impl fmt::Debug for VariableKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name)
    }
}
impl fmt::Display for VariableKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name)
    }
}

/// The object-safe face of a [`Manifold`], implemented for every one of them.
trait ErasedManifold: fmt::Debug + Send + Sync {
    fn kind(&self) -> VariableKind;
    fn retract(&self, delta: &[f64]) -> Variable;
    /// `out = self ⊕ δ` in place when `out` is of the same type (no allocation); false otherwise.
    fn retract_into(&self, delta: &[f64], out: &mut dyn ErasedManifold) -> bool;
    fn local(&self, other: &dyn ErasedManifold) -> Option<Vec<f64>>;
    fn local_jacobian(&self, other: &dyn ErasedManifold) -> Option<Vec<f64>>;
    fn to_saved(&self) -> Vec<f64>;
    fn coordinates(&self) -> Vec<f64>;
    fn clone_box(&self) -> Box<dyn ErasedManifold>;
    fn eq_dyn(&self, other: &dyn ErasedManifold) -> bool;
    fn as_any(&self) -> &dyn Any;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<T: Manifold> ErasedManifold for T {
    fn kind(&self) -> VariableKind {
        VariableKind::of::<T>()
    }
    fn retract(&self, delta: &[f64]) -> Variable {
        Variable::new(Manifold::retract(self, delta))
    }
    fn retract_into(&self, delta: &[f64], out: &mut dyn ErasedManifold) -> bool {
        match out.as_any_mut().downcast_mut::<T>() {
            Some(out) => {
                *out = Manifold::retract(self, delta);
                true
            }
            None => false,
        }
    }
    fn local(&self, other: &dyn ErasedManifold) -> Option<Vec<f64>> {
        other.as_any().downcast_ref::<T>().map(|o| Manifold::local(self, o))
    }
    fn local_jacobian(&self, other: &dyn ErasedManifold) -> Option<Vec<f64>> {
        other.as_any().downcast_ref::<T>().map(|o| Manifold::local_jacobian(self, o))
    }
    fn to_saved(&self) -> Vec<f64> {
        Manifold::to_saved(self)
    }
    fn coordinates(&self) -> Vec<f64> {
        Manifold::coordinates(self)
    }
    fn clone_box(&self) -> Box<dyn ErasedManifold> {
        Box::new(self.clone())
    }
    fn eq_dyn(&self, other: &dyn ErasedManifold) -> bool {
        other.as_any().downcast_ref::<T>() == Some(self)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// The value of one variable, of any [`Manifold`] kind.
pub struct Variable(Box<dyn ErasedManifold>);

impl Variable {
    /// A variable holding `value`.
    pub fn new<T: Manifold>(value: T) -> Variable {
        Variable(Box::new(value))
    }
    /// The variable's kind.
    pub fn kind(&self) -> VariableKind {
        self.0.kind()
    }
    /// Scalar dimension.
    pub fn dim(&self) -> usize {
        self.kind().dim()
    }
    /// The value as a `T`, if it is one.
    pub fn get<T: Manifold>(&self) -> Option<&T> {
        self.0.as_any().downcast_ref::<T>()
    }
    /// Whether the value is a `T`.
    pub fn is<T: Manifold>(&self) -> bool {
        self.kind().is::<T>()
    }
    /// The value as a `T`, or an error naming both kinds (`what` says whose value it is).
    pub fn expect<T: Manifold>(&self, what: &str) -> Result<&T> {
        self.get::<T>().ok_or_else(|| {
            Error::InvalidInput(format!("{what} must be a {}, got a {}", T::KIND, self.kind().name()))
        })
    }
    /// x ⊕ δ in the variable's chart; `delta.len()` must equal [`Variable::dim`].
    pub fn retract(&self, delta: &[f64]) -> Variable {
        self.0.retract(delta)
    }
    /// Set `self` to `base ⊕ δ`, reusing `self`'s storage when it is of `base`'s kind (the batch
    /// solvers retract every variable per iteration into one buffer).
    pub fn retract_from(&mut self, base: &Variable, delta: &[f64]) {
        if !base.0.retract_into(delta, self.0.as_mut()) {
            *self = base.retract(delta);
        }
    }
    /// The tangent vector δ with self ⊕ δ = other; both must be of the same kind.
    pub fn local(&self, other: &Variable) -> Result<Vec<f64>> {
        self.0.local(other.0.as_ref()).ok_or_else(|| self.mismatch(other))
    }
    /// d local(self, x ⊕ δ) / dδ at δ = 0 (row-major `dim x dim`, see [`Manifold::local_jacobian`]).
    pub fn local_jacobian(&self, x: &Variable) -> Result<Vec<f64>> {
        self.0.local_jacobian(x.0.as_ref()).ok_or_else(|| self.mismatch(x))
    }
    fn mismatch(&self, other: &Variable) -> Error {
        Error::InvalidInput(format!("cannot compare a {} with a {}", self.kind().name(), other.kind().name()))
    }
    /// Whether every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.0.to_saved().iter().all(|v| v.is_finite())
    }
    /// Plain coordinates ([`Manifold::coordinates`]): Pose2 (x, y, theta); Point2 (x, y);
    /// Pose3 (x, y, z, qx, qy, qz, qw); Point3 (x, y, z).
    pub fn coordinates(&self) -> Vec<f64> {
        self.0.coordinates()
    }
    /// The numbers that determine the value exactly ([`Manifold::to_saved`]).
    pub fn to_saved(&self) -> Vec<f64> {
        self.0.to_saved()
    }
    /// The Pose2 inside, if this is one.
    pub fn as_pose2(&self) -> Option<&Pose2> {
        self.get()
    }
    /// The Point2 inside, if this is one.
    pub fn as_point2(&self) -> Option<&Point2> {
        self.get()
    }
    /// The Pose3 inside, if this is one.
    pub fn as_pose3(&self) -> Option<&Pose3> {
        self.get()
    }
    /// The Point3 inside, if this is one.
    pub fn as_point3(&self) -> Option<&Point3> {
        self.get()
    }
}

impl Clone for Variable {
    fn clone(&self) -> Self {
        Variable(self.0.clone_box())
    }
}

impl PartialEq for Variable {
    fn eq(&self, other: &Self) -> bool {
        self.0.eq_dyn(other.0.as_ref())
    }
}

impl fmt::Debug for Variable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&self.0, f)
    }
}

impl<T: Manifold> From<T> for Variable {
    fn from(value: T) -> Self {
        Variable::new(value)
    }
}

fn check_saved(kind: &str, numbers: &[f64], n: usize) -> Result<()> {
    if numbers.len() != n {
        return Err(Error::InvalidInput(format!("a {kind} needs {n} numbers, got {}", numbers.len())));
    }
    if numbers.iter().any(|c| !c.is_finite()) {
        return Err(Error::InvalidInput(format!("a {kind} has a non-finite number")));
    }
    Ok(())
}

impl Manifold for Pose2 {
    const KIND: &'static str = "Pose2";
    const DIM: usize = 3;
    fn retract(&self, delta: &[f64]) -> Self {
        LieGroup::retract(self, delta)
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        LieGroup::local(self, other)
    }
    /// x y cos θ sin θ.
    fn to_saved(&self) -> Vec<f64> {
        vec![self.x(), self.y(), self.rotation.cos(), self.rotation.sin()]
    }
    fn from_saved(c: &[f64]) -> Result<Self> {
        check_saved(Self::KIND, c, 4)?;
        if ((c[2] * c[2] + c[3] * c[3]) - 1.0).abs() > 1e-6 {
            return Err(Error::InvalidInput("a Pose2's rotation is not a unit (cos, sin) pair".into()));
        }
        Ok(Pose2::from_parts(Rot2::from_cos_sin_unchecked(c[2], c[3]), Point2::new(c[0], c[1])))
    }
    fn coordinates(&self) -> Vec<f64> {
        vec![self.x(), self.y(), self.theta()]
    }
    /// [[R_selfᵀ R_x, 0], [0, 1]].
    fn local_jacobian(&self, x: &Self) -> Vec<f64> {
        let r = self.rotation.matrix().transpose() * x.rotation.matrix();
        vec![r[(0, 0)], r[(0, 1)], 0.0, r[(1, 0)], r[(1, 1)], 0.0, 0.0, 0.0, 1.0]
    }
}

impl Manifold for Pose3 {
    const KIND: &'static str = "Pose3";
    const DIM: usize = 6;
    fn retract(&self, delta: &[f64]) -> Self {
        LieGroup::retract(self, delta)
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        LieGroup::local(self, other)
    }
    /// The rotation matrix row-major (9 numbers), then x y z.
    fn to_saved(&self) -> Vec<f64> {
        let m = self.rotation.matrix();
        let mut c: Vec<f64> = (0..9).map(|i| m[(i / 3, i % 3)]).collect();
        c.extend_from_slice(&[self.translation.x, self.translation.y, self.translation.z]);
        c
    }
    fn from_saved(c: &[f64]) -> Result<Self> {
        check_saved(Self::KIND, c, 12)?;
        let m = nalgebra::Matrix3::from_row_slice(&c[..9]);
        if ((m.transpose() * m) - nalgebra::Matrix3::identity()).abs().max() > 1e-6 {
            return Err(Error::InvalidInput("a Pose3's rotation matrix is not orthonormal".into()));
        }
        Ok(Pose3::new(Rot3::from_matrix_unchecked(m), Point3::new(c[9], c[10], c[11])))
    }
    /// x y z qx qy qz qw.
    fn coordinates(&self) -> Vec<f64> {
        let q = self.rotation.quaternion();
        vec![self.translation.x, self.translation.y, self.translation.z, q[0], q[1], q[2], q[3]]
    }
    /// [[R_selfᵀ R_x, 0], [0, Jr⁻¹(Log(R_selfᵀ R_x))]].
    fn local_jacobian(&self, x: &Self) -> Vec<f64> {
        let e = LieGroup::local(self, x);
        let rel = self.rotation.matrix().transpose() * x.rotation.matrix();
        let jr = Rot3::right_jacobian_inverse(&nalgebra::Vector3::new(e[3], e[4], e[5]));
        let mut m = nalgebra::Matrix6::<f64>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rel);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&jr);
        (0..36).map(|i| m[(i / 6, i % 6)]).collect()
    }
}

macro_rules! point_manifold {
    ($t:ty, $kind:literal, $dim:literal) => {
        impl Manifold for $t {
            const KIND: &'static str = $kind;
            const DIM: usize = $dim;
            fn retract(&self, delta: &[f64]) -> Self {
                LieGroup::retract(self, delta)
            }
            fn local(&self, other: &Self) -> Vec<f64> {
                LieGroup::local(self, other)
            }
            fn to_saved(&self) -> Vec<f64> {
                self.iter().copied().collect()
            }
            fn from_saved(c: &[f64]) -> Result<Self> {
                check_saved(Self::KIND, c, $dim)?;
                Ok(<$t>::from_column_slice(c))
            }
            /// The identity (a vector space).
            fn local_jacobian(&self, _x: &Self) -> Vec<f64> {
                let mut m = vec![0.0; $dim * $dim];
                (0..$dim).for_each(|i| m[i * $dim + i] = 1.0);
                m
            }
        }
    };
}
point_manifold!(Point2, "Point2", 2);
point_manifold!(Point3, "Point3", 3);

/// A set of variable values keyed by [`Key`], kept in insertion order.
#[derive(Clone, Debug, Default)]
pub struct Values {
    index: KeyMap<usize>,
    keys: Vec<Key>,
    values: Vec<Variable>,
}

impl Values {
    /// An empty set.
    pub fn new() -> Values {
        Values::default()
    }
    /// Insert a new variable; an error if the key exists or the value is not finite.
    pub fn insert(&mut self, key: Key, value: impl Into<Variable>) -> Result<()> {
        let value = value.into();
        if self.index.contains_key(&key) {
            return Err(Error::key(key, "already has a value"));
        }
        if !value.is_finite() {
            return Err(Error::key(key, format!("value is not finite: {value:?}")));
        }
        self.index.insert(key, self.keys.len());
        self.keys.push(key);
        self.values.push(value);
        Ok(())
    }
    /// Replace the value of an existing variable (same kind).
    pub fn update(&mut self, key: Key, value: impl Into<Variable>) -> Result<()> {
        let value = value.into();
        let i = *self.index.get(&key).ok_or_else(|| Error::key(key, "has no value"))?;
        if self.values[i].kind() != value.kind() {
            return Err(Error::key(
                key,
                format!("is a {}, cannot set a {}", self.values[i].kind().name(), value.kind().name()),
            ));
        }
        self.values[i] = value;
        Ok(())
    }
    /// The value of `key`.
    pub fn get(&self, key: Key) -> Option<&Variable> {
        self.index.get(&key).map(|&i| &self.values[i])
    }
    /// The value of `key`, or an error naming it.
    pub fn at(&self, key: Key) -> Result<&Variable> {
        self.get(key).ok_or_else(|| Error::key(key, "has no value"))
    }
    /// The value of `key` as a `T`, or an error naming the key (missing, or of another kind).
    pub fn typed<T: Manifold>(&self, key: Key) -> Result<&T> {
        let v = self.at(key)?;
        v.get::<T>().ok_or_else(|| Error::key(key, format!("is a {}, not a {}", v.kind().name(), T::KIND)))
    }
    /// Whether `key` has a value.
    pub fn contains(&self, key: Key) -> bool {
        self.index.contains_key(&key)
    }
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.keys.len()
    }
    /// Whether there are no variables.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }
    /// Keys in insertion order.
    pub fn keys(&self) -> &[Key] {
        &self.keys
    }
    /// (key, value) pairs in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (Key, &Variable)> {
        self.keys.iter().copied().zip(self.values.iter())
    }
    /// Total scalar dimension.
    pub fn dim(&self) -> usize {
        self.values.iter().map(|v| v.dim()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roundtrip<T: Manifold>(value: T) {
        let saved = value.to_saved();
        let back = T::from_saved(&saved).unwrap();
        assert_eq!(back.to_saved(), saved, "{}", T::KIND);
        assert_eq!(Variable::new(back), Variable::new(value));
    }

    #[test]
    fn built_in_kinds_save_bit_for_bit() {
        roundtrip(Pose2::new(1.0, -2.0, 3.0));
        roundtrip(Point2::new(0.1, 0.2));
        roundtrip(Pose3::new(Rot3::from_ypr(0.1, -0.2, 0.3), Point3::new(1.0, 2.0, 3.0)));
        roundtrip(Point3::new(0.1, 0.2, 0.3));
        assert!(Pose2::from_saved(&[0.0, 0.0, 2.0, 0.0]).is_err());
        assert!(Point2::from_saved(&[0.0]).is_err());
        assert!(Point3::from_saved(&[0.0, f64::NAN, 0.0]).is_err());
    }

    #[test]
    fn analytic_local_jacobians_match_the_numerical_default() {
        fn numerical<T: Manifold>(a: &T, x: &T) -> Vec<f64> {
            // the trait's default, called through a wrapper that does not override it
            #[derive(Clone, Debug, PartialEq)]
            struct Plain<T>(T);
            impl<T: Manifold> Manifold for Plain<T> {
                const KIND: &'static str = "Plain";
                const DIM: usize = T::DIM;
                fn retract(&self, d: &[f64]) -> Self {
                    Plain(self.0.retract(d))
                }
                fn local(&self, o: &Self) -> Vec<f64> {
                    self.0.local(&o.0)
                }
                fn to_saved(&self) -> Vec<f64> {
                    self.0.to_saved()
                }
                fn from_saved(c: &[f64]) -> Result<Self> {
                    T::from_saved(c).map(Plain)
                }
            }
            Manifold::local_jacobian(&Plain(a.clone()), &Plain(x.clone()))
        }
        fn check<T: Manifold>(a: T, x: T) {
            let ana = Manifold::local_jacobian(&a, &x);
            let num = numerical(&a, &x);
            for (p, q) in ana.iter().zip(&num) {
                assert!((p - q).abs() < 1e-7, "{}: {ana:?} vs {num:?}", T::KIND);
            }
        }
        check(Pose2::new(1.0, 2.0, 0.5), Pose2::new(1.5, 1.0, -2.5));
        check(Point2::new(1.0, 2.0), Point2::new(-1.0, 0.5));
        check(
            Pose3::new(Rot3::from_ypr(0.1, 0.2, 0.3), Point3::new(1.0, 2.0, 3.0)),
            Pose3::new(Rot3::from_ypr(-0.4, 0.1, 1.3), Point3::new(0.5, -2.0, 1.0)),
        );
        check(Point3::new(1.0, 2.0, 3.0), Point3::new(0.0, 0.5, 1.0));
    }

    #[test]
    fn kinds_compare_by_type_and_values_by_content() {
        let a = Variable::from(Pose2::new(1.0, 2.0, 0.5));
        assert_eq!(a.kind(), VariableKind::of::<Pose2>());
        assert_ne!(a.kind(), VariableKind::of::<Point3>());
        assert_eq!(a.kind().name(), "Pose2");
        assert!(a.local(&Variable::from(Point2::new(0.0, 0.0))).is_err());
        assert_eq!(a.get::<Pose2>().unwrap().x(), 1.0);
        assert!(a.get::<Pose3>().is_none());
        assert_ne!(a, Variable::from(Pose2::new(1.0, 2.0, 0.6)));
    }
}
