"""Hook for the last stage, simulation in the loop (the controller of issue "Controller
Generator and the MuJoCo digital twin").

When ``flexauto.control`` exposes ``closed_loop_error(assembly, task, trajectory) -> float``
(the largest tcp tracking error [m] of a closed-loop run in the twin), the best few candidates
are run through it and any whose error exceeds the tolerance is eliminated with the measured
error as the reason. Until then :func:`closed_loop_stage` returns None and the synthesis
report says the stage was not run.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["HOOK_NAME", "ClosedLoopStage", "closed_loop_stage"]

HOOK_NAME = "closed_loop_error"


class ClosedLoopStage:
    """Run candidates closed loop with the generated controller.

    Args:
        runner: ``closed_loop_error(assembly, task, trajectory) -> float`` [m].
        tolerance: Largest accepted tracking error [m].
    """

    name = "closed loop"

    def __init__(self, runner: Callable[..., float], tolerance: float = 1e-3) -> None:
        self.runner = runner
        self.tolerance = tolerance

    def reason(self, assembly: Any, task: Any, trajectory: dict[str, Any]) -> str:
        """Empty if the closed-loop run tracks within the tolerance, else the measured error."""
        err = float(self.runner(assembly, task, trajectory))
        if err > self.tolerance:
            return f"closed-loop tracking error {err * 1e3:.2f} mm > {self.tolerance * 1e3:.2f} mm"
        return ""


def closed_loop_stage(tolerance: float = 1e-3) -> ClosedLoopStage | None:
    """The stage, if ``flexauto.control`` provides the runner; else None."""
    try:
        control = importlib.import_module("flexauto.control")
    except Exception:  # the controller package is optional here and may be incomplete
        return None
    runner = getattr(control, HOOK_NAME, None)
    return ClosedLoopStage(runner, tolerance) if callable(runner) else None
