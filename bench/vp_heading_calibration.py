#!/usr/bin/env python3
"""Victoria Park with the ids hidden, against a recalibrated odometry heading noise (issue 11).

The bundled file's odometry is too confident in its heading for the file's loop closures (README,
"Real data with the ids hidden"). This script divides the heading entry r33 of every ODOMETRY
record's square-root information matrix by each factor given (sigma_theta times the factor, x and
y unchanged; the bundled file's r12, r13, r23 are 0), optionally adds `--heading-offset` radians to
every odometry heading (a bias correction), writes the recalibrated file to a temporary directory,
and runs `isam run FILE --associate ml --stats S -q` on it, then the same file with known ids. It
prints a Markdown table: factor, heading offset, landmarks, rejected, agreement with the file's
ids, normalized chi2 with association and with known ids, and both times.

`--residuals` instead prints the odometry residuals of the known-id solution of the bundled file
(prediction minus measurement, per component: mean, standard deviation, the model's sigma, and the
heading's mean over each 1000 steps), which show the heading's bias.

    bench/vp_heading_calibration.py [--factors 1,5,8,9,10,11,12] [--heading-offset 0] [--mode ml] [--gate 0.99]
    bench/vp_heading_calibration.py --residuals

Build first (`cargo build --release`). Reads only datasets/victoriaPark.txt.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ISAM_BIN = os.path.join(ROOT, 'target', 'release', 'isam')
DATASET = os.path.join(ROOT, 'datasets', 'victoriaPark.txt')


def odometry_record(src, number, line):
    """The fields of `line` (line `number` of `src`) if it is an ODOMETRY record, else None; exits
    on a malformed one."""
    t = line.split()
    if not t or t[0] != 'ODOMETRY':
        return None
    if len(t) != 12:
        sys.exit('%s:%d: an ODOMETRY record has %d fields, expected 12' % (src, number, len(t)))
    return t


def odometry(src):
    """The ODOMETRY records of `src`: (line number, fields)."""
    with open(src) as f:
        for number, line in enumerate(f, 1):
            t = odometry_record(src, number, line)
            if t is not None:
                yield number, t


def recalibrate(src, dst, factor, heading_offset=0.0):
    """Copy `src` to `dst` with r33 of each ODOMETRY record divided by `factor` and
    `heading_offset` added to its heading."""
    with open(src) as f, open(dst, 'w') as out:
        for number, line in enumerate(f, 1):
            t = odometry_record(src, number, line)
            if t is not None:
                t[5] = repr(float(t[5]) + heading_offset)
                t[11] = repr(float(t[11]) / factor)
                line = ' '.join(t) + '\n'
            out.write(line)


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def residuals():
    """Odometry residuals of the known-id solution, per component."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, 'solution.g2o')
        p = subprocess.run([ISAM_BIN, 'run', DATASET, '--output', out, '-q'], capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit('failed: isam run %s --output\n%s' % (DATASET, p.stderr[-1500:]))
        poses = {}
        with open(out) as f:
            for line in f:
                t = line.split()
                if t and t[0] == 'VERTEX_SE2':
                    poses[int(t[1])] = tuple(float(v) for v in t[2:5])
    rows = []
    first = None
    for number, t in odometry(DATASET):
        first = first or t
        (ax, ay, at), (bx, by, bt) = poses[int(t[1])], poses[int(t[2])]
        c, s = math.cos(at), math.sin(at)
        dx, dy = bx - ax, by - ay
        predicted = (c * dx + s * dy, -s * dx + c * dy, wrap(bt - at))
        measured = [float(v) for v in t[3:6]]
        rows.append((predicted[0] - measured[0], predicted[1] - measured[1], wrap(predicted[2] - measured[2])))
    n = len(rows)
    print('known-id solution of %s, %d odometry records: prediction minus measurement' % (os.path.basename(DATASET), n))
    print('| component | mean | standard deviation | model sigma |')
    print('|---|---|---|---|')
    # (every ODOMETRY record of the bundled file has the same square-root information matrix:
    # the first one's gives the model's sigmas)
    for k, name in enumerate(['x (m)', 'y (m)', 'heading (rad)']):
        values = [r[k] for r in rows]
        mean = sum(values) / n
        std = math.sqrt(sum((v - mean) ** 2 for v in values) / n)
        sigma = 1.0 / float(first[[6, 9, 11][k]])
        print('| %s | %.3g | %.3g | %.3g |' % (name, mean, std, sigma))
    print()
    print('heading residual, mean per 1000 steps: ' + ', '.join(
        '%.2e' % (sum(r[2] for r in rows[i:i + 1000]) / len(rows[i:i + 1000])) for i in range(0, n, 1000)))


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
    ap.add_argument('--heading-offset', type=float, default=0.0, help='radians added to every odometry heading')
    ap.add_argument('--residuals', action='store_true', help="print the known-id solution's odometry residuals instead")
    args = ap.parse_args()
    if not os.path.exists(ISAM_BIN):
        sys.exit('%s is missing: run `cargo build --release` first' % ISAM_BIN)
    if args.residuals:
        if args.heading_offset != 0.0:
            sys.exit('--residuals reads the bundled file as it is: drop --heading-offset')
        residuals()
        return
    if not math.isfinite(args.heading_offset):
        sys.exit('--heading-offset must be a finite number')
    try:
        factors = [float(x) for x in args.factors.split(',') if x]
    except ValueError:
        sys.exit('--factors must be numbers separated by commas, got %r' % args.factors)
    if not factors or any(not f > 0 for f in factors):
        sys.exit('--factors must be positive numbers')
    print('| heading noise x | heading offset rad | landmarks (file: 151) | rejected | agreement | normalized chi2 | known ids: normalized chi2 | seconds | known ids: seconds |')
    print('|---|---|---|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as tmp:
        for factor in factors:
            path = os.path.join(tmp, 'victoriaPark_heading%g.txt' % factor)
            recalibrate(DATASET, path, factor, args.heading_offset)
            a = stats(path, ['--associate', args.mode, '--gate', args.gate])
            k = stats(path, [])
            print('| %g | %g | %d | %d | %.3f | %.3f | %.3f | %.2f | %.2f |' % (
                factor, args.heading_offset, a['landmarks'], a['rejected'], a['association_agreement'], a['normalized_chi2'],
                k['normalized_chi2'], a['total_seconds'], k['total_seconds']), flush=True)


if __name__ == '__main__':
    main()
