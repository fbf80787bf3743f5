"""The Python examples in examples/ run (with plots into a temporary directory)."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
EXAMPLES = os.path.join(ROOT, "examples")


@pytest.mark.parametrize("script", ["pose_graph.py", "landmarks.py"])
def test_example_runs(script, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, os.path.join(EXAMPLES, script), "--plot", str(tmp_path / "fig")],
        capture_output=True, text=True, env=env, timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    pngs = [p for p in os.listdir(tmp_path) if p.endswith(".png")]
    assert len(pngs) >= 2, r.stdout


def test_landmarks_step_by_step(tmp_path):
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, "landmarks.py"), "--steps", "300"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "300 steps" in r.stdout


def test_associate_example(tmp_path):
    # the Python online object and isam.run(associate=) on a simulated loop written by the CLI
    cli = os.path.join(ROOT, "target", "release", "isam")
    data = tmp_path / "loop.txt"
    if os.path.exists(cli):
        subprocess.run([cli, "simulate", "loop", "-q", "--poses", "150", "--landmarks", "80", "--seed", "3", "--out", str(data)], check=True)
    else:
        pytest.skip("target/release/isam not built")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for extra in ([], ["--stream"]):
        r = subprocess.run(
            [sys.executable, os.path.join(EXAMPLES, "associate.py"), "--dataset", str(data), "--plot", str(tmp_path / "a"), *extra],
            capture_output=True, text=True, env=env, timeout=600,
        )
        assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "a_association.png").exists()


SIDE_BY_SIDE = os.path.join(EXAMPLES, "gtsam_side_by_side")
# (script, max pose difference, max covariance difference relative to the largest entry) against GTSAM
PROGRAMS = [("pose_graph_steps.py", 1e-4, 1e-4), ("manhattan.py", 0.05, 0.01), ("gps_3d.py", 1e-5, 1e-3)]


def _run(script, out, *extra):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, script, "--out", str(out), *extra], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


@pytest.mark.parametrize("script", [p for p, _, _ in PROGRAMS])
def test_issue16_programs_run(script, tmp_path):
    extra = ["--plot", str(tmp_path / "map.png")] if script == "manhattan.py" else []
    _run(os.path.join(EXAMPLES, script), tmp_path / "ours.npz", *extra)
    import numpy as np

    data = np.load(tmp_path / "ours.npz")
    assert np.all(np.isfinite(data["poses"])) and np.all(np.isfinite(data["covariances"]))


@pytest.mark.parametrize("script, pose_tol, cov_tol", PROGRAMS)
def test_issue16_programs_agree_with_gtsam(script, pose_tol, cov_tol, tmp_path):
    pytest.importorskip("gtsam")
    import numpy as np

    _run(os.path.join(EXAMPLES, script), tmp_path / "ours.npz")
    _run(os.path.join(SIDE_BY_SIDE, script), tmp_path / "gtsam.npz")
    ours, theirs = np.load(tmp_path / "ours.npz"), np.load(tmp_path / "gtsam.npz")
    d = ours["poses"] - theirs["poses"]
    if d.ndim == 2:  # Pose2 rows x y theta: compare angles wrapped
        d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d).max() <= pose_tol
    cov = theirs["covariances"]
    if cov.shape[-1] == 6:  # GTSAM's Pose3 tangent order [omega; v] to ours [v; omega]
        order = [3, 4, 5, 0, 1, 2]
        cov = cov[:, order][:, :, order]
    assert np.abs(ours["covariances"] - cov).max() <= cov_tol * np.abs(cov).max()
