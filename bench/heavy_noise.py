#!/usr/bin/env python3
"""Manhattan 3500 with heavy orientation noise: the convergence table of issue 13.

Every relative orientation of the bundled Manhattan 3500 (`datasets/manhattanOlson3500.txt`) is
perturbed by N(0, sigma) and its theta square-root information set to match,
1 / sqrt(sigma^2 + (1/44.72)^2) (the file's own theta sigma is 1/44.72). Such variants are common
benchmarks of pose-graph solvers from a poor start.

    bench/heavy_noise.py generate --out DIR [--sigmas 0.1,0.2,0.3] [--seeds 1,2,3]
    bench/heavy_noise.py table [--isam BIN] [--isam17 BIN] [--sigmas ...] [--seeds ...] [--out DIR]

`generate` writes DIR/manhattan-sigma{S}-seed{N}.txt (bit-reproducible: Python's Mersenne Twister
seeded per file). `table` generates the files (into a temporary directory unless --out is given),
runs each of: incremental Gauss-Newton, incremental dog leg, batch LM from odometry, batch LM from
chordal, batch dog leg from chordal, with the isam CLI (default: target/release/isam), and prints a Markdown table of the final
normalized chi2, the wall time and any error. With --isam17, Kaess's iSAM 1.7 (its default mode and
its dog leg mode -P) is run on the same files side by side.
"""
import argparse
import json
import math
import os
import random
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE = os.path.join(ROOT, "datasets", "manhattanOlson3500.txt")
THETA_SQRT_INFORMATION = 44.72135955  # the file's own: theta sigma 1/44.72


def perturbed(sigma, seed, source=SOURCE):
    """The lines of Manhattan with every relative orientation perturbed by N(0, sigma)."""
    rng = random.Random(seed)
    sqrt_info = 1.0 / math.sqrt(sigma * sigma + 1.0 / THETA_SQRT_INFORMATION**2)
    out = []
    with open(source) as f:
        for line in f:
            tokens = line.split()
            if not tokens or tokens[0] not in ("ODOMETRY", "EDGE2", "LOOP"):
                out.append(line.rstrip("\n"))
                continue
            if len(tokens) != 12:
                raise SystemExit(f"{source}: unexpected record with {len(tokens)} fields: {line.strip()}")
            theta = float(tokens[5]) + rng.gauss(0.0, sigma)
            theta = math.atan2(math.sin(theta), math.cos(theta))
            tokens[5] = repr(theta)
            tokens[11] = repr(sqrt_info)  # upper triangle xx xy xt yy yt tt: tt is the last
            out.append(" ".join(tokens))
    return out


def file_name(sigma, seed):
    return f"manhattan-sigma{sigma:g}-seed{seed}.txt"


def generate(directory, sigmas, seeds):
    os.makedirs(directory, exist_ok=True)
    paths = []
    for sigma in sigmas:
        for seed in seeds:
            path = os.path.join(directory, file_name(sigma, seed))
            with open(path, "w") as f:
                f.write("\n".join(perturbed(sigma, seed)) + "\n")
            paths.append((sigma, seed, path))
    return paths


# (label, extra isam arguments)
RUNS = [
    ("incremental GN", []),
    ("incremental dog leg", ["--method", "dogleg"]),
    ("batch LM, odometry", ["--batch", "--method", "lm", "--init", "odometry"]),
    ("batch LM, chordal", ["--batch", "--method", "lm", "--init", "chordal"]),
    ("batch dog leg, chordal", ["--batch", "--method", "dogleg", "--init", "chordal"]),
]


def run_isam(binary, path, extra, timeout):
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as stats_file:
        stats_path = stats_file.name
    start = time.perf_counter()
    try:
        proc = subprocess.run([binary, "run", path, "--stats", stats_path, "--quiet", *extra],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, timeout, "timeout"
    seconds = time.perf_counter() - start
    try:
        if proc.returncode != 0:
            message = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"
            return None, seconds, message
        with open(stats_path) as f:
            stats = json.load(f)
        return stats.get("normalized_chi2"), seconds, None
    finally:
        os.unlink(stats_path)


def run_isam17(binary, path, extra, timeout):
    start = time.perf_counter()
    try:
        proc = subprocess.run([binary, *extra, path], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, timeout, "timeout"
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        return None, seconds, f"exit {proc.returncode}" + (" (crashed)" if proc.returncode < 0 else "")
    found = re.findall(r"Normalized chi-square value:\s*([-+0-9.eEinfa]+)", proc.stdout)
    if not found:
        return None, seconds, "no normalized chi-square in its output"
    return float(found[-1]), seconds, None


def cell(result):
    chi2, seconds, error = result
    if error:
        return f"error ({error[:60]}) {seconds:.2f} s"
    return f"{chi2:.6g} ({seconds:.2f} s)"


def table(args):
    sigmas = [float(s) for s in args.sigmas.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    directory = args.out or tempfile.mkdtemp(prefix="heavy-noise-")
    files = generate(directory, sigmas, seeds)
    columns = [label for label, _ in RUNS]
    if args.isam17:
        columns += ["iSAM 1.7", "iSAM 1.7 -P"]
    print("| σ (rad) | seed | " + " | ".join(columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    rows = []
    for sigma, seed, path in files:
        cells = []
        for label, extra in RUNS:
            result = run_isam(args.isam, path, extra, args.timeout)
            cells.append(result)
            print(f"  {file_name(sigma, seed)}: {label}: {cell(result)}", file=sys.stderr)
        if args.isam17:
            for extra in ([], ["-P"]):
                result = run_isam17(args.isam17, path, extra, args.timeout)
                cells.append(result)
                print(f"  {file_name(sigma, seed)}: iSAM 1.7 {' '.join(extra)}: {cell(result)}", file=sys.stderr)
        rows.append((sigma, seed, cells))
        print(f"| {sigma:g} | {seed} | " + " | ".join(cell(c) for c in cells) + " |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{"sigma": s, "seed": n, "runs": {c: {"normalized_chi2": r[0], "seconds": r[1], "error": r[2]}
                                                       for c, r in zip(columns, cells)}} for s, n, cells in rows], f, indent=1)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="write the perturbed files")
    g.add_argument("--out", required=True)
    t = sub.add_parser("table", help="generate and run, print the table")
    t.add_argument("--out", help="keep the generated files here")
    t.add_argument("--isam", default=os.path.join(ROOT, "target", "release", "isam"))
    t.add_argument("--isam17", help="an iSAM 1.7 binary, run side by side")
    t.add_argument("--timeout", type=float, default=600.0)
    t.add_argument("--json", help="also write the figures as JSON")
    for p in (g, t):
        p.add_argument("--sigmas", default="0.1,0.2,0.3")
        p.add_argument("--seeds", default="1,2,3")
    args = parser.parse_args()
    if args.command == "generate":
        for sigma, seed, path in generate(args.out, [float(s) for s in args.sigmas.split(",")],
                                          [int(s) for s in args.seeds.split(",")]):
            print(path)
    else:
        table(args)


if __name__ == "__main__":
    main()
