"""The progress display of ``flexauto synthesize``: one line per stage with its counts (rich).

Besides the stages (``entered`` / ``survived``), the pipeline reports the tree search as
``search`` (nodes explored, complete candidates), ``cut <reason>`` (branches cut) and
``settled`` (rule-allowed candidates settled so far, of all): the display shows those and an
estimate of the time left, ``elapsed * (total - settled) / settled``. The estimate assumes the
candidates still ahead cost what the settled ones cost on average (cut subtrees settle many at
once, so it is optimistic while the search cuts and accurate once the survivors dominate).
"""

from __future__ import annotations

import time
from types import TracebackType

from rich.console import Console
from rich.progress import Progress, TaskID, TextColumn

__all__ = ["StageProgress", "eta_seconds"]


def eta_seconds(elapsed: float, settled: int, total: int) -> float | None:
    """Estimated time left [s] after settling ``settled`` of ``total`` in ``elapsed`` [s];
    None before anything settled."""
    if settled <= 0:
        return None
    return max(elapsed * (total - settled) / settled, 0.0)


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "--:--"
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class StageProgress:
    """Live counts per stage on stderr; a no-op when disabled (``--quiet``).

    Args:
        enabled: Show the display.
    """

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._progress: Progress | None = None
        self._tasks: dict[str, TaskID] = {}
        self._start = time.perf_counter()

    def __enter__(self) -> StageProgress:
        self._start = time.perf_counter()
        if self.enabled:
            self._progress = Progress(
                TextColumn("{task.description:>18}"),
                TextColumn("{task.fields[left]:>16} {task.fields[a]:>12}"),
                TextColumn("{task.fields[right]:>10} {task.fields[b]:>12}"),
                console=Console(stderr=True),
                transient=False,
            )
            self._progress.start()
        return self

    def _show(self, key: str, left: str, a: str, right: str = "", b: str = "") -> None:
        if self._progress is None:
            return
        if key not in self._tasks:
            self._tasks[key] = self._progress.add_task(
                key, left=left, a=a, right=right, b=b, total=None
            )
        self._progress.update(self._tasks[key], left=left, a=a, right=right, b=b)

    def update(self, stage: str, entered: int, survived: int) -> None:
        """Show the counts of ``stage`` (or of the search: see the module docstring)."""
        if stage == "search":
            self._show(stage, "explored", f"{entered:,}", "complete", f"{survived:,}")
        elif stage.startswith("cut "):
            self._show(stage, "branches cut", f"{entered:,}")
        elif stage == "settled":
            eta = eta_seconds(time.perf_counter() - self._start, entered, survived)
            self._show("time left", f"settled {entered:,}", f"of {survived:,}", "ETA", _clock(eta))
        else:
            self._show(stage, "entered", f"{entered:,}", "survived", f"{survived:,}")

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        if self._progress is not None:
            self._progress.stop()
