import numpy as np
import pytest
from matplotlib.figure import Figure

import isam
from isam import plot


@pytest.fixture(scope="module")
def result():
    text = "".join(
        f"ODOMETRY {i} {i + 1} 1 0 {0.3 if i % 5 == 4 else 0.0} 10 0 0 10 0 20\n" + f"LANDMARK {i + 1} {i % 3} 1 1 10 0 10\n"
        for i in range(20)
    )
    return isam.run(isam.loads(text, name="loop.txt"), reorder_every=5)


def test_trajectory(result, tmp_path):
    fig = plot.trajectory(result)
    assert isinstance(fig, Figure)
    fig.savefig(tmp_path / "t.png")
    covs = result.solver.marginal_covariances([isam.X(i) for i in range(21)])
    fig = plot.trajectory(result.poses(), result.landmarks(), covariances=[covs[isam.X(i)] for i in range(21)], title="t")
    assert len(fig.axes[0].patches) == 21
    fig = plot.trajectory(result.solver, covariances={0: covs[isam.X(0)], 5: covs[isam.X(5)]})
    assert len(fig.axes[0].patches) == 2
    with pytest.raises(ValueError):
        plot.trajectory(np.zeros((3, 4)))
    with pytest.raises(ValueError):
        plot.trajectory(result.poses(), np.zeros((3, 5)))


def test_covariance_ellipses():
    fig = Figure()
    ax = fig.add_subplot()
    plot.covariance_ellipses(ax, [[0, 0], [1, 1]], [np.eye(2), np.diag([4.0, 1.0])], nsigma=1.0)
    assert len(ax.patches) == 2 and ax.patches[1].width == pytest.approx(4.0)
    with pytest.raises(ValueError):
        plot.covariance_ellipses(ax, [[0, 0]], [np.eye(2), np.eye(2)])


def test_sparsity(result, tmp_path):
    for src in (result, result.solver, result.solver.r_nonzeros()):
        fig = plot.sparsity(src)
        assert isinstance(fig, Figure)
    fig = plot.sparsity(result.solver, blocks=True)
    assert "blocks" in fig.axes[0].get_title()
    b = isam.run(isam.load(__import__("pathlib").Path(__file__).resolve().parents[3] / "datasets" / "sphere400.txt"), batch=True)
    assert b.solver is None
    fig = plot.sparsity(result.solver, title="R")
    fig.savefig(tmp_path / "s.png")


def test_step_times_and_givens(result):
    fig = plot.step_times(result)
    assert isinstance(fig, Figure)
    assert isinstance(plot.step_times(result.per_step, log=False), Figure)
    s = isam.Isam()
    s.add_variable(isam.X(0), isam.Pose2())
    s.add_factor(isam.PriorFactor(isam.X(0), isam.Pose2(), isam.Gaussian.unit(3)))
    rows = [s.update()]
    assert isinstance(plot.step_times(rows), Figure)
    assert isinstance(plot.givens_per_step(result), Figure)
    existing = Figure().add_subplot()
    assert plot.givens_per_step(rows, ax=existing) is existing.get_figure()
