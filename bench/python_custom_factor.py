"""Callback overhead of factors written in Python (issue 16): Manhattan 3500 with every between
factor (odometry and loop closures) as a Python CustomFactor, against the built-in factor, in isam
and, when `gtsam` is importable, in GTSAM (its CustomFactor against its BetweenFactorPose2).

Both libraries get the same problem, read here from datasets/manhattanOlson3500.txt (no other input):
a prior on pose 0 (sigma 0.01, PRIOR_SIGMA), each ODOMETRY/EDGE2 record as a between factor with
the record's information matrix, replayed one step per new pose, the new pose initialized by
composing the measurement onto the older pose's current estimate.

The Python error function is the same arithmetic in both libraries (numpy, g2o's EDGE_SE2 error,
which is isam's BetweenFactorPose2 error): e = [R_zᵀ (t_rel - t_z), wrap(θ_rel - θ_z)], rel = a⁻¹ b,
with its analytic Jacobians; so the difference between the libraries is the cost of calling back
into Python and of what each solver relinearizes, not the error's arithmetic. isam is also run with
numerical Jacobians (no jacobian_fn: central differences, 13 calls per linearization).

Modes (each timed as the wall clock of the whole replay, median of --repeat runs):
- isam incremental:  Isam() with defaults (batch step every 100 steps, final batch step)
- isam batch:        optimize(..., method="gn") from the dead-reckoning initial values
- gtsam incremental: ISAM2 with default parameters, one update per step
- gtsam batch:       GaussNewtonOptimizer from the same initial values

Usage: python bench/python_custom_factor.py [--repeat 3] [--skip-numerical] [--skip-gtsam]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from typing import Any, Callable, List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

import isam

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
DATASET = os.path.join(ROOT, "datasets", "manhattanOlson3500.txt")
PRIOR_SIGMA = 0.01  # the iSAM text format's gauge prior (sqrt-information 100 I)

# (i, j, measured (x, y, theta), upper-triangular square-root information S, Σ⁻¹ = SᵀS)
Edge = Tuple[int, int, Tuple[float, float, float], npt.NDArray[np.float64]]
Array = npt.NDArray[np.float64]


def read(path: str) -> List[Edge]:
    """ODOMETRY / EDGE2 records: (i, j, (x, y, theta), 3x3 square-root information, as iSAM's text
    format gives it: the upper triangle row by row)."""
    edges: List[Edge] = []
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t or t[0] not in ("ODOMETRY", "EDGE2"):
                continue
            i, j = int(t[1]), int(t[2])
            x, y, th = (float(v) for v in t[3:6])
            a, b, c, d, e, g = (float(v) for v in t[6:12])
            sqrt_info = np.array([[a, b, c], [0.0, d, e], [0.0, 0.0, g]])
            edges.append((i, j, (x, y, th), sqrt_info))
    return edges


def steps(edges: List[Edge]) -> List[List[Edge]]:
    """One step per new pose: the records whose newest pose is that pose, in file order."""
    out: List[List[Edge]] = []
    newest = 0
    for edge in sorted(edges, key=lambda e: max(e[0], e[1])):  # stable: file order within a step
        m = max(edge[0], edge[1])
        if m > newest or not out:
            out.append([])
            newest = m
        out[-1].append(edge)
    return out


# ---- the Python error and Jacobians (shared arithmetic) ----------------------------------------


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def between_error_np(ax: float, ay: float, ath: float, bx: float, by: float, bth: float, z: Sequence[float]) -> Array:
    ca, sa = math.cos(ath), math.sin(ath)
    dx, dy = bx - ax, by - ay
    tx, ty = ca * dx + sa * dy, -sa * dx + ca * dy  # t_rel = R_aᵀ (t_b - t_a)
    cz, sz = math.cos(z[2]), math.sin(z[2])
    ex, ey = tx - z[0], ty - z[1]
    return np.array([cz * ex + sz * ey, -sz * ex + cz * ey, wrap(bth - ath - z[2])])


def between_jacobians_np(ax: float, ay: float, ath: float, bx: float, by: float, bth: float, z: Sequence[float]) -> List[Array]:
    ca, sa = math.cos(ath), math.sin(ath)
    dx, dy = bx - ax, by - ay
    tx, ty = ca * dx + sa * dy, -sa * dx + ca * dy
    cz, sz = math.cos(z[2]), math.sin(z[2])
    rzt = np.array([[cz, sz], [-sz, cz]])
    c, s = math.cos(bth - ath), math.sin(bth - ath)
    ja = np.zeros((3, 3))
    ja[:2, :2] = -rzt
    ja[:2, 2] = -rzt @ np.array([-ty, tx])
    ja[2, 2] = -1.0
    jb = np.eye(3)
    jb[:2, :2] = rzt @ np.array([[c, -s], [s, c]])
    return [ja, jb]


# ---- isam ---------------------------------------------------------------------------------------


def isam_error(values: List[Any], measured: Array) -> Array:
    a, b = values
    return between_error_np(a.x, a.y, a.theta, b.x, b.y, b.theta, measured)


def isam_jacobians(values: List[Any], measured: Array) -> List[Array]:
    a, b = values
    return between_jacobians_np(a.x, a.y, a.theta, b.x, b.y, b.theta, measured)


def isam_factor(edge: Edge, kind: str) -> isam.Factor:
    i, j, z, sqrt_info = edge
    noise = isam.Gaussian.from_sqrt_information(sqrt_info)
    if kind == "builtin":
        return isam.BetweenFactorPose2(isam.X(i), isam.X(j), isam.Pose2(*z), noise)
    jac = isam_jacobians if kind == "custom-analytic" else None
    return isam.CustomFactor([isam.X(i), isam.X(j)], noise, isam_error, jac, measured=list(z))


def isam_incremental(edges: List[Edge], kind: str) -> Tuple[float, float]:
    t0 = time.perf_counter()
    solver = isam.Isam()
    solver.add_variable(isam.X(0), isam.Pose2())
    solver.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.isotropic(3, PRIOR_SIGMA)))
    for step in steps(edges):
        for edge in step:
            i, j, z, _ = edge
            if edge is step[0]:  # the step's first record introduces its new pose
                if j > i:
                    solver.add_variable(isam.X(j), solver.estimate_pose2(isam.X(i)) * isam.Pose2(*z))
                else:
                    solver.add_variable(isam.X(i), solver.estimate_pose2(isam.X(j)) * isam.Pose2(*z).inverse())
            solver.add_factor(isam_factor(edge, kind))
        solver.update()
    solver.finish()
    return time.perf_counter() - t0, solver.chi2()


def dead_reckoning(edges: List[Edge]) -> List[Tuple[float, float, float]]:
    poses = [(0.0, 0.0, 0.0)]
    for i, j, z, _ in edges:
        if j == len(poses) and i < j:
            x, y, th = poses[i]
            c, s = math.cos(th), math.sin(th)
            poses.append((x + c * z[0] - s * z[1], y + s * z[0] + c * z[1], wrap(th + z[2])))
    return poses


def isam_batch(edges: List[Edge], kind: str) -> Tuple[float, float]:
    t0 = time.perf_counter()
    initial = {isam.X(k): isam.Pose2(*p) for k, p in enumerate(dead_reckoning(edges))}
    factors = [isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.isotropic(3, PRIOR_SIGMA))]
    factors += [isam_factor(e, kind) for e in edges]
    result = isam.optimize(factors, initial, method="gn")
    return time.perf_counter() - t0, result.chi2


# ---- GTSAM --------------------------------------------------------------------------------------


def gtsam_factor(gtsam: Any, edge: Edge, kind: str) -> Any:
    i, j, z, sqrt_info = edge
    noise = gtsam.noiseModel.Gaussian.SqrtInformation(sqrt_info)
    if kind == "builtin":
        return gtsam.BetweenFactorPose2(gtsam.symbol("x", i), gtsam.symbol("x", j), gtsam.Pose2(*z), noise)

    def error(this: Any, values: Any, H: Optional[List[Array]]) -> Array:
        k1, k2 = this.keys()
        a, b = values.atPose2(k1), values.atPose2(k2)
        if H is not None:
            ja, jb = between_jacobians_np(a.x(), a.y(), a.theta(), b.x(), b.y(), b.theta(), z)
            H[0] = ja
            H[1] = jb
        return between_error_np(a.x(), a.y(), a.theta(), b.x(), b.y(), b.theta(), z)

    return gtsam.CustomFactor(noise, [gtsam.symbol("x", i), gtsam.symbol("x", j)], error)


def gtsam_incremental(gtsam: Any, edges: List[Edge], kind: str) -> Tuple[float, float]:
    t0 = time.perf_counter()
    X = lambda k: gtsam.symbol("x", k)  # noqa: E731
    solver = gtsam.ISAM2(gtsam.ISAM2Params())
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, PRIOR_SIGMA)))
    values.insert(X(0), gtsam.Pose2())
    solver.update(graph, values)
    everything = gtsam.NonlinearFactorGraph()
    everything.push_back(graph)
    for step in steps(edges):
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        for edge in step:
            i, j, z, _ = edge
            if edge is step[0]:
                if j > i:
                    values.insert(X(j), solver.calculateEstimatePose2(X(i)).compose(gtsam.Pose2(*z)))
                else:
                    values.insert(X(i), solver.calculateEstimatePose2(X(j)).compose(gtsam.Pose2(*z).inverse()))
            graph.add(gtsam_factor(gtsam, edge, kind))
        everything.push_back(graph)
        solver.update(graph, values)
    estimate = solver.calculateEstimate()
    return time.perf_counter() - t0, 2 * everything.error(estimate)


def gtsam_batch(gtsam: Any, edges: List[Edge], kind: str) -> Tuple[float, float]:
    t0 = time.perf_counter()
    X = lambda k: gtsam.symbol("x", k)  # noqa: E731
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, PRIOR_SIGMA)))
    for e in edges:
        graph.add(gtsam_factor(gtsam, e, kind))
    initial = gtsam.Values()
    for k, p in enumerate(dead_reckoning(edges)):
        initial.insert(X(k), gtsam.Pose2(*p))
    params = gtsam.GaussNewtonParams()
    params.setMaxIterations(100)
    params.setRelativeErrorTol(1e-6)
    result = gtsam.GaussNewtonOptimizer(graph, initial, params).optimize()
    return time.perf_counter() - t0, 2 * graph.error(result)


# ---- driver -------------------------------------------------------------------------------------


def median_time(fn: Callable[[], Tuple[float, float]], repeat: int) -> Tuple[float, float]:
    runs = [fn() for _ in range(repeat)]
    return statistics.median(t for t, _ in runs), runs[-1][1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--skip-numerical", action="store_true", help="skip isam's numerical-Jacobian runs")
    parser.add_argument("--skip-gtsam", action="store_true")
    args = parser.parse_args()

    edges = read(DATASET)
    print(f"Manhattan: {len(edges)} between factors, {len(steps(edges))} steps; median of {args.repeat}")
    rows: List[Tuple[str, str, float, float]] = []
    kinds = ["builtin", "custom-analytic"] + ([] if args.skip_numerical else ["custom-numerical"])
    for mode, run in (("incremental", isam_incremental), ("batch", isam_batch)):
        for kind in kinds:
            t, chi2 = median_time(lambda: run(edges, kind), args.repeat)
            rows.append(("isam", f"{mode} {kind}", t, chi2))
            print(f"isam  {mode:11s} {kind:17s} {t:8.3f} s   chi2 {chi2:.4f}", flush=True)
    gtsam: Any = None
    if not args.skip_gtsam:
        try:
            import gtsam as gtsam_module

            gtsam = gtsam_module
        except ImportError:
            print("gtsam is not importable: GTSAM rows skipped (pip install gtsam==4.3.0)")
    if gtsam is not None:
        for mode, grun in (("incremental", gtsam_incremental), ("batch", gtsam_batch)):
            for kind in ("builtin", "custom-analytic"):
                t, chi2 = median_time(lambda: grun(gtsam, edges, kind), args.repeat)
                rows.append(("gtsam", f"{mode} {kind}", t, chi2))
                print(f"gtsam {mode:11s} {kind:17s} {t:8.3f} s   chi2 {chi2:.4f}", flush=True)
    times = {(lib, what): t for lib, what, t, _ in rows}
    print("\nratios (time with Python factors / time with the built-in factor):")
    for mode in ("incremental", "batch"):
        for lib in ("isam", "gtsam"):
            base = times.get((lib, f"{mode} builtin"))
            for kind in kinds:
                t = times.get((lib, f"{mode} {kind}"))
                if base and t:
                    print(f"  {lib:5s} {mode:11s} {kind:17s} {t / base:7.1f}x")
        ours, theirs = times.get(("isam", f"{mode} custom-analytic")), times.get(("gtsam", f"{mode} custom-analytic"))
        if ours and theirs:
            print(f"  {mode}: isam CustomFactor / GTSAM CustomFactor = {ours / theirs:.2f} (GTSAM {theirs / ours:.1f}x the time)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
