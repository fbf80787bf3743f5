"""A pose graph built by hand and solved step by step, printing the newest pose and its marginal
covariance after every step: GTSAM's Pose2SLAMExample, incrementally.

Same problem in GTSAM: examples/gtsam_side_by_side/pose_graph_steps.py.
Run: python examples/pose_graph_steps.py [--out result.npz]
"""

import argparse
import math

import numpy as np

import isam

parser = argparse.ArgumentParser()
parser.add_argument("--out", help="save the final poses and covariances (npz)")
args = parser.parse_args()

prior_noise = isam.Gaussian.from_sigmas([0.3, 0.3, 0.1])
odometry_noise = isam.Gaussian.from_sigmas([0.2, 0.2, 0.1])
# (from, to, measured, initial guess of "to"): odometry around a square, then a loop closure
steps = [
    (1, 2, isam.Pose2(2, 0, 0), isam.Pose2(2.3, 0.1, -0.2)),
    (2, 3, isam.Pose2(2, 0, math.pi / 2), isam.Pose2(4.1, 0.1, math.pi / 2)),
    (3, 4, isam.Pose2(2, 0, math.pi / 2), isam.Pose2(4.0, 2.0, math.pi)),
    (4, 5, isam.Pose2(2, 0, math.pi / 2), isam.Pose2(2.1, 2.1, -math.pi / 2)),
    (5, 2, isam.Pose2(2, 0, math.pi / 2), None),
]

solver = isam.Isam()
solver.add_variable(isam.X(1), isam.Pose2(0.5, 0.0, 0.2))
solver.add_factor(isam.PriorFactor(isam.X(1), isam.Pose2(0, 0, 0), prior_noise))
solver.update()
for i, j, z, guess in steps:
    if guess is not None:
        solver.add_variable(isam.X(j), guess)
    solver.add_factor(isam.BetweenFactorPose2(isam.X(i), isam.X(j), z, odometry_noise))
    solver.update()
    newest = isam.X(max(i, j))
    print(f"after {i}->{j}: x{max(i, j)} = {solver.estimate_pose2(newest)}")
    print(np.array2string(solver.marginal_covariance(newest, relinearize=True), precision=5))
solver.finish()

keys = solver.keys()
poses = np.array([solver.estimate_pose2(k).to_array() for k in keys])
covariances = np.array([solver.marginal_covariance(k, relinearize=True) for k in keys])
print("final:", *(solver.estimate_pose2(k) for k in keys), sep="\n  ")
if args.out:
    np.savez(args.out, poses=poses, covariances=covariances)
