"""Idioms that must type-check under `mypy --strict` and `pyright` (tests/test_typing.py runs both on
this file, the README snippets and examples/*.py) and run (test_typing.py also executes it).

Each line uses a value with its static type, without casts: the typed accessors give Pose2 / Pose3
/ arrays, key lists are any Sequence[int], exceptions are caught by their built-in bases.
"""

from __future__ import annotations

from typing import List, Sequence

import numpy as np
import numpy.typing as npt

import isam

Array = npt.NDArray[np.float64]


def planar() -> None:
    solver = isam.Isam(reorder_every=50)
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.isotropic(3, 0.01)))
    solver.update()
    z = isam.Pose2(1.0, 0.0, 0.1)
    for i in range(1, 5):
        guess: isam.Pose2 = solver.estimate_pose2(isam.X(i - 1)) * z  # the README's idiom
        solver.add_variable(isam.X(i), guess)
        solver.add_factor(isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), z, isam.Gaussian.from_sigmas([0.1, 0.1, 0.05])))
        solver.update()
    solver.add_variable(isam.L(0), isam.Point2(2.0, 1.0))
    solver.add_factor(isam.PosePoint2Factor(isam.X(4), isam.L(0), [0.5, 0.5], isam.Gaussian.isotropic(2, 0.1)))
    solver.update()
    landmark: Array = solver.estimate_point2(isam.L(0))
    seen: Array = solver.estimate_pose2(isam.X(4)).transform_to(landmark)
    assert seen.shape == (2,)
    theta: float = solver.estimate_pose2(isam.X(4)).theta
    keys: Sequence[int] = range(isam.X(0), isam.X(3))
    covs = solver.marginal_covariances(keys)
    joint: Array = solver.joint_marginal_covariance((isam.X(0), isam.X(1)), relinearize=True)
    at_estimate: Array = solver.marginal_covariance(isam.X(4), relinearize=True)
    assert len(covs) == 3 and joint.shape == (6, 6) and at_estimate.shape == (3, 3) and np.isfinite(theta)
    try:
        solver.estimate_pose3(isam.X(0))
    except TypeError as e:  # KindError is a TypeError
        assert "Pose2" in str(e)
    try:
        solver.estimate_of(isam.X(99))
    except KeyError:  # VariableError is a KeyError
        pass


def spatial_with_a_custom_factor() -> None:
    def gps(values: List[isam.Pose2 | isam.Pose3 | Array], measured: Array) -> Array:
        pose = values[0]
        assert isinstance(pose, isam.Pose3)
        return pose.translation() - measured

    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose3())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose3(), isam.Gaussian.from_sigmas([1, 1, 1, 0.01, 0.01, 0.01])))
    solver.add_factor(isam.CustomFactor([isam.X(0)], isam.Gaussian.isotropic(3, 0.1), gps, measured=[1.0, 2.0, 3.0]))
    solver.update()
    pose: isam.Pose3 = solver.estimate_pose3(isam.X(0))
    t: Array = pose.translation()
    assert t.shape == (3,)
    result = isam.optimize([isam.PriorFactor(isam.X(0), isam.Pose3(), isam.Gaussian.isotropic(6, 0.1))], {isam.X(0): isam.Pose3()})
    same: isam.Pose3 = result.estimate_pose3(isam.X(0))
    cov: Array = result.marginal_covariance(isam.X(0))
    assert cov.shape == (6, 6) and same.equals(isam.Pose3())


def errors() -> None:
    try:
        isam.Gaussian.from_sigmas([1.0, -1.0])
    except ValueError as e:  # InvalidInputError is a ValueError
        assert isinstance(e, isam.IsamError)
    try:
        isam.load("/nonexistent/file.g2o")
    except OSError as e:  # FileError is an OSError
        assert isinstance(e, isam.FileError)


if __name__ == "__main__":
    planar()
    spatial_with_a_custom_factor()
    errors()
    print("ok")
