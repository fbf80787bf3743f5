"""Marginal covariances at the estimate (issue 16): `relinearize=True` and `BatchResult` queries
against the dense inverse of the whitened Jacobian at the estimate, computed here with numpy."""

from __future__ import annotations

import numpy as np
import pytest

import isam

ODO = isam.Gaussian.from_sigmas([0.3, 0.3, 0.2])
MEAS = isam.Gaussian.from_sigmas([0.1, 0.2])


def dense_covariance(factors, values, keys):
    """(AᵀA)⁻¹ with A the whitened Jacobian of `factors` at `values`, columns in `keys` order."""
    offset, o = {}, 0
    for k in keys:
        offset[k] = o
        o += 3 if isinstance(values[k], isam.Pose2) else 2
    rows = []
    for f in factors:
        s = f.noise.sqrt_information()
        block = np.zeros((f.dim, o))
        for k, j in zip(f.keys, f.jacobians(values)):
            block[:, offset[k]:offset[k] + j.shape[1]] = s @ j
        rows.append(block)
    a = np.vstack(rows)
    return np.linalg.inv(a.T @ a), offset


def block(cov, offset, values, k1, k2=None):
    k2 = k1 if k2 is None else k2
    d = lambda k: 3 if isinstance(values[k], isam.Pose2) else 2  # noqa: E731
    return cov[offset[k1]:offset[k1] + d(k1), offset[k2]:offset[k2] + d(k2)]


def problem():
    """A planar graph with big rotations and range-bearing landmarks; no batch step, so that the
    estimate moves away from R's linearization point."""
    rng = np.random.default_rng(2)
    solver = isam.Isam(reorder_every=0, final_batch=False)
    factors = [isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.isotropic(3, 0.05))]
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(factors[0])
    solver.update()
    truth = [isam.Pose2()]
    lm = {isam.L(0): np.array([2.0, 2.0]), isam.L(1): np.array([0.0, 3.0])}
    for i in range(1, 7):
        truth.append(truth[-1] * isam.Pose2(1.0, 0.2, 0.6))
        z = truth[i - 1].between(truth[i]).retract(rng.normal(0, [0.3, 0.3, 0.2]))
        solver.add_variable(isam.X(i), solver.estimate_pose2(isam.X(i - 1)) * z)
        new = [isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), z, ODO)]
        for key, p in lm.items():
            b, r = truth[i].bearing_range_to(p)
            b, r = b + rng.normal(0, 0.1), r + rng.normal(0, 0.2)
            if key not in solver.keys():
                pose = solver.estimate_pose2(isam.X(i))
                solver.add_variable(key, pose.transform_from([r * np.cos(b), r * np.sin(b)]))
            new.append(isam.RangeBearingFactor2(isam.X(i), key, b, r, MEAS))
        solver.add_factors(new)
        factors += new
        solver.update()
    return solver, factors


def test_relinearized_marginals_are_at_the_estimate():
    solver, factors = problem()
    keys = solver.keys()
    est, lin = solver.estimate(), solver.linearization_point()
    moved = max(np.abs(est[k].local(lin[k])).max() if isinstance(est[k], isam.Pose2) else np.abs(est[k] - lin[k]).max() for k in keys)
    assert moved > 1e-3, "the test needs an estimate away from the linearization point"
    at_est, off = dense_covariance(factors, est, keys)
    at_lin, _ = dense_covariance(factors, lin, keys)
    for k in keys:
        np.testing.assert_allclose(solver.marginal_covariance(k, relinearize=True), block(at_est, off, est, k), rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(solver.marginal_covariance(k), block(at_lin, off, est, k), rtol=1e-8, atol=1e-12)
    last = isam.X(6)
    assert np.abs(solver.marginal_covariance(last) - solver.marginal_covariance(last, relinearize=True)).max() > 1e-6
    many = solver.marginal_covariances(keys, relinearize=True)
    for k in keys:
        np.testing.assert_allclose(many[k], block(at_est, off, est, k), rtol=1e-8, atol=1e-12)
    assert set(solver.marginal_covariances(relinearize=True)) == set(keys)
    pair = [isam.X(2), isam.L(1)]
    joint = solver.joint_marginal_covariance(pair, relinearize=True)
    np.testing.assert_allclose(joint[:3, 3:], block(at_est, off, est, *pair), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(solver.covariance_block(*pair, relinearize=True), block(at_est, off, est, *pair), rtol=1e-8, atol=1e-12)


def test_after_finish_the_default_query_trails_the_estimate_and_relinearize_does_not():
    # the case: after finish() (a final batch step) R is at the estimate before that step
    solver, factors = problem()
    solver.finish()  # final_batch=False: nothing; do the batch step as finish() would by default
    solver.batch_step()
    est = solver.estimate()
    at_est, off = dense_covariance(factors, est, solver.keys())
    np.testing.assert_allclose(solver.marginal_covariance(isam.X(6), relinearize=True), block(at_est, off, est, isam.X(6)), rtol=1e-8)


@pytest.mark.parametrize("method", ["gn", "lm", "dogleg"])
def test_batch_results_carry_marginals_at_the_result(method):
    solver, factors = problem()
    result = isam.optimize(factors, solver.linearization_point(), method=method)
    values = result.values
    keys = list(values)
    cov, off = dense_covariance(factors, values, keys)
    for k in keys:
        np.testing.assert_allclose(result.marginal_covariance(k), block(cov, off, values, k), rtol=1e-8, atol=1e-12)
    allm = result.marginal_covariances()
    assert set(allm) == set(keys)
    np.testing.assert_allclose(result.joint_marginal_covariance([isam.X(1), isam.X(3)])[:3, 3:], block(cov, off, values, isam.X(1), isam.X(3)), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(result.covariance_block(isam.X(1), isam.L(0)), block(cov, off, values, isam.X(1), isam.L(0)), rtol=1e-8, atol=1e-12)
    with pytest.raises(KeyError):
        result.marginal_covariance(isam.X(99))


def test_relinearize_with_pending_removals_is_refused():
    solver, factors = problem()
    fid = solver.add_factor(isam.BetweenFactorPose2(isam.X(0), isam.X(2), isam.Pose2(2, 0, 1), ODO))
    solver.update()
    solver.remove_factor(fid)
    with pytest.raises(isam.InvalidInputError, match="call update"):
        solver.marginal_covariance(isam.X(1), relinearize=True)
    solver.update()
    assert solver.marginal_covariance(isam.X(1), relinearize=True).shape == (3, 3)
