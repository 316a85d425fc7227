"""``tracking.png``: reference vs actual tcp, tracking errors, joint torques and force."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from flexauto.control.metrics import orientation_errors

__all__ = ["plot_run"]


def plot_run(result: Any, path: Path | str) -> Path:
    """Draw a :class:`~flexauto.control.run.RunResult` into ``path`` (PNG, written atomically).

    Panels: tcp position (reference dashed, actual solid) [m]; position error [mm] and
    orientation error [deg]; joint torque over peak torque; contact / grasp force [N].
    """
    log = result.log
    path = Path(path)
    t = log["t"] - log["t"][0]
    track = log["ref_index"] >= 0
    fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    ax = axes[0]
    for c, (name, color) in enumerate(zip("xyz", ("C0", "C1", "C2"), strict=True)):
        ax.plot(t, log["tcp_position"][:, c], color=color, label=f"{name} actual")
        ax.plot(t, log["ref_position"][:, c], "--", color=color, lw=1, label=f"{name} reference")
    ax.set_ylabel("tcp position [m]")
    ax.legend(ncol=3, fontsize=7)
    ax.set_title(f"{result.metrics['sequence']}  ({result.metrics['scene']})", fontsize=9)
    ax = axes[1]
    pos = np.linalg.norm(log["tcp_position"] - log["ref_position"], axis=1) * 1e3
    ori = np.rad2deg(orientation_errors(log["ref_quaternion"], log["tcp_quaternion"]))
    ax.plot(t[track], pos[track], label="position error [mm]")
    ax.plot(t[track], ori[track], label="orientation error [deg]")
    ax.set_ylabel("tracking error")
    ax.legend(fontsize=7)
    ax = axes[2]
    limit = np.asarray(result.metrics["torque"]["limit_nm"], dtype=float)
    names = [str(n) for n in log["joint_names"]]
    for j in np.flatnonzero(limit > 0):
        ax.plot(t, log["tau"][:, j] / limit[j], lw=1, label=names[j])
    ax.axhline(1.0, color="k", lw=0.5)
    ax.axhline(-1.0, color="k", lw=0.5)
    ax.set_ylabel("τ / τ_peak")
    ax.legend(ncol=4, fontsize=7)
    ax = axes[3]
    ax.plot(t, log["force"], label="contact force on the tool [N]")
    if "pulse" in log:
        ax.plot(t, np.linalg.norm(log["pulse"], axis=1), label="external pulse [N]")
    cf = result.metrics.get("contact_force")
    if cf:
        ax.axhspan(
            cf["target_n"] - cf["tolerance_n"], cf["target_n"] + cf["tolerance_n"], alpha=0.15
        )
    ax.set_ylabel("force [N]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7)
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
    return path
