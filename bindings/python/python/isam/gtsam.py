"""A bridge to GTSAM (``pip install gtsam``; this module imports only when ``gtsam`` does).

- :func:`from_gtsam` converts a ``gtsam.NonlinearFactorGraph`` and ``gtsam.Values`` into isam
  factors and initial values: priors on Pose2 / Pose3 / Point2 / Point3, ``BetweenFactorPose2`` /
  ``BetweenFactorPose3``, ``BearingRangeFactor2D`` and ``BearingFactor2D`` (Pose2 to Point2).
  Anything else (robust or constrained noise models included) is refused, naming every factor that
  has no counterpart.
- :func:`to_gtsam` (and :func:`to_gtsam_values`, :func:`to_gtsam_graph`) go the other way for an
  estimate and a list of factors.
- :func:`pose3_covariance_to_gtsam`, :func:`pose3_covariance_from_gtsam`,
  :func:`pose3_sigmas_to_gtsam`, :func:`pose3_sigmas_from_gtsam` carry 6x6 covariances and sigmas
  between isam's Pose3 tangent order ``[v; omega]`` and GTSAM's ``[omega; v]``.

What is the same and what is not (see also the README, "Coming from GTSAM"):

- **Keys** are the same integers (``isam.X(3) == gtsam.symbol('x', 3)``).
- **Pose3 tangent order** differs: isam ``[v; omega]``, GTSAM ``[omega; v]``. The conversions
  permute noise models (their square-root information columns) accordingly.
- **Errors** agree to first order, not exactly: isam's between error is ``local(z, a⁻¹b)`` in
  its chart (Pose2: ``[R_zᵀ(t - t_z), θ - θ_z]``, g2o's EDGE_SE2; Pose3: ``[R_zᵀ(t - t_z),
  Log(R_zᵀR)]``), GTSAM's is ``Logmap(z⁻¹ a⁻¹ b)``. Both vanish at the same point and have the same
  Jacobian there, so solutions differ only by second-order terms of the residuals (tiny for good
  measurements) and covariances at the same estimate agree closely.
- **Retraction**: isam ``x ⊕ δ = x · Pose2(δ)`` (Pose3: ``(R·Exp(ω), t + R v)``), GTSAM
  ``x · Expmap(δ)`` by default. Same to first order.
"""

from __future__ import annotations

from typing import Any, Dict, Iterable, List, Mapping, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

try:
    import gtsam as _gtsam  # type: ignore[import-not-found, import-untyped, unused-ignore]  # pyright: ignore[reportMissingImports]
except ImportError as _e:  # pragma: no cover - exercised where gtsam is missing
    raise ImportError(
        "isam.gtsam needs the gtsam package (pip install gtsam); the rest of isam works without it"
    ) from _e

import isam

__all__ = [
    "from_gtsam",
    "to_gtsam",
    "to_gtsam_graph",
    "to_gtsam_values",
    "pose3_covariance_to_gtsam",
    "pose3_covariance_from_gtsam",
    "pose3_sigmas_to_gtsam",
    "pose3_sigmas_from_gtsam",
    "pose_from_gtsam",
    "pose_to_gtsam",
]

_Array = npt.NDArray[np.float64]
_Value = Union[isam.Pose2, isam.Pose3, _Array]

# e_gtsam = P e_isam for Pose3 (swap the translation and rotation blocks); P = Pᵀ = P⁻¹
_SWAP: _Array = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
_SWAP_ORDER = [3, 4, 5, 0, 1, 2]


def pose3_covariance_to_gtsam(covariance: npt.ArrayLike) -> _Array:
    """A 6x6 Pose3 covariance in isam's tangent order [v; omega] to GTSAM's [omega; v]."""
    c: _Array = np.asarray(covariance, dtype=np.float64)
    if c.shape != (6, 6):
        raise isam.InvalidInputError(f"a Pose3 covariance must be 6x6, got shape {c.shape}")
    out: _Array = c[np.ix_(_SWAP_ORDER, _SWAP_ORDER)]
    return out


def pose3_covariance_from_gtsam(covariance: npt.ArrayLike) -> _Array:
    """A 6x6 Pose3 covariance in GTSAM's tangent order [omega; v] to isam's [v; omega]."""
    return pose3_covariance_to_gtsam(covariance)  # the permutation is its own inverse


def pose3_sigmas_to_gtsam(sigmas: npt.ArrayLike) -> _Array:
    """Six Pose3 sigmas [vx vy vz wx wy wz] (isam) to [wx wy wz vx vy vz] (GTSAM)."""
    s = np.asarray(sigmas, dtype=float)
    if s.shape != (6,):
        raise isam.InvalidInputError(f"Pose3 sigmas must be 6 numbers, got shape {s.shape}")
    return s[_SWAP_ORDER]


def pose3_sigmas_from_gtsam(sigmas: npt.ArrayLike) -> _Array:
    """Six Pose3 sigmas [wx wy wz vx vy vz] (GTSAM) to [vx vy vz wx wy wz] (isam)."""
    return pose3_sigmas_to_gtsam(sigmas)


def pose_from_gtsam(pose: Any) -> Union[isam.Pose2, isam.Pose3]:
    """A ``gtsam.Pose2`` / ``gtsam.Pose3`` as an isam pose."""
    if isinstance(pose, _gtsam.Pose2):
        return isam.Pose2(pose.x(), pose.y(), pose.theta())
    if isinstance(pose, _gtsam.Pose3):
        return isam.Pose3(pose.rotation().matrix(), pose.translation())
    raise TypeError(f"expected a gtsam.Pose2 or gtsam.Pose3, got {type(pose).__name__}")


def pose_to_gtsam(pose: Union[isam.Pose2, isam.Pose3]) -> Any:
    """An isam pose as a ``gtsam.Pose2`` / ``gtsam.Pose3``."""
    if isinstance(pose, isam.Pose2):
        return _gtsam.Pose2(pose.x, pose.y, pose.theta)
    if isinstance(pose, isam.Pose3):
        return _gtsam.Pose3(_gtsam.Rot3(pose.rotation()), pose.translation())
    raise TypeError(f"expected an isam.Pose2 or isam.Pose3, got {type(pose).__name__}")


def _value_from_gtsam(values: Any, key: int) -> _Value:
    for getter in ("atPose2", "atPose3"):
        try:
            return pose_from_gtsam(getattr(values, getter)(key))
        except RuntimeError:
            pass
    for getter in ("atPoint2", "atPoint3"):
        try:
            return np.asarray(getattr(values, getter)(key), dtype=float)
        except RuntimeError:
            pass
    raise isam.InvalidInputError(
        f"from_gtsam: value {_gtsam.DefaultKeyFormatter(key)} is not a Pose2, Pose3, Point2 or Point3"
    )


def _noise_from_gtsam(model: Any, pose3: bool, where: str) -> isam.Gaussian:
    if isinstance(model, _gtsam.noiseModel.Robust):
        raise _Unsupported(f"{where}: robust noise model ({type(model.robust()).__name__})")
    if model.isConstrained():
        raise _Unsupported(f"{where}: constrained noise model")
    r = np.asarray(model.R(), dtype=float)
    if pose3:
        r = r @ _SWAP  # R_isam = R_gtsam P: whitens e_isam as R_gtsam whitens e_gtsam = P e_isam
    return isam.Gaussian.from_sqrt_information(r)


def _noise_to_gtsam(noise: isam.Gaussian, pose3: bool) -> Any:
    r = noise.sqrt_information()
    if pose3:
        r = r @ _SWAP
    return _gtsam.noiseModel.Gaussian.SqrtInformation(r)


class _Unsupported(Exception):
    pass


def _factor_from_gtsam(f: Any) -> isam.Factor:
    kind = type(f).__name__
    keys = [int(k) for k in f.keys()]
    where = f"{kind} on {', '.join(_gtsam.DefaultKeyFormatter(k) for k in keys)}"
    if kind in ("PriorFactorPose2", "PriorFactorPose3"):
        return isam.PriorFactor(keys[0], pose_from_gtsam(f.prior()), _noise_from_gtsam(f.noiseModel(), kind.endswith("3"), where))
    if kind in ("PriorFactorPoint2", "PriorFactorPoint3"):
        return isam.PriorFactor(keys[0], np.asarray(f.prior(), dtype=float), _noise_from_gtsam(f.noiseModel(), False, where))
    if kind == "BetweenFactorPose2":
        z = pose_from_gtsam(f.measured())
        assert isinstance(z, isam.Pose2)
        return isam.BetweenFactorPose2(keys[0], keys[1], z, _noise_from_gtsam(f.noiseModel(), False, where))
    if kind == "BetweenFactorPose3":
        z3 = pose_from_gtsam(f.measured())
        assert isinstance(z3, isam.Pose3)
        return isam.BetweenFactorPose3(keys[0], keys[1], z3, _noise_from_gtsam(f.noiseModel(), True, where))
    if kind == "BearingRangeFactor2D":
        m = f.measured()
        return isam.RangeBearingFactor2(keys[0], keys[1], m.bearing().theta(), m.range(), _noise_from_gtsam(f.noiseModel(), False, where))
    if kind == "BearingFactor2D":
        return isam.BearingFactor2(keys[0], keys[1], f.measured().theta(), _noise_from_gtsam(f.noiseModel(), False, where))
    raise _Unsupported(f"{where}: no isam counterpart")


SUPPORTED = (
    "PriorFactorPose2, PriorFactorPose3, PriorFactorPoint2, PriorFactorPoint3, BetweenFactorPose2, "
    "BetweenFactorPose3, BearingRangeFactor2D, BearingFactor2D (Gaussian noise models)"
)


def from_gtsam(graph: Any, values: Any) -> Tuple[List[isam.Factor], Dict[int, _Value]]:
    """isam factors and initial values from a ``gtsam.NonlinearFactorGraph`` and ``gtsam.Values``.

    Returns ``(factors, initial)`` for ``isam.optimize(factors, initial)`` or an ``Isam``. Keys are
    kept (the same integers). Pose3 noise models are permuted into isam's tangent order. Raises
    ``InvalidInputError`` listing every factor without a counterpart (supported: see
    ``SUPPORTED``) and every value of another kind.
    """
    factors: List[isam.Factor] = []
    refused: List[str] = []
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None:
            continue
        try:
            factors.append(_factor_from_gtsam(f))
        except _Unsupported as e:
            refused.append(f"factor {i} ({e})")
    if refused:
        more = f" and {len(refused) - 10} more" if len(refused) > 10 else ""
        raise isam.InvalidInputError(
            f"from_gtsam: {len(refused)} factor(s) cannot be converted: {'; '.join(refused[:10])}{more}. Supported: {SUPPORTED}"
        )
    initial = {int(k): _value_from_gtsam(values, int(k)) for k in values.keys()}
    return factors, initial


def to_gtsam_values(values: Mapping[int, _Value]) -> Any:
    """A ``gtsam.Values`` from an isam estimate (dict key -> Pose2 / Pose3 / point array)."""
    out = _gtsam.Values()
    for k, v in values.items():
        if isinstance(v, (isam.Pose2, isam.Pose3)):
            out.insert(int(k), pose_to_gtsam(v))
        else:
            p = np.asarray(v, dtype=float)
            if p.shape == (2,):
                out.insert(int(k), p)  # Point2
            elif p.shape == (3,):
                out.insert(int(k), p)  # Point3
            else:
                raise isam.InvalidInputError(f"to_gtsam_values: value {isam.key_name(int(k))} has shape {p.shape}, not a point")
    return out


def _factor_to_gtsam(f: isam.Factor) -> Any:
    keys = f.keys
    where = f"{f.name} on {', '.join(isam.key_name(k) for k in keys)}"
    if isinstance(f, isam.PriorFactor):
        m = f.measured
        if isinstance(m, isam.Pose2):
            return _gtsam.PriorFactorPose2(keys[0], pose_to_gtsam(m), _noise_to_gtsam(f.noise, False))
        if isinstance(m, isam.Pose3):
            return _gtsam.PriorFactorPose3(keys[0], pose_to_gtsam(m), _noise_to_gtsam(f.noise, True))
        p = np.asarray(m, dtype=float)
        cls = _gtsam.PriorFactorPoint2 if p.shape == (2,) else _gtsam.PriorFactorPoint3
        return cls(keys[0], p, _noise_to_gtsam(f.noise, False))
    if isinstance(f, isam.BetweenFactorPose2):
        return _gtsam.BetweenFactorPose2(keys[0], keys[1], pose_to_gtsam(f.measured), _noise_to_gtsam(f.noise, False))
    if isinstance(f, isam.BetweenFactorPose3):
        return _gtsam.BetweenFactorPose3(keys[0], keys[1], pose_to_gtsam(f.measured), _noise_to_gtsam(f.noise, True))
    if isinstance(f, isam.RangeBearingFactor2):
        bearing, rng = f.measured
        return _gtsam.BearingRangeFactor2D(keys[0], keys[1], _gtsam.Rot2(bearing), rng, _noise_to_gtsam(f.noise, False))
    if isinstance(f, isam.BearingFactor2):
        return _gtsam.BearingFactor2D(keys[0], keys[1], _gtsam.Rot2(f.measured), _noise_to_gtsam(f.noise, False))
    raise _Unsupported(f"{where}: no GTSAM counterpart in its Python package")


def to_gtsam_graph(factors: Iterable[isam.Factor]) -> Any:
    """A ``gtsam.NonlinearFactorGraph`` from isam factors (priors, betweens, range-bearing and bearing
    factors; PosePoint2/3 and CustomFactor have no counterpart and are refused, listed)."""
    graph = _gtsam.NonlinearFactorGraph()
    refused: List[str] = []
    for i, f in enumerate(factors):
        try:
            graph.add(_factor_to_gtsam(f))
        except _Unsupported as e:
            refused.append(f"factor {i} ({e})")
    if refused:
        raise isam.InvalidInputError(f"to_gtsam_graph: {len(refused)} factor(s) cannot be converted: {'; '.join(refused[:10])}")
    return graph


def to_gtsam(factors: Sequence[isam.Factor], values: Mapping[int, _Value]) -> Tuple[Any, Any]:
    """``(gtsam.NonlinearFactorGraph, gtsam.Values)`` from isam factors and an estimate."""
    return to_gtsam_graph(factors), to_gtsam_values(values)
