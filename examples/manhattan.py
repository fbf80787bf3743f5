"""Manhattan 3500 incrementally (one iSAM step per new pose), then a plot of the map and the
marginal covariance of the last pose.

Same problem in GTSAM: examples/gtsam_side_by_side/manhattan.py.
Run: python examples/manhattan.py [--plot manhattan.png] [--out result.npz]
"""

import argparse
import os

import numpy as np

import isam

parser = argparse.ArgumentParser()
parser.add_argument("--plot", help="save the map to this PNG")
parser.add_argument("--out", help="save the poses and the last pose's covariance (npz)")
args = parser.parse_args()

path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "datasets", "manhattanOlson3500.txt")
result = isam.run(path)
assert result.solver is not None
last = isam.X(result.stats["poses"] - 1)
covariance = result.solver.marginal_covariance(last, relinearize=True)
print(f"{result.stats['poses']} poses in {result.stats['total_seconds']:.2f} s, normalized chi2 {result.stats['normalized_chi2']:.4f}")
print(f"covariance of {isam.key_name(last)}:\n{np.array2string(covariance, precision=6)}")
if args.plot:
    from isam import plot

    plot.trajectory(result, title="Manhattan 3500").savefig(args.plot)
if args.out:
    np.savez(args.out, poses=result.poses(), covariances=covariance[None])
