"""The progress display of ``flexauto synthesize``: one line per stage with its counts (rich).

Besides the stages (``entered`` / ``survived``), the pipeline reports the tree search as
``search`` (nodes explored, complete candidates), ``cut <reason>`` (branches cut) and
``settled`` (rule-allowed candidates settled so far, of all): the display shows those and an
estimate of the time left, ``elapsed * (total - settled) / settled``. The estimate assumes the
candidates still ahead cost what the settled ones cost on average (cut subtrees settle many at
once, so it is optimistic while the search cuts and accurate once the survivors dominate).

Where stderr is not a terminal (a log file, a batch job, CI), rich draws nothing until the end,
so a run of hours would say nothing for hours: there the display also writes one plain line
every ``interval`` seconds (default :data:`LOG_INTERVAL`) with the elapsed time, the search's
and each stage's counts and the estimate, e.g. ``synthesize 10:00: explored 1,234, complete
2,345; cuts connector 36,738, rules 27, ...; kinematic+static 1,042 -> 352, ...; settled 9,859
of 40,442,820, ETA 11:23:10``.
"""

from __future__ import annotations

import time
from types import TracebackType

from rich.console import Console
from rich.progress import Progress, TaskID, TextColumn

__all__ = ["LOG_INTERVAL", "StageProgress", "eta_seconds"]

LOG_INTERVAL = 60.0  # [s] between plain progress lines where stderr is not a terminal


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
        interval: Seconds between plain progress lines when the console is not a terminal
            (0: a line at every update).
        console: Where to draw (default: stderr).
    """

    def __init__(
        self, enabled: bool = True, interval: float = LOG_INTERVAL, console: Console | None = None
    ) -> None:
        self.enabled = enabled
        self.interval = interval
        self._console = console
        self._progress: Progress | None = None
        self._tasks: dict[str, TaskID] = {}
        self._start = time.perf_counter()
        self._plain = False  # write plain lines (the console is not a terminal)
        self._next_line = 0.0  # perf_counter time of the next plain line
        self._counts: dict[str, str] = {}  # the latest text per stage, in first-seen order

    def __enter__(self) -> StageProgress:
        self._start = time.perf_counter()
        if self.enabled:
            console = self._console if self._console is not None else Console(stderr=True)
            self._console = console
            self._plain = not console.is_terminal
            self._next_line = self._start + self.interval
            self._progress = Progress(
                TextColumn("{task.description:>18}"),
                TextColumn("{task.fields[left]:>16} {task.fields[a]:>12}"),
                TextColumn("{task.fields[right]:>10} {task.fields[b]:>12}"),
                console=console,
                transient=False,
            )
            self._progress.start()
        return self

    def _log(self, key: str, text: str) -> None:
        """Remember ``key``'s counts; write the plain line when it is due."""
        self._counts[key] = text
        now = time.perf_counter()
        if not self._plain or now < self._next_line or self._console is None:
            return
        self._next_line = now + self.interval
        cuts = [v for k, v in self._counts.items() if k.startswith("cut ")]
        stages = [v for k, v in self._counts.items() if k not in ("search", "time left")]
        parts = [
            self._counts.get("search", ""),
            "cuts " + ", ".join(cuts) if cuts else "",
            ", ".join(v for v in stages if v not in cuts),
            self._counts.get("time left", ""),
        ]
        line = "; ".join(p for p in parts if p)
        self._console.print(
            f"synthesize {_clock(now - self._start)}: {line}", highlight=False, soft_wrap=True
        )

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
        if self._progress is None:
            return
        if stage == "search":
            self._show(stage, "explored", f"{entered:,}", "complete", f"{survived:,}")
            self._log(stage, f"explored {entered:,}, complete {survived:,}")
        elif stage.startswith("cut "):
            self._show(stage, "branches cut", f"{entered:,}")
            self._log(stage, f"{stage[4:]} {entered:,}")
        elif stage == "settled":
            eta = eta_seconds(time.perf_counter() - self._start, entered, survived)
            self._show("time left", f"settled {entered:,}", f"of {survived:,}", "ETA", _clock(eta))
            self._log("time left", f"settled {entered:,} of {survived:,}, ETA {_clock(eta)}")
        else:
            self._show(stage, "entered", f"{entered:,}", "survived", f"{survived:,}")
            self._log(stage, f"{stage} {entered:,} -> {survived:,}")

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        if self._progress is not None:
            self._progress.stop()
