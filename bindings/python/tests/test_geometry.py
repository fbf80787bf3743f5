import math
import pickle

import numpy as np
import pytest

import isam


def test_pose2_basics():
    p = isam.Pose2(1.0, 2.0, 0.5)
    assert (p.x, p.y, p.theta) == (1.0, 2.0, 0.5)
    assert isam.Pose2() == isam.Pose2(0, 0, 0)
    np.testing.assert_allclose(p.translation(), [1, 2])
    np.testing.assert_allclose(p.rotation(), [[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    m = p.matrix()
    assert m.shape == (3, 3)
    assert isam.Pose2.from_matrix(m).equals(p)
    assert isam.Pose2.from_array(p.to_array()).equals(p)
    q = isam.Pose2(-1.0, 0.5, 3.0)
    assert (p * q).equals(p.compose(q))
    np.testing.assert_allclose((p * q).matrix(), p.matrix() @ q.matrix(), atol=1e-12)
    assert p.between(q).equals(p.inverse() * q)
    assert (p * p.inverse()).equals(isam.Pose2())
    pt = np.array([0.3, -0.7])
    np.testing.assert_allclose(p.transform_to(p.transform_from(pt)), pt, atol=1e-12)
    b, r = isam.Pose2().bearing_range_to([0.0, 2.0])
    assert b == pytest.approx(math.pi / 2) and r == pytest.approx(2.0)
    xi = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(isam.Pose2.exp(xi).log(), xi, atol=1e-12)
    np.testing.assert_allclose(p.local(p.retract(xi)), xi, atol=1e-12)
    assert "Pose2(" in repr(p)
    assert pickle.loads(pickle.dumps(p)) == p


def test_pose2_angle_at_pi():
    p = isam.Pose2(0, 0, math.pi)
    assert p.theta == pytest.approx(math.pi)
    assert isam.Pose2(0, 0, -math.pi).equals(p)


def test_pose2_errors():
    with pytest.raises(isam.InvalidInputError):
        isam.Pose2(float("nan"), 0, 0)
    with pytest.raises(isam.InvalidInputError):
        isam.Pose2.from_matrix(np.eye(4))
    with pytest.raises(isam.InvalidInputError):
        isam.Pose2.from_array([1, 2])
    with pytest.raises(TypeError):
        isam.Pose2.from_array("abc")
    with pytest.raises(TypeError):
        isam.Pose2(0, 0, 0) * 3  # type: ignore[operator]


def test_pose3_basics():
    r = isam.Pose3.from_ypr(0.3, -0.2, 0.1).rotation()
    p = isam.Pose3(r, [1.0, 2.0, 3.0])
    assert (p.x, p.y, p.z) == (1.0, 2.0, 3.0)
    np.testing.assert_allclose(p.translation(), [1, 2, 3])
    np.testing.assert_allclose(p.rotation(), r, atol=1e-12)
    np.testing.assert_allclose(p.ypr(), (0.3, -0.2, 0.1), atol=1e-12)
    q = p.quaternion()
    assert q.shape == (4,) and q[3] >= 0
    assert isam.Pose3.from_quaternion(q, p.translation()).equals(p)
    assert isam.Pose3.from_array(p.to_array()).equals(p)
    assert isam.Pose3.from_matrix(p.matrix()).equals(p)
    assert isam.Pose3().equals(isam.Pose3.from_quaternion([0, 0, 0, 1]))
    o = isam.Pose3.from_ypr(-1.0, 0.4, 0.2, 0.5, -0.5, 1.0)
    np.testing.assert_allclose((p * o).matrix(), p.matrix() @ o.matrix(), atol=1e-12)
    assert p.compose(o).equals(p * o)
    assert p.between(o).equals(p.inverse() * o)
    pt = np.array([0.3, -0.7, 2.0])
    np.testing.assert_allclose(p.transform_to(p.transform_from(pt)), pt, atol=1e-12)
    xi = np.array([0.1, -0.2, 0.3, 0.05, 0.1, -0.2])
    np.testing.assert_allclose(isam.Pose3.exp(xi).log(), xi, atol=1e-12)
    np.testing.assert_allclose(p.local(p.retract(xi)), xi, atol=1e-10)
    assert p == isam.Pose3(r, [1.0, 2.0, 3.0])
    assert "Pose3(" in repr(p)


def test_pose3_errors():
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3(np.ones((3, 3)))
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3(np.eye(2))
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3(None, [1, 2])
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3.from_quaternion([0, 0, 0, 0])
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3.from_matrix(np.eye(3))
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3.from_array([0] * 7)
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3.from_ypr(float("inf"), 0, 0)
    with pytest.raises(isam.InvalidInputError):
        isam.Pose3.exp([0.0] * 5)


def test_points_and_keys():
    np.testing.assert_array_equal(isam.Point2(1, 2), [1.0, 2.0])
    np.testing.assert_array_equal(isam.Point3(1, 2, 3), [1.0, 2.0, 3.0])
    assert isam.X(3) == isam.symbol("x", 3)
    assert isam.L(3) == isam.symbol("l", 3) != isam.X(3)
    assert isam.key_name(isam.X(12)) == "x12"
    assert isam.key_char(isam.L(5)) == "l"
    assert isam.key_index(isam.L(5)) == 5
    assert isam.key_name(isam.symbol("b", 7)) == "b7"
    with pytest.raises(isam.InvalidInputError):
        isam.symbol("xy", 1)
    with pytest.raises(isam.InvalidInputError):
        isam.symbol("x", 2**56)
    with pytest.raises(ValueError, match=r"\[0, 2\*\*56\)"):  # InvalidInputError, not OverflowError
        isam.X(-1)
