//! The registry of variable and factor kinds: each kind is named once, with its (de)serialization.
//!
//! Checkpoints ([`crate::Isam::save`]) and graph files ([`crate::io::graph`]) store a variable as
//! its kind name ([`Manifold::KIND`]) and its saved numbers ([`Manifold::to_saved`]), and a factor
//! as its kind name ([`SaveFactor::KIND`]), keys, measurement ([`SaveFactor::measurement`]),
//! square-root information and robust kernel. Loading looks the kind name up here. The built-in
//! kinds are registered from the start:
//!
//! - variables: Pose2, Point2, Pose3, Point3;
//! - factors: Prior, BetweenPose2, BetweenPose3, PosePoint2, PosePoint3, RangeBearing2, Bearing2,
//!   each optionally wrapped in [`crate::factors::Robust`].
//!
//! A type defined outside the crate registers itself once, before saving or loading:
//!
//! ```
//! use isam::registry;
//! # use isam::{values::Manifold, Result};
//! #[derive(Clone, Debug, PartialEq)]
//! struct Scale(f64);
//! impl Manifold for Scale {
//!     const KIND: &'static str = "Scale";
//!     const DIM: usize = 1;
//!     fn retract(&self, d: &[f64]) -> Self { Scale(self.0 + d[0]) }
//!     fn local(&self, o: &Self) -> Vec<f64> { vec![o.0 - self.0] }
//!     fn to_saved(&self) -> Vec<f64> { vec![self.0] }
//!     fn from_saved(c: &[f64]) -> Result<Self> { Ok(Scale(c[0])) }
//! }
//! registry::register_variable::<Scale>().unwrap();
//! let saved = registry::save_variable(&Scale(2.5).into()).unwrap();
//! assert_eq!(saved.kind, "Scale");
//! assert_eq!(registry::load_variable(&saved).unwrap().get::<Scale>(), Some(&Scale(2.5)));
//! ```
//!
//! Registering the same type twice is harmless; registering another type under a taken name is an
//! error that names it.

use crate::error::{Error, Result};
use crate::factors::{
    self, downcast, Bearing2, BetweenPose2, BetweenPose3, Factor, MeasurementRecord, PosePoint2, PosePoint3, Prior,
    RangeBearing2, Robust, RobustKernel, SaveFactor,
};
use crate::geometry::{Point2, Point3, Pose2, Pose3};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::{Manifold, Variable};
use nalgebra::DMatrix;
use std::any::TypeId;
use std::collections::HashMap;
use std::sync::{OnceLock, RwLock};

/// A variable as saved: its kind name and the numbers of [`Manifold::to_saved`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedVariable {
    /// The kind name ([`Manifold::KIND`]).
    pub kind: String,
    /// The saved numbers.
    pub coords: Vec<f64>,
}

/// A factor as saved: kind name, keys, measurement, noise and robust kernel.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedFactor {
    /// The kind name ([`SaveFactor::KIND`]).
    pub kind: String,
    /// The keys (packed [`Key`] values), in the factor's order.
    pub keys: Vec<u64>,
    /// The measurement's numbers ([`MeasurementRecord::numbers`]).
    pub measurement: Vec<f64>,
    /// The measured value, where the measurement is one (a prior's value).
    pub value: Option<SavedVariable>,
    /// Row-major upper-triangular square-root information.
    pub sqrt_information: Vec<f64>,
    /// The robust kernel, if the factor is wrapped in [`Robust`].
    pub robust: Option<RobustKernel>,
}

struct VariableEntry {
    type_id: TypeId,
    load: fn(&[f64]) -> Result<Variable>,
}

struct FactorEntry {
    type_id: TypeId,
    save: fn(&dyn Factor) -> Option<MeasurementRecord>,
    load: fn(&[Key], &MeasurementRecord, Gaussian) -> Result<Box<dyn Factor>>,
}

#[derive(Default)]
struct Registry {
    variables: HashMap<&'static str, VariableEntry>,
    factors: HashMap<&'static str, FactorEntry>,
}

impl Registry {
    fn add_variable<T: Manifold>(&mut self) -> Result<()> {
        let entry = VariableEntry { type_id: TypeId::of::<T>(), load: |c| T::from_saved(c).map(Variable::new) };
        add(&mut self.variables, T::KIND, entry, |e| e.type_id, "variable")
    }
    fn add_factor<F: SaveFactor>(&mut self) -> Result<()> {
        let entry = FactorEntry {
            type_id: TypeId::of::<F>(),
            save: |f| downcast::<F>(f).map(SaveFactor::measurement),
            load: |keys, m, noise| F::from_measurement(keys, m, noise).map(|f| Box::new(f) as Box<dyn Factor>),
        };
        add(&mut self.factors, F::KIND, entry, |e| e.type_id, "factor")
    }
    fn with_built_ins() -> Registry {
        let mut r = Registry::default();
        let built_in = "the built-in kinds have distinct names";
        r.add_variable::<Pose2>().expect(built_in);
        r.add_variable::<Point2>().expect(built_in);
        r.add_variable::<Pose3>().expect(built_in);
        r.add_variable::<Point3>().expect(built_in);
        r.add_factor::<Prior>().expect(built_in);
        r.add_factor::<BetweenPose2>().expect(built_in);
        r.add_factor::<BetweenPose3>().expect(built_in);
        r.add_factor::<PosePoint2>().expect(built_in);
        r.add_factor::<PosePoint3>().expect(built_in);
        r.add_factor::<RangeBearing2>().expect(built_in);
        r.add_factor::<Bearing2>().expect(built_in);
        r
    }
}

fn add<E>(map: &mut HashMap<&'static str, E>, kind: &'static str, entry: E, id: fn(&E) -> TypeId, what: &str) -> Result<()> {
    match map.get(kind) {
        Some(old) if id(old) == id(&entry) => Ok(()),
        Some(_) => Err(Error::InvalidInput(format!("the {what} kind name '{kind}' is already registered for another type"))),
        None => {
            map.insert(kind, entry);
            Ok(())
        }
    }
}

fn registry() -> &'static RwLock<Registry> {
    static REGISTRY: OnceLock<RwLock<Registry>> = OnceLock::new();
    REGISTRY.get_or_init(|| RwLock::new(Registry::with_built_ins()))
}

fn read() -> std::sync::RwLockReadGuard<'static, Registry> {
    // a panic while holding the lock cannot leave the maps half-written: insertion is one call
    registry().read().unwrap_or_else(|e| e.into_inner())
}

/// Register the variable type `T` under [`Manifold::KIND`], for saving and loading.
pub fn register_variable<T: Manifold>() -> Result<()> {
    registry().write().unwrap_or_else(|e| e.into_inner()).add_variable::<T>()
}

/// Register the factor type `F` under [`SaveFactor::KIND`], for saving and loading.
pub fn register_factor<F: SaveFactor>() -> Result<()> {
    registry().write().unwrap_or_else(|e| e.into_inner()).add_factor::<F>()
}

/// The registered variable kind names, sorted.
pub fn variable_kinds() -> Vec<&'static str> {
    let mut names: Vec<_> = read().variables.keys().copied().collect();
    names.sort_unstable();
    names
}

/// The registered factor kind names, sorted.
pub fn factor_kinds() -> Vec<&'static str> {
    let mut names: Vec<_> = read().factors.keys().copied().collect();
    names.sort_unstable();
    names
}

/// A variable as saved; an error names a kind that is not registered.
pub fn save_variable(value: &Variable) -> Result<SavedVariable> {
    let kind = value.kind();
    match read().variables.get(kind.name()) {
        Some(entry) if kind.is_type(entry.type_id) => Ok(SavedVariable { kind: kind.name().to_string(), coords: value.to_saved() }),
        Some(_) => Err(Error::InvalidInput(format!("variable kind '{kind}' is registered for another type"))),
        None => Err(unregistered("variable", kind.name(), "register_variable")),
    }
}

/// A variable from its saved form; an error names an unknown kind or bad numbers.
pub fn load_variable(saved: &SavedVariable) -> Result<Variable> {
    let load = read().variables.get(saved.kind.as_str()).map(|e| e.load);
    let load = load.ok_or_else(|| unregistered("variable", &saved.kind, "register_variable"))?;
    load(&saved.coords)
}

fn unregistered(what: &str, kind: &str, function: &str) -> Error {
    Error::InvalidInput(format!(
        "{what} kind '{kind}' is not registered (call isam::registry::{function} for it first)"
    ))
}

/// A factor as saved; an error names a factor kind that is not registered (and its keys).
pub fn save_factor(factor: &dyn Factor) -> Result<SavedFactor> {
    let (plain, robust) = match downcast::<Robust>(factor) {
        Some(r) => (r.wrapped(), Some(r.kernel())),
        None => (factor, None),
    };
    let record = {
        let registry = read();
        let entry = registry.factors.get(plain.name()).ok_or_else(|| {
            Error::InvalidInput(format!(
                "factor kind '{}' on {:?} is not registered (implement SaveFactor and call isam::registry::register_factor for it)",
                plain.name(),
                plain.keys()
            ))
        })?;
        (entry.save)(plain).ok_or_else(|| {
            Error::InvalidInput(format!("factor kind '{}' is registered for another type than this factor's", plain.name()))
        })?
    };
    Ok(SavedFactor {
        kind: plain.name().to_string(),
        keys: plain.keys().iter().map(|k| k.0).collect(),
        measurement: record.numbers,
        value: record.value.as_ref().map(save_variable).transpose()?,
        sqrt_information: plain.noise().sqrt_information_row_major().to_vec(),
        robust,
    })
}

/// A factor from its saved form, validated by its constructor.
pub fn load_factor(saved: &SavedFactor) -> Result<Box<dyn Factor>> {
    let keys: Vec<Key> = saved.keys.iter().map(|&k| Key(k)).collect();
    let n = (saved.sqrt_information.len() as f64).sqrt() as usize;
    if n == 0 || n * n != saved.sqrt_information.len() {
        return Err(Error::InvalidInput(format!(
            "factor {}: square-root information of {} entries is not square",
            saved.kind,
            saved.sqrt_information.len()
        )));
    }
    let noise = Gaussian::from_sqrt_information(&DMatrix::from_row_slice(n, n, &saved.sqrt_information))?;
    let record = MeasurementRecord {
        numbers: saved.measurement.clone(),
        value: saved.value.as_ref().map(load_variable).transpose()?,
    };
    let load = read().factors.get(saved.kind.as_str()).map(|e| e.load);
    let load = load.ok_or_else(|| unregistered("factor", &saved.kind, "register_factor"))?;
    let factor = load(&keys, &record, noise)?;
    Ok(match saved.robust {
        Some(kernel) => Box::new(factors::Robust::new(factor, kernel)?),
        None => factor,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rot3;

    fn roundtrip(f: Box<dyn Factor>) {
        let saved = save_factor(f.as_ref()).unwrap();
        let back = load_factor(&saved).unwrap();
        assert_eq!(save_factor(back.as_ref()).unwrap(), saved);
        assert_eq!(back.name(), f.name());
        assert_eq!(back.keys(), f.keys());
    }

    #[test]
    fn every_built_in_factor_round_trips() {
        let (a, b) = (Key::pose(1), Key::landmark(2));
        let g = |n| Gaussian::isotropic(n, 0.3).unwrap();
        roundtrip(Box::new(Prior::new(a, Pose2::new(1.0, 2.0, 3.0), g(3)).unwrap()));
        roundtrip(Box::new(Prior::new(b, Point3::new(1.0, 2.0, 3.0), g(3)).unwrap()));
        roundtrip(Box::new(BetweenPose2::new(a, Key::pose(2), Pose2::new(1.0, 2.0, -3.0), g(3)).unwrap()));
        let p3 = Pose3::new(Rot3::from_ypr(0.1, 0.2, 0.3), Point3::new(1.0, 2.0, 3.0));
        roundtrip(Box::new(BetweenPose3::new(a, Key::pose(2), p3, g(6)).unwrap()));
        roundtrip(Box::new(PosePoint2::new(a, b, Point2::new(1.0, 2.0), g(2)).unwrap()));
        roundtrip(Box::new(PosePoint3::new(a, b, Point3::new(1.0, 2.0, 3.0), g(3)).unwrap()));
        roundtrip(Box::new(RangeBearing2::new(a, b, 0.5, 2.0, g(2)).unwrap()));
        roundtrip(Box::new(Bearing2::new(a, b, 0.5, g(1)).unwrap()));
        let inner = Box::new(PosePoint2::new(a, b, Point2::new(1.0, 2.0), g(2)).unwrap());
        roundtrip(Box::new(Robust::new(inner, RobustKernel::Cauchy(1.5)).unwrap()));
        assert_eq!(factor_kinds().len(), 7);
        assert!(variable_kinds().contains(&"Pose3"));
    }

    #[test]
    fn unknown_kinds_and_taken_names_are_errors_that_name_them() {
        let bad = SavedVariable { kind: "Velocity9".into(), coords: vec![0.0] };
        assert!(load_variable(&bad).unwrap_err().to_string().contains("Velocity9"));
        #[derive(Clone, Debug, PartialEq)]
        struct FakePose2;
        impl Manifold for FakePose2 {
            const KIND: &'static str = "Pose2";
            const DIM: usize = 1;
            fn retract(&self, _: &[f64]) -> Self {
                FakePose2
            }
            fn local(&self, _: &Self) -> Vec<f64> {
                vec![0.0]
            }
            fn to_saved(&self) -> Vec<f64> {
                vec![]
            }
            fn from_saved(_: &[f64]) -> Result<Self> {
                Ok(FakePose2)
            }
        }
        let e = register_variable::<FakePose2>().unwrap_err();
        assert!(e.to_string().contains("Pose2"), "{e}");
        assert!(save_variable(&Variable::new(FakePose2)).is_err());
        register_variable::<Pose2>().unwrap();
    }
}
