#!/usr/bin/env python3
"""Incremental runs against iSAM 1.7, interleaved (issue 14's incremental rows).

`bench/compare.py` runs each tool's repetitions in a block; on this machine, whose speed changes by
up to 1.5x between phases of a few minutes, the two blocks of one dataset can fall into different
phases. This script alternates within every round, dataset by dataset: each of our modes once,
then iSAM 1.7 once, so that each ratio comes from the same minute. It reports per dataset and mode
the median of our times, the median of iSAM 1.7's, and the median of the per-round ratios.

    bench/isam17_interleaved.py --isam17 BIN [--rounds 3] [--datasets manhattanOlson3500,...]
                                [--simulated]

- ours: `target/release/isam run FILE --stats S -q` with each mode's flags, its `total_seconds`
  (the solver's time, file reading excluded). Build it first (`cargo build --release`).
- iSAM 1.7: `BIN FILE` in its default mode (full solution every step, batch step every 100, final
  batch step), its "Accumulated computation time" (file reading excluded). BIN is built by
  `../shared/anchors/build-isam17.sh` (a measuring instrument, not part of this repository).
- `--simulated` adds the 10 000-pose Manhattan world (`isam simulate manhattan --poses 10000
  --seed 1`, written to a temporary directory).

Reads only the repository's datasets; prints a Markdown table to stdout.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ISAM_BIN = os.path.join(ROOT, 'target', 'release', 'isam')
DATASETS = ['manhattanOlson3500', 'victoriaPark', 'cityTrees10000', 'sphere400', 'sphere2500']
MODES = [
    ('default (exact)', []),
    ('exact, reorder at fill x1.5', ['--reorder-fill', '1.5', '--reorder-every', '0']),
    ('threshold 1e-3, reorder at fill x1.5', ['--propagation-threshold', '1e-3', '--reorder-fill', '1.5',
                                              '--reorder-every', '0']),
    ('threshold 1e-3, reorder at work x3', ['--propagation-threshold', '1e-3', '--reorder-cost', '3',
                                            '--reorder-every', '0']),
    ('threshold 1e-3, reorder at fill x1.5, 3 partial', ['--propagation-threshold', '1e-3', '--reorder-fill', '1.5',
                                                         '--reorder-every', '0', '--partial-reorders', '3']),
    ('full back-substitution', ['--full-back-substitution']),
]


def ours(path, extra):
    """One run of ours; (seconds, chi2)."""
    with tempfile.TemporaryDirectory() as tmp:
        stats = os.path.join(tmp, 's.json')
        cmd = [ISAM_BIN, 'run', path, '--stats', stats, '-q'] + extra
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit('ours failed: %s\n%s' % (' '.join(cmd), p.stderr[-1500:]))
        with open(stats) as f:
            s = json.load(f)
    return s['total_seconds'], s['chi2']


def isam17(binary, path):
    """One run of iSAM 1.7; its accumulated computation time."""
    p = subprocess.run([binary, path], capture_output=True, text=True)
    m = re.search(r'Accumulated computation time: ([0-9.eE+-]+)s', p.stdout)
    if p.returncode != 0 or not m:
        sys.exit('iSAM 1.7 failed on %s (exit %d)' % (path, p.returncode))
    return float(m.group(1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--isam17', metavar='BIN', required=True, help='an iSAM 1.7 binary')
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--datasets', default=','.join(DATASETS))
    ap.add_argument('--simulated', action='store_true', help='add the simulated 10 000-pose Manhattan world')
    args = ap.parse_args()
    if args.rounds < 1:
        sys.exit('--rounds must be at least 1')
    if not os.path.exists(ISAM_BIN):
        sys.exit('%s is missing: run `cargo build --release` first' % ISAM_BIN)
    if not os.path.exists(args.isam17):
        sys.exit('no iSAM 1.7 binary at %s (build one with ../shared/anchors/build-isam17.sh)' % args.isam17)
    tmp = tempfile.TemporaryDirectory()
    paths = []
    for n in [n for n in args.datasets.split(',') if n]:
        path = os.path.join(ROOT, 'datasets', n + '.txt')
        if not os.path.exists(path):
            sys.exit('unknown dataset %r (not in datasets/)' % n)
        paths.append((n, path))
    if args.simulated:
        path = os.path.join(tmp.name, 'manhattan10000.txt')
        subprocess.run([ISAM_BIN, 'simulate', 'manhattan', '--poses', '10000', '--seed', '1', '--out', path],
                       check=True, capture_output=True)
        paths.append(('manhattan10000', path))
    runs = {(n, m): [] for n, _ in paths for m, _ in MODES}
    chi2 = {}
    reference = {n: [] for n, _ in paths}
    for r in range(args.rounds):
        for n, path in paths:
            for mode, extra in MODES:
                t, c = ours(path, extra)
                runs[(n, mode)].append(t)
                chi2[(n, mode)] = c
            reference[n].append(isam17(args.isam17, path))
            print('round %d %s: iSAM 1.7 %.3f s, ours %s' % (r + 1, n, reference[n][-1],
                  ', '.join('%.3f' % runs[(n, m)][-1] for m, _ in MODES)), file=sys.stderr, flush=True)
    print('| dataset | iSAM 1.7 s | ' + ' | '.join(m for m, _ in MODES) + ' |')
    print('|---|---|' + '---|' * len(MODES))
    for n, _ in paths:
        cells = []
        for mode, _ in MODES:
            t = runs[(n, mode)]
            ratio = statistics.median(ref / ours_t for ref, ours_t in zip(reference[n], t))
            cells.append('%.3f s (%.1fx)' % (statistics.median(t), ratio))
        print('| %s | %.2f | %s |' % (n, statistics.median(reference[n]), ' | '.join(cells)))
    print('\n%d interleaved rounds. Cells: the median of our times (`total_seconds`) and the median of the '
          'per-round ratios iSAM 1.7 / ours. Final chi2 per mode: %s.' % (
              args.rounds, '; '.join('%s %s' % (n, ' / '.join('%.6g' % chi2[(n, m)] for m, _ in MODES))
                                    for n, _ in paths)))


if __name__ == '__main__':
    main()
