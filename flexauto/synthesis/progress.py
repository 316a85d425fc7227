"""The progress display of ``flexauto synthesize``: one line per stage with its counts (rich)."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.progress import Progress, TaskID, TextColumn

__all__ = ["StageProgress"]


class StageProgress:
    """Live counts per stage on stderr; a no-op when disabled (``--quiet``).

    Args:
        enabled: Show the display.
    """

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._progress: Progress | None = None
        self._tasks: dict[str, TaskID] = {}

    def __enter__(self) -> StageProgress:
        if self.enabled:
            self._progress = Progress(
                TextColumn("{task.description:>18}"),
                TextColumn("entered {task.fields[entered]:>10,}"),
                TextColumn("survived {task.fields[survived]:>10,}"),
                console=Console(stderr=True),
                transient=False,
            )
            self._progress.start()
        return self

    def update(self, stage: str, entered: int, survived: int) -> None:
        """Show the counts of ``stage``."""
        if self._progress is None:
            return
        if stage not in self._tasks:
            self._tasks[stage] = self._progress.add_task(stage, entered=0, survived=0, total=None)
        self._progress.update(self._tasks[stage], entered=entered, survived=survived)

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        if self._progress is not None:
            self._progress.stop()
