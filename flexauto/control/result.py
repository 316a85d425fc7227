"""The record of a finished run: log arrays, metrics, and how they are written to disk."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from flexauto.assembly.robot_dir import write_atomic
from flexauto.control.verdict import run_failure
from flexauto.files import json_text

__all__ = ["RunResult"]


@dataclass(frozen=True, eq=False)
class RunResult:
    """A finished run: its log arrays and its metrics.

    Attributes:
        log: ``t, q, qd, tau, q_d, qd_d, tcp_position, tcp_quaternion, ref_position,
            ref_quaternion, force`` and ``phase, ref_index, contact, tip_position, pulse,
            object_pose, joint_names, arm_index, q_tool_nominal``.
        metrics: The content of ``run.json``.
        world: The compiled world the run used (for recordings; not saved).
        error: The exception a plant raised mid-run (a CAN fault), after which the run
            stopped; the log holds everything up to it (``metrics["fault"]`` says what).
    """

    log: dict[str, np.ndarray]
    metrics: dict[str, Any]
    world: mujoco.MjModel | None = None
    error: Exception | None = None

    @property
    def ok(self) -> bool:
        """Whether the run did its task (:func:`~flexauto.control.verdict.run_failure`: no
        guard tripped, no collision or touch of the arm, no torque above or held at its
        limit, the task's last pose reached)."""
        return not self.failure

    @property
    def failure(self) -> str:
        """Why the run did not do its task, in one line (empty: it did)."""
        return run_failure(self.metrics)

    def save(self, out: Path | str) -> Path:
        """Write ``log.npz`` and then ``run.json`` into ``out`` (created).

        The figure and the rerun recording are drawn by :func:`flexauto.viz.save_run`, which
        calls this last.
        """
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        np.savez(buffer, **self.log)  # type: ignore[arg-type]
        write_atomic(out / "log.npz", buffer.getvalue())
        write_atomic(out / "run.json", json_text(self.metrics) + "\n")
        for name in ("log.npz", "run.json"):
            (out / name).chmod(0o644)
        return out

    def __repr__(self) -> str:
        tr = self.metrics["tracking"]["position_error_mm"]
        return (
            f"RunResult({self.metrics['sequence']!r}, ticks={self.log['t'].size}, "
            f"rms={tr['rms']:.3f} mm, max={tr['max']:.3f} mm, fault={self.metrics['fault']!r})"
        )
