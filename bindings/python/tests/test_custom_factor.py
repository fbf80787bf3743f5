"""CustomFactor: factors written in Python, in batch and incremental solves, with numerical or
analytic Jacobians, errors from callbacks, and checkpoints of solvers holding them."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import numpy as np
import pytest

import isam

ODO = isam.Gaussian.from_sigmas([0.1, 0.1, 0.05])
PRIOR = isam.Gaussian.isotropic(3, 0.01)


def between_error(values, measured):
    """BetweenFactorPose2's error in Python: local(z, a^-1 b)."""
    a, b = values
    z = isam.Pose2(*measured)
    return z.local(a.between(b))


def between_jacobians(values, measured):
    """BetweenFactorPose2's analytic Jacobians (the Rust factor's formulas)."""
    a, b = values
    z = isam.Pose2(*measured)
    rel = a.between(b)
    rz_t = z.rotation().T
    t = rel.translation()
    perp = np.array([-t[1], t[0]])
    jb = np.eye(3)
    jb[:2, :2] = rz_t @ rel.rotation()
    ja = np.zeros((3, 3))
    ja[:2, :2] = -rz_t
    ja[:2, 2] = -rz_t @ perp
    ja[2, 2] = -1.0
    return [ja, jb]


def loop(n=8):
    """A noisy square-ish loop: measurements (i, j, Pose2) with a loop closure."""
    rng = np.random.default_rng(3)
    truth = [isam.Pose2()]
    for i in range(1, n):
        truth.append(truth[-1] * isam.Pose2(1.0, 0.0, np.pi / 4 if i % 2 else 0.3))
    edges = []
    for i in range(1, n):
        edges.append((i - 1, i, truth[i - 1].between(truth[i]).retract(rng.normal(0, [0.05, 0.05, 0.02]))))
    edges.append((0, n - 1, truth[0].between(truth[n - 1]).retract(rng.normal(0, [0.05, 0.05, 0.02]))))
    return truth, edges


def between(i, j, z, kind, jac=False):
    if kind == "builtin":
        return isam.BetweenFactorPose2(isam.X(i), isam.X(j), z, ODO)
    return isam.CustomFactor([isam.X(i), isam.X(j)], ODO, between_error, between_jacobians if jac else None,
                             measured=z.to_array())


def incremental(kind, jac=False):
    truth, edges = loop()
    solver = isam.Isam(reorder_every=3)
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR))
    solver.update()
    for i, j, z in edges:
        if j == i + 1:
            solver.add_variable(isam.X(j), solver.estimate_pose2(isam.X(i)) * z)
        solver.add_factor(between(i, j, z, kind, jac))
        solver.update()
    solver.finish()
    return solver


@pytest.mark.parametrize("jac", [False, True])
def test_custom_between_matches_the_builtin_incrementally(jac):
    ours, ref = incremental("custom", jac), incremental("builtin")
    # numerical Jacobians differ from the analytic ones by ~1e-10: the same solution to that order
    np.testing.assert_allclose(ours.poses(), ref.poses(), atol=1e-7)
    assert ours.chi2() == pytest.approx(ref.chi2(), rel=1e-6)
    np.testing.assert_allclose(ours.marginal_covariance(isam.X(7)), ref.marginal_covariance(isam.X(7)), rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("jac", [False, True])
@pytest.mark.parametrize("method", ["gn", "lm", "dogleg"])
def test_custom_between_matches_the_builtin_in_batch(jac, method):
    truth, edges = loop()
    initial = {isam.X(i): p.retract([0.2, -0.1, 0.1]) for i, p in enumerate(truth)}
    prior = isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR)
    ours = isam.optimize([prior] + [between(i, j, z, "custom", jac) for i, j, z in edges], initial, method=method)
    ref = isam.optimize([prior] + [between(i, j, z, "builtin") for i, j, z in edges], initial, method=method)
    np.testing.assert_allclose(ours.poses(), ref.poses(), atol=1e-7)
    assert ours.chi2 == pytest.approx(ref.chi2, rel=1e-6, abs=1e-12)


def test_numerical_jacobians_agree_with_analytic_ones():
    rng = np.random.default_rng(11)
    for _ in range(20):
        a = isam.Pose2(*rng.normal(0, 2, 3))
        b = isam.Pose2(*rng.normal(0, 2, 3))
        z = isam.Pose2(*rng.normal(0, 1, 3))
        values = {isam.X(0): a, isam.X(1): b}
        numeric = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, between_error, measured=z.to_array())
        analytic = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, between_error, between_jacobians, measured=z.to_array())
        builtin = isam.BetweenFactorPose2(isam.X(0), isam.X(1), z, ODO)
        np.testing.assert_allclose(numeric.error(values), builtin.error(values), atol=1e-12)
        for jn, ja, jb in zip(numeric.jacobians(values), analytic.jacobians(values), builtin.jacobians(values)):
            np.testing.assert_allclose(ja, jb, atol=1e-12)
            np.testing.assert_allclose(jn, jb, atol=1e-8)


def test_numerical_jacobians_in_3d_and_for_points():
    rng = np.random.default_rng(5)
    noise6 = isam.Gaussian.isotropic(6, 0.1)
    noise3 = isam.Gaussian.isotropic(3, 0.1)
    for _ in range(10):
        a = isam.Pose3.exp(rng.normal(0, 1, 6))
        b = isam.Pose3.exp(rng.normal(0, 1, 6))
        z = isam.Pose3.exp(rng.normal(0, 0.5, 6))
        p = rng.normal(0, 3, 3)
        values = {isam.X(0): a, isam.X(1): b, isam.L(0): p}
        custom = isam.CustomFactor([isam.X(0), isam.X(1)], noise6, lambda v, m, z=z: z.local(v[0].between(v[1])))
        builtin = isam.BetweenFactorPose3(isam.X(0), isam.X(1), z, noise6)
        for jn, jb in zip(custom.jacobians(values), builtin.jacobians(values)):
            np.testing.assert_allclose(jn, jb, atol=1e-7)
        seen = a.transform_to(p)
        custom_pt = isam.CustomFactor([isam.X(0), isam.L(0)], noise3, lambda v, m: v[0].transform_to(v[1]) - m, measured=seen)
        builtin_pt = isam.PosePoint3Factor(isam.X(0), isam.L(0), seen, noise3)
        for jn, jb in zip(custom_pt.jacobians(values), builtin_pt.jacobians(values)):
            np.testing.assert_allclose(jn, jb, atol=1e-7)


def test_a_gps_factor_on_pose3():
    # the example: a translation-only measurement of a 3D pose, written in Python
    def gps(values, measured):
        return values[0].translation() - measured

    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose3.from_ypr(0.3, 0.0, 0.0, 1.0, 2.0, 3.0))
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose3(), isam.Gaussian.from_sigmas([10, 10, 10, 0.01, 0.01, 0.01])))
    fid = solver.add_factor(isam.CustomFactor([isam.X(0)], isam.Gaussian.isotropic(3, 0.01), gps, measured=[5.0, 6.0, 7.0]))
    assert isinstance(fid, int)
    solver.update()
    solver.batch_step()
    p = solver.estimate_pose3(isam.X(0))
    np.testing.assert_allclose(p.translation(), [5.0, 6.0, 7.0], atol=1e-3)
    np.testing.assert_allclose(p.rotation(), np.eye(3), atol=1e-6)


def test_properties_and_repr():
    f = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, between_error, measured=[1, 2, 3])
    assert f.keys == [isam.X(0), isam.X(1)]
    assert f.dim == 3
    assert f.name == "CustomFactor"
    assert f.label == "between_error"
    assert f.registered_name is None
    assert f.error_fn is between_error and f.jacobian_fn is None
    np.testing.assert_array_equal(f.measured, [1.0, 2.0, 3.0])
    received = []
    probe = isam.CustomFactor([isam.X(0)], isam.Gaussian.unit(1), lambda v, m: received.append(m) or np.zeros(1), measured=[4.0])
    probe.error({isam.X(0): isam.Pose2()})
    assert not received[0].flags.writeable  # the callback cannot change the factor's measurement
    assert "between_error" in repr(f) and "x0, x1" in repr(f)
    # keys may be any sequence of ints
    g = isam.CustomFactor((isam.X(0),), isam.Gaussian.unit(1), lambda v, m: np.zeros(1))
    h = isam.CustomFactor(np.array([isam.X(0)], dtype=np.uint64), isam.Gaussian.unit(1), lambda v, m: np.zeros(1))
    assert g.keys == h.keys == [isam.X(0)]


def test_bad_constructions_are_clear_errors():
    with pytest.raises(TypeError, match="callable"):
        isam.CustomFactor([isam.X(0)], ODO, 3)
    with pytest.raises(TypeError, match="needs error_fn"):
        isam.CustomFactor([isam.X(0)], ODO)
    with pytest.raises(isam.InvalidInputError, match="at least one"):
        isam.CustomFactor([], ODO, between_error)
    with pytest.raises(isam.InvalidInputError, match="twice"):
        isam.CustomFactor([isam.X(0), isam.X(0)], ODO, between_error)
    with pytest.raises(ValueError, match="finite"):
        isam.CustomFactor([isam.X(0)], ODO, between_error, measured=[np.nan])
    with pytest.raises(isam.InvalidInputError, match="no custom factor is registered under the name 'nope'"):
        isam.CustomFactor([isam.X(0)], ODO, name="nope")


def _solver_with(factor):
    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_variable(isam.X(1), isam.Pose2(1, 0, 0))
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR))
    solver.add_factor(factor)
    return solver


def test_an_exception_in_a_callback_propagates_as_itself_naming_the_factor():
    def broken(values, measured):
        raise ZeroDivisionError("sensor model blew up")

    f = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, broken)
    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_variable(isam.X(1), isam.Pose2(1, 0, 0))
    # add_factor linearizes the factor at once: the callback's exception comes out of it
    with pytest.raises(ZeroDivisionError, match="sensor model blew up") as info:
        solver.add_factor(f)
    notes = " ".join(getattr(info.value, "__notes__", []))
    assert "CustomFactor 'test_an_exception_in_a_callback_propagates_as_itself_naming_the_factor.<locals>.broken' on x0, x1" in notes
    assert "error_fn" in notes
    assert solver.num_factors == 0  # refused, the solver unchanged
    # the same in batch, and from Factor.error
    with pytest.raises(ZeroDivisionError):
        isam.optimize([f], {isam.X(0): isam.Pose2(), isam.X(1): isam.Pose2()})
    with pytest.raises(ZeroDivisionError):
        f.error({isam.X(0): isam.Pose2(), isam.X(1): isam.Pose2()})


def test_an_exception_during_update_propagates():
    fail = []

    def sometimes(values, measured):
        if fail:
            raise RuntimeError("late failure")
        return between_error(values, measured)

    solver = _solver_with(isam.CustomFactor([isam.X(0), isam.X(1)], ODO, sometimes, measured=[1, 0, 0]))
    solver.update()
    fail.append(True)
    with pytest.raises(RuntimeError, match="late failure") as info:
        solver.batch_step()  # relinearizes every factor
    assert "CustomFactor" in " ".join(info.value.__notes__)
    fail.clear()
    solver.batch_step()  # usable again
    assert solver.chi2() < 1e-9


def test_an_exception_in_jacobian_fn_propagates():
    def jac(values, measured):
        raise KeyError("no jacobian today")

    f = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, between_error, jac, measured=[1, 0, 0])
    with pytest.raises(KeyError) as info:
        _solver_with(f)
    assert "jacobian_fn" in " ".join(info.value.__notes__)


@pytest.mark.parametrize(
    "error_fn, jacobian_fn, message",
    [
        (lambda v, m: np.zeros(2), None, "returned 2 numbers but the noise model has dimension 3"),
        (lambda v, m: np.zeros((3, 1)), None, "must return a 1-D array of 3 numbers"),
        (lambda v, m: "abc", None, "must return a 1-D array of 3 numbers"),
        (lambda v, m: None, None, "must return a 1-D array of 3 numbers"),
        (lambda v, m: np.array([0.0, np.nan, 0.0]), None, "non-finite"),
        (lambda v, m: np.zeros(3), lambda v, m: [np.eye(3)], "one per key"),
        (lambda v, m: np.zeros(3), lambda v, m: [np.eye(3), np.eye(2)], "item 1 has shape"),
        (lambda v, m: np.zeros(3), lambda v, m: 5, "one per key"),
        (lambda v, m: np.zeros(3), lambda v, m: [np.eye(3), np.full((3, 3), np.inf)], "non-finite"),
    ],
)
def test_wrong_results_are_clear_errors(error_fn, jacobian_fn, message):
    f = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, error_fn, jacobian_fn)
    with pytest.raises(isam.InvalidInputError, match=message) as info:
        _solver_with(f)
    assert "CustomFactor '<lambda>' on x0, x1" in str(info.value)


def test_wrong_kind_inside_the_callback_is_the_users_exception():
    # error_fn treats a Pose2 as a Pose3: AttributeError from the user's own code, propagated
    f = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, lambda v, m: v[0].z * np.ones(3))
    with pytest.raises(AttributeError):
        _solver_with(f)


def test_a_solver_holding_an_unnamed_custom_factor_refuses_to_save(tmp_path):
    solver = incremental("custom")
    path = tmp_path / "state.isam"
    with pytest.raises(isam.InvalidInputError, match=r"CustomFactor 'between_error' on x0, x1") as info:
        solver.save(path)
    assert "name" in str(info.value) and "register_custom_factor" in str(info.value)
    assert not path.exists()


CHILD = r"""
import sys, numpy as np, isam
register = sys.argv[2] == "register"
if register:
    def between_error(values, measured):
        a, b = values
        return isam.Pose2(*measured).local(a.between(b))
    isam.register_custom_factor("between2", between_error)
try:
    solver = isam.Isam.load(sys.argv[1])
except isam.InvalidInputError as e:
    print("ERROR", e)
    sys.exit(3)
print(repr(solver.chi2()))
"""


def test_named_custom_factors_are_saved_and_resolved_on_load(tmp_path):
    isam.register_custom_factor("between2", between_error)
    assert "between2" in isam.registered_custom_factors()
    truth, edges = loop()
    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR))
    for i, j, z in edges:
        if j == i + 1:
            solver.add_variable(isam.X(j), solver.estimate_pose2(isam.X(i)) * z)
        f = isam.CustomFactor([isam.X(i), isam.X(j)], ODO, name="between2", measured=z.to_array())
        assert f.registered_name == "between2" and f.label == "between2"
        solver.add_factor(f)
        solver.update()
    path = tmp_path / "state.isam"
    solver.save(path)
    # in this process the name resolves
    again = isam.Isam.load(path)
    assert again.chi2() == solver.chi2()
    again.batch_step()
    solver.batch_step()
    np.testing.assert_array_equal(again.poses(), solver.poses())
    # a fresh process without the registration: refused, naming the factor and what to do
    r = subprocess.run([sys.executable, "-c", CHILD, str(path), "none"], capture_output=True, text=True)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "CustomFactor 'between2'" in r.stdout and "register_custom_factor('between2'" in r.stdout
    # with it: loads, same chi2
    r = subprocess.run([sys.executable, "-c", CHILD, str(path), "register"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert float(r.stdout) == pytest.approx(isam.Isam.load(path).chi2(), rel=1e-12)


def test_name_argument_registers_the_functions(tmp_path):
    f = isam.CustomFactor([isam.X(0), isam.X(1)], ODO, between_error, between_jacobians, measured=[1, 0, 0], name="between_analytic")
    assert "between_analytic" in isam.registered_custom_factors()
    g = isam.CustomFactor([isam.X(1), isam.X(2)], ODO, name="between_analytic", measured=[1, 0, 0])
    assert g.jacobian_fn is between_jacobians
    solver = _solver_with(f)
    solver.update()
    solver.save(tmp_path / "s.isam")
    loaded = isam.Isam.load(tmp_path / "s.isam")
    assert loaded.chi2() == pytest.approx(solver.chi2())


def test_one_solver_from_two_threads_is_a_clear_error():
    solver_box = []
    seen = []

    def meddle():
        try:
            solver_box[0].chi2()
        except isam.IsamError as e:
            seen.append(str(e))

    def error_fn(values, measured):
        # while update() runs this callback, another thread uses the same solver
        t = threading.Thread(target=meddle)
        t.start()
        t.join()
        return between_error(values, measured)

    solver = isam.Isam()
    solver_box.append(solver)
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_variable(isam.X(1), isam.Pose2(1, 0, 0))
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), PRIOR))
    solver.add_factor(isam.CustomFactor([isam.X(0), isam.X(1)], ODO, error_fn, measured=[1, 0, 0]))
    solver.update()
    solver.batch_step()
    assert seen, "the other thread was not refused"
    assert all("not shareable across threads" in m for m in seen)
    assert "Already mutably borrowed" not in seen[0]
    # afterwards the solver works normally from any thread
    out = []
    t = threading.Thread(target=lambda: out.append(solver.chi2()))
    t.start()
    t.join()
    assert out[0] == pytest.approx(solver.chi2())


def test_concurrent_updates_from_two_threads_never_corrupt():
    # two threads hammering one solver: every call either succeeds or raises the busy error
    solver = incremental("builtin")
    errors = []

    def work():
        for _ in range(200):
            try:
                solver.batch_step()
                solver.estimate()
            except isam.IsamError as e:
                assert "not shareable across threads" in str(e)
                errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert solver.chi2() < 100


def test_custom_factor_in_the_stubs():
    import inspect

    sig = inspect.signature(isam.CustomFactor)
    assert list(sig.parameters) == ["keys", "noise", "error_fn", "jacobian_fn", "measured", "name"]
