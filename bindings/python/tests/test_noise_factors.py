import math

import numpy as np
import pytest

import isam


def test_gaussian_forms_agree():
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.002], [0.0, 0.002, 0.01]])
    a = isam.Gaussian.from_covariance(cov)
    b = isam.Gaussian.from_information(np.linalg.inv(cov))
    c = isam.Gaussian.from_sqrt_information(a.sqrt_information())
    for g in (a, b, c):
        assert g.dim == 3
        np.testing.assert_allclose(g.covariance(), cov, atol=1e-12)
        np.testing.assert_allclose(g.information(), np.linalg.inv(cov), rtol=1e-9)
        s = g.sqrt_information()
        assert np.allclose(np.tril(s, -1), 0) and np.all(np.diag(s) > 0)
    # a non-triangular square root is reduced by QR
    q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    d = isam.Gaussian.from_sqrt_information(q @ a.sqrt_information())
    np.testing.assert_allclose(d.covariance(), cov, atol=1e-12)
    s = isam.Gaussian.from_sigmas([0.5, 2.0])
    np.testing.assert_allclose(s.sqrt_information(), [[2.0, 0.0], [0.0, 0.5]])
    np.testing.assert_allclose(s.whiten([1.0, 1.0]), [2.0, 0.5])
    np.testing.assert_allclose(isam.Gaussian.isotropic(2, 0.1).covariance(), 0.01 * np.eye(2))
    np.testing.assert_allclose(isam.Gaussian.unit(4).information(), np.eye(4))
    assert "Gaussian(dim=2" in repr(s)


def test_gaussian_errors():
    with pytest.raises(isam.InvalidInputError, match="sigma 1"):
        isam.Gaussian.from_sigmas([1.0, 0.0])
    with pytest.raises(isam.InvalidInputError, match="non-finite"):
        isam.Gaussian.from_sigmas([float("nan")])
    with pytest.raises(isam.InvalidInputError, match="not positive definite"):
        isam.Gaussian.from_information([[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(isam.InvalidInputError, match="not symmetric"):
        isam.Gaussian.from_covariance([[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(isam.InvalidInputError, match="zero diagonal"):
        isam.Gaussian.from_sqrt_information([[1.0, 0.0], [0.0, 0.0]])
    with pytest.raises(isam.InvalidInputError):
        isam.Gaussian.from_sqrt_information(np.ones((2, 3)))
    with pytest.raises(isam.InvalidInputError):
        isam.Gaussian.unit(0)
    with pytest.raises(isam.InvalidInputError):
        isam.Gaussian.unit(2).whiten([1.0])
    with pytest.raises(TypeError):
        isam.Gaussian.from_covariance("abc")


N2 = isam.Gaussian.from_sigmas([0.1, 0.2])
N3 = isam.Gaussian.from_sigmas([0.1, 0.1, 0.05])
N6 = isam.Gaussian.isotropic(6, 0.1)


def test_factors_attributes_and_errors():
    a, b = isam.Pose2(1, 2, 0.5), isam.Pose2(2, 2, 1.0)
    values = {isam.X(0): a, isam.X(1): b, isam.L(0): np.array([3.0, 4.0])}
    prior = isam.PriorFactor(isam.X(0), a, N3)
    assert isinstance(prior, isam.Factor)
    assert prior.keys == [isam.X(0)] and prior.dim == 3 and prior.name == "Prior"
    assert prior.measured == a and prior.noise.dim == 3
    np.testing.assert_allclose(prior.error(values), 0, atol=1e-12)
    assert prior.chi2(values) == pytest.approx(0)
    between = isam.BetweenFactorPose2(isam.X(0), isam.X(1), a.between(b), N3)
    np.testing.assert_allclose(between.error(values), 0, atol=1e-12)
    assert between.measured.equals(a.between(b))
    off = isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose2(), N3)
    e = off.error(values)
    np.testing.assert_allclose(off.whitened_error(values), N3.whiten(e))
    assert off.chi2(values) == pytest.approx(float(np.sum(N3.whiten(e) ** 2)))
    pp = isam.PosePoint2Factor(isam.X(0), isam.L(0), a.transform_to([3.0, 4.0]), N2)
    np.testing.assert_allclose(pp.error(values), 0, atol=1e-12)
    np.testing.assert_allclose(pp.measured, a.transform_to([3.0, 4.0]))
    br, rr = a.bearing_range_to([3.0, 4.0])
    rb = isam.RangeBearingFactor2(isam.X(0), isam.L(0), br, rr, N2)
    np.testing.assert_allclose(rb.error(values), 0, atol=1e-12)
    assert rb.measured == pytest.approx((br, rr))
    bf = isam.BearingFactor2(isam.X(0), isam.L(0), br, isam.Gaussian.from_sigmas([0.01]))
    np.testing.assert_allclose(bf.error(values), 0, atol=1e-12)
    assert bf.measured == pytest.approx(br) and bf.dim == 1
    p3a = isam.Pose3.from_ypr(0.1, 0.2, 0.3, 1, 2, 3)
    p3b = isam.Pose3.from_ypr(0.4, -0.2, 0.1, 2, 2, 3)
    v3 = {isam.X(0): p3a, isam.X(1): p3b, isam.L(1): np.array([1.0, 0.0, 5.0])}
    b3 = isam.BetweenFactorPose3(isam.X(0), isam.X(1), p3a.between(p3b), N6)
    np.testing.assert_allclose(b3.error(v3), 0, atol=1e-10)
    pp3 = isam.PosePoint3Factor(isam.X(0), isam.L(1), p3a.transform_to([1.0, 0.0, 5.0]), N3)
    np.testing.assert_allclose(pp3.error(v3), 0, atol=1e-12)
    assert isam.PriorFactor(isam.L(1), [1.0, 0.0, 5.0], N3).chi2(v3) == pytest.approx(0)
    assert "BetweenPose2(x0, x1)" == repr(between)


def test_evaluating_a_factor_on_values_of_the_wrong_kind_names_its_variables():
    between = isam.BetweenFactorPose2(isam.X(0), isam.L(0), isam.Pose2(), N3)
    values = {isam.X(0): isam.Pose2(), isam.L(0): np.array([3.0, 4.0])}
    for evaluate in (between.error, between.whitened_error, between.jacobians, between.chi2):
        with pytest.raises(isam.InvalidInputError, match=r"must be a Pose2, got a Point2 \(the factor on x0, l0\)"):
            evaluate(values)


def test_factor_construction_errors():
    with pytest.raises(isam.InvalidInputError, match="dimension 3"):
        isam.PriorFactor(isam.X(0), isam.Pose2(), N2)
    with pytest.raises(isam.InvalidInputError, match="itself"):
        isam.BetweenFactorPose2(isam.X(0), isam.X(0), isam.Pose2(), N3)
    with pytest.raises(TypeError):
        isam.BetweenFactorPose2(isam.X(0), isam.X(1), isam.Pose3(), N3)  # type: ignore[arg-type]
    with pytest.raises(isam.InvalidInputError):
        isam.BetweenFactorPose3(isam.X(0), isam.X(1), isam.Pose3(), N3)
    with pytest.raises(isam.InvalidInputError):
        isam.PosePoint2Factor(isam.X(0), isam.L(0), [1.0, 2.0, 3.0], N2)
    with pytest.raises(isam.InvalidInputError):
        isam.PosePoint2Factor(isam.X(0), isam.L(0), [1.0, float("nan")], N2)
    with pytest.raises(isam.InvalidInputError):
        isam.PosePoint3Factor(isam.X(0), isam.L(0), [1.0, 2.0], N3)
    with pytest.raises(isam.InvalidInputError):
        isam.RangeBearingFactor2(isam.X(0), isam.L(0), 0.1, -1.0, N2)
    with pytest.raises(isam.InvalidInputError):
        isam.BearingFactor2(isam.X(0), isam.L(0), float("inf"), isam.Gaussian.unit(1))
    with pytest.raises(TypeError):
        isam.PriorFactor(isam.X(0), "pose", N3)
    with pytest.raises(isam.InvalidInputError):
        isam.PriorFactor(isam.X(0), [1.0, 2.0, 3.0, 4.0], N3)
    with pytest.raises(TypeError):
        isam.PriorFactor("x0", isam.Pose2(), N3)
    f = isam.PriorFactor(isam.X(0), isam.Pose2(), N3)
    with pytest.raises(isam.VariableError) as e:
        f.error({})
    assert e.value.key == "x0"
    with pytest.raises(TypeError):
        f.error([isam.Pose2()])
    with pytest.raises(isam.InvalidInputError, match="must be a Pose2"):
        f.error({isam.X(0): np.array([1.0, 2.0, 3.0])})
    with pytest.raises(TypeError):
        isam.Factor()  # the base class has no constructor
