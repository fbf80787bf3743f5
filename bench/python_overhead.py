"""Overhead of the Python bindings on Manhattan 3500 (issue 5).

Compares, on the same incremental run (iSAM defaults: solve every step, batch step every 100, final
batch step):

- cli:            `target/release/isam run datasets/manhattanOlson3500.txt` (wall clock of the process,
                  and the solve time it reports in --stats)
- run:            `isam.run(path)` (wall clock of the call, file reading included)
- step/estimate_of: one `Isam.update()` per pose through the Python API, factors from `Dataset.factors()`,
                  new poses initialized in Python from `estimate_of(older pose) * measured`, and the new
                  pose's estimate fetched with `estimate_of` after every update
- step/estimate:  the same, fetching the full estimate (`estimate()`, a dict of every variable) every step
- step/poses:     the same, fetching all poses as a numpy array (`poses()`) every step

Usage: python bench/python_overhead.py [--repeat 3] [--dataset datasets/manhattanOlson3500.txt] [--cli target/release/isam]
Build first: cargo build --release -p isam-cli; pip install ./bindings/python.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import isam

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))


def step_by_step(dataset: isam.Dataset, fetch: str) -> float:
    t0 = time.perf_counter()
    factors = dataset.factors()
    solver = isam.Isam()
    known: set = set()
    for start, end in dataset.steps():
        newest = None
        for f in factors[start:end]:
            for k in f.keys:
                if k not in known:
                    if isinstance(f, isam.PriorFactor):
                        solver.add_variable(k, f.measured)
                    else:  # odometry / loop closure to a new pose: compose onto the older pose
                        solver.add_variable(k, solver.estimate_of(f.keys[0]) * f.measured)
                    known.add(k)
                    newest = k
            solver.add_factor(f)
        solver.update()
        if fetch == "estimate_of":
            solver.estimate_of(newest)
        elif fetch == "estimate":
            solver.estimate()
        elif fetch == "poses":
            solver.poses()
    solver.finish()
    elapsed = time.perf_counter() - t0
    assert abs(solver.normalized_chi2() - 1.0375) < 2e-3, solver.normalized_chi2()
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=os.path.join(ROOT, "datasets", "manhattanOlson3500.txt"))
    ap.add_argument("--cli", default=os.path.join(ROOT, "target", "release", "isam"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()

    results: dict = {}

    def best(name: str, fn) -> None:
        times = [fn() for _ in range(args.repeat)]
        results[name] = {"min": min(times), "all": times}
        print(f"{name:22s} {min(times):8.3f} s   (runs: {', '.join(f'{t:.3f}' for t in times)})", flush=True)

    if os.path.exists(args.cli):
        solve_times = []

        def cli() -> float:
            with tempfile.TemporaryDirectory() as d:
                stats = os.path.join(d, "stats.json")
                t0 = time.perf_counter()
                subprocess.run([args.cli, "run", args.dataset, "--stats", stats], check=True, stdout=subprocess.DEVNULL)
                t = time.perf_counter() - t0
                solve_times.append(json.load(open(stats))["total_seconds"])
                return t

        best("cli (process)", cli)
        results["cli (solve, --stats)"] = {"min": min(solve_times), "all": solve_times}
        print(f"{'cli (solve, --stats)':22s} {min(solve_times):8.3f} s")
    else:
        print(f"no CLI at {args.cli}: cargo build --release -p isam-cli", file=sys.stderr)

    def run() -> float:
        t0 = time.perf_counter()
        isam.run(args.dataset)
        return time.perf_counter() - t0

    best("isam.run", run)
    dataset = isam.load(args.dataset)
    for fetch in ("estimate_of", "estimate", "poses"):
        best(f"step/{fetch}", lambda fetch=fetch: step_by_step(dataset, fetch))

    if "cli (process)" in results:
        ref = results["cli (process)"]["min"]
        print("\nratio to the CLI process:")
        for k, v in results.items():
            print(f"  {k:22s} {v['min'] / ref:6.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
