#!/usr/bin/env python3
"""Marginal covariances: isam (Rust) against GTSAM 4.3's Marginals on the same linear system.

For each dataset the Rust example `covariance_timing --export DIR` runs iSAM incrementally with
default parameters and writes the whitened Jacobian blocks A, b of every factor at the final
linearization point (the system R factors), its marginals of all variables, its joint marginal of
the last pose with every landmark and its timings. This script builds the same linear system as a
gtsam.GaussianFactorGraph of JacobianFactors (unit noise: the blocks are already whitened), so
both sides invert exactly the same A^T A, then

  * checks every marginal and every block of the joint marginal against GTSAM (1e-6 relative),
  * times GTSAM (median of 5): Marginals construction (elimination), (b) marginalCovariance of
    every pose, (c) jointMarginalCovariance of the last pose with every landmark,

and prints them next to the Rust timings of the same run.

Setup:  python3 -m venv /work/venv-gtsam && /work/venv-gtsam/bin/pip install gtsam==4.3.0 numpy
Usage:  /work/venv-gtsam/bin/python bench/gtsam_marginals.py [--no-build] [--dir DIR] [DATASET...]
        (run from the repository root; default datasets: manhattanOlson3500 victoriaPark)
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import gtsam


def median_time(reps, f):
    times, out = [], None
    for _ in range(reps):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def read_system(path):
    variables = {}  # index -> (key string, dim)
    factors = []  # (list of (index, dim), rows, [A_k], b)
    with open(path) as fh:
        for line in fh:
            f = line.split()
            if not f:
                continue
            if f[0] == "V":
                variables[int(f[1])] = (f[2], int(f[3]))
            elif f[0] == "F":
                k = int(f[1])
                keys = [(int(f[2 + 2 * i]), int(f[3 + 2 * i])) for i in range(k)]
                rows = int(f[2 + 2 * k])
                vals = np.array(f[3 + 2 * k:], dtype=float)
                blocks, o = [], 0
                for _, d in keys:
                    blocks.append(vals[o:o + rows * d].reshape(rows, d))
                    o += rows * d
                b = vals[o:o + rows]
                assert o + rows == len(vals), line[:80]
                factors.append((keys, rows, blocks, b))
    return variables, factors


def build_graph(factors):
    graph = gtsam.GaussianFactorGraph()
    for keys, rows, blocks, b in factors:
        model = gtsam.noiseModel.Unit.Create(rows)
        args = []
        for (v, _), a in zip(keys, blocks):
            args += [v, a]
        graph.add(gtsam.JacobianFactor(*args, b.reshape(-1, 1), model))
    return graph


def read_marginals(path):
    out = {}
    with open(path) as fh:
        for line in fh:
            f = line.split()
            v, d = int(f[0]), int(f[1])
            out[v] = np.array(f[2:], dtype=float).reshape(d, d)
    return out


def read_joint(path):
    with open(path) as fh:
        idx = [int(x) for x in fh.readline().split()]
        m = np.loadtxt(fh)
    return idx, m


def rel_err(ours, ref, scale=None):
    scale = np.abs(ref).max() if scale is None else scale
    return np.abs(ours - ref).max() / scale


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="*", default=["manhattanOlson3500", "victoriaPark"])
    ap.add_argument("--dir", default="/tmp/isam_covariance_export")
    ap.add_argument("--no-build", action="store_true", help="reuse an existing export")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--full-max-vars", type=int, default=None, help="passed to the Rust example")
    args = ap.parse_args()

    if not args.no_build:
        cmd = ["cargo", "run", "--release", "-p", "isam", "--example", "covariance_timing", "--", "--export", args.dir]
        if args.full_max_vars is not None:
            cmd += ["--full-max-vars", str(args.full_max_vars)]
        cmd += [os.path.join("datasets", d + ".txt") for d in args.datasets]
        print("+", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)

    ok = True
    for name in args.datasets:
        base = os.path.join(args.dir, name + "_")
        variables, factors = read_system(base + "system.txt")
        ours_t = json.load(open(base + "ours_timings.json"))
        ours_m = read_marginals(base + "ours_marginals.txt")
        graph = build_graph(factors)
        zero = gtsam.VectorValues()
        for v, (_, d) in variables.items():
            zero.insert(v, np.zeros(d))
        t_build, marginals = median_time(args.reps, lambda: gtsam.Marginals(graph, zero))

        poses = [v for v, (k, _) in variables.items() if k.startswith("x")]
        landmarks = [v for v, (k, _) in variables.items() if k.startswith("l")]
        # Agreement of every marginal (poses and landmarks).
        worst = 0.0
        for v in variables:
            ref = marginals.marginalCovariance(v)
            worst = max(worst, rel_err(ours_m[v], ref))
        print(f"\n{name}: {len(poses)} poses, {len(landmarks)} landmarks, {len(factors)} factors, n = {ours_t['n']}")
        print(f"  marginals of all {len(variables)} variables vs GTSAM: max rel. error {worst:.2e}")
        ok &= worst <= 1e-6

        t_b, _ = median_time(args.reps, lambda: [marginals.marginalCovariance(v) for v in poses])
        rows = [("construction (elimination)", None, t_build),
                ("(a) last pose block column", ours_t["a_last_column_s"], None),
                (f"(b) all {len(poses)} pose marginals", ours_t["b_all_pose_marginals_s"], t_b)]
        if landmarks:
            joint_idx, ours_joint = read_joint(base + "ours_joint.txt")
            t_c, jm = median_time(args.reps, lambda: marginals.jointMarginalCovariance(joint_idx))
            dims = [variables[v][1] for v in joint_idx]
            offs = np.concatenate([[0], np.cumsum(dims)])
            diag_scale = [np.abs(ours_joint[offs[i]:offs[i + 1], offs[i]:offs[i + 1]]).max() for i in range(len(joint_idx))]
            worst_j = 0.0
            for i, vi in enumerate(joint_idx):
                for j, vj in enumerate(joint_idx):
                    ref = jm.at(vi, vj)
                    ours = ours_joint[offs[i]:offs[i + 1], offs[j]:offs[j + 1]]
                    worst_j = max(worst_j, rel_err(ours, ref, np.sqrt(diag_scale[i] * diag_scale[j])))
            print(f"  joint marginal of the last pose with {len(landmarks)} landmarks ({offs[-1]}x{offs[-1]}) vs GTSAM: max rel. error {worst_j:.2e}")
            ok &= worst_j <= 1e-6
            rows.append((f"(c) joint last pose + {len(landmarks)} landmarks", ours_t["c_joint_s"], t_c))
        if ours_t.get("full_inversion_s") is not None:
            rows.append(("full inversion (isam, all n^2 entries)", ours_t["full_inversion_s"], None))
        print(f"  {'median of ' + str(args.reps):<44} {'isam':>12} {'GTSAM 4.3':>12} {'speedup':>9}")
        for label, ours, theirs in rows:
            o = f"{ours * 1e3:10.2f}ms" if ours is not None else f"{'-':>12}"
            g = f"{theirs * 1e3:10.2f}ms" if theirs is not None else f"{'-':>12}"
            s = f"{theirs / ours:8.1f}x" if ours and theirs else f"{'':>9}"
            print(f"  {label:<44} {o} {g} {s}")
    print("\nagreement within 1e-6:", "yes" if ok else "NO")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
