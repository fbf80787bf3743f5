import os
import threading

import numpy as np
import pytest

import isam

N3 = isam.Gaussian.from_sigmas([0.1, 0.1, 0.05])
PRIOR = isam.Gaussian.isotropic(3, 0.01)


def chain(solver: isam.Isam, n: int = 5, landmark: bool = True) -> None:
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR))
    solver.update()
    for i in range(1, n):
        solver.add_variable(isam.X(i), isam.Pose2(0.9 * i, 0.1, 0.0))
        solver.add_factor(isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), isam.Pose2(1.0, 0.0, 0.0), N3))
        if landmark and i == 2:
            solver.add_variable(isam.L(0), [2.0, 1.0])
            solver.add_factor(isam.PosePoint2Factor(isam.X(2), isam.L(0), [0.0, 1.0], isam.Gaussian.from_sigmas([0.1, 0.1])))
        solver.update()


def test_params_mirror_rust():
    d = isam.Isam.default_params()
    assert d == {"solve_every": 1, "reorder_every": 100, "final_batch": True, "keep_last_poses": 1,
                 "full_back_substitution": False, "method": "gn", "trust_region_initial": 1.0,
                 "reject_worse_relinearizations": True, "reorder_fill_factor": 0.0,
                 "reorder_cost_factor": 0.0, "propagation_threshold": 0.0, "partial_reorders": 0}
    s = isam.Isam(reorder_every=3, final_batch=False)
    assert s.params == {**d, "reorder_every": 3, "final_batch": False}
    with pytest.raises(TypeError, match="'reorder_evry'"):
        isam.Isam(reorder_evry=3)
    with pytest.raises(TypeError, match="must be a bool"):
        isam.Isam(final_batch=1)
    with pytest.raises(TypeError, match="non-negative int"):
        isam.Isam(solve_every=1.5)
    with pytest.raises(TypeError):
        isam.Isam(solve_every=True)
    with pytest.raises(isam.InvalidParameterError) as e:
        isam.Isam(solve_every=0)
    assert e.value.name == "solve_every"
    with pytest.raises(isam.InvalidParameterError):
        isam.Isam(reorder_every=-1)
    b = isam.default_batch_params()
    assert b["method"] == "gn" and b["max_iterations"] == 100 and b["lambda_initial"] == 1e-5


def test_incremental_chain():
    s = isam.Isam()
    chain(s)
    assert s.num_variables == 6 and s.num_factors == 6 and s.dim == 17
    assert s.steps == 5
    x4 = s.estimate_of(isam.X(4))
    assert isinstance(x4, isam.Pose2) and x4.x == pytest.approx(4.0) and abs(x4.y) < 1e-9
    np.testing.assert_allclose(s.estimate_of(isam.L(0)), [2.0, 1.0], atol=1e-9)
    est = s.estimate()
    assert set(est) == set(s.keys()) and isinstance(est[isam.L(0)], np.ndarray)
    poses = s.poses()
    assert poses.shape == (5, 3)
    np.testing.assert_allclose(poses[:, 0], [0, 1, 2, 3, 4], atol=1e-9)
    assert s.landmarks().shape == (1, 2)
    assert s.chi2() == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(s.normalized_chi2()) or s.normalized_chi2() >= 0
    assert sorted(s.ordering()) == sorted(s.keys())
    assert set(s.linearization_point()) == set(s.keys())
    assert s.total_givens_rotations > 0 and s.nnz_r > 0
    assert "Isam(variables=6" in repr(s)


def test_update_stats_and_batch_step():
    s = isam.Isam(reorder_every=2)
    s.add_variable(isam.X(0), isam.Pose2())
    s.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR))
    st = s.update()
    expected = {"step", "batch", "solved", "solved_rows", "rejected_steps", "relinearization_rejected", "givens_rotations",
                "work", "nnz_r", "new_variables", "new_factors",
                "seconds_linearize", "seconds_givens", "seconds_ordering", "seconds_factor", "seconds_solve", "seconds_total", "partial_reorder"}
    assert set(st) == expected
    assert st["step"] == 0 and st["new_variables"] == 1 and st["new_factors"] == 1 and not st["batch"]
    s.add_variable(isam.X(1), isam.Pose2(1, 0, 0))
    s.add_factor(isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(1, 0, 0), N3))
    s.update()
    s.add_variable(isam.X(2), isam.Pose2(2, 0, 0))
    s.add_factors([isam.BetweenFactorPose2(isam.X(1), isam.X(2), isam.Pose2(1, 0, 0), N3)])
    assert s.update()["batch"]  # step 2 with reorder_every=2
    bs = s.batch_step()
    assert bs["batch"] and s.batch_steps == 2
    fin = s.finish()
    assert fin is not None and fin["batch"]
    assert isam.Isam(final_batch=False).finish() is None


def test_r_pattern_and_dense():
    s = isam.Isam()
    chain(s, 4, landmark=False)
    rows, cols = s.r_nonzeros()
    assert len(rows) == s.nnz_r == len(cols)
    assert np.all(cols >= rows)
    r, d = s.r_dense()
    assert r.shape == (s.dim, s.dim) and d.shape == (s.dim,)
    assert np.allclose(np.tril(r, -1), 0)
    mask = np.zeros_like(r, dtype=bool)
    mask[rows, cols] = True
    assert np.all(r[~mask] == 0)
    br, bc = s.r_block_pattern()
    assert len(br) == len(bc) and np.all(bc >= br) and br.max() == s.num_variables - 1
    # R^T R is the information: its inverse's last block is the marginal of the last pose
    cov = np.linalg.inv(r.T @ r)
    order = s.ordering()
    p = order.index(isam.X(3))
    np.testing.assert_allclose(s.marginal_covariance(isam.X(3)), cov[3 * p:3 * p + 3, 3 * p:3 * p + 3], rtol=1e-8, atol=1e-12)


def test_covariances():
    s = isam.Isam()
    chain(s)
    m = s.marginal_covariance(isam.L(0))
    assert m.shape == (2, 2) and np.all(np.linalg.eigvalsh(m) > 0)
    all_ = s.marginal_covariances()
    assert set(all_) == set(s.keys())
    some = s.marginal_covariances([isam.X(1), isam.L(0)])
    np.testing.assert_allclose(some[isam.L(0)], m)
    j = s.joint_marginal_covariance([isam.X(1), isam.L(0)])
    assert j.shape == (5, 5)
    np.testing.assert_allclose(j[:3, :3], all_[isam.X(1)], rtol=1e-9)
    np.testing.assert_allclose(j[:3, 3:], s.covariance_block(isam.X(1), isam.L(0)), rtol=1e-9, atol=1e-15)
    # marginals grow along the chain
    assert np.trace(all_[isam.X(4)]) > np.trace(all_[isam.X(1)])
    with pytest.raises(isam.VariableError):
        s.marginal_covariance(isam.X(99))
    pose = s.estimate_of(isam.X(4))
    f = isam.PosePoint2Factor(isam.X(4), isam.L(9), [1.0, 0.0], isam.Gaussian.from_sigmas([0.1, 0.1]))
    c = isam.conservative_landmark_covariance(all_[isam.X(4)], pose, f)
    assert c.shape == (2, 2) and np.all(np.linalg.eigvalsh(c) > 0)
    with pytest.raises(isam.IsamError):
        isam.conservative_landmark_covariance(np.eye(3), pose, isam.PriorFactor(isam.X(0), pose, N3))


def test_solver_errors():
    s = isam.Isam()
    s.add_variable(isam.X(0), isam.Pose2())
    with pytest.raises(isam.VariableError, match="already") as e:
        s.add_variable(isam.X(0), isam.Pose2())
    assert e.value.key == "x0"
    with pytest.raises(isam.VariableError) as e:
        s.add_factor(isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(), N3))
    assert e.value.key == "x1"
    with pytest.raises(isam.InvalidInputError):
        s.add_factor(isam.PriorFactor(isam.X(0), [0.0, 0.0, 0.0], N3))  # Point3 prior on a Pose2
    with pytest.raises(TypeError):
        s.add_factor("not a factor")
    with pytest.raises(TypeError):
        s.add_variable(isam.X(1), "pose")
    with pytest.raises(isam.VariableError):
        s.estimate_of(isam.X(7))
    s.add_variable(isam.X(1), isam.Pose2(1, 0, 0))
    s.add_factor(isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(1, 0, 0), N3))
    with pytest.raises(isam.UnderConstrainedError) as e:  # no prior: the gauge is free
        s.update()
    assert isinstance(e.value.variables, list) and e.value.variables
    assert all(isinstance(v, str) for v in e.value.variables)
    assert isinstance(e.value, isam.IsamError)


def test_optimize():
    truth = [isam.Pose2(float(i), 0.0, 0.0) for i in range(5)]
    factors = [isam.PriorFactor(isam.X(0), truth[0], PRIOR)]
    factors += [isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), truth[i - 1].between(truth[i]), N3) for i in range(1, 5)]
    factors.append(isam.RangeBearingFactor2(isam.X(4), isam.L(0), *truth[4].bearing_range_to([5.0, 1.0]), isam.Gaussian.from_sigmas([0.01, 0.1])))
    initial = {isam.X(i): isam.Pose2(i * 1.1, 0.2, 0.05 * i) for i in range(5)}
    initial[isam.L(0)] = np.array([4.5, 1.5])
    for method in ("gn", "lm", "dogleg"):
        r = isam.optimize(factors, initial, method=method)
        assert r.chi2 < 1e-10, method
        assert r.stats["iterations"] >= 1 and r.stats["converged"]
        np.testing.assert_allclose(r.poses()[:, 0], np.arange(5), atol=1e-6)
        np.testing.assert_allclose(r.landmarks(), [[5.0, 1.0]], atol=1e-6)
        assert set(r.values) == set(initial)
        rows, cols = r.r_nonzeros()
        assert len(rows) == r.stats["nnz_r"]
        br, bc = r.r_block_pattern()
        assert len(br) == len(bc) > 0
        assert sorted(r.ordering()) == sorted(initial)
        assert "BatchResult(" in repr(r)
    with pytest.raises(TypeError, match="'max_iter'"):
        isam.optimize(factors, initial, max_iter=3)
    with pytest.raises(isam.InvalidParameterError):
        isam.optimize(factors, initial, method="newton")
    with pytest.raises(isam.InvalidParameterError):
        isam.optimize(factors, initial, lambda_factor=0.5)
    with pytest.raises(isam.VariableError):
        isam.optimize(factors, {isam.X(0): isam.Pose2()})
    with pytest.raises(TypeError):
        isam.optimize(factors, [isam.Pose2()])
    with pytest.raises(isam.UnderConstrainedError):
        isam.optimize(factors[1:2], {isam.X(0): isam.Pose2(), isam.X(1): isam.Pose2()})


def test_pose3_incremental():
    s = isam.Isam()
    n6 = isam.Gaussian.from_sigmas([0.1, 0.1, 0.1, 0.05, 0.05, 0.05])
    s.add_variable(isam.X(0), isam.Pose3())
    s.add_factor(isam.PriorFactor(isam.X(0), isam.Pose3(), isam.Gaussian.isotropic(6, 0.01)))
    s.update()
    step = isam.Pose3.from_ypr(0.1, 0.0, 0.0, 1.0, 0.0, 0.0)
    for i in range(1, 4):
        s.add_variable(isam.X(i), s.estimate_of(isam.X(i - 1)) * step)
        s.add_factor(isam.BetweenFactorPose3(isam.X(i - 1), isam.X(i), step, n6))
        s.update()
    s.add_variable(isam.L(0), [3.0, 1.0, 0.5])
    s.add_factor(isam.PosePoint3Factor(isam.X(3), isam.L(0), [0.5, 0.2, 0.5], isam.Gaussian.isotropic(3, 0.1)))
    s.update()
    assert s.poses().shape == (4, 7) and s.landmarks().shape == (1, 3)
    assert s.marginal_covariance(isam.X(3)).shape == (6, 6)


def test_incremental_dog_leg_and_batch_initializations(datasets: "os.PathLike[str]") -> None:
    """Issue 13 through Python's parameters: method='dogleg' incrementally, init= for batch runs."""
    manhattan = os.path.join(datasets, "manhattanOlson3500.txt")
    gn = isam.run(manhattan)
    dogleg = isam.run(manhattan, method="dogleg")
    assert dogleg.stats["incremental_method"] == "dogleg"
    assert abs(dogleg.stats["normalized_chi2"] - gn.stats["normalized_chi2"]) < 1e-3
    solver = isam.Isam(method="dogleg", trust_region_initial=0.5)
    assert solver.params["method"] == "dogleg"
    with pytest.raises(isam.InvalidParameterError, match="batch"):
        isam.Isam(method="lm")
    chordal = isam.run(manhattan, batch=True, method="lm", init="chordal")
    assert chordal.stats["initialization"] == "chordal"
    assert chordal.stats["stop_reason"] == "relative_decrease"
    with pytest.raises(isam.InvalidParameterError, match="init"):
        isam.run(manhattan, init="chordal")
    with pytest.raises(isam.InvalidParameterError, match="unknown initialization"):
        isam.run(manhattan, batch=True, init="magic")
