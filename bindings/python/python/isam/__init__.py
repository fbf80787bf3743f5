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
  perturbed on the right, in the solver's chart: Pose2 ``x ⊕ δ = x · Pose2(δx, δy, δθ)``, Pose3
  ``x ⊕ [v; ω] = (R·Exp(ω), t + R v)`` — not ``x · Exp(δ)``; the two agree to first order. Pose2
  tangent order (x, y, theta), Pose3 [v; omega] (GTSAM: [omega; v]; see ``isam.gtsam``).
- **Typed access**: ``estimate_of(k)`` returns any kind; ``estimate_pose2(k)``, ``estimate_pose3(k)``,
  ``estimate_point2(k)``, ``estimate_point3(k)`` return one (``KindError`` otherwise).
- **Factors in Python**: ``CustomFactor(keys, noise, error_fn, jacobian_fn=None)``.
- **Parameters** are keyword arguments named and defaulted as the fields of the Rust ``IsamParams`` /
  ``BatchParams`` (``Isam.default_params()``, ``default_batch_params()``); an unknown keyword raises
  ``TypeError``, an out-of-range value ``InvalidParameterError``.
- **Errors** derive from ``IsamError`` and from the matching built-in: ``VariableError`` is a
  ``KeyError``, ``FileError`` an ``OSError``, ``InvalidInputError`` / ``InvalidParameterError`` /
  ``ParseError`` ``ValueError`` subclasses, ``KindError`` a ``TypeError``, ``NumericalError`` an
  ``ArithmeticError``, ``UnderConstrainedError`` a ``RuntimeError``.
"""

from __future__ import annotations

from typing import Any as _Any
from typing import Mapping as _Mapping
from typing import Sequence as _Sequence

import numpy as _np
import numpy.typing as _npt

from ._isam import (
    BatchResult,
    BearingFactor2,
    BetweenFactorPose2,
    BetweenFactorPose3,
    CustomFactor,
    Dataset,
    Factor,
    FileError,
    Gaussian,
    InvalidInputError,
    InvalidParameterError,
    Isam,
    IsamError,
    KindError,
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
    register_custom_factor,
    registered_custom_factors,
    run,
    set_threads,
    symbol,
    threads,
)

#: Whether the Rust crate was built with marginal covariances (``Isam.marginal_covariance``).
HAS_COVARIANCE: bool = hasattr(Isam, "marginal_covariance")


def from_gtsam(graph: _Any, values: _Any) -> "tuple[list[Factor], dict[int, _Any]]":
    """isam factors and initial values from a ``gtsam.NonlinearFactorGraph`` and ``gtsam.Values``
    (needs the gtsam package; see :mod:`isam.gtsam`)."""
    from . import gtsam as bridge

    return bridge.from_gtsam(graph, values)


def to_gtsam(factors: "_Sequence[Factor]", values: "_Mapping[int, _Any]") -> "tuple[_Any, _Any]":
    """``(gtsam.NonlinearFactorGraph, gtsam.Values)`` from isam factors and an estimate (needs the
    gtsam package; see :mod:`isam.gtsam`)."""
    from . import gtsam as bridge

    return bridge.to_gtsam(factors, values)


def Point2(x: float, y: float) -> _npt.NDArray[_np.float64]:
    """A planar point as a numpy array of shape (2,)."""
    return _np.array([x, y], dtype=float)


def Point3(x: float, y: float, z: float) -> _npt.NDArray[_np.float64]:
    """A point in space as a numpy array of shape (3,)."""
    return _np.array([x, y, z], dtype=float)


__all__ = [
    "BatchResult",
    "BearingFactor2",
    "BetweenFactorPose2",
    "BetweenFactorPose3",
    "CustomFactor",
    "Dataset",
    "Factor",
    "FileError",
    "Gaussian",
    "HAS_COVARIANCE",
    "InvalidInputError",
    "InvalidParameterError",
    "Isam",
    "IsamError",
    "KindError",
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
    "from_gtsam",
    "key_char",
    "key_index",
    "key_name",
    "load",
    "loads",
    "optimize",
    "register_custom_factor",
    "registered_custom_factors",
    "run",
    "set_threads",
    "symbol",
    "threads",
    "to_gtsam",
]
