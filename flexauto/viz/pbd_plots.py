"""Figures of the task model and its reproduction, like the paper's Fig. 3 (matplotlib, Agg).

``model.png``: one panel per task frame with the demonstrations seen from it, the Gaussians
as 2σ ellipses and the reproduction for the demonstrated frames (Fig. 3b-c), plus a world
panel. ``traj.png``: for the new frame poses, the demonstrations mapped to each new frame,
each frame's regression (Fig. 3d), their product — the mean and its 2σ tube (Fig. 3e) — and
the reproduction over time.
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

from flexauto.geometry import SE3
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


def _frame_axes(ax: Axes, pose: SE3, i0: int, i1: int, color: str, size: float) -> None:
    """A frame's origin and its x (solid) and y (dotted) axes, projected on the plane."""
    o = pose.translation
    ax.plot(o[i0], o[i1], marker="s", color=color, ms=7, mec="k", zorder=5)
    for col, ls in ((0, "-"), (1, ":")):
        e = pose.rotation[:, col] * size
        ax.plot([o[i0], o[i0] + e[i0]], [o[i1], o[i1] + e[i1]], color=color, ls=ls, lw=1.5)


def _demo_poses(model: TaskModel) -> dict[str, dict[str, SE3]]:
    """Frames of each training demonstration as recorded in the model report."""
    raw = model.report.get("demo_frames", {})
    return {d: {n: SE3.from_pos_quat(v[:3], v[3:]) for n, v in fr.items()} for d, fr in raw.items()}


def plot_model(model: TaskModel, path: str | Path) -> Path:
    """Demonstrations, Gaussians and reproductions in every frame and the world (Fig. 3).

    One panel per task frame (the demonstrations seen from it, the Gaussians as 2σ ellipses,
    shaded by how much the frame matters, and the model's reproduction for each
    demonstration's own frames) plus a world panel (demonstrations, reproductions, frames).
    """
    P = len(model.frame_names)
    fig = Figure(figsize=(4.6 * (P + 1), 5.0), layout="constrained")
    axes = fig.subplots(1, P + 1, squeeze=False)[0]
    frames_by_demo = _demo_poses(model)
    s = np.linspace(0.0, 1.0, 120)
    repro: dict[str, np.ndarray] = {}  # world positions per demonstration  (T, 3)
    for name, poses in frames_by_demo.items():
        mu = model.gmm.reproduce(frames_from_poses(poses, model.frame_names), s)[0]
        repro[name] = mu[:, :3]
    imp = model.importance()
    for j in range(P):
        _frame_panel(axes[j], model, j, imp, frames_by_demo, repro)
    _world_panel(axes[P], model, frames_by_demo, repro)
    fig.suptitle(
        f"Task model: {model.n_components} Gaussians, {len(model.demo_names)} demonstrations, "
        f"frames {list(model.frame_names)}"
    )
    return _save(fig, path)


def _frame_panel(
    ax: Axes,
    model: TaskModel,
    j: int,
    imp: np.ndarray,
    frames_by_demo: dict[str, dict[str, SE3]],
    repro: dict[str, np.ndarray],
) -> None:
    """Frame ``j``'s panel: the demonstrations seen from it, the Gaussians shaded by the
    frame's importance ``imp (K, P)`` and the reproductions ``repro`` (world, (T, 3) each)."""
    name = model.frame_names[j]
    X = model.data[j]  # (N, A) local points
    i0, i1 = _plane(X[:, 1:4])
    for i, d in enumerate(np.array_split(np.arange(X.shape[0]), len(model.demo_names))):
        ax.plot(X[d, 1 + i0], X[d, 1 + i1], color="tab:red", lw=0.8, alpha=0.6,
                label="demonstrations" if i == 0 else None)  # fmt: skip
    for k in range(model.n_components):
        mu = model.gmm.means[j, k, [1 + i0, 1 + i1]]
        cov = model.gmm.covariances[j, k][np.ix_([1 + i0, 1 + i1], [1 + i0, 1 + i1])]
        _ellipse(ax, mu, cov, "tab:green", 0.1 + 0.6 * float(imp[k, j]))
    ax.plot([], [], color="tab:green", lw=6, alpha=0.5, label="Gaussians (2σ)")
    for i, (dname, poses) in enumerate(frames_by_demo.items()):
        loc = poses[name].inverse().apply(repro[dname])
        ax.plot(loc[:, i0], loc[:, i1], "k--", lw=1.0,
                label="reproduction (demonstrated frames)" if i == 0 else None)  # fmt: skip
    ax.plot(0, 0, marker="s", color="k", ms=6)
    ax.set_title(f"frame '{name}'")
    ax.set_xlabel(f"{_AX[i0]} in '{name}' [m]")
    ax.set_ylabel(f"{_AX[i1]} in '{name}' [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=7)


def _world_panel(
    ax: Axes,
    model: TaskModel,
    frames_by_demo: dict[str, dict[str, SE3]],
    repro: dict[str, np.ndarray],
) -> None:
    """The world panel: each demonstration, its reproduction ``repro`` (T, 3) and its frames."""
    ax.set_title("world")
    if not frames_by_demo:
        ax.text(0.5, 0.5, "no demonstration frames in this model", ha="center", va="center")
        return
    n_demo = len(model.demo_names)
    i0, i1 = _plane(np.concatenate([v for v in repro.values()]))
    for i, (dname, poses) in enumerate(frames_by_demo.items()):
        j0 = model.demo_names.index(dname) if dname in model.demo_names else i
        X = model.data[0, np.array_split(np.arange(model.data.shape[1]), n_demo)[j0]]
        w = poses[model.frame_names[0]].apply(X[:, 1:4])
        ax.plot(w[:, i0], w[:, i1], color="tab:red", lw=0.8, alpha=0.6,
                label="demonstrations" if i == 0 else None)  # fmt: skip
        ax.plot(repro[dname][:, i0], repro[dname][:, i1], "k--", lw=1.0,
                label="reproductions" if i == 0 else None)  # fmt: skip
        for jf, fname in enumerate(model.frame_names):
            _frame_axes(ax, poses[fname], i0, i1, _COLORS[(jf + 1) % len(_COLORS)], 0.03)
    for jf, fname in enumerate(model.frame_names):
        ax.plot([], [], marker="s", ls="", color=_COLORS[(jf + 1) % len(_COLORS)],
                label=f"frame '{fname}' (x solid, y dotted)")  # fmt: skip
    ax.set_xlabel(f"world {_AX[i0]} [m]")
    ax.set_ylabel(f"world {_AX[i1]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=7)


def plot_trajectory(model: TaskModel, traj: TaskTrajectory, path: str | Path) -> Path:
    """The demonstrations mapped to the new frames, the tube and the mean (Fig. 3d-e)."""
    poses = traj.frames()
    frames = frames_from_poses(poses, model.frame_names)
    s = (traj.t - traj.t[0]) / max(traj.duration, 1e-12)
    mu_w = model.gmm.reproduce(frames, s)[2]
    i0, i1 = _plane(traj.position)
    fig = Figure(figsize=(13.0, 6.5), layout="constrained")
    ax_w, ax_t = fig.subplots(1, 2)
    n_demo = len(model.demo_names)
    for j, name in enumerate(model.frame_names):
        c = _COLORS[(j + 1) % len(_COLORS)]
        X = model.data[j]
        for i, d in enumerate(np.array_split(np.arange(X.shape[0]), n_demo)):
            w = poses[name].apply(X[d, 1:4])
            ax_w.plot(w[:, i0], w[:, i1], color=c, lw=0.7, alpha=0.35,
                      label=f"demonstrations seen from '{name}'" if i == 0 else None)  # fmt: skip
        ax_w.plot(mu_w[j, :, i0], mu_w[j, :, i1], color=c, lw=1.2, ls="--",
                  label=f"GMR in '{name}'")  # fmt: skip
        _frame_axes(ax_w, poses[name], i0, i1, c, 0.03)
    step = max(1, len(traj) // 60)
    for k in range(0, len(traj), step):
        cov = traj.covariance[k][np.ix_([i0, i1], [i0, i1])]
        _ellipse(ax_w, traj.position[k, [i0, i1]], cov, "gold", 0.35)
    ax_w.plot([], [], color="gold", lw=6, alpha=0.6, label="tube (2σ)")
    ax_w.plot(traj.position[:, i0], traj.position[:, i1], color="k", lw=2, label="mean")
    ax_w.plot(*traj.position[0, [i0, i1]], "o", color="k", ms=6, label="start")
    ax_w.set_xlabel(f"world {_AX[i0]} [m]")
    ax_w.set_ylabel(f"world {_AX[i1]} [m]")
    ax_w.set_aspect("equal", adjustable="datalim")
    ax_w.legend(loc="best", fontsize=7)
    ax_w.set_title("new frames: demonstrations mapped to them, product (tube 2σ)")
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
