"""GTSAM version of examples/gps_3d.py: the same helix and position fixes, the fix as a
gtsam.CustomFactor with its Jacobian (GTSAM's Pose3 tangent order is [omega; v]); needs
`pip install gtsam`. Run: python examples/gtsam_side_by_side/gps_3d.py [--out result.npz]
"""

# gtsam ships no type information
# pyright: reportMissingImports=false, reportMissingModuleSource=false

import argparse
from functools import partial
from typing import List, Optional

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

parser = argparse.ArgumentParser()
parser.add_argument("--out", help="save the poses and covariances (npz, covariances in GTSAM's order)")
args = parser.parse_args()

rng = np.random.default_rng(42)
odometry_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.01, 0.01, 0.01, 0.05, 0.05, 0.05]))  # [omega; v]
gps_noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.3)


def gps_error(measured: np.ndarray, this: gtsam.CustomFactor, values: gtsam.Values, jacobians: Optional[List[np.ndarray]]) -> np.ndarray:
    """The pose's position minus the fix, and its Jacobian [0, R]."""
    pose = values.atPose3(this.keys()[0])
    if jacobians is not None:
        jacobians[0] = np.hstack([np.zeros((3, 3)), pose.rotation().matrix()])
    return np.asarray(pose.translation() - measured)


step = gtsam.Pose3(gtsam.Rot3.Ypr(0.2, 0.0, 0.05), np.array([1.0, 0.0, 0.1]))
truth = [gtsam.Pose3()]
graph = gtsam.NonlinearFactorGraph()
graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
initial = gtsam.Values()
initial.insert(X(0), gtsam.Pose3())
for i in range(1, 30):
    truth.append(truth[-1].compose(step))
    noise = rng.normal(0.0, [0.01, 0.01, 0.01, 0.05, 0.05, 0.05])  # yaw pitch roll x y z
    z = step.compose(gtsam.Pose3(gtsam.Rot3.Ypr(*noise[:3]), noise[3:]))
    graph.add(gtsam.BetweenFactorPose3(X(i - 1), X(i), z, odometry_noise))
    initial.insert(X(i), initial.atPose3(X(i - 1)).compose(z))
    if i % 5 == 0:
        fix = truth[i].translation() + rng.normal(0.0, 0.3, 3)
        graph.add(gtsam.CustomFactor(gps_noise, [X(i)], partial(gps_error, fix)))

result = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams()).optimize()
print(f"{graph.size()} factors, chi2 {2 * graph.error(initial):.1f} -> {2 * graph.error(result):.3f}")
error = [np.linalg.norm(result.atPose3(X(i)).translation() - p.translation()) for i, p in enumerate(truth)]
print(f"position error: mean {np.mean(error):.3f} m, max {np.max(error):.3f} m")
marginals = gtsam.Marginals(graph, result)
last = marginals.marginalCovariance(X(29))
print(f"x29 position sigmas {np.sqrt(np.diag(last)[3:]).round(3)}, rotation sigmas {np.sqrt(np.diag(last)[:3]).round(4)}")
if args.out:
    poses = np.array([result.atPose3(X(i)).matrix() for i in range(30)])
    np.savez(args.out, poses=poses, covariances=np.array([marginals.marginalCovariance(X(i)) for i in range(30)]))
