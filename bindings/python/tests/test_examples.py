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
