"""Errors and help (issues 12 item 6 and 16): exception classes derive from the matching built-ins,
shape errors are one class, parameter errors name the parameter, no binding panics on hostile sizes
or values, constructors show their parameters, every public item has a docstring, short reprs."""

from __future__ import annotations

import inspect
import itertools

import numpy as np
import pytest

import isam
import isam._isam as ext

MANHATTAN = str(__import__("pathlib").Path(__file__).resolve().parents[3] / "datasets" / "manhattanOlson3500.txt")


def test_exception_classes_derive_from_builtins():
    pairs = {
        isam.VariableError: KeyError,
        isam.FileError: OSError,
        isam.InvalidInputError: ValueError,
        isam.InvalidParameterError: ValueError,
        isam.ParseError: ValueError,
        isam.KindError: TypeError,
        isam.NumericalError: ArithmeticError,
        isam.UnderConstrainedError: RuntimeError,
    }
    for cls, builtin in pairs.items():
        assert issubclass(cls, isam.IsamError) and issubclass(cls, builtin), cls
        assert cls.__module__ == "isam" and cls.__doc__


def test_ported_except_clauses_catch_them(tmp_path):
    solver = isam.Isam()
    with pytest.raises(KeyError) as info:
        solver.estimate_of(isam.X(7))
    assert isinstance(info.value, isam.VariableError) and info.value.key == "x7"
    assert str(info.value).startswith("variable x7")  # not KeyError's quoted form
    with pytest.raises(OSError) as info:
        isam.load(tmp_path / "missing.g2o")
    assert info.value.errno == 2 and info.value.path.endswith("missing.g2o")
    assert "missing.g2o" in str(info.value) and "[Errno" not in str(info.value)
    with pytest.raises(ValueError):
        isam.loads("VERTEX_SE2 0 1 2\nEDGE_SE2 0 1 nonsense\n")
    with pytest.raises(ValueError):
        isam.Gaussian.from_sigmas([1.0, 0.0])


def test_shape_errors_are_one_class():
    shape_errors = [
        lambda: isam.Pose2.from_array(np.zeros((3, 3))),
        lambda: isam.Pose2.from_array([1.0, 2.0]),
        lambda: isam.Pose3.from_matrix(np.eye(3)),
        lambda: isam.Pose3.from_matrix(np.ones(16)),
        lambda: isam.Gaussian.from_sigmas(np.ones((2, 2))),
        lambda: isam.Gaussian.from_covariance(np.ones(3)),
        lambda: isam.Gaussian.from_covariance(np.eye(3)[:2]),
        lambda: isam.Gaussian.unit(3).whiten([1.0]),
        lambda: isam.PosePoint2Factor(isam.X(0), isam.L(0), [1.0, 2.0, 3.0], isam.Gaussian.unit(2)),
        lambda: isam.Pose2().transform_from(np.zeros((2, 1))),
        lambda: isam.Isam().add_variable(isam.X(0), np.zeros((2, 2))),
        lambda: isam.Isam().add_variable(isam.X(0), [1.0, 2.0, 3.0, 4.0]),
    ]
    for call in shape_errors:
        with pytest.raises(isam.InvalidInputError, match="expected|must have|must be square|dimension|shape|2 or 3"):
            call()
    # not numbers at all: a TypeError
    for call in [lambda: isam.Pose2.from_array("abc"), lambda: isam.Gaussian.from_sigmas({"a": 1})]:
        with pytest.raises(TypeError):
            call()


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: isam.Isam(solve_every=0), "solve_every"),
        (lambda: isam.Isam(reorder_every=-1), "reorder_every"),
        (lambda: isam.optimize([], {}, max_iterations=0), "max_iterations"),
        (lambda: isam.optimize([], {}, lambda_factor=float("nan")), "lambda_factor"),
        (lambda: isam.optimize([], {}, factorization="bogus"), "factorization"),
        (lambda: isam.optimize([], {}, method="bogus"), "method"),
        (lambda: isam.run(MANHATTAN, method="lm"), "method"),
    ],
)
def test_parameter_errors_name_the_parameter(call, name):
    with pytest.raises(isam.InvalidParameterError) as info:
        call()
    assert info.value.name == name
    assert name in str(info.value)
    assert "`parameter`" not in str(info.value) and "'parameter'" not in str(info.value)


def test_unknown_and_wrong_type_keywords():
    with pytest.raises(TypeError, match="unexpected keyword argument 'reorder'"):
        isam.Isam(reorder=3)
    with pytest.raises(TypeError, match="parameter 'final_batch' must be a bool"):
        isam.Isam(final_batch="yes")


# ---- hostile sizes and values: never a PanicException ----------------------------------------

HOSTILE = [
    2**63, 2**64, -1, 0, 2**32, float("nan"), float("inf"), -1e308, 1e300, None, "", "x" * 300,
    [], [1e300] * 6, [float("nan")] * 7, np.array([]), np.full(7, np.nan), np.ones((3, 3)), np.ones((4, 4)) * 1e308,
    np.ones(20000), np.zeros((0, 0)), np.ones((1, 1, 1)), object(),
]


def _samples(tmp_path):
    g2 = isam.Gaussian.unit(2)
    text = "ODOMETRY 0 1 1 0 0 10 0 0 10 0 10\nLANDMARK 1 0 1 1 10 0 10\n"
    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.unit(3)))
    solver.update()
    data = isam.loads(text)
    result = isam.optimize([isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.unit(3))], {isam.X(0): isam.Pose2()})
    return [
        isam.Pose2(1, 2, 0.5), isam.Pose3(), isam.Gaussian.unit(3),
        isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.unit(3)),
        isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(), isam.Gaussian.unit(3)),
        isam.PosePoint2Factor(isam.X(0), isam.L(0), [1, 2], g2),
        isam.RangeBearingFactor2(isam.X(0), isam.L(0), 0.1, 2.0, g2),
        isam.CustomFactor([isam.X(0)], isam.Gaussian.unit(3), lambda v, m: np.zeros(3)),
        solver, data, result, isam.run(data), isam.Stream(),
    ]


def _is_panic(e: BaseException) -> bool:
    return type(e).__name__ == "PanicException"


def _call_all(fn, nparams):
    """Call fn with every hostile value in every position (the others hostile too, and valid-ish 0)."""
    for h in HOSTILE:
        for args in ([h] * nparams, *([0] * i + [h] + [0] * (nparams - i - 1) for i in range(nparams))):
            try:
                fn(*args)
            except BaseException as e:  # noqa: B036 - we look for PanicException, a BaseException
                assert not _is_panic(e), f"{getattr(fn, '__qualname__', fn)}{tuple(args)!r:.200}: {e}"
                if isinstance(e, (KeyboardInterrupt, SystemExit)):
                    raise


def _arity(fn):
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return None
    return sum(1 for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name not in ("self", "cls"))


SKIP = {"save", "finish", "load", "run", "push"}  # file writers, and calls that end an object's life


def test_no_binding_panics_on_hostile_inputs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # anything that writes a file writes it here
    checked = 0
    for name in dir(ext):
        obj = getattr(ext, name)
        if name.startswith("_") or (inspect.isclass(obj) and issubclass(obj, BaseException)):
            continue
        if inspect.isclass(obj):
            n = _arity(obj)
            if n is not None:
                _call_all(obj, n)
                checked += 1
            for attr, raw in vars(obj).items():
                if attr.startswith("_") or attr in SKIP or not isinstance(raw, staticmethod) and not callable(raw):
                    continue
                if isinstance(inspect.getattr_static(obj, attr), staticmethod):
                    fn = getattr(obj, attr)
                    n = _arity(fn)
                    if n is not None:
                        _call_all(fn, n)
                        checked += 1
        elif callable(obj) and name not in SKIP:
            n = _arity(obj)
            if n is not None:
                _call_all(obj, n)
                checked += 1
    for sample in _samples(tmp_path):
        for attr in dir(sample):
            if attr.startswith("_") or attr in SKIP:
                continue
            try:
                fn = getattr(sample, attr)
            except BaseException as e:
                assert not _is_panic(e), f"{type(sample).__name__}.{attr}: {e}"
                continue
            if not callable(fn) or inspect.isclass(fn):
                continue
            n = _arity(fn)
            if n is None:
                continue
            if n == 0:
                try:
                    fn()
                except BaseException as e:
                    assert not _is_panic(e), f"{type(sample).__name__}.{attr}(): {e}"
            else:
                _call_all(fn, n)
            checked += 1
    assert checked > 100


def test_hostile_sizes_and_indices_are_value_errors():
    for call in [
        lambda: isam.X(-1),
        lambda: isam.X(2**64),
        lambda: isam.L(2**70),
        lambda: isam.symbol("x", -5),
        lambda: isam.Gaussian.unit(-1),
        lambda: isam.Gaussian.unit(2**64),
        lambda: isam.Gaussian.isotropic(2**63, 1.0),
        lambda: isam.Gaussian.isotropic(-3, 1.0),
        lambda: isam.key_name(-1),
        lambda: isam.Isam().remove_factor(-1),
    ]:
        with pytest.raises(ValueError):
            call()
    assert isam.X(np.uint64(3)) == isam.X(3)
    assert isam.Gaussian.unit(np.int32(2)).dim == 2
    with pytest.raises(TypeError):
        isam.Gaussian.unit(2.5)


def test_specific_hostile_cases():
    for call in [
        lambda: isam.symbol("x", 2**56),
        lambda: isam.X(2**64),
        lambda: isam.X(-1),
        lambda: isam.Gaussian.isotropic(2**63, 1.0),
        lambda: isam.Gaussian.from_sigmas(np.ones(20000)),
        lambda: isam.Gaussian.from_covariance(np.diag([np.inf, 1.0])),
        lambda: isam.Pose2.exp([1e308, 1e308, 1e308]),
        lambda: isam.Pose3.from_quaternion([0, 0, 0, 0]),
        lambda: isam.Isam().marginal_covariances([isam.X(0)]),
        lambda: isam.Isam().joint_marginal_covariance([2**64 - 1]),
    ]:
        try:
            call()
        except BaseException as e:
            assert not _is_panic(e), e
            assert isinstance(e, (isam.IsamError, TypeError, OverflowError, ValueError)), repr(e)


# ---- help -----------------------------------------------------------------------------------------


def test_constructors_show_their_parameters():
    expected = {
        "Isam": ["solve_every", "reorder_every", "final_batch", "keep_last_poses", "full_back_substitution", "method",
                 "trust_region_initial", "reject_worse_relinearizations", "reorder_fill_factor",
                 "reorder_cost_factor", "propagation_threshold", "partial_reorders"],
        "Pose2": ["x", "y", "theta"],
        "Pose3": ["rotation", "translation"],
        "PriorFactor": ["key", "value", "noise"],
        "BetweenFactorPose2": ["key1", "key2", "measured", "noise"],
        "CustomFactor": ["keys", "noise", "error_fn", "jacobian_fn", "measured", "name"],
        "Stream": ["associate", "gate", "covariance_scale", "covariance", "format", "params"],
    }
    for name, params in expected.items():
        assert list(inspect.signature(getattr(isam, name)).parameters) == params, name
        assert ", ".join(params[:2]) in inspect.getdoc(getattr(isam, name)) or params[0] in str(inspect.signature(getattr(isam, name)))
    assert "reorder_every=100" in str(inspect.signature(isam.Isam))
    assert "method='gn'" in str(inspect.signature(isam.optimize))


def test_every_public_item_has_a_docstring():
    missing = []
    for name in dir(ext):
        obj = getattr(ext, name)
        if name.startswith("_"):
            continue
        if not (obj.__doc__ or "").strip():
            missing.append(name)
        if inspect.isclass(obj):
            for attr, raw in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if not (getattr(raw, "__doc__", None) or "").strip():
                    missing.append(f"{name}.{attr}")
    assert missing == []


def test_short_reprs():
    assert repr(isam.Pose2(1, 2, 0.5)) == "Pose2(x=1, y=2, theta=0.5)"
    tiny = isam.Pose2(1, 0, np.pi / 2) * isam.Pose2(1, 0, -np.pi / 2)
    assert repr(tiny) == "Pose2(x=1, y=1, theta=0)"
    assert repr(isam.Pose2(1234.5678901234, -0.000000000000000013877, -3.0)) == "Pose2(x=1234.567890123, y=0, theta=-3)"
    assert repr(isam.Pose3()) == "Pose3(x=0, y=0, z=0, qx=0, qy=0, qz=0, qw=1)"
    assert repr(isam.Gaussian.from_sigmas([0.1, 0.2])) == "Gaussian(dim=2, sigmas=[0.1, 0.2])"
    assert repr(isam.Gaussian.from_covariance([[1.0, 0.5], [0.5, 1.0]])) == "Gaussian(dim=2, correlated)"
    assert repr(isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(), isam.Gaussian.unit(3))) == "BetweenPose2(x0, x1)"
    for r in (repr(isam.Isam()), repr(isam.loads("ODOMETRY 0 1 1 0 0 10 0 0 10 0 10\n"))):
        assert len(r) < 120


def test_keys_accept_any_sequence():
    solver = isam.Isam()
    for i in range(3):
        solver.add_variable(isam.X(i), isam.Pose2(i, 0, 0))
        solver.add_factor(isam.PriorFactor(isam.X(i), isam.Pose2(i, 0, 0), isam.Gaussian.unit(3)))
    solver.update()
    ks = [isam.X(0), isam.X(2)]
    ref = solver.joint_marginal_covariance(ks)
    for seq in (tuple(ks), np.array(ks, dtype=np.uint64), (k for k in ks), range(isam.X(0), isam.X(3), 2)):
        np.testing.assert_array_equal(solver.joint_marginal_covariance(seq), ref)
    assert set(solver.marginal_covariances(itertools.islice(ks, 1))) == {isam.X(0)}
    with pytest.raises(TypeError):
        solver.marginal_covariances("x0")
