"""GTSAM version of examples/manhattan.py: Manhattan 3500 with gtsam.ISAM2, one update per new
pose, then a plot; needs `pip install gtsam matplotlib`. GTSAM reads g2o but not iSAM's text
format, so the records are parsed here.
Run: python examples/gtsam_side_by_side/manhattan.py [--plot manhattan.png] [--out result.npz]
"""

# gtsam ships no type information
# pyright: reportMissingImports=false, reportMissingModuleSource=false

import argparse
import os
import time
from typing import Any, Dict, List, Tuple

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

parser = argparse.ArgumentParser()
parser.add_argument("--plot", help="save the map to this PNG")
parser.add_argument("--out", help="save the poses and the last pose's covariance (npz)")
args = parser.parse_args()

path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "datasets", "manhattanOlson3500.txt")
steps: Dict[int, List[Tuple[int, int, Any, np.ndarray]]] = {}  # newest pose -> its records, in file order (iSAM's replay order)
with open(path) as f:
    for line in f:
        t = line.split()
        i, j = int(t[1]), int(t[2])
        s = [float(v) for v in t[6:12]]  # upper triangle of the square-root information
        sqrt_info = np.array([[s[0], s[1], s[2]], [0, s[3], s[4]], [0, 0, s[5]]])
        steps.setdefault(max(i, j), []).append((i, j, gtsam.Pose2(*map(float, t[3:6])), sqrt_info))

start = time.perf_counter()
solver = gtsam.ISAM2(gtsam.ISAM2Params())
graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, 0.01)))
values.insert(X(0), gtsam.Pose2())
solver.update(graph, values)
for newest in sorted(steps):
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for i, j, z, sqrt_info in steps[newest]:
        if not values.exists(X(newest)):
            older = solver.calculateEstimatePose2(X(min(i, j)))
            values.insert(X(newest), older.compose(z if j == newest else z.inverse()))
        graph.add(gtsam.BetweenFactorPose2(X(i), X(j), z, gtsam.noiseModel.Gaussian.SqrtInformation(sqrt_info)))
    solver.update(graph, values)
estimate = solver.calculateEstimate()
seconds = time.perf_counter() - start
last = X(max(steps))
all_factors = solver.getFactorsUnsafe()
covariance = gtsam.Marginals(all_factors, estimate).marginalCovariance(last)
m, n = sum(all_factors.at(k).dim() for k in range(all_factors.size())), 3 * estimate.size()
print(f"{estimate.size()} poses in {seconds:.2f} s, normalized chi2 {2 * all_factors.error(estimate) / (m - n):.4f}")
print(f"covariance of x{max(steps)}:\n{np.array2string(covariance, precision=6)}")
poses = np.array([[p.x(), p.y(), p.theta()] for p in (estimate.atPose2(X(k)) for k in range(max(steps) + 1))])
if args.plot:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(poses[:, 0], poses[:, 1], "-", lw=0.5)
    ax.set_aspect("equal")
    ax.set_title("Manhattan 3500")
    fig.savefig(args.plot)
if args.out:
    np.savez(args.out, poses=poses, covariances=covariance[None])
