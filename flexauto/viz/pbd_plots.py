"""Figures of the task model and its reproduction, like the paper's Fig. 3 (matplotlib, Agg).

``model.png``: the demonstrations seen from every task frame with the Gaussians as 2σ
ellipses (Fig. 3b-c). ``traj.png``: for the new frame poses, each frame's regression in the
world (Fig. 3d), their product — the reproduction and its 2σ tube (Fig. 3e) — and the
reproduction over time.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from flexauto.pbd.frames import frames_from_poses
from flexauto.pbd.model import TaskModel
from flexauto.pbd.trajectory import TaskTrajectory

__all__ = ["plot_model", "plot_trajectory"]

_AX = "xyz"
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple")


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path


def _ellipse(ax: Axes, mu: np.ndarray, cov: np.ndarray, color: str, alpha: float) -> None:
    """A 2σ ellipse of a 2-D Gaussian."""
    w, v = np.linalg.eigh(cov)
    w = np.maximum(w, 0.0)
    angle = float(np.degrees(np.arctan2(v[1, 1], v[0, 1])))
    ax.add_patch(
        Ellipse(
            (float(mu[0]), float(mu[1])),
            4.0 * np.sqrt(w[1]),
            4.0 * np.sqrt(w[0]),
            angle=angle,
            facecolor=color,
            edgecolor=color,
            alpha=alpha,
        )
    )


def _plane(points: np.ndarray) -> tuple[int, int]:
    """The two coordinate axes with the largest spread of ``points (N, 3)``."""
    i, j = sorted(np.argsort(np.var(points, axis=0))[-2:])
    return int(i), int(j)


def plot_model(model: TaskModel, path: str | Path) -> Path:
    """Demonstrations and Gaussians in every frame; returns the PNG path."""
    P = len(model.frame_names)
    fig = Figure(figsize=(5.0 * P, 7.5), layout="constrained")
    axes = fig.subplots(2, P, squeeze=False)
    n_demo = len(model.demo_names)
    imp = model.importance()
    for j, name in enumerate(model.frame_names):
        X = model.data[j]  # (N, A) local points
        i0, i1 = _plane(X[:, 1:4])
        ax = axes[0, j]
        for d in np.array_split(np.arange(X.shape[0]), n_demo):
            ax.plot(X[d, 1 + i0], X[d, 1 + i1], color="tab:red", lw=0.8, alpha=0.7)
        for k in range(model.n_components):
            mu = model.gmm.means[j, k, [1 + i0, 1 + i1]]
            cov = model.gmm.covariances[j, k][np.ix_([1 + i0, 1 + i1], [1 + i0, 1 + i1])]
            _ellipse(ax, mu, cov, "tab:green", 0.15 + 0.6 * float(imp[k, j]))
        ax.set_title(f"frame '{name}': demonstrations and Gaussians (2σ)")
        ax.set_xlabel(f"{_AX[i0]} [m]")
        ax.set_ylabel(f"{_AX[i1]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax = axes[1, j]
        for c in range(3):
            for d in np.array_split(np.arange(X.shape[0]), n_demo):
                ax.plot(X[d, 0], X[d, 1 + c], color=_COLORS[c + 1], lw=0.6, alpha=0.6)
            for k in range(model.n_components):
                idx = [0, 1 + c]
                _ellipse(
                    ax,
                    model.gmm.means[j, k, idx],
                    model.gmm.covariances[j, k][np.ix_(idx, idx)],
                    _COLORS[c + 1],
                    0.25,
                )
        ax.set_xlabel("normalised time s")
        ax.set_ylabel(f"position in '{name}' [m] (x, y, z)")
    fig.suptitle(
        f"Task model: {model.n_components} Gaussians, {n_demo} demonstrations, "
        f"frames {list(model.frame_names)}"
    )
    return _save(fig, path)


def plot_trajectory(model: TaskModel, traj: TaskTrajectory, path: str | Path) -> Path:
    """Per-frame regressions, their product and the reproduction over time; the PNG path."""
    frames = frames_from_poses(traj.frames(), model.frame_names)
    s = (traj.t - traj.t[0]) / max(traj.duration, 1e-12)
    _, _, mu_w, sig_w = model.gmm.reproduce(frames, s)
    i0, i1 = _plane(traj.position)
    fig = Figure(figsize=(12.0, 7.0), layout="constrained")
    ax_w, ax_t = fig.subplots(1, 2)
    step = max(1, len(traj) // 40)
    for j, name in enumerate(model.frame_names):
        c = _COLORS[(j + 1) % len(_COLORS)]
        for k in range(0, len(traj), step):
            cov = sig_w[j, k][np.ix_([i0, i1], [i0, i1])]
            _ellipse(ax_w, mu_w[j, k, [i0, i1]], cov, c, 0.05)
        ax_w.plot(mu_w[j, :, i0], mu_w[j, :, i1], color=c, lw=1, label=f"GMR in '{name}'")
        b = frames[j].b
        ax_w.plot(b[i0], b[i1], marker="s", color=c, ms=8)
    for k in range(0, len(traj), step):
        cov = traj.covariance[k][np.ix_([i0, i1], [i0, i1])]
        _ellipse(ax_w, traj.position[k, [i0, i1]], cov, "gold", 0.5)
    ax_w.plot(traj.position[:, i0], traj.position[:, i1], color="k", lw=2, label="reproduction")
    ax_w.set_xlabel(f"world {_AX[i0]} [m]")
    ax_w.set_ylabel(f"world {_AX[i1]} [m]")
    ax_w.set_aspect("equal", adjustable="datalim")
    ax_w.legend(loc="best", fontsize=8)
    ax_w.set_title("product of the frames' Gaussians (tube: 2σ)")
    for ci in range(3):
        sd = np.sqrt(np.maximum(traj.covariance[:, ci, ci], 0.0))
        ax_t.plot(traj.t, traj.position[:, ci], color=_COLORS[ci + 1], label=_AX[ci])
        ax_t.fill_between(
            traj.t,
            traj.position[:, ci] - 2 * sd,
            traj.position[:, ci] + 2 * sd,
            color=_COLORS[ci + 1],
            alpha=0.2,
        )
    for name, v in traj.extras.items():
        ax_t.plot(traj.t, 0.1 * v, "k--", label=f"{name} (x0.1)")
    ax_t.set_xlabel("t [s]")
    ax_t.set_ylabel("position [m]")
    ax_t.legend(loc="best", fontsize=8)
    ax_t.set_title("reproduction over time (2σ)")
    return _save(fig, path)
