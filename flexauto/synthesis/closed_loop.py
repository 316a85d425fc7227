"""Simulation in the loop: the best candidates run closed loop in the MuJoCo twin.

Each of the best few feasible assemblies runs the task with the controller generated for it
(:func:`flexauto.control.run_task`: CLIK + passivity-based tracking at 500 Hz, start-up move,
the pen pressing on the door) in the task's scene; an assembly whose run fails as ``flexauto
run`` judges it (:func:`flexauto.control.verdict.run_failure`: a guard stopped it, the arm
collided (deeper than 1 mm, ``check``'s rule), a torque above or held at its limit, the
task's last pose not reached by 10 mm), or whose largest tcp position error while tracking
exceeds the tolerance (1 mm), is eliminated with the reason. When the task has no scene folder
(``scene.xml`` + ``task.toml``) the stage is skipped and the report says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.control.run import RunOptions, run_task
from flexauto.control.time_law import TimeLaw
from flexauto.errors import FlexautoError

__all__ = [
    "ClosedLoopOutcome", "ClosedLoopStage", "closed_loop_stage", "not_run_reason", "ranked_law",
]  # fmt: skip

DEFAULT_TOLERANCE = 1e-3  # [m]: largest tcp position error while tracking


@dataclass(frozen=True)
class ClosedLoopOutcome:
    """One closed-loop run.

    Attributes:
        sequence: The assembly string.
        max_error: Largest tcp position error while tracking [m] (nan if it did not run).
        rms_error: RMS tcp position error while tracking [m].
        reason: Empty if it tracks within the tolerance, else why not.
        duration: The run's task duration [s] on its reference grid (nan if it did not
            run): the ranked one, or longer where the run had to re-time the task.
        retime_factor: How much slower the run ran the ranked law (1: as ranked).
        retime: Why the run re-timed the task ("" when it ran the ranked law as ranked).
    """

    sequence: str
    max_error: float
    rms_error: float
    reason: str
    duration: float = float("nan")
    retime_factor: float = 1.0
    retime: str = ""


class ClosedLoopStage:
    """Run one candidate closed loop and compare its tracking error with the tolerance.

    Args:
        tolerance: Largest accepted tcp position error while tracking [m].
    """

    name = "closed loop"

    def __init__(self, tolerance: float = DEFAULT_TOLERANCE) -> None:
        self.tolerance = tolerance

    def run(
        self, names: tuple[str, ...], task: Any, library: Any,
        trajectory: dict[str, np.ndarray] | None = None,
    ) -> ClosedLoopOutcome:  # fmt: skip
        """The closed-loop outcome of the assembly ``names`` on ``task``, run on the time law
        of its ranked ``trajectory`` when given (what synthesis ranks is what runs)."""
        seq = ",".join(names)
        arrays: dict[str, Any] = {"t": task.t, "position": task.position,
                                  "quaternion": task.quaternion}  # fmt: skip
        if task.grip is not None:
            arrays["grip"] = task.grip
        try:
            options = RunOptions(
                time_law=None if trajectory is None else ranked_law(trajectory, task)
            )
            result = run_task(Assembly.from_names(names, library), arrays, task.folder, options)
        except FlexautoError as exc:
            return ClosedLoopOutcome(seq, float("nan"), float("nan"), f"closed loop failed: {exc}")
        m = result.metrics
        err = m["tracking"]["position_error_mm"]
        worst, rms = float(err["max"]) * 1e-3, float(err["rms"]) * 1e-3
        why = ""
        if result.failure:  # what `flexauto run` reports as a failed run (exit 3)
            why = f"closed-loop run failed: {result.failure} (MuJoCo twin, generated controller)"
        elif not np.isfinite(worst):  # a diverged or guard-stopped run is not a pass
            why = "closed-loop tracking error not finite (the run diverged or a guard stopped it)"
        elif worst > self.tolerance:
            why = (
                f"closed-loop tracking error {worst * 1e3:.3f} mm > {self.tolerance * 1e3:.3f} mm "
                "(MuJoCo twin, generated controller)"
            )
        retime = m.get("retime", {"factor": 1.0, "limit": ""})
        factor, duration = float(retime["factor"]), float(m.get("task_duration_s", "nan"))
        limit = retime["limit"] if factor > 1.0 else ""
        return ClosedLoopOutcome(seq, worst, rms, why, duration, factor, limit)


def ranked_law(trajectory: dict[str, np.ndarray], task: Any) -> TimeLaw:
    """The time law of a candidate's time-scaled ``trajectory`` on ``task``."""
    # q̇, q̈: what the dynamics stage verified, the ranked branch's torques at start-up
    derivatives: dict[str, np.ndarray] = {
        k: trajectory[k] for k in ("qd", "qdd") if k in trajectory
    }
    return TimeLaw.from_joint_trajectory({
        "t": trajectory["t"], "task_time": trajectory["task_time"], "q": trajectory["q"],
        **derivatives,
        "task_span": np.array([task.t[0], task.t[-1]]),
        "sample_time": task.t[task.sample_indices],
        "sample_position": task.position[task.sample_indices],
    })  # fmt: skip


def closed_loop_stage(task: Any, tolerance: float = DEFAULT_TOLERANCE) -> ClosedLoopStage | str:
    """The stage for ``task``, or why it cannot run."""
    folder = getattr(task, "folder", None)
    if folder is None or getattr(task, "scene_xml", None) is None:
        return (
            "simulation in the loop not run: the task has no scene folder "
            "(task.toml with a scene.mjcf) for the twin"
        )
    return ClosedLoopStage(tolerance)


def not_run_reason(best: str | None, closed: dict[str, ClosedLoopOutcome], budget: int) -> str:
    """Why the feasible assemblies the closed loop did not run were left untested.

    Args:
        best: The best assembly after the runs (None when none is left).
        closed: The outcomes of the runs, by assembly string.
        budget: How many runs were allowed (``--closed-loop``).
    """
    if best is not None and best in closed and not closed[best].reason:
        return "ranked below the best, which tracks"
    if len(closed) >= budget:
        return f"ranked below the {len(closed):,} that ran (--closed-loop {budget})"
    return "not in the listed ranking"
