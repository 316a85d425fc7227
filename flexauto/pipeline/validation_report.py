"""What a validation found: each context's outcome (:class:`ContextResult`: the check's and
the run's verdicts, the run's figures, the time law it ran on, what the twin did) and the
report over all contexts on one assembly (:class:`ValidationReport`: success rate, how often
the check agrees with the twin, the figures' distribution; ``validation.json``). The runs
themselves: :mod:`flexauto.pipeline.validate`."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.assembly.robot_dir import write_atomic
from flexauto.files import json_text

__all__ = ["ContextResult", "ValidationReport"]


@dataclass(frozen=True)
class ContextResult:
    """One validation context.

    Attributes:
        index: Context number.
        frames: Frame poses ``{name: {"position", "quaternion"}}``.
        feasible: Whether the check passed.
        success: Whether the check passed and the run met the task's bar.
        reason: Why not ("" on success): the check's verdict, the run's failure, or both.
        metrics: The run's key figures (errors [mm], [deg], force fraction, placement).
        timing: The run's time law: ``ranked`` (what the stages rank for the context, as
            ``flexauto run`` runs) or ``task`` (the trajectory's own, where the check fails).
        twin_ok: Whether the twin's run met the task's bar (whatever the check said).
    """

    index: int
    frames: dict[str, dict[str, list[float]]]
    feasible: bool
    success: bool
    reason: str
    metrics: dict[str, float]
    timing: str = "ranked"
    twin_ok: bool = False

    @property
    def check_agrees(self) -> bool:
        """Whether the check's verdict is the twin's."""
        return self.feasible == self.twin_ok


@dataclass(frozen=True)
class ValidationReport:
    """All contexts of a validation on one assembly."""

    scene: str
    sequence: str
    results: tuple[ContextResult, ...]
    notes: tuple[str, ...] = ()  # what `flexauto learn` reports about the task model

    @property
    def success_rate(self) -> float:
        """Fraction of successful contexts."""
        return float(np.mean([r.success for r in self.results])) if self.results else 0.0

    def as_dict(self) -> dict[str, Any]:
        """Machine-readable summary (``validation.json``)."""
        keys = sorted({k for r in self.results for k in r.metrics})
        dist = {
            k: {
                "median": float(np.median(v)),
                "p90": float(np.percentile(v, 90)),
                "max": float(np.max(v)),
            }
            for k in keys
            if (v := [r.metrics[k] for r in self.results if k in r.metrics])
        }
        return {
            "scene": self.scene,
            "sequence": self.sequence,
            "contexts": len(self.results),
            "successes": int(sum(r.success for r in self.results)),
            "success_rate": self.success_rate,
            "check_agrees": int(sum(r.check_agrees for r in self.results)),
            "check_refuses_twin_ok": int(sum(r.twin_ok and not r.feasible for r in self.results)),
            "check_passes_twin_fails": int(sum(r.feasible and not r.twin_ok for r in self.results)),
            "distribution": dist,
            "notes": list(self.notes),
            "results": [asdict(r) for r in self.results],
        }

    def save(self, out: Path | str) -> Path:
        """Write ``validation.json`` into ``out``."""
        path = Path(out) / "validation.json"
        write_atomic(path, json_text(self.as_dict()) + "\n")
        path.chmod(0o644)
        return path
