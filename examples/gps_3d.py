"""A small 3D problem with a GPS-like factor written in Python (isam.CustomFactor): a helix of 3D
poses with odometry, and a position fix every fifth pose; batch-optimized, then the marginal
covariances at the result.

Same problem in GTSAM: examples/gtsam_side_by_side/gps_3d.py.
Run: python examples/gps_3d.py [--out result.npz]
"""

import argparse
from typing import List, Union

import numpy as np
import numpy.typing as npt

import isam

parser = argparse.ArgumentParser()
parser.add_argument("--out", help="save the poses and covariances (npz)")
args = parser.parse_args()

Array = npt.NDArray[np.float64]
rng = np.random.default_rng(42)
odometry_noise = isam.Gaussian.from_sigmas([0.05, 0.05, 0.05, 0.01, 0.01, 0.01])  # [v; omega]
gps_noise = isam.Gaussian.isotropic(3, 0.3)


def gps_error(values: List[Union[isam.Pose2, isam.Pose3, Array]], measured: Array) -> Array:
    """The pose's position minus the fix (numerical Jacobians: no jacobian_fn)."""
    pose = values[0]
    assert isinstance(pose, isam.Pose3)
    return pose.translation() - measured


step = isam.Pose3.from_ypr(0.2, 0.0, 0.05, 1.0, 0.0, 0.1)
truth = [isam.Pose3()]
factors: List[isam.Factor] = [isam.PriorFactor(isam.X(0), isam.Pose3(), isam.Gaussian.isotropic(6, 1e-3))]
initial = {isam.X(0): isam.Pose3()}
for i in range(1, 30):
    truth.append(truth[-1] * step)
    noise = rng.normal(0.0, [0.01, 0.01, 0.01, 0.05, 0.05, 0.05])  # yaw pitch roll x y z
    z = step * isam.Pose3.from_ypr(*noise)
    factors.append(isam.BetweenFactorPose3(isam.X(i - 1), isam.X(i), z, odometry_noise))
    initial[isam.X(i)] = initial[isam.X(i - 1)] * z
    if i % 5 == 0:
        fix = truth[i].translation() + rng.normal(0.0, 0.3, 3)
        factors.append(isam.CustomFactor([isam.X(i)], gps_noise, gps_error, measured=fix))

result = isam.optimize(factors, initial, method="lm")
print(f"{len(factors)} factors, chi2 {result.stats['initial_chi2']:.1f} -> {result.chi2:.3f}")
error = [np.linalg.norm(result.estimate_pose3(isam.X(i)).translation() - p.translation()) for i, p in enumerate(truth)]
print(f"position error: mean {np.mean(error):.3f} m, max {np.max(error):.3f} m")
last = result.marginal_covariance(isam.X(29))
print(f"x29 position sigmas {np.sqrt(np.diag(last)[:3]).round(3)}, rotation sigmas {np.sqrt(np.diag(last)[3:]).round(4)}")
if args.out:
    poses = np.array([result.estimate_pose3(isam.X(i)).matrix() for i in range(30)])
    np.savez(args.out, poses=poses, covariances=np.array([result.marginal_covariance(isam.X(i)) for i in range(30)]))
