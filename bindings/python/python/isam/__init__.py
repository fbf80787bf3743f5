"""iSAM: incremental smoothing and mapping (Kaess, Ranganathan, Dellaert, T-RO 2008).

Python bindings of the Rust ``isam`` crate. The API follows GTSAM where that is natural:

>>> import isam
>>> solver = isam.Isam()
>>> solver.add_variable(isam.X(0), isam.Pose2(0, 0, 0))
>>> solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(0, 0, 0), isam.Gaussian.from_sigmas([0.01, 0.01, 0.01])))
>>> stats = solver.update()
>>> solver.add_variable(isam.X(1), isam.Pose2(0.9, 0.1, 0.0))
>>> solver.add_factor(isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(1, 0, 0), isam.Gaussian.from_sigmas([0.1, 0.1, 0.05])))
>>> stats = solver.update()
>>> round(solver.estimate_of(isam.X(1)).x, 6)
1.0

Conventions:

- **Keys** are ints: ``X(i)`` for poses, ``L(j)`` for landmarks, ``symbol(c, i)`` for anything else
  (GTSAM's packing: the character in the top 8 bits, the index in the low 56).
- **Points** are numpy arrays of shape (2,) or (3,); any array-like of 2 or 3 numbers is accepted
  where a point is expected. ``Point2(x, y)`` and ``Point3(x, y, z)`` build such arrays.
- **Poses** are ``Pose2(x, y, theta)`` and ``Pose3(rotation, translation)``. Tangent spaces are
  perturbed on the right (x ⊕ δ = x · Exp(δ)); Pose2 tangent order (x, y, theta), Pose3 [v; omega].
- **Parameters** are keyword arguments named and defaulted as the fields of the Rust ``IsamParams`` /
  ``BatchParams`` (``Isam.default_params()``, ``default_batch_params()``); an unknown keyword raises
  ``TypeError``, an out-of-range value ``InvalidParameterError``.
- **Errors** derive from ``IsamError``.
"""

from __future__ import annotations

import numpy as _np

from ._isam import (
    BatchResult,
    BearingFactor2,
    BetweenFactorPose2,
    BetweenFactorPose3,
    Dataset,
    Factor,
    FileError,
    Gaussian,
    InvalidInputError,
    InvalidParameterError,
    Isam,
    IsamError,
    L,
    NumericalError,
    ParseError,
    Pose2,
    Pose3,
    PosePoint2Factor,
    PosePoint3Factor,
    PriorFactor,
    RangeBearingFactor2,
    RunResult,
    Stream,
    UnderConstrainedError,
    VariableError,
    X,
    __version__,
    conservative_landmark_covariance,
    default_batch_params,
    key_char,
    key_index,
    key_name,
    load,
    loads,
    optimize,
    run,
    symbol,
)

#: Whether the Rust crate was built with marginal covariances (``Isam.marginal_covariance``).
HAS_COVARIANCE: bool = hasattr(Isam, "marginal_covariance")


def Point2(x: float, y: float) -> _np.ndarray:
    """A planar point as a numpy array of shape (2,)."""
    return _np.array([x, y], dtype=float)


def Point3(x: float, y: float, z: float) -> _np.ndarray:
    """A point in space as a numpy array of shape (3,)."""
    return _np.array([x, y, z], dtype=float)


__all__ = [
    "BatchResult",
    "BearingFactor2",
    "BetweenFactorPose2",
    "BetweenFactorPose3",
    "Dataset",
    "Factor",
    "FileError",
    "Gaussian",
    "HAS_COVARIANCE",
    "InvalidInputError",
    "InvalidParameterError",
    "Isam",
    "IsamError",
    "L",
    "NumericalError",
    "ParseError",
    "Point2",
    "Point3",
    "Pose2",
    "Pose3",
    "PosePoint2Factor",
    "PosePoint3Factor",
    "PriorFactor",
    "RangeBearingFactor2",
    "RunResult",
    "Stream",
    "UnderConstrainedError",
    "VariableError",
    "X",
    "__version__",
    "conservative_landmark_covariance",
    "default_batch_params",
    "key_char",
    "key_index",
    "key_name",
    "load",
    "loads",
    "optimize",
    "run",
    "symbol",
]
