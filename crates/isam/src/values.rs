//! Variables and their values: the estimate and the linearization point are both [`Values`].
//!
//! A [`Variable`] is one block column of the measurement Jacobian A (paper eq. 6): Point2 (dimension 2),
//! Pose2 and Point3 (3), Pose3 (6). Updates are applied on the right in the variable's chart,
//! x ⊕ δ (see [`crate::geometry`]).

use crate::error::{Error, Result};
use crate::geometry::{LieGroup, Point2, Point3, Pose2, Pose3};
use crate::key::Key;
use std::collections::HashMap;

/// The kind of a variable, which fixes its dimension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum VariableKind {
    /// A planar pose (x, y, theta); dimension 3.
    Pose2,
    /// A planar point; dimension 2.
    Point2,
    /// A pose in space; dimension 6, tangent (vx, vy, vz, wx, wy, wz).
    Pose3,
    /// A point in space; dimension 3.
    Point3,
}

impl VariableKind {
    /// Scalar dimension of the variable's tangent space.
    pub const fn dim(self) -> usize {
        match self {
            VariableKind::Pose2 => 3,
            VariableKind::Point2 => 2,
            VariableKind::Pose3 => 6,
            VariableKind::Point3 => 3,
        }
    }
    /// A human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            VariableKind::Pose2 => "Pose2",
            VariableKind::Point2 => "Point2",
            VariableKind::Pose3 => "Pose3",
            VariableKind::Point3 => "Point3",
        }
    }
}

/// The value of one variable.
#[derive(Clone, Debug, PartialEq)]
pub enum Variable {
    /// A planar pose.
    Pose2(Pose2),
    /// A planar point.
    Point2(Point2),
    /// A pose in space.
    Pose3(Pose3),
    /// A point in space.
    Point3(Point3),
}

impl Variable {
    /// The variable's kind.
    pub fn kind(&self) -> VariableKind {
        match self {
            Variable::Pose2(_) => VariableKind::Pose2,
            Variable::Point2(_) => VariableKind::Point2,
            Variable::Pose3(_) => VariableKind::Pose3,
            Variable::Point3(_) => VariableKind::Point3,
        }
    }
    /// Scalar dimension.
    pub fn dim(&self) -> usize {
        self.kind().dim()
    }
    /// x ⊕ δ in the variable's chart; `delta.len()` must equal [`Variable::dim`].
    pub fn retract(&self, delta: &[f64]) -> Variable {
        match self {
            Variable::Pose2(p) => Variable::Pose2(p.retract(delta)),
            Variable::Point2(p) => Variable::Point2(p.retract(delta)),
            Variable::Pose3(p) => Variable::Pose3(p.retract(delta)),
            Variable::Point3(p) => Variable::Point3(p.retract(delta)),
        }
    }
    /// The tangent vector δ with self ⊕ δ = other; both must be of the same kind.
    pub fn local(&self, other: &Variable) -> Result<Vec<f64>> {
        Ok(match (self, other) {
            (Variable::Pose2(a), Variable::Pose2(b)) => a.local(b),
            (Variable::Point2(a), Variable::Point2(b)) => a.local(b),
            (Variable::Pose3(a), Variable::Pose3(b)) => a.local(b),
            (Variable::Point3(a), Variable::Point3(b)) => a.local(b),
            _ => {
                return Err(Error::InvalidInput(format!(
                    "cannot compare a {} with a {}",
                    self.kind().name(),
                    other.kind().name()
                )))
            }
        })
    }
    /// Whether every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.coordinates().iter().all(|v| v.is_finite())
    }
    /// Plain coordinates: Pose2 (x, y, theta); Point2 (x, y); Pose3 (x, y, z, qx, qy, qz, qw);
    /// Point3 (x, y, z).
    pub fn coordinates(&self) -> Vec<f64> {
        match self {
            Variable::Pose2(p) => vec![p.x(), p.y(), p.theta()],
            Variable::Point2(p) => vec![p.x, p.y],
            Variable::Pose3(p) => {
                let q = p.rotation.quaternion();
                vec![p.translation.x, p.translation.y, p.translation.z, q[0], q[1], q[2], q[3]]
            }
            Variable::Point3(p) => vec![p.x, p.y, p.z],
        }
    }
    /// The Pose2 inside, if this is one.
    pub fn as_pose2(&self) -> Option<&Pose2> {
        if let Variable::Pose2(p) = self { Some(p) } else { None }
    }
    /// The Point2 inside, if this is one.
    pub fn as_point2(&self) -> Option<&Point2> {
        if let Variable::Point2(p) = self { Some(p) } else { None }
    }
    /// The Pose3 inside, if this is one.
    pub fn as_pose3(&self) -> Option<&Pose3> {
        if let Variable::Pose3(p) = self { Some(p) } else { None }
    }
    /// The Point3 inside, if this is one.
    pub fn as_point3(&self) -> Option<&Point3> {
        if let Variable::Point3(p) = self { Some(p) } else { None }
    }
}

impl From<Pose2> for Variable {
    fn from(p: Pose2) -> Self {
        Variable::Pose2(p)
    }
}
impl From<Point2> for Variable {
    fn from(p: Point2) -> Self {
        Variable::Point2(p)
    }
}
impl From<Pose3> for Variable {
    fn from(p: Pose3) -> Self {
        Variable::Pose3(p)
    }
}
impl From<Point3> for Variable {
    fn from(p: Point3) -> Self {
        Variable::Point3(p)
    }
}

/// A set of variable values keyed by [`Key`], kept in insertion order.
#[derive(Clone, Debug, Default)]
pub struct Values {
    index: HashMap<Key, usize>,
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
            return Err(Error::Key { key: key.to_string(), message: "already has a value".into() });
        }
        if !value.is_finite() {
            return Err(Error::Key { key: key.to_string(), message: format!("value is not finite: {value:?}") });
        }
        self.index.insert(key, self.keys.len());
        self.keys.push(key);
        self.values.push(value);
        Ok(())
    }
    /// Replace the value of an existing variable (same kind).
    pub fn update(&mut self, key: Key, value: impl Into<Variable>) -> Result<()> {
        let value = value.into();
        let i = *self
            .index
            .get(&key)
            .ok_or_else(|| Error::Key { key: key.to_string(), message: "has no value".into() })?;
        if self.values[i].kind() != value.kind() {
            return Err(Error::Key {
                key: key.to_string(),
                message: format!("is a {}, cannot set a {}", self.values[i].kind().name(), value.kind().name()),
            });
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
        self.get(key).ok_or_else(|| Error::Key { key: key.to_string(), message: "has no value".into() })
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
