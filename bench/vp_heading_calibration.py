#!/usr/bin/env python3
"""Victoria Park with the ids hidden, against a recalibrated odometry heading noise (issue 11).

The bundled file's odometry is too confident in its heading for the file's loop closures (README,
"Real data with the ids hidden"). This script divides the heading entry r33 of every ODOMETRY
record's square-root information matrix by each factor given (sigma_theta times the factor, x and
y unchanged; the bundled file's r12, r13, r23 are 0), writes the recalibrated file to a temporary
directory, and runs `isam run FILE --associate ml --stats S -q` on it, then the same file with known
ids. It prints a Markdown table: factor, landmarks, rejected, agreement with the file's ids,
normalized chi2 with association and with known ids, and both times.

    bench/vp_heading_calibration.py [--factors 1,5,8,9,10,11,12] [--mode ml] [--gate 0.99]

Build first (`cargo build --release`). Reads only datasets/victoriaPark.txt.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ISAM_BIN = os.path.join(ROOT, 'target', 'release', 'isam')
DATASET = os.path.join(ROOT, 'datasets', 'victoriaPark.txt')


def recalibrate(src, dst, factor):
    """Copy `src` to `dst` with r33 of each ODOMETRY record divided by `factor`."""
    with open(src) as f, open(dst, 'w') as out:
        for number, line in enumerate(f, 1):
            t = line.split()
            if t and t[0] == 'ODOMETRY':
                if len(t) != 12:
                    sys.exit('%s:%d: an ODOMETRY record has %d fields, expected 12' % (src, number, len(t)))
                t[11] = repr(float(t[11]) / factor)
                line = ' '.join(t) + '\n'
            out.write(line)


def stats(path, extra):
    with tempfile.TemporaryDirectory() as tmp:
        s = os.path.join(tmp, 's.json')
        cmd = [ISAM_BIN, 'run', path, '--stats', s, '-q'] + extra
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit('failed: %s\n%s' % (' '.join(cmd), p.stderr[-1500:]))
        with open(s) as f:
            return json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--factors', default='1,5,8,9,10,11,12', help='heading noise factors, comma-separated')
    ap.add_argument('--mode', default='ml', help='association mode (nn, ml, ml-exact, ml-full)')
    ap.add_argument('--gate', default='0.99', help='chi-square gate confidence')
    args = ap.parse_args()
    if not os.path.exists(ISAM_BIN):
        sys.exit('%s is missing: run `cargo build --release` first' % ISAM_BIN)
    try:
        factors = [float(x) for x in args.factors.split(',') if x]
    except ValueError:
        sys.exit('--factors must be numbers separated by commas, got %r' % args.factors)
    if not factors or any(not f > 0 for f in factors):
        sys.exit('--factors must be positive numbers')
    print('| heading noise x | landmarks (file: 151) | rejected | agreement | normalized chi2 | known ids: normalized chi2 | seconds | known ids: seconds |')
    print('|---|---|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as tmp:
        for factor in factors:
            path = os.path.join(tmp, 'victoriaPark_heading%g.txt' % factor)
            recalibrate(DATASET, path, factor)
            a = stats(path, ['--associate', args.mode, '--gate', args.gate])
            k = stats(path, [])
            print('| %g | %d | %d | %.3f | %.3f | %.3f | %.2f | %.2f |' % (
                factor, a['landmarks'], a['rejected'], a['association_agreement'], a['normalized_chi2'],
                k['normalized_chi2'], a['total_seconds'], k['total_seconds']), flush=True)


if __name__ == '__main__':
    main()
