"""A pose graph from scratch: a robot drives a square loop twice, with odometry and loop closures.

Run: python examples/pose_graph.py [--plot out.png]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import isam


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--plot", help="save the trajectory and R's sparsity to this PNG prefix")
    args = parser.parse_args()

    rng = np.random.default_rng(7)
    odo_sigmas = np.array([0.05, 0.05, 0.02])
    odo_noise = isam.Gaussian.from_sigmas(odo_sigmas)
    loop_noise = isam.Gaussian.from_covariance(np.diag(odo_sigmas**2))

    # Ground truth: 4 sides of 5 steps, twice around.
    truth = [isam.Pose2(0.0, 0.0, 0.0)]
    for i in range(1, 40):
        turn = math.pi / 2 if i % 5 == 0 else 0.0
        truth.append(truth[-1] * isam.Pose2(1.0, 0.0, turn))

    solver = isam.Isam(reorder_every=10)
    solver.add_variable(isam.X(0), truth[0])
    solver.add_factor(isam.PriorFactor(isam.X(0), truth[0], isam.Gaussian.isotropic(3, 1e-3)))
    solver.update()
    for i in range(1, len(truth)):
        z = truth[i - 1].between(truth[i]).retract(rng.normal(0.0, odo_sigmas))
        # initialize the new pose by composing the measurement onto the current estimate
        guess = solver.estimate_pose2(isam.X(i - 1)) * z
        solver.add_variable(isam.X(i), guess)
        solver.add_factor(isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), z, odo_noise))
        if i >= 20:  # second lap: loop closure to the pose of the first lap
            solver.add_factor(isam.BetweenFactorPose2(isam.X(i - 20), isam.X(i), truth[i - 20].between(truth[i]), loop_noise))
        stats = solver.update()
        if stats["batch"]:
            print(f"step {stats['step']}: batch step, nnz(R) = {stats['nnz_r']}")
    solver.finish()

    est = solver.poses()
    gt = np.array([p.to_array() for p in truth])
    err = np.linalg.norm(est[:, :2] - gt[:, :2], axis=1)
    print(f"{solver.num_variables} poses, {solver.num_factors} factors, chi2 {solver.chi2():.3f}, "
          f"normalized {solver.normalized_chi2():.3f}")
    print(f"position error: mean {err.mean():.4f}, max {err.max():.4f}")
    last = solver.marginal_covariance(isam.X(len(truth) - 1))
    print("marginal covariance of the last pose (x y theta):")
    print(np.array2string(last, precision=6))

    # The same problem in batch, from dead-reckoning initial values.
    initial = solver.linearization_point()
    result = isam.optimize([isam.PriorFactor(isam.X(0), truth[0], isam.Gaussian.isotropic(3, 1e-3))] + [
        isam.BetweenFactorPose2(isam.X(i - 1), isam.X(i), truth[i - 1].between(truth[i]), odo_noise) for i in range(1, len(truth))
    ], initial, method="lm")
    print(f"batch LM on the noise-free measurements: chi2 {result.chi2:.2e} after {result.stats['iterations']} iterations")
    assert result.chi2 < 1e-8
    assert err.max() < 0.5

    if args.plot:
        from isam import plot

        covs = solver.marginal_covariances([isam.X(i) for i in range(len(truth))])
        plot.trajectory(solver, covariances=[covs[isam.X(i)] for i in range(len(truth))], title="pose graph").savefig(f"{args.plot}_trajectory.png")
        plot.sparsity(solver).savefig(f"{args.plot}_sparsity.png")
        print(f"wrote {args.plot}_trajectory.png, {args.plot}_sparsity.png")


if __name__ == "__main__":
    main()
