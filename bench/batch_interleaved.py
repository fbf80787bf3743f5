#!/usr/bin/env python3
"""Batch Gauss-Newton, optimizer time against optimizer time, interleaved (issue 14's batch rows).

On a shared or throttled machine a run of one tool after the other measures the machine as much as
the tools: their speed changes by 1.5x between phases of a few minutes. This script alternates the
tools within every round (ours, then the other, dataset by dataset), so that each pair of figures
comes from the same minute, and reports the medians over the rounds and the median of the
per-round ratios.

    bench/batch_interleaved.py [--rounds 5] [--datasets manhattanOlson3500,cityTrees10000,...]
                               [--relative-tolerance 1e-5] [--one-thread] [--simulated]

- ours: `target/release/isam run FILE --batch --method gn --stats S -q`, its `optimizer_seconds`
  (ordering, linearizations, factorizations and solves; file reading excluded). Build it first
  (`cargo build --release`).
- 2D datasets against g2o (`bench/anchors/g2o_bench.py --algo gn`, its `solve_s`:
  initialize_optimization + optimize), 3D datasets against GTSAM (`bench/anchors/gtsam_bench.py
  --mode gn`, its `optimize_s`: optimize(), the Python loop building its graph excluded), both in
  the Python of `GTSAM_PYTHON` (default
  /work/venv-gtsam/bin/python; `pip install gtsam==4.3.0 g2opy` into a venv).
- `--simulated` adds the 10 000-pose Manhattan world (`isam simulate manhattan --poses 10000
  --seed 1`, written to a temporary directory), against g2o GN.
- `--relative-tolerance T` also runs ours at that stopping rule (GTSAM's default is 1e-5, ours
  1e-6) and reports that column too.
- `--one-thread` also runs ours with `--threads 1` (the default uses two threads for the numeric
  factorization of large problems, with the same results; g2o and GTSAM's wheels run on one) and
  reports that column too.

Reads only the repository's datasets; prints a Markdown table to stdout.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ANCHORS = os.path.join(ROOT, 'bench', 'anchors')
GTSAM_PY = os.environ.get('GTSAM_PYTHON', '/work/venv-gtsam/bin/python')
ISAM_BIN = os.path.join(ROOT, 'target', 'release', 'isam')

# dataset stem: the other tool's anchor script, its arguments, its name, and its key for the
# optimizer's time (g2o: initialize_optimization + optimize; GTSAM: optimize(), the Python loop
# that builds its graph excluded)
OTHERS = {
    'manhattanOlson3500': ('g2o_bench.py', ['--algo', 'gn'], 'g2o GN', 'solve_s'),
    'cityTrees10000': ('g2o_bench.py', ['--algo', 'gn'], 'g2o GN', 'solve_s'),
    'sphere400': ('gtsam_bench.py', ['--mode', 'gn'], 'GTSAM GN', 'optimize_s'),
    'sphere2500': ('gtsam_bench.py', ['--mode', 'gn'], 'GTSAM GN', 'optimize_s'),
}
# not bundled: simulated by `--simulated`
SIMULATED = {'manhattan10000': ('g2o_bench.py', ['--algo', 'gn'], 'g2o GN', 'solve_s')}


def ours(path, extra):
    """One run of our batch GN; its optimizer seconds and iterations."""
    with tempfile.TemporaryDirectory() as tmp:
        stats = os.path.join(tmp, 's.json')
        cmd = [ISAM_BIN, 'run', path, '--batch', '--method', 'gn', '--stats', stats, '-q'] + extra
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit('ours failed: %s\n%s' % (' '.join(cmd), p.stderr[-1500:]))
        with open(stats) as f:
            s = json.load(f)
    return s['optimizer_seconds'], s['iterations']


def other(script, args, key, path):
    """One run of an anchor script; its optimizer seconds (`key` of its JSON)."""
    cmd = [GTSAM_PY, os.path.join(ANCHORS, script), path] + args + ['--json']
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit('anchor failed: %s\n%s' % (' '.join(cmd), p.stderr[-1500:]))
    return json.loads(p.stdout.strip().splitlines()[-1])[key]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rounds', type=int, default=5)
    ap.add_argument('--datasets', default=','.join(OTHERS))
    ap.add_argument('--relative-tolerance', metavar='T', help='also run ours at this relative tolerance')
    ap.add_argument('--one-thread', action='store_true', help='also run ours on one thread (--threads 1)')
    ap.add_argument('--simulated', action='store_true', help='add the simulated 10 000-pose Manhattan world')
    args = ap.parse_args()
    if args.rounds < 1:
        sys.exit('--rounds must be at least 1')
    if not os.path.exists(ISAM_BIN):
        sys.exit('%s is missing: run `cargo build --release` first' % ISAM_BIN)
    names = [n for n in args.datasets.split(',') if n]
    for n in names:
        if n not in OTHERS:
            sys.exit('unknown dataset %r (known: %s)' % (n, ', '.join(OTHERS)))
    paths = {n: os.path.join(ROOT, 'datasets', n + '.txt') for n in names}
    tools = {n: OTHERS[n] for n in names}
    tmp = tempfile.TemporaryDirectory()
    if args.simulated:
        for n, tool in SIMULATED.items():
            paths[n] = os.path.join(tmp.name, n + '.txt')
            subprocess.run([ISAM_BIN, 'simulate', 'manhattan', '--poses', '10000', '--seed', '1', '--out', paths[n]],
                           check=True, capture_output=True)
            names.append(n)
            tools[n] = tool
    runs = {n: {'ours': [], 'other': [], 'tol': [], 'one': [], 'iters': None, 'tol_iters': None} for n in names}
    for r in range(args.rounds):
        for n in names:
            path = paths[n]
            script, extra, _, key = tools[n]
            t, it = ours(path, [])
            runs[n]['ours'].append(t)
            runs[n]['iters'] = it
            runs[n]['other'].append(other(script, extra, key, path))
            if args.relative_tolerance:
                t, it = ours(path, ['--relative-tolerance', args.relative_tolerance])
                runs[n]['tol'].append(t)
                runs[n]['tol_iters'] = it
            if args.one_thread:
                runs[n]['one'].append(ours(path, ['--threads', '1'])[0])
            print('round %d %s: ours %.4f s, other %.4f s' % (r + 1, n, runs[n]['ours'][-1], runs[n]['other'][-1]),
                  file=sys.stderr, flush=True)
    head = '| dataset | other | its s | ours s (iterations) | ratio of medians | median of round ratios |'
    sep = '|---|---|---|---|---|---|'
    if args.relative_tolerance:
        head += ' ours at %s s (iterations) | ratio |' % args.relative_tolerance
        sep += '---|---|'
    if args.one_thread:
        head += ' ours on one thread s | ratio |'
        sep += '---|---|'
    print(head)
    print(sep)
    for n in names:
        d = runs[n]
        mo, mt = statistics.median(d['other']), statistics.median(d['ours'])
        per_round = statistics.median(o / t for o, t in zip(d['other'], d['ours']))
        line = '| %s | %s | %.4f | %.4f (%d) | %.2fx | %.2fx |' % (n, tools[n][2], mo, mt, d['iters'], mo / mt, per_round)
        if args.relative_tolerance:
            mtol = statistics.median(d['tol'])
            line += ' %.4f (%d) | %.2fx |' % (mtol, d['tol_iters'], mo / mtol)
        if args.one_thread:
            mone = statistics.median(d['one'])
            line += ' %.4f | %.2fx |' % (mone, mo / mone)
        print(line)
    print('\n%d interleaved rounds; medians. Ours: `optimizer_seconds`; g2o: its `solve_s`; GTSAM: its '
          '`optimize_s`.' % args.rounds)


if __name__ == '__main__':
    main()
