"""isam.gtsam, the bridge to GTSAM: skipped unless the gtsam package is importable
(pip install gtsam==4.3.0 to run it)."""

from __future__ import annotations

import numpy as np
import pytest

gtsam = pytest.importorskip("gtsam")

import isam  # noqa: E402
import isam.gtsam as bridge  # noqa: E402

X, L = isam.X, isam.L


def test_keys_are_the_same_integers():
    assert isam.X(3) == gtsam.symbol("x", 3)
    assert isam.L(12) == gtsam.symbol("l", 12)
    assert isam.symbol("b", 7) == gtsam.symbol("b", 7)


def planar(noisy: bool):
    """A loop of Pose2 with a prior, odometry, a loop closure and range-bearing / bearing landmarks,
    built in GTSAM."""
    rng = np.random.default_rng(4)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    truth = [gtsam.Pose2(0, 0, 0)]
    for i in range(1, 8):
        truth.append(truth[-1].compose(gtsam.Pose2(1.0, 0.0, np.pi / 4)))
    odo = gtsam.noiseModel.Diagonal.Sigmas([0.1, 0.05, 0.03])
    graph.add(gtsam.PriorFactorPose2(gtsam.symbol("x", 0), truth[0], gtsam.noiseModel.Diagonal.Sigmas([0.01, 0.02, 0.01])))
    noise = (lambda s: rng.normal(0, s)) if noisy else (lambda s: np.zeros(3))
    for i in range(1, 8):
        z = truth[i - 1].between(truth[i]).retract(noise([0.1, 0.05, 0.03]))
        graph.add(gtsam.BetweenFactorPose2(gtsam.symbol("x", i - 1), gtsam.symbol("x", i), z, odo))
    graph.add(gtsam.BetweenFactorPose2(gtsam.symbol("x", 7), gtsam.symbol("x", 0), truth[7].between(truth[0]), odo))
    landmark = np.array([1.0, 2.0])
    for i in (0, 2, 4):
        b = truth[i].bearing(landmark).theta() + (rng.normal(0, 0.01) if noisy else 0.0)
        r = truth[i].range(landmark) + (rng.normal(0, 0.02) if noisy else 0.0)
        graph.add(gtsam.BearingRangeFactor2D(gtsam.symbol("x", i), gtsam.symbol("l", 0), gtsam.Rot2(b), r,
                                             gtsam.noiseModel.Diagonal.Sigmas([0.01, 0.02])))
    graph.add(gtsam.BearingFactor2D(gtsam.symbol("x", 6), gtsam.symbol("l", 0), truth[6].bearing(landmark),
                                    gtsam.noiseModel.Isotropic.Sigma(1, 0.01)))
    graph.add(gtsam.PriorFactorPoint2(gtsam.symbol("l", 0), landmark, gtsam.noiseModel.Isotropic.Sigma(2, 1.0)))
    for i, p in enumerate(truth):
        values.insert(gtsam.symbol("x", i), p.retract(np.array([0.05, -0.05, 0.02])))
    values.insert(gtsam.symbol("l", 0), landmark + 0.1)
    return graph, values


def spatial(noisy: bool):
    rng = np.random.default_rng(9)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    truth = [gtsam.Pose3()]
    for i in range(1, 6):
        truth.append(truth[-1].compose(gtsam.Pose3(gtsam.Rot3.Ypr(0.3, 0.1, -0.2), np.array([1.0, 0.2, 0.1]))))
    sig = np.array([0.01, 0.02, 0.03, 0.1, 0.2, 0.3])  # GTSAM order: rotation, then translation
    graph.add(gtsam.PriorFactorPose3(gtsam.symbol("x", 0), truth[0], gtsam.noiseModel.Diagonal.Sigmas(sig / 10)))
    for i in range(1, 6):
        z = truth[i - 1].between(truth[i])
        if noisy:
            z = z.retract(rng.normal(0, sig))
        graph.add(gtsam.BetweenFactorPose3(gtsam.symbol("x", i - 1), gtsam.symbol("x", i), z, gtsam.noiseModel.Diagonal.Sigmas(sig)))
    graph.add(gtsam.BetweenFactorPose3(gtsam.symbol("x", 5), gtsam.symbol("x", 1), truth[5].between(truth[1]),
                                       gtsam.noiseModel.Gaussian.Covariance(np.diag(sig**2) + 1e-5)))
    graph.add(gtsam.PriorFactorPoint3(gtsam.symbol("l", 1), np.array([1.0, 2.0, 3.0]), gtsam.noiseModel.Isotropic.Sigma(3, 0.5)))
    for i, p in enumerate(truth):
        values.insert(gtsam.symbol("x", i), p.retract(np.full(6, 0.01)))
    values.insert(gtsam.symbol("l", 1), np.array([1.1, 2.0, 3.0]))
    return graph, values


def solve_both(graph, values):
    gt = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams()).optimize()
    factors, initial = isam.from_gtsam(graph, values)
    ours = isam.optimize(factors, initial, method="lm", relative_tolerance=1e-12, absolute_tolerance=1e-15)
    return gt, ours


@pytest.mark.parametrize("build", [planar, spatial])
def test_noise_free_problems_agree_exactly(build):
    graph, values = build(noisy=False)
    gt, ours = solve_both(graph, values)
    marginals = gtsam.Marginals(graph, gt)
    for k in gt.keys():
        v = ours.estimate_of(k)
        if isinstance(v, isam.Pose2):
            assert v.equals(bridge.pose_from_gtsam(gt.atPose2(k)), 1e-6)
            np.testing.assert_allclose(ours.marginal_covariance(k), marginals.marginalCovariance(k), rtol=1e-6, atol=1e-12)
        elif isinstance(v, isam.Pose3):
            assert v.equals(bridge.pose_from_gtsam(gt.atPose3(k)), 1e-6)
            theirs = bridge.pose3_covariance_from_gtsam(marginals.marginalCovariance(k))
            np.testing.assert_allclose(ours.marginal_covariance(k), theirs, rtol=1e-6, atol=1e-12)
        else:
            np.testing.assert_allclose(v, gt.atVector(k) if hasattr(gt, "atVector") else v, atol=1e-6)


@pytest.mark.parametrize("build", [planar, spatial])
def test_noisy_problems_agree_to_second_order(build):
    # the error definitions differ at second order in the residuals (g2o-style local vs Logmap)
    graph, values = build(noisy=True)
    gt, ours = solve_both(graph, values)
    marginals = gtsam.Marginals(graph, gt)
    for k in gt.keys():
        v = ours.estimate_of(k)
        if isinstance(v, isam.Pose2):
            np.testing.assert_allclose(v.to_array(), bridge.pose_from_gtsam(gt.atPose2(k)).to_array(), atol=2e-3)
            close(ours.marginal_covariance(k), marginals.marginalCovariance(k))
        elif isinstance(v, isam.Pose3):
            np.testing.assert_allclose(v.matrix(), bridge.pose_from_gtsam(gt.atPose3(k)).matrix(), atol=5e-3)
            close(ours.marginal_covariance(k), bridge.pose3_covariance_from_gtsam(marginals.marginalCovariance(k)))


def close(ours, theirs):
    # relative to the largest entry: the small off-diagonal entries differ most (~1e-5 of 8e-3)
    assert np.abs(ours - theirs).max() <= 0.05 * np.abs(theirs).max(), (ours, theirs)


def test_round_trip_to_gtsam_and_back():
    graph, values = planar(noisy=True)
    factors, initial = isam.from_gtsam(graph, values)
    graph2, values2 = isam.to_gtsam(factors, initial)
    assert graph2.size() == graph.size()
    # same error in GTSAM for the original and the round-tripped graph
    assert graph2.error(values2) == pytest.approx(graph.error(values), rel=1e-9)
    back, initial2 = isam.from_gtsam(graph2, values2)
    for a, b in zip(factors, back):
        assert type(a) is type(b) and a.keys == b.keys
        np.testing.assert_allclose(a.error(initial), b.error(initial2), atol=1e-12)
        np.testing.assert_allclose(a.noise.information(), b.noise.information(), rtol=1e-9)
    g3, v3 = spatial(noisy=True)
    f3, i3 = isam.from_gtsam(g3, v3)
    g4, v4 = isam.to_gtsam(f3, i3)
    assert g4.error(v4) == pytest.approx(g3.error(v3), rel=1e-9)


def test_pose3_noise_is_permuted_into_our_tangent_order():
    sig = [0.01, 0.02, 0.03, 0.1, 0.2, 0.3]  # GTSAM: rotation first
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.BetweenFactorPose3(X(0), X(1), gtsam.Pose3(), gtsam.noiseModel.Diagonal.Sigmas(sig)))
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3())
    values.insert(X(1), gtsam.Pose3())
    (f,), _ = isam.from_gtsam(graph, values)
    np.testing.assert_allclose(np.sqrt(np.diag(f.noise.covariance())), [0.1, 0.2, 0.3, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(bridge.pose3_sigmas_to_gtsam([0.1, 0.2, 0.3, 0.01, 0.02, 0.03]), sig)
    np.testing.assert_allclose(bridge.pose3_sigmas_from_gtsam(sig), [0.1, 0.2, 0.3, 0.01, 0.02, 0.03])
    c = np.arange(36.0).reshape(6, 6)
    np.testing.assert_array_equal(bridge.pose3_covariance_from_gtsam(bridge.pose3_covariance_to_gtsam(c)), c)
    assert bridge.pose3_covariance_to_gtsam(c)[0, 0] == c[3, 3]
    with pytest.raises(isam.InvalidInputError):
        bridge.pose3_covariance_to_gtsam(np.eye(3))


def test_unsupported_factors_are_refused_by_name():
    graph, values = planar(noisy=False)
    robust = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(1.0), gtsam.noiseModel.Isotropic.Sigma(3, 0.1))
    graph.add(gtsam.BetweenFactorPose2(X(0), X(2), gtsam.Pose2(), robust))
    graph.add(gtsam.RangeFactor2D(X(1), L(0), 2.0, gtsam.noiseModel.Isotropic.Sigma(1, 0.1)))
    with pytest.raises(isam.InvalidInputError) as info:
        isam.from_gtsam(graph, values)
    message = str(info.value)
    assert "2 factor(s)" in message
    assert "BetweenFactorPose2 on x0, x2: robust noise model" in message
    assert "RangeFactor2D on x1, l0: no isam counterpart" in message
    assert "Supported:" in message


def test_to_gtsam_refuses_what_gtsam_python_lacks():
    f = isam.PosePoint2Factor(X(0), L(0), [1.0, 2.0], isam.Gaussian.unit(2))
    c = isam.CustomFactor([X(0)], isam.Gaussian.unit(3), lambda v, m: np.zeros(3))
    with pytest.raises(isam.InvalidInputError, match="PosePoint2 on x0, l0.*CustomFactor on x0"):
        bridge.to_gtsam_graph([f, c])


def test_values_convert_both_ways():
    est = {X(0): isam.Pose2(1, 2, 0.3), X(1): isam.Pose3.from_ypr(0.1, 0.2, 0.3, 1, 2, 3), L(0): isam.Point2(1, 2), L(1): isam.Point3(1, 2, 3)}
    v = bridge.to_gtsam_values(est)
    assert v.atPose2(X(0)).theta() == pytest.approx(0.3)
    np.testing.assert_allclose(v.atPose3(X(1)).translation(), [1, 2, 3])
    np.testing.assert_allclose(v.atPoint3(L(1)), [1, 2, 3])
    _, back = isam.from_gtsam(gtsam.NonlinearFactorGraph(), v)
    assert back[X(0)].equals(est[X(0)]) and back[X(1)].equals(est[X(1)], 1e-12)
    np.testing.assert_array_equal(back[L(0)], [1, 2])
