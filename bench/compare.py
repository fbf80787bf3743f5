#!/usr/bin/env python3
"""End-to-end timings of the `isam` CLI on the bundled datasets, against iSAM 1.7 and GTSAM 4.3.

For each dataset:

  * incremental (CLI defaults: full solution every step, batch step every 100, final batch step):
    `target/release/isam run FILE --stats s.json -q` REPS times under `/usr/bin/time -v`; median of
    the solver's own total_seconds (file reading excluded), max of "Maximum resident set size";
    again with `--full-back-substitution` (all of R back-substituted every step, as iSAM 1.7);
  * batch: `--batch --method gn` (lm for victoriaPark, where GN diverges), same.

Reported next to ours:

  * iSAM 1.7 (Kaess's C++): CONSTANTS measured earlier on this kind of machine
    (the anchor kit's README), not run here unless `--isam17 BIN` is given;
  * GTSAM 4.3 (ISAM2, NonlinearISAM, batch GN/LM) run by this script through
    bench/anchors/gtsam_bench.py in fresh processes, REPS times each, median of its solve_s
    (graph construction per step included, parsing excluded);
  * optionally g2o (g2opy, batch) through bench/anchors/g2o_bench.py (2D datasets).

The runs of one dataset are interleaved: each round runs every mode of ours and every other tool
once, and the next round starts only then, so that the figures compared in a row come from the same
minutes (this machine's speed changes by up to 2x between phases of a few minutes, and a block of
runs per tool once gave a ratio that the interleaved scripts, bench/isam17_interleaved.py and
bench/batch_interleaved.py, did not see).

The table goes to stdout and to bench/results.md (overwritten) with the date, `uname -a`, nproc and
the load average before and after (the machine may be shared: read ratios, not absolute times).

Usage (from the repository root, or anywhere: paths are resolved from this file):
    bench/compare.py [--quick] [--reps N] [--no-build] [--no-gtsam] [--no-g2o]
                     [--gtsam-datasets manhattanOlson3500,sphere400]
                     [--datasets name,...] [--out bench/results.md]
--quick: 1 repetition, no GTSAM / g2o (smoke test).
"""

import argparse
import datetime
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ANCHORS = os.environ.get('ISAM_ANCHORS', os.path.join(ROOT, 'bench', 'anchors'))
GTSAM_PY = os.environ.get('GTSAM_PYTHON', '/work/venv-gtsam/bin/python')
ISAM_BIN = os.path.join(ROOT, 'target', 'release', 'isam')

# GTSAM's default relativeErrorTol (GaussNewtonParams, LevenbergMarquardtParams), for the batch rows
# that compare at the same stopping rule
GTSAM_RELATIVE_TOLERANCE = '1e-5'

# (dataset stem, batch method)
DATASETS = [
    ('manhattanOlson3500', 'gn'),
    ('victoriaPark', 'lm'),
    ('cityTrees10000', 'gn'),
    ('sphere400', 'gn'),
    ('sphere2500', 'gn'),
]

# iSAM 1.7, Release build, medians of 3, on this kind of machine (anchors README). Not run here.
ISAM17_INCREMENTAL = {'manhattanOlson3500': 2.22, 'victoriaPark': 5.99, 'cityTrees10000': 12.40,
                      'sphere400': 0.31, 'sphere2500': 19.84}
ISAM17_BATCH = {('manhattanOlson3500', 'gn'): 0.11, ('manhattanOlson3500', 'lm'): 0.12,
                ('cityTrees10000', 'gn'): 0.31, ('cityTrees10000', 'lm'): 0.34,
                ('sphere2500', 'gn'): 2.06, ('sphere2500', 'lm'): 1.73,
                ('victoriaPark', 'lm'): 2.05}

# victoriaPark is left out by default: its landmark factors are Python CustomFactors in gtsam_bench.py,
# and one ISAM2 run took more than 3 minutes on the shared 2-core machine.
DEFAULT_GTSAM = 'manhattanOlson3500,sphere400'
TWO_D = {'manhattanOlson3500', 'victoriaPark', 'cityTrees10000', 'manhattan10000'}
THREE_D = {'sphere400', 'sphere2500'}

# The simulated problem of issue 14: a 10 000-pose Manhattan world, written by our simulator into a
# temporary directory (seeded: the same file every time).
SIMULATED = ('manhattan10000', 'gn', ['simulate', 'manhattan', '--poses', '10000', '--seed', '1'])

# The fast incremental configurations, beside the defaults: the changed-only back-substitution
# with a threshold (approximate between batch steps), and with reordering when fill-in, or the
# steps' work, has grown instead of every 100 steps.
# 1e-3 is GTSAM ISAM2's default wildfireThreshold.
FAST_THRESHOLD = '1e-6'
WILDFIRE_THRESHOLD = '1e-3'
FAST_MODES = [
    ('incremental, reorder at fill x1.5', ['--reorder-fill', '1.5', '--reorder-every', '0']),
    ('incremental, threshold %s' % FAST_THRESHOLD, ['--propagation-threshold', FAST_THRESHOLD]),
    ('incremental, threshold %s, reorder at fill x1.5' % FAST_THRESHOLD,
     ['--propagation-threshold', FAST_THRESHOLD, '--reorder-fill', '1.5', '--reorder-every', '0']),
    ('incremental, threshold %s (ISAM2\'s default), reorder at fill x1.5' % WILDFIRE_THRESHOLD,
     ['--propagation-threshold', WILDFIRE_THRESHOLD, '--reorder-fill', '1.5', '--reorder-every', '0']),
    ('incremental, reorder at work x3', ['--reorder-cost', '3', '--reorder-every', '0']),
    ('incremental, threshold %s (ISAM2\'s default), reorder at work x3' % WILDFIRE_THRESHOLD,
     ['--propagation-threshold', WILDFIRE_THRESHOLD, '--reorder-cost', '3', '--reorder-every', '0']),
    ('incremental, threshold %s (ISAM2\'s default), reorder at fill x1.5, 3 partial' % WILDFIRE_THRESHOLD,
     ['--propagation-threshold', WILDFIRE_THRESHOLD, '--reorder-fill', '1.5', '--reorder-every', '0',
      '--partial-reorders', '3']),
]


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def uptime():
    try:
        return subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()
    except OSError:
        with open('/proc/loadavg') as f:
            return 'loadavg ' + f.read().strip()


def ours_once(path, extra, r):
    """One run of the CLI (repetition r): its stats, with the peak RSS."""
    with tempfile.TemporaryDirectory() as tmp:
        stats_path = os.path.join(tmp, 's.json')
        cmd = ['/usr/bin/time', '-v', ISAM_BIN, 'run', path, '--stats', stats_path, '-q'] + extra
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit('failed (%d): %s\n%s' % (p.returncode, ' '.join(cmd), p.stderr[-2000:]))
        m = re.search(r'Maximum resident set size \(kbytes\): (\d+)', p.stderr)
        with open(stats_path) as f:
            s = json.load(f)
    s['rss_mb'] = int(m.group(1)) / 1024.0 if m else float('nan')
    log('  ours %s %s rep %d: %.3f s, chi2 %.6g, RSS %.0f MB'
        % (os.path.basename(path), ' '.join(extra) or 'incremental', r + 1, s['total_seconds'], s['chi2'], s['rss_mb']))
    return s


def interleaved(jobs):
    """Run `jobs` (name, repetitions, one(r)) round-robin: repetition r of every job before
    repetition r + 1 of any, so that the figures compared in a table row come from the same
    minutes (this machine's speed changes by up to 2x between phases of a few minutes; a block of
    runs per tool can fall into one phase and its rival's into another). A job whose run returns
    None (an anchor that failed) is not run again and gives None. Returns {name: [results] or None}."""
    results = {name: [] for name, _, _ in jobs}
    for r in range(max((reps for _, reps, _ in jobs), default=0)):
        for name, reps, one in jobs:
            if r < reps and results[name] is not None:
                res = one(r)
                results[name] = None if res is None else results[name] + [res]
    return results


def summarize(runs, seconds_key, rss_key):
    """The first run's figures, with median/min/max of runs[*][seconds_key] and max of rss_key."""
    times = sorted(r[seconds_key] for r in runs)
    out = dict(runs[0])
    out['runs'] = runs
    out['median_s'] = statistics.median(times)
    out['min_s'], out['max_s'] = times[0], times[-1]
    out[rss_key] = max(r[rss_key] for r in runs)
    return out


def anchor_once(script, args, r):
    """One fresh process of an anchor script (single mode, --json), repetition r; None if it fails."""
    cmd = [GTSAM_PY, os.path.join(ANCHORS, script)] + args + ['--json']
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        log('  anchor failed (%d): %s\n%s' % (p.returncode, ' '.join(cmd), p.stderr[-1500:]))
        return None
    res = json.loads(p.stdout.strip().splitlines()[-1])
    res['process_wall_s'] = time.perf_counter() - t0
    log('  %s %s rep %d: %.3f s, chi2 %.6g, RSS %.0f MB'
        % (script, ' '.join(args[1:]), r + 1, res['solve_s'], res.get('chi2_isam', res['chi2']), res['peak_rss_mb']))
    return res


def summarize_anchor(runs):
    """An anchor's runs summarized (median of solve_s), or None when it failed."""
    if not runs:
        return None
    out = summarize(runs, 'solve_s', 'peak_rss_mb')
    out['reps'] = len(runs)
    return out


def isam17_once(binary, path, r):
    """One run of an iSAM 1.7 binary in its default mode (full solution every step, batch step
    every 100, final batch step), repetition r: its "Accumulated computation time" (file reading
    excluded, as our total_seconds), or None if it fails."""
    p = subprocess.run([binary, path], capture_output=True, text=True)
    m = re.search(r'Accumulated computation time: ([0-9.eE+-]+)s', p.stdout)
    if p.returncode != 0 or not m:
        log('  iSAM 1.7 failed on %s (exit %d)' % (os.path.basename(path), p.returncode))
        return None
    log('  iSAM 1.7 %s rep %d: %.3f s' % (os.path.basename(path), r + 1, float(m.group(1))))
    return float(m.group(1))


def fmt(v, spec='%.3f'):
    if v is None:
        return '–'
    if isinstance(v, float) and v != v:
        return '–'
    return spec % v


def ratio(a, b):
    if a is None or b is None or not b:
        return None
    return a / b


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true', help='1 repetition, skip GTSAM and g2o')
    ap.add_argument('--reps', type=int, default=5)
    ap.add_argument('--no-build', action='store_true')
    ap.add_argument('--no-gtsam', action='store_true')
    ap.add_argument('--no-g2o', action='store_true')
    ap.add_argument('--gtsam-datasets', default=DEFAULT_GTSAM,
                    help='comma-separated dataset stems to run GTSAM on (default %s)' % DEFAULT_GTSAM)
    ap.add_argument('--gtsam-reps', type=int, default=0, help='default: --reps')
    ap.add_argument('--datasets', default=','.join([d for d, _ in DATASETS] + [SIMULATED[0]]))
    ap.add_argument('--out', default=os.path.join(ROOT, 'bench', 'results.md'))
    ap.add_argument('--isam17', metavar='BIN',
                    help='an iSAM 1.7 binary (e.g. built by build-isam17.sh): run it side by side for the incremental '
                         'rows instead of quoting the constants')
    args = ap.parse_args()
    reps = 1 if args.quick else args.reps
    gtsam_reps = args.gtsam_reps or reps
    use_gtsam = not (args.quick or args.no_gtsam)
    if use_gtsam and not os.path.exists(GTSAM_PY):
        log('no GTSAM python at %s: skipping GTSAM' % GTSAM_PY)
        use_gtsam = False
    use_g2o = use_gtsam and not args.no_g2o
    if use_g2o:
        chk = subprocess.run([GTSAM_PY, '-c', 'import g2opy'], capture_output=True)
        if chk.returncode != 0:
            log('g2opy not importable: skipping g2o')
            use_g2o = False
    gtsam_sets = set(x for x in args.gtsam_datasets.split(',') if x)
    wanted = [x for x in args.datasets.split(',') if x]

    load_before = uptime()
    started = datetime.datetime.now().astimezone()
    if not args.no_build:
        log('cargo build --release -p isam-cli')
        subprocess.run(['cargo', 'build', '--release', '-p', 'isam-cli'], cwd=ROOT, check=True)
    if not os.path.exists('/usr/bin/time'):
        raise SystemExit('/usr/bin/time missing: apt-get install -y time')

    rows = []      # main table
    anchors = []   # GTSAM / g2o detail
    solver_rows = []  # batch, optimizer time against optimizer time
    simulated_dir = tempfile.TemporaryDirectory()
    sets = [(name, method, os.path.join(ROOT, 'datasets', name + '.txt')) for name, method in DATASETS]
    if SIMULATED[0] in wanted:
        path = os.path.join(simulated_dir.name, SIMULATED[0] + '.txt')
        subprocess.run([ISAM_BIN] + SIMULATED[2] + ['--out', path], check=True, capture_output=True)
        sets.append((SIMULATED[0], SIMULATED[1], path))
    for name, method, path in sets:
        if name not in wanted:
            continue
        log('%s' % name)
        # Every run of this dataset, each tool and mode once per round (`interleaved`): the batch
        # runs side by side, then our incremental modes, iSAM 1.7 and GTSAM's incremental ones.
        gtsam_incremental = use_gtsam and name in gtsam_sets
        # batch GTSAM on every 3D dataset too (issue 14 compares batch GN against it there), and
        # ours at the same stopping rule as GTSAM's default (relativeErrorTol 1e-5; ours is 1e-6)
        gtsam_batch = use_gtsam and (name in gtsam_sets or name in THREE_D)
        ours_jobs = [('bat', ['--batch', '--method', method])]
        if gtsam_batch:
            ours_jobs.append(('bat_tol', ['--batch', '--method', method, '--relative-tolerance', GTSAM_RELATIVE_TOLERANCE]))
        ours_batch = len(ours_jobs)
        ours_jobs += [('inc', []), ('full', ['--full-back-substitution'])]
        ours_jobs += [('fast %d' % i, extra) for i, (_, extra) in enumerate(FAST_MODES)]
        ours_one = [(key, reps, lambda r, extra=extra: ours_once(path, extra, r)) for key, extra in ours_jobs]
        jobs = ours_one[:ours_batch]
        if gtsam_batch:
            jobs.append(('g_bat', gtsam_reps, lambda r: anchor_once('gtsam_bench.py', [path, '--mode', method], r)))
        if use_g2o and name in TWO_D:
            jobs.append(('g2o', gtsam_reps, lambda r: anchor_once('g2o_bench.py', [path, '--algo', method], r)))
        jobs += ours_one[ours_batch:]
        if args.isam17:
            jobs.append(('isam17', reps, lambda r: isam17_once(args.isam17, path, r)))
        if gtsam_incremental:
            jobs.append(('g_inc', gtsam_reps, lambda r: anchor_once('gtsam_bench.py', [path, '--mode', 'isam2'], r)))
            jobs.append(('g_nl', gtsam_reps, lambda r: anchor_once('gtsam_bench.py', [path, '--mode', 'nlisam'], r)))
        done = interleaved(jobs)
        ours = {key: summarize(done[key], 'total_seconds', 'rss_mb') for key, _ in ours_jobs}
        inc, full, bat = ours['inc'], ours['full'], ours['bat']
        fast = [(mode, ours['fast %d' % i]) for i, (mode, _) in enumerate(FAST_MODES)]
        g_inc, g_nl, g_bat, res = (summarize_anchor(done.get(key)) for key in ('g_inc', 'g_nl', 'g_bat', 'g2o'))
        for tool, mode, anchor in (('GTSAM ISAM2', 'incremental', g_inc), ('GTSAM NonlinearISAM', 'incremental', g_nl)):
            if anchor:
                anchors.append((name, tool, mode, anchor, inc))
        if g_bat:
            anchors.append((name, 'GTSAM batch ' + method.upper(), 'batch ' + method, g_bat, bat))
            solver_rows.append((name, 'GTSAM batch ' + method.upper(), g_bat, 'optimize_s', bat))
            solver_rows.append((name, 'GTSAM batch %s, ours at its tolerance %s' % (method.upper(), GTSAM_RELATIVE_TOLERANCE),
                                g_bat, 'optimize_s', ours['bat_tol']))
        if res:
            anchors.append((name, 'g2o batch ' + method.upper(), 'batch ' + method, res, bat))
            solver_rows.append((name, 'g2o batch ' + method.upper(), res, 'solve_s', bat))
        if args.isam17:
            isam17 = statistics.median(done['isam17']) if done['isam17'] else None
        else:
            isam17 = ISAM17_INCREMENTAL.get(name)
        rows.append((name, 'incremental', inc, isam17, g_inc, g_nl))
        rows.append((name, 'incremental, full back-substitution', full, isam17, None, None))
        for mode, res in fast:
            rows.append((name, mode, res, isam17, None, None))
        rows.append((name, 'batch ' + method, bat, ISAM17_BATCH.get((name, method)), g_bat, None))
    load_after = uptime()

    def gt(res):
        return res['median_s'] if res else None

    lines = []
    lines.append('| dataset | mode | ours s | iSAM 1.7 s | 1.7/ours | GTSAM s ¹ | GTSAM/ours | '
                 'GTSAM NonlinearISAM s | NLISAM/ours | chi2 ours | norm. chi2 ours | chi2 GTSAM ² | '
                 'nnz(R) | iters ³ | peak RSS ours MB |')
    lines.append('|' + '---|' * 15)
    for name, mode, s, ref, g, gnl in rows:
        gchi = (g.get('chi2_isam', g['chi2']) if g else None)
        lines.append('| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %d | %d | %.0f |' % (
            name, mode, fmt(s['median_s']), fmt(ref, '%.2f'), fmt(ratio(ref, s['median_s']), '%.2f'),
            fmt(gt(g)), fmt(ratio(gt(g), s['median_s']), '%.2f'),
            fmt(gt(gnl)), fmt(ratio(gt(gnl), s['median_s']), '%.2f'),
            fmt(s['chi2'], '%.6g'), fmt(s['normalized_chi2'], '%.4f'), fmt(gchi, '%.6g'),
            s['nnz_r'], s['iterations'], s['rss_mb']))
    table = '\n'.join(lines)

    alines = []
    if anchors:
        alines.append('| dataset | system | mode | median s | min–max s | ours s | system/ours | chi2 (own cost) | '
                      'chi2 (iSAM cost) | norm. chi2 (iSAM cost) | peak RSS MB | ours RSS MB |')
        alines.append('|' + '---|' * 12)
        for name, tool, mode, res, ours in anchors:
            alines.append('| %s | %s | %s | %s | %s–%s | %s | %s | %s | %s | %s | %.0f | %.0f |' % (
                name, tool, mode, fmt(res['median_s']), fmt(res['min_s']), fmt(res['max_s']),
                fmt(ours['median_s']), fmt(ratio(res['median_s'], ours['median_s']), '%.2f'),
                fmt(res['chi2'], '%.6g'), fmt(res.get('chi2_isam'), '%.6g'), fmt(res.get('chi2_isam_norm'), '%.4f'),
                res['peak_rss_mb'], ours['rss_mb']))
    atable = '\n'.join(alines)

    slines = []
    if solver_rows:
        slines.append('| dataset | system | its optimizer s | ours: optimizer_seconds | system/ours | its iterations | ours |')
        slines.append('|' + '---|' * 7)
        for name, tool, res, key, ours in solver_rows:
            theirs = statistics.median(r[key] for r in res['runs'])
            mine = statistics.median(r['optimizer_seconds'] for r in ours['runs'])
            slines.append('| %s | %s | %s | %s | %s | %s | %d |' % (
                name, tool, fmt(theirs), fmt(mine), fmt(ratio(theirs, mine), '%.2f'), res.get('iterations', '–'),
                ours['iterations']))
    stable = '\n'.join(slines)

    uname = subprocess.run(['uname', '-a'], capture_output=True, text=True).stdout.strip()
    nproc = subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()
    notes = [
        'Ours: median of %d run(s), interleaved with the other tools\' runs round by round, of `target/release/isam run FILE --stats s.json -q` (incremental: CLI defaults, '
        'full solution every step, batch step every 100, final batch step; batch: `--batch --method M`), the '
        'solver\'s total_seconds (file reading excluded). The default incremental run back-substitutes only the new '
        'variables\' rows on steps whose new rows are exactly as many as the new unknowns (odometry to a new pose, '
        'a first landmark sighting: the older variables\' least-squares values cannot move); "full back-substitution" '
        'is `--full-back-substitution`, all of R every step as iSAM 1.7 does (same solution up to rounding). Other '
        'steps back-substitute only the rows whose inputs changed (exact: the same solution as a full '
        'back-substitution). "threshold T" is `--propagation-threshold T`: a change below T is not passed on, so '
        'the estimate between batch steps is approximate (the final batch step solves fully; compare the chi2 '
        'columns); "reorder at fill x1.5" is `--reorder-fill 1.5 --reorder-every 0`, a batch step when nnz(R)/n '
        'has grown by 1.5 since the last one instead of every 100 steps; "reorder at work x3" is `--reorder-cost 3 '
        '--reorder-every 0`, a batch step when the mean work of the latest 20 steps (nonzeros of R the Givens '
        'updates and the back-substitution touched) exceeds 3 times that of the first 20 after the last batch '
        'step; "3 partial" is `--partial-reorders 3`: of every four reorderings the schedule asks for, three are '
        'partial (R reordered from the lowest row touched since the last one, without relinearizing) and one is a '
        'full batch step. manhattan10000 is `isam simulate %s` '
        '(not bundled; written to a temporary directory). Peak RSS = max "Maximum resident set size" of '
        '`/usr/bin/time -v` over the runs (whole process).' % (reps, ' '.join(SIMULATED[2][1:])),
        ('iSAM 1.7 incremental figures were run in this script (`--isam17 %s`, median of %d, its "Accumulated '
         'computation time"); its batch figures are CONSTANTS measured earlier on this kind of machine. ' % (args.isam17, reps)
         if args.isam17 else
         'iSAM 1.7 figures are CONSTANTS measured earlier on this kind of machine (Release build, medians of 3), '
         'not run by this script (`--isam17 BIN` runs a binary side by side). ') +
        'GTSAM (and g2o) run in this script, %s.'
        % ('%d fresh process(es) each, median of solve_s' % gtsam_reps if use_gtsam else 'skipped in this run'),
        '¹ GTSAM ISAM2 (default ISAM2Params, calculateEstimate every step) for incremental rows, GTSAM batch with '
        'the same method (default params) for batch rows; "–" = not run on this dataset.',
        '² GTSAM\'s result evaluated with iSAM\'s cost (chi2_isam of gtsam_bench.py), comparable with "chi2 ours".',
        '³ batch: optimizer iterations; incremental: batch steps (relinearize + reorder + refactor).',
        'Ratios > 1 mean ours is faster.',
    ]
    header = ['# isam benchmark results', '',
              '- date: %s' % started.strftime('%Y-%m-%d %H:%M:%S %Z'),
              '- machine: `%s`, nproc %s' % (uname, nproc),
              '- load before: `%s`' % load_before,
              '- load after: `%s`' % load_after,
              '- command: `bench/compare.py %s`' % ' '.join(sys.argv[1:]), '']
    body = header + ['## Ours vs iSAM 1.7 and GTSAM', '', table, ''] + ['- ' + n for n in notes] + ['']
    if anchors:
        body += ['## GTSAM / g2o runs', '', atable, '']
    if solver_rows:
        body += ['## Batch: optimizer time against optimizer time', '', stable, '',
                 '- Medians over the runs above. Ours: `optimizer_seconds` of `--stats` (ordering, linearizations, '
                 'factorizations, solves, cost evaluations; building the graph and the initial values excluded). '
                 'g2o: its `solve_s` (initialize_optimization + optimize, graph building excluded). GTSAM: its '
                 '`optimize_s` (the optimizer\'s optimize(), the Python loop building the graph excluded).', '']
    text = '\n'.join(body)
    print(text)
    with open(args.out, 'w') as f:
        f.write(text)
    log('written %s' % args.out)


if __name__ == '__main__':
    main()
