import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import isam

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
STATS_KEYS = {
    "dataset", "mode", "method", "poses", "landmarks", "factors", "variables", "measurement_rows", "chi2",
    "normalized_chi2", "initial_chi2", "nnz_r", "iterations", "converged", "total_seconds", "steps",
    "batch_steps", "givens_rotations", "partial_solves", "max_step_seconds", "read_seconds", "phase_seconds",
    "unknowns", "skipped_records", "repaired_records",
    "incremental_method", "rejected_steps", "rejected_relinearizations", "ill_scaled_solves", "initialization_seconds",
    "solved_rows", "optimizer_seconds", "two_thread_factorizations", "partial_reorders",
}


def test_load(datasets):
    d = isam.load(datasets / "manhattanOlson3500.txt")
    assert d.name == "manhattanOlson3500" and d.format == "isam" and d.dimension == 2
    assert d.num_poses == 3500 and d.num_landmarks == 0
    assert d.num_entries == len(d) == 5599  # 5598 measurements + the gauge prior
    steps = d.steps()
    assert len(steps) == d.num_steps == 3500 and steps[0][0] == 0 and steps[-1][1] == len(d)
    entries = d.entries()
    assert entries[0] == (0, "Prior", [isam.X(0)])
    assert entries[1][0] == 1 and entries[1][1] == "BetweenPose2"
    factors = d.factors()
    assert len(factors) == len(d)
    assert isinstance(factors[0], isam.PriorFactor) and isinstance(factors[1], isam.BetweenFactorPose2)
    init = d.initial_values()
    assert len(init) == 3500 and isinstance(init[isam.X(10)], isam.Pose2)
    assert d.vertices() == {} and not d.reordered
    assert "manhattanOlson3500" in repr(d)
    v = isam.load(str(datasets / "victoriaPark.txt"), format="isam")
    assert v.num_landmarks > 0 and isinstance(v.factors()[2], (isam.PosePoint2Factor, isam.BetweenFactorPose2))
    s = isam.load(datasets / "sphere400.txt")
    assert s.dimension == 3 and isinstance(s.factors()[1], isam.BetweenFactorPose3)


def test_loads_and_parse_errors(small_isam_text, tmp_path):
    d = isam.loads(small_isam_text, name="square.txt")
    assert d.num_poses == 4 and d.num_landmarks == 1 and d.name == "square"
    with pytest.raises(isam.ParseError) as e:
        isam.loads("ODOMETRY 0 1 1 0 0 10 0 0 10 0\n", name="bad.txt")
    assert e.value.file == "bad.txt" and e.value.line == 1 and e.value.message
    bad = tmp_path / "bad.txt"
    bad.write_text(small_isam_text + "ODOMETRY 3 4 1 0 zero 10 0 0 10 0 20\n")
    with pytest.raises(isam.ParseError) as e:
        isam.load(bad)
    assert e.value.file == str(bad) and e.value.line == 7
    assert isinstance(e.value, isam.IsamError)
    with pytest.raises(isam.ParseError) as e:
        isam.loads("FOO 1 2 3\n")
    assert e.value.line == 1
    with pytest.raises(isam.ParseError):
        isam.loads("")
    with pytest.raises(isam.FileError) as e:
        isam.load(tmp_path / "missing.txt")
    assert e.value.path.endswith("missing.txt")
    with pytest.raises(isam.InvalidParameterError):
        isam.load(bad, format="xml")
    with pytest.raises(TypeError):
        isam.load(3)


def test_run_incremental_matches_cli_stats(datasets, tmp_path):
    r = isam.run(datasets / "manhattanOlson3500.txt")
    s = r.stats
    assert set(s) == STATS_KEYS
    assert set(s["phase_seconds"]) == {"linearize", "givens", "ordering", "factor", "solve"}
    assert s["mode"] == "incremental" == r.mode and s["method"] == "isam"
    assert s["poses"] == 3500 and s["steps"] == 3500
    assert s["normalized_chi2"] == pytest.approx(1.0375, abs=2e-3)
    poses = r.poses()
    assert poses.shape == (3500, 3) and r.landmarks().shape == (0, 2)
    np.testing.assert_allclose(poses[0], [0, 0, 0], atol=1e-6)
    per = r.per_step
    assert len(per["seconds_total"]) == 3501 and per["batch"][-1] and per["batch"].dtype == bool
    assert int(per["givens_rotations"].sum()) == s["givens_rotations"]
    assert r.solver is not None and r.solver.nnz_r == s["nnz_r"]
    assert r.batch_stats is None and r.dimension == 2
    assert set(r.estimate()) == {isam.X(i) for i in range(3500)}
    assert "RunResult(" in repr(r)
    cli = os.path.join(ROOT, "target", "release", "isam")
    if os.path.exists(cli):
        out = tmp_path / "stats.json"
        subprocess.run([cli, "run", str(datasets / "manhattanOlson3500.txt"), "--stats", str(out)], check=True, capture_output=True)
        cs = json.loads(out.read_text())
        assert set(cs) == STATS_KEYS
        for k in ("poses", "factors", "variables", "unknowns", "measurement_rows", "nnz_r", "steps", "batch_steps", "givens_rotations"):
            assert cs[k] == s[k], k
        assert cs["chi2"] == pytest.approx(s["chi2"], rel=1e-9)


def test_run_params_and_batch(datasets, small_isam_text):
    path = datasets / "manhattanOlson3500.txt"
    d = isam.load(path)
    r = isam.run(d, reorder_every=0, final_batch=False, solve_every=10)
    assert r.stats["batch_steps"] == 0 and len(r.per_step["step"]) == 3500
    b = isam.run(d, batch=True, method="lm", max_iterations=30)
    assert b.mode == "batch" and b.stats["method"] == "lm" and b.solver is None
    assert b.batch_stats is not None and b.batch_stats["iterations"] <= 30
    # a batch run says where its time went too (no Givens phase), within the optimizer's time
    phases = b.stats["phase_seconds"]
    assert phases["givens"] == 0 and min(phases["linearize"], phases["ordering"], phases["factor"], phases["solve"]) > 0
    assert sum(phases.values()) <= b.stats["optimizer_seconds"]
    assert b.stats["normalized_chi2"] == pytest.approx(1.0375, abs=2e-3)
    assert b.poses().shape == (3500, 3) and len(b.per_step["step"]) == 0
    sq = isam.run(isam.loads(small_isam_text, name="square.txt"))
    assert sq.landmarks().shape == (1, 2)
    s3 = isam.run(datasets / "sphere400.txt")
    assert s3.poses().shape == (400, 7) and s3.dimension == 3
    np.testing.assert_allclose(np.linalg.norm(s3.poses()[:, 3:], axis=1), 1.0)
    with pytest.raises(TypeError, match="'max_iterations'"):
        isam.run(d, max_iterations=3)  # a batch parameter in an incremental run
    with pytest.raises(TypeError, match="'reorder_every'"):
        isam.run(d, batch=True, reorder_every=3)
    with pytest.raises(isam.InvalidParameterError):
        isam.run(d, method="lm")
    with pytest.raises(isam.InvalidParameterError):
        isam.run(d, batch=True, method="bfgs")
    with pytest.raises(isam.InvalidParameterError) as e:
        isam.run(d, solve_every=0)
    assert e.value.name == "solve_every"
    with pytest.raises(TypeError):
        isam.run(42)
    with pytest.raises(isam.FileError):
        isam.run("/nonexistent/file.txt")


def test_run_releases_the_gil(datasets):
    d = isam.load(datasets / "manhattanOlson3500.txt")
    counter = [0]
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            counter[0] += 1
            time.sleep(0.001)

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.01)
        before = counter[0]
        t0 = time.perf_counter()
        isam.run(d)
        elapsed = time.perf_counter() - t0
        during = counter[0] - before
    finally:
        stop.set()
        t.join()
    # with the GIL held the spinner could not run at all during the call
    assert during > 0.2 * elapsed / 0.0012, (during, elapsed)


def test_step_by_step_equals_run(datasets):
    path = datasets / "manhattanOlson3500.txt"
    d = isam.load(path)
    factors, steps = d.factors(), d.steps()[:300]
    s = isam.Isam(final_batch=False)
    for start, end in steps:
        for f in factors[start:end]:
            for k in f.keys:
                if k not in s.keys():
                    if isinstance(f, isam.PriorFactor):
                        s.add_variable(k, f.measured)
                    else:
                        s.add_variable(k, s.estimate_of(f.keys[0]) * f.measured)
            s.add_factor(f)
        s.update()
    last_line = d.entries()[steps[-1][1] - 1][0]
    text = "".join(path.read_text().splitlines(True)[:last_line])
    ref = isam.run(isam.loads(text, name="prefix.txt"), final_batch=False)
    np.testing.assert_allclose(s.poses(), ref.poses(), atol=1e-12)
    assert s.steps == 300 and s.chi2() == pytest.approx(ref.stats["chi2"], rel=1e-12)


def test_full_back_substitution_gives_the_same_solution(datasets):
    d = isam.load(datasets / "cityTrees10000.txt")
    default = isam.run(d, final_batch=False)
    full = isam.run(d, final_batch=False, full_back_substitution=True)
    rows = default.per_step["solved_rows"]
    full_rows = full.per_step["solved_rows"]
    # the default solves only the new variables' rows on most steps; the full one every row
    assert (rows < full_rows).sum() > 5000 and (rows <= full_rows).all()
    assert np.abs(default.poses() - full.poses()).max() < 1e-8
    assert default.stats["chi2"] == pytest.approx(full.stats["chi2"], rel=1e-10)
    assert default.solver.partial_solves == default.stats["partial_solves"] == (rows < full_rows).sum()
    assert full.solver.partial_solves == 0
    assert default.stats["solved_rows"] == rows.sum() and full.stats["solved_rows"] == full_rows.sum()


def test_reordering_when_the_work_has_grown(datasets):
    d = isam.load(datasets / "manhattanOlson3500.txt")
    fixed = isam.run(d)
    by_work = isam.run(d, reorder_every=0, reorder_cost_factor=3.0)
    work, batch = by_work.per_step["work"], by_work.per_step["batch"]
    # every incremental step works on R, a batch step reports none
    assert (work[~batch] > 0).all() and (work[batch] == 0).all()
    steps = np.flatnonzero(batch[:-1])  # the last is the final batch step
    assert 5 < len(steps) < 100 and (steps % 100 != 0).any()
    # each batch step after the first: the latest 20 steps' work above 3x the first 20 after the last
    for previous, step in zip(steps, steps[1:]):
        assert step - previous > 20
        assert work[step - 20:step].sum() > 3.0 * work[previous + 1:previous + 21].sum()
    assert by_work.stats["chi2"] == pytest.approx(fixed.stats["chi2"], rel=5e-4)
    with pytest.raises(isam.InvalidParameterError) as e:
        isam.Isam(reorder_cost_factor=1.0)
    assert e.value.name == "reorder_cost_factor"


def test_propagation_threshold_solves_fewer_rows_close_to_the_exact_solution(datasets):
    d = isam.load(datasets / "manhattanOlson3500.txt")
    exact = isam.run(d, final_batch=False)
    approximate = isam.run(d, final_batch=False, propagation_threshold=1e-4)
    assert approximate.stats["solved_rows"] < 0.8 * exact.stats["solved_rows"]
    # each row solved against inputs within the threshold of current: a small multiple of it
    assert np.abs(approximate.poses() - exact.poses()).max() < 1e-2
    with pytest.raises(isam.InvalidParameterError) as e:
        isam.Isam(propagation_threshold=-1.0)
    assert e.value.name == "propagation_threshold"


def test_partial_reorders_replace_batch_steps_with_the_same_result(datasets):
    d = isam.load(datasets / "manhattanOlson3500.txt")
    schedule = dict(reorder_every=0, reorder_fill_factor=1.5)
    full = isam.run(d, **schedule)
    partial = isam.run(d, partial_reorders=3, **schedule)
    assert partial.stats["partial_reorders"] > 0 and full.stats["partial_reorders"] == 0
    assert partial.stats["batch_steps"] < full.stats["batch_steps"]
    assert abs(partial.stats["normalized_chi2"] - full.stats["normalized_chi2"]) <= 5e-4 * full.stats["normalized_chi2"]
    with pytest.raises(isam.InvalidParameterError) as e:
        isam.Isam(partial_reorders=-1)
    assert e.value.name == "partial_reorders"


def _loop_text():
    # a small loop: 40 poses on a circle with 12 landmarks seen from each pose, noise-free
    import math
    lines, poses = [], []
    for i in range(40):
        a = 2 * math.pi * i / 40
        poses.append((10 * math.cos(a), 10 * math.sin(a), a + math.pi / 2))
    marks = [(14 * math.cos(2 * math.pi * j / 12), 14 * math.sin(2 * math.pi * j / 12)) for j in range(12)]
    for i, (x, y, t) in enumerate(poses):
        if i > 0:
            px, py, pt = poses[i - 1]
            dx, dy = x - px, y - py
            c, s = math.cos(pt), math.sin(pt)
            lines.append(f"ODOMETRY {i-1} {i} {c*dx+s*dy} {-s*dx+c*dy} {t-pt} 20 0 0 20 0 50")
        for j, (mx, my) in enumerate(marks):
            dx, dy = mx - x, my - y
            if dx * dx + dy * dy < 100:
                c, s = math.cos(t), math.sin(t)
                lines.append(f"LANDMARK {i} {100+j} {c*dx+s*dy} {-s*dx+c*dy} 10 0 10")
    return "\n".join(lines) + "\n"


def test_run_associate_and_stream_agree(tmp_path):
    path = tmp_path / "loop.txt"
    path.write_text(_loop_text())
    known = isam.run(str(path))
    result = isam.run(str(path), associate="ml")
    s = result.stats
    assert s["association_agreement"] > 0.99, s
    assert s["landmarks"] == known.stats["landmarks"]
    assert result.associations() is not None and known.associations() is None
    stream = isam.Stream(associate="ml", covariance=True)
    decisions = []
    for line in path.read_text().splitlines():
        for step in stream.push(line):
            assert step["covariance"].shape == (3, 3)
            decisions.extend(step["associations"])
    last, summary = stream.finish()
    if last is not None:
        decisions.extend(last["associations"])
    assert [d[1:] for d in decisions] == [d[1:] for d in result.associations()]
    assert summary["landmarks"] == s["landmarks"]
    with pytest.raises(isam.InvalidParameterError):
        isam.run(str(path), associate="xx")
    with pytest.raises(isam.IsamError):
        stream.push("ODOMETRY 0 1 1 0 0 1 0 0 1 0 1")


def test_threads_change_speed_not_results(datasets):
    # sphere2500's factorizations are large enough to split over two threads (module sparse::split)
    before = isam.threads()
    try:
        results = []
        for n in (1, 2):
            isam.set_threads(n)
            assert isam.threads() == n
            r = isam.run(datasets / "sphere2500.txt", batch=True, max_iterations=3)
            results.append((r.stats["chi2"], r.stats["iterations"]))
            # the factorizations split on two threads (each is above the 4e6-flop threshold), none on one
            splits = r.stats["two_thread_factorizations"]
            assert (splits >= r.stats["iterations"]) if n == 2 else (splits == 0), r.stats
        assert results[0] == results[1]
        for bad in (0, 3, -1):
            with pytest.raises(ValueError, match="1 or 2"):
                isam.set_threads(bad)
    finally:
        isam.set_threads(before)


def test_a_bad_isam_threads_is_named_at_import():
    env = dict(os.environ, ISAM_THREADS="abc")
    p = subprocess.run([sys.executable, "-W", "always", "-c", "import isam; print(isam.threads())"], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "ISAM_THREADS must be a positive integer" in p.stderr and "'abc'" in p.stderr
    assert p.stdout.strip() in ("1", "2")
