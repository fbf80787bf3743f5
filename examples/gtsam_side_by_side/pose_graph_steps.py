"""GTSAM version of examples/pose_graph_steps.py (the same problem with gtsam.ISAM2); needs
`pip install gtsam`. Run: python examples/gtsam_side_by_side/pose_graph_steps.py [--out result.npz]
"""

# gtsam ships no type information
# pyright: reportMissingImports=false, reportMissingModuleSource=false

import argparse
import math

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

parser = argparse.ArgumentParser()
parser.add_argument("--out", help="save the final poses and covariances (npz)")
args = parser.parse_args()

prior_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.3, 0.3, 0.1]))
odometry_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.2, 0.2, 0.1]))
# (from, to, measured, initial guess of "to"): odometry around a square, then a loop closure
steps = [
    (1, 2, gtsam.Pose2(2, 0, 0), gtsam.Pose2(2.3, 0.1, -0.2)),
    (2, 3, gtsam.Pose2(2, 0, math.pi / 2), gtsam.Pose2(4.1, 0.1, math.pi / 2)),
    (3, 4, gtsam.Pose2(2, 0, math.pi / 2), gtsam.Pose2(4.0, 2.0, math.pi)),
    (4, 5, gtsam.Pose2(2, 0, math.pi / 2), gtsam.Pose2(2.1, 2.1, -math.pi / 2)),
    (5, 2, gtsam.Pose2(2, 0, math.pi / 2), None),
]

params = gtsam.ISAM2Params()
params.relinearizeSkip = 1  # relinearize at every update (the default skips 10), as isam's finish() does at the end
solver = gtsam.ISAM2(params)
graph = gtsam.NonlinearFactorGraph()
values = gtsam.Values()
values.insert(X(1), gtsam.Pose2(0.5, 0.0, 0.2))
graph.add(gtsam.PriorFactorPose2(X(1), gtsam.Pose2(0, 0, 0), prior_noise))
solver.update(graph, values)
for i, j, z, guess in steps:
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    if guess is not None:
        values.insert(X(j), guess)
    graph.add(gtsam.BetweenFactorPose2(X(i), X(j), z, odometry_noise))
    solver.update(graph, values)
    newest = X(max(i, j))
    print(f"after {i}->{j}: x{max(i, j)} = {solver.calculateEstimatePose2(newest)}")
    print(np.array2string(solver.marginalCovariance(newest), precision=5))
for _ in range(3):  # converge (isam: finish() is one more Gauss-Newton batch step)
    solver.update()

estimate = solver.calculateEstimate()
keys = [X(k) for k in range(1, 6)]
poses = np.array([[p.x(), p.y(), p.theta()] for p in (estimate.atPose2(k) for k in keys)])
# at the estimate (ISAM2.marginalCovariance is at its linearization point, which may lag behind)
marginals = gtsam.Marginals(solver.getFactorsUnsafe(), estimate)
covariances = np.array([marginals.marginalCovariance(k) for k in keys])
print("final:", *(estimate.atPose2(k) for k in keys), sep="\n  ")
if args.out:
    np.savez(args.out, poses=poses, covariances=covariances)
