#!/usr/bin/env python3
"""Instructions executed by one run, counted by cachegrind: an A/B measure that the machine's noise
does not move.

On this machine the wall-clock time of one run changes by up to 1.5-2x between phases of a few
minutes, so a kernel change worth a few percent cannot be told from noise by timing it. The
number of instructions a run executes is the same from run to run (one thread, the same input),
and the solver's kernels run at a high, steady rate of instructions per cycle, so fewer
instructions are a faster run unless the change moves memory traffic (prefetching, layout):
those still need interleaved timings (`bench/isam17_interleaved.py`, runs of the two builds in
alternation).

    bench/instructions.py BIN [BIN ...] [--datasets manhattanOlson3500,victoriaPark] [--top 10]
                          [-- extra flags for `isam run`]

Each BIN (an `isam` binary, e.g. `target/release/isam` and a copy of an older build) runs
`BIN run datasets/D.txt -q --threads 1 FLAGS` under `valgrind --tool=cachegrind --cache-sim=no`
(Debian: `apt-get install valgrind`). Prints the instructions per binary and dataset, the ratio to
the first binary, and with `--top N` the N functions with the most instructions (self cost) of
each run. The default flags are the fastest mode of `bench/isam17_interleaved.py` (threshold
1e-3, a batch step when fill has grown by 1.5, 3 partial reorderings).

Reads only the repository's datasets.
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_FLAGS = ['--propagation-threshold', '1e-3', '--reorder-fill', '1.5', '--reorder-every', '0',
                 '--partial-reorders', '3']


def count(binary, dataset, flags, top):
    """(total instructions, [(instructions, function)] of the `top` largest) of one run."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, 'cachegrind.out')
        path = os.path.join(ROOT, 'datasets', dataset + '.txt')
        run = subprocess.run(['valgrind', '--tool=cachegrind', '--cache-sim=no', '--cachegrind-out-file=' + out,
                              binary, 'run', path, '-q', '--threads', '1', *flags],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if run.returncode != 0:
            sys.exit('%s on %s failed:\n%s' % (binary, dataset, run.stderr[-2000:]))
        total = re.search(r'I\s+refs:\s+([0-9,]+)', run.stderr)
        if total is None:
            sys.exit('no instruction count in the output of valgrind:\n' + run.stderr[-2000:])
        by_function = {}
        if top:
            # cg_annotate lists file:function pairs (code inlined from another file is its own
            # pair): summed by function
            annotated = subprocess.run(['cg_annotate', '--auto=no', out], capture_output=True, text=True).stdout
            for line in annotated.splitlines():
                m = re.match(r'\s*([0-9,]+)\s+(?:\([ 0-9.]+%\)\s+)?(\S.*:\S.*)$', line)
                if m and 'PROGRAM TOTALS' not in line:
                    name = m.group(2).split(':', 1)[1]
                    by_function[name] = by_function.get(name, 0) + int(m.group(1).replace(',', ''))
        functions = sorted(((n, f) for f, n in by_function.items()), reverse=True)
        return int(total.group(1).replace(',', '')), functions[:top]


def main():
    args = sys.argv[1:]
    extra = None
    if '--' in args:
        at = args.index('--')
        args, extra = args[:at], args[at + 1:]
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('binaries', nargs='+', help='isam binaries to compare (the first is the baseline)')
    parser.add_argument('--datasets', default='manhattanOlson3500,victoriaPark,sphere400')
    parser.add_argument('--top', type=int, default=0, help='also list the N functions with the most instructions')
    options = parser.parse_args(args)
    flags = DEFAULT_FLAGS if extra is None else extra
    print('| dataset | ' + ' | '.join(options.binaries) + ' |')
    print('|---|' + '---|' * len(options.binaries))
    listings = []
    for dataset in options.datasets.split(','):
        counts = []
        for binary in options.binaries:
            total, functions = count(binary, dataset, flags, options.top)
            counts.append(total)
            if functions:
                listings.append((dataset, binary, functions))
        cells = ['%.1fM' % (counts[0] / 1e6)] + ['%.1fM (%.3fx)' % (c / 1e6, c / counts[0]) for c in counts[1:]]
        print('| %s | %s |' % (dataset, ' | '.join(cells)))
    print('\nInstructions of `isam run datasets/D.txt -q --threads 1 %s` (cachegrind); ratios to the first binary.'
          % ' '.join(flags))
    for dataset, binary, functions in listings:
        print('\n%s, %s:' % (dataset, binary))
        for n, name in functions:
            print('  %10.1fM  %s' % (n / 1e6, name[:140]))


if __name__ == '__main__':
    main()
