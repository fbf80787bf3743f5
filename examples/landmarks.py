"""Victoria Park (a landmark dataset) through isam.run, with marginal covariances.

Run: python examples/landmarks.py [--dataset datasets/victoriaPark.txt] [--steps N] [--plot prefix]

Prints the --stats summary, the marginal covariance of the last pose and of a few landmarks,
and (with --plot) saves the map with 3-sigma ellipses, the sparsity of R and the time per step.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np

import isam

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", default=os.path.join(HERE, "..", "datasets", "victoriaPark.txt"))
    parser.add_argument("--steps", type=int, default=0, help="replay only the first N steps step by step (0 = whole file via isam.run)")
    parser.add_argument("--plot", help="save PNGs with this prefix")
    args = parser.parse_args()

    data = isam.load(args.dataset)
    print(data)
    if args.steps:
        # Step by step through the Python API: a step per new pose, as isam.run does.
        solver = isam.Isam()
        factors = data.factors()
        per_step: Any = []  # a list of update() dicts here, a dict of arrays from isam.run
        for start, end in data.steps()[: args.steps]:
            for f in factors[start:end]:
                known = set(solver.keys())
                new = [k for k in f.keys if k not in known]
                if new:
                    k = new[0]
                    if isinstance(f, isam.PriorFactor):
                        solver.add_variable(k, f.measured)
                    elif isinstance(f, isam.BetweenFactorPose2):
                        solver.add_variable(k, solver.estimate_pose2(f.keys[0]) * f.measured)
                    else:  # landmark seen from a known pose
                        solver.add_variable(k, solver.estimate_pose2(f.keys[0]).transform_from(f.measured))
                solver.add_factor(f)
            per_step.append(solver.update())
        solver.finish()
        poses, lms = solver.poses(), solver.landmarks()
        print(f"{len(per_step)} steps: chi2 {solver.chi2():.3f}, normalized {solver.normalized_chi2():.4f}")
    else:
        result = isam.run(data)
        assert result.solver is not None  # incremental runs keep their solver
        solver = result.solver
        per_step = result.per_step
        poses, lms = result.poses(), result.landmarks()
        s = result.stats
        print(f"{s['poses']} poses, {s['landmarks']} landmarks, {s['steps']} steps in {s['total_seconds']:.2f} s, "
              f"normalized chi2 {s['normalized_chi2']:.4f}, nnz(R) {s['nnz_r']}")
    last = max(k for k in solver.keys() if isam.key_char(k) == "x")
    print(f"marginal covariance of {isam.key_name(last)}:\n{np.array2string(solver.marginal_covariance(last), precision=5)}")
    landmark_keys = sorted(k for k in solver.keys() if isam.key_char(k) == "l")
    covs = solver.marginal_covariances(landmark_keys)
    sd = np.array([np.sqrt(np.diag(c)) for c in covs.values()])
    print(f"{len(covs)} landmark marginals: position standard deviation median {np.median(sd):.4f}, max {sd.max():.4f}")
    assert np.all(np.isfinite(sd)) and np.all(sd > 0)

    if args.plot:
        from isam import plot

        fig = plot.trajectory(poses, lms, title=f"{data.name}: map with 3-sigma landmark ellipses")
        plot.covariance_ellipses(fig.axes[0], lms, [covs[k] for k in landmark_keys], nsigma=3.0)
        fig.savefig(f"{args.plot}_map.png", dpi=150)
        plot.sparsity(solver).savefig(f"{args.plot}_sparsity.png", dpi=150)
        plot.step_times(per_step).savefig(f"{args.plot}_times.png", dpi=150)
        print(f"wrote {args.plot}_map.png, {args.plot}_sparsity.png, {args.plot}_times.png")


if __name__ == "__main__":
    main()
