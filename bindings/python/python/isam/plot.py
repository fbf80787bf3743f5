"""Plots with matplotlib; every function returns the ``matplotlib.figure.Figure``.

Figures are built with ``matplotlib.figure.Figure`` (no pyplot state, any backend works); save them
with ``fig.savefig(path)``. Pass ``ax=`` to draw into an existing axes instead (its figure is returned).

- :func:`trajectory`: poses (and landmarks), optionally covariance ellipses.
- :func:`covariance_ellipses`: n-sigma ellipses of 2x2 covariances into an axes.
- :func:`sparsity`: the nonzero pattern of the square-root information matrix R (paper Fig. 5b/c).
- :func:`step_times`: seconds per step (paper Fig. 6), batch steps marked.
- :func:`givens_per_step`: Givens rotations per step (paper Fig. 4).
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

try:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.patches import Ellipse
except ImportError as _err:  # pragma: no cover - exercised only without matplotlib
    raise ImportError("isam.plot needs matplotlib: pip install 'isam[plot]'") from _err

__all__ = ["trajectory", "covariance_ellipses", "sparsity", "step_times", "givens_per_step"]


def _axes(ax: Optional[Axes], figsize: Tuple[float, float] = (6.0, 6.0)) -> Tuple[Figure, Axes]:
    if ax is not None:
        fig = ax.get_figure()
        assert fig is not None
        return fig, ax  # type: ignore[return-value]
    fig = Figure(figsize=figsize)
    return fig, fig.add_subplot()


def _arrays(source: Any, landmarks: Any) -> Tuple[np.ndarray, np.ndarray]:
    if hasattr(source, "poses"):
        poses = np.asarray(source.poses(), dtype=float)
        if landmarks is None and hasattr(source, "landmarks"):
            landmarks = source.landmarks()
    else:
        poses = np.asarray(source, dtype=float)
    if poses.ndim != 2 or poses.shape[1] not in (3, 7):
        raise ValueError(f"poses must be an (N, 3) or (N, 7) array, got shape {poses.shape}")
    lm = np.zeros((0, 2)) if landmarks is None else np.asarray(landmarks, dtype=float)
    if lm.size and (lm.ndim != 2 or lm.shape[1] not in (2, 3)):
        raise ValueError(f"landmarks must be an (M, 2) or (M, 3) array, got shape {lm.shape}")
    return poses, lm


def covariance_ellipses(
    ax: Axes,
    centers: Any,
    covariances: Sequence[Any],
    *,
    nsigma: float = 3.0,
    **style: Any,
) -> Axes:
    """Draw the ``nsigma`` ellipse of each 2x2 covariance (the x-y block of a pose's) at its center."""
    centers = np.asarray(centers, dtype=float).reshape(-1, 2)
    if len(centers) != len(covariances):
        raise ValueError(f"{len(centers)} centers but {len(covariances)} covariances")
    style = {"fill": False, "color": "tab:red", "linewidth": 0.8, **style}
    for c, cov in zip(centers, covariances):
        cov = np.asarray(cov, dtype=float)[:2, :2]
        vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
        vals = np.clip(vals, 0.0, None)
        angle = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
        width, height = 2.0 * nsigma * np.sqrt(vals[1]), 2.0 * nsigma * np.sqrt(vals[0])
        ax.add_patch(Ellipse((float(c[0]), float(c[1])), width, height, angle=angle, **style))
    return ax


def trajectory(
    source: Any,
    landmarks: Any = None,
    *,
    covariances: Optional[Union[Mapping[int, Any], Sequence[Any]]] = None,
    nsigma: float = 3.0,
    ax: Optional[Axes] = None,
    title: Optional[str] = None,
) -> Figure:
    """The trajectory (x-y of every pose, in pose-id order) and landmarks.

    ``source``: anything with ``poses()`` (``RunResult``, ``Isam``, ``BatchResult``; its
    ``landmarks()`` are drawn too) or an (N, 3) / (N, 7) array. ``covariances``: 2x2 (or larger,
    the x-y block is used) covariances drawn as ``nsigma`` ellipses, either a sequence aligned with
    the poses or a dict pose index (row of ``poses``) -> covariance. Pose2 marginals are in the
    body frame (the solver's tangent space); their x-y block is rotated by theta into the world.
    """
    poses, lm = _arrays(source, landmarks)
    fig, ax = _axes(ax)

    def world(i: int, cov: Any) -> np.ndarray:
        # Pose2 marginals are in the body frame (tangent x, y, theta): rotate the x-y block by theta.
        c = np.asarray(cov, dtype=float)[:2, :2]
        if poses.shape[1] == 3:
            t = poses[i, 2]
            r = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
            c = r @ c @ r.T
        return c

    ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:blue", linewidth=0.8, label="poses")
    if lm.size:
        ax.plot(lm[:, 0], lm[:, 1], "+", color="tab:green", markersize=4, label="landmarks")
    if covariances is not None:
        if isinstance(covariances, Mapping):
            idx = sorted(covariances)
            covariance_ellipses(ax, poses[idx, :2], [world(i, covariances[i]) for i in idx], nsigma=nsigma)
        else:
            covs = [world(i, c) for i, c in enumerate(covariances)]
            covariance_ellipses(ax, poses[: len(covs), :2], covs, nsigma=nsigma)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.legend(loc="best")
    if title:
        ax.set_title(title)
    return fig


def sparsity(
    source: Any,
    *,
    blocks: bool = False,
    markersize: Optional[float] = None,
    ax: Optional[Axes] = None,
    title: Optional[str] = None,
) -> Figure:
    """The nonzero pattern of R (paper Fig. 5b/c): ``source`` has ``r_nonzeros()`` (``Isam``,
    ``BatchResult``, ``RunResult.solver``) or is a ``(rows, cols)`` pair. ``blocks=True`` plots the
    block pattern (one dot per variable block) instead of scalar entries."""
    if hasattr(source, "solver") and source.solver is not None and not hasattr(source, "r_nonzeros"):
        source = source.solver
    if hasattr(source, "r_nonzeros"):
        rows, cols = source.r_block_pattern() if blocks else source.r_nonzeros()
    else:
        rows, cols = source
    rows, cols = np.asarray(rows), np.asarray(cols)
    fig, ax = _axes(ax)
    n = int(max(rows.max(initial=-1), cols.max(initial=-1)) + 1)
    if markersize is None:
        markersize = max(0.05, min(2.0, 300.0 / max(n, 1)))
    ax.plot(cols, rows, "s", markersize=markersize, color="black", linestyle="none")
    ax.set_xlim(-0.5, n - 0.5)
    ax.set_ylim(n - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_title(title or f"R: {n}x{n}, {len(rows)} nonzero {'blocks' if blocks else 'entries'}")
    return fig


def _per_step(per_step: Any) -> Mapping[str, np.ndarray]:
    if hasattr(per_step, "per_step"):
        per_step = per_step.per_step
    if isinstance(per_step, Mapping):
        return {k: np.asarray(v) for k, v in per_step.items()}
    rows = list(per_step)
    keys = rows[0].keys() if rows else []
    return {k: np.asarray([r[k] for r in rows]) for k in keys}


def step_times(per_step: Any, *, ax: Optional[Axes] = None, title: Optional[str] = None, log: bool = True) -> Figure:
    """Seconds per step (paper Fig. 6): ``per_step`` is a ``RunResult``, its ``per_step`` dict of
    arrays, or a list of ``Isam.update()`` dicts. Batch steps are marked in red."""
    d = _per_step(per_step)
    t = d.get("seconds_total", np.zeros(0))
    fig, ax = _axes(ax, (8.0, 4.0))
    steps = np.arange(len(t))
    ax.plot(steps, t, ".", markersize=2, color="tab:blue", label="incremental step")
    if "batch" in d and len(t):
        b = d["batch"].astype(bool)
        ax.plot(steps[b], t[b], "o", markersize=3, color="tab:red", label="batch step")
    if log and len(t) and np.all(t[t > 0] > 0) and np.any(t > 0):
        ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("seconds")
    ax.legend(loc="best")
    ax.set_title(title or f"time per step (total {float(np.sum(t)):.3f} s)")
    return fig


def givens_per_step(per_step: Any, *, ax: Optional[Axes] = None, title: Optional[str] = None) -> Figure:
    """Givens rotations per step (paper Fig. 4)."""
    d = _per_step(per_step)
    g = d.get("givens_rotations", np.zeros(0))
    fig, ax = _axes(ax, (8.0, 4.0))
    ax.plot(np.arange(len(g)), g, ".", markersize=2, color="tab:blue")
    ax.set_xlabel("step")
    ax.set_ylabel("Givens rotations")
    ax.set_title(title or f"Givens rotations per step (total {int(np.sum(g))})")
    return fig
