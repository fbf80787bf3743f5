"""Saved state, factor removal and robust cost from Python."""
import numpy as np
import pytest

import isam


def _chain(n=6):
    solver = isam.Isam(reorder_every=0)
    noise = isam.Gaussian.from_sigmas([0.1, 0.1, 0.05])
    solver.add_variable(isam.X(0), isam.Pose2(0, 0, 0))
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.isotropic(3, 0.01)))
    solver.update()
    for i in range(1, n):
        z = isam.Pose2(1.0, 0.0, 0.1)
        solver.add_variable(isam.X(i), solver.estimate_of(isam.X(i - 1)) * z)
        solver.add_factor(isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), z, noise))
        solver.update()
    return solver, noise


def test_save_load_continues_identically(tmp_path):
    solver, noise = _chain()
    path = tmp_path / "state.isam"
    solver.save(path)
    restored = isam.Isam.load(path)
    assert restored.chi2() == solver.chi2()
    for s in (solver, restored):
        z = isam.Pose2(1.0, 0.0, 0.1)
        s.add_variable(isam.X(6), s.estimate_of(isam.X(5)) * z)
        s.add_factor(isam.BetweenFactorPose2(isam.X(5), isam.X(6), z, noise))
        s.update()
    assert np.array_equal(solver.poses(), restored.poses())


def test_load_of_a_bad_file_is_an_error(tmp_path):
    path = tmp_path / "bad.isam"
    path.write_text("not a checkpoint")
    with pytest.raises(isam.IsamError):
        isam.Isam.load(path)


def test_remove_a_wrong_loop_closure():
    solver, noise = _chain()
    clean = solver.chi2()
    fid = solver.add_factor(isam.BetweenFactorPose2(isam.X(0), isam.X(5), isam.Pose2(-3.0, 4.0, 2.0), noise))
    assert isinstance(fid, int)
    solver.update()
    assert solver.chi2() > 100 * max(clean, 1e-9)
    solver.remove_factor(fid)
    solver.update()  # the removal takes effect by a batch step (one Gauss-Newton iteration)
    for _ in range(10):  # more iterations from the estimate the wrong closure distorted
        solver.batch_step()
    assert solver.chi2() < 1e-6
    with pytest.raises(isam.IsamError):
        solver.remove_factor(fid)
    assert solver.robust_chi2() == pytest.approx(solver.chi2())


def test_hostile_sizes_and_values_raise_errors_not_panics():
    # issue 12 items 6-7: each of these panicked, aborted the interpreter or returned NaN
    hostile = [
        lambda: isam.Gaussian.isotropic(2**63, 1.0),
        lambda: isam.Gaussian.unit(2**32),
        lambda: isam.Gaussian.unit(100000),
        lambda: isam.Gaussian.isotropic(100000, 1.0),
        lambda: isam.Gaussian.from_sigmas(np.ones(20000)),
        lambda: isam.Gaussian.unit(0),
        lambda: isam.Pose3.exp([0, 0, 0, 1e300, 0, 0]),
        lambda: isam.Pose2.from_matrix(np.zeros((3, 3))),
    ]
    for i, call in enumerate(hostile):
        with pytest.raises(isam.IsamError):
            call()
    # a non-finite measured pose is refused by the factor
    with pytest.raises((isam.IsamError, ValueError)):
        isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(float("nan"), 0, 0), isam.Gaussian.unit(3))
