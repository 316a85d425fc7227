"""A run's folder: the data :meth:`RunResult.save` writes plus its figure and recording.

The controller layer writes only data (``log.npz``, ``run.json``); drawing belongs here, above
it, so that :mod:`flexauto.control` never imports plotting or logging libraries.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flexauto.control.result import RunResult

__all__ = ["save_run"]


def save_run(
    result: RunResult, out: Path | str, *, plots: bool = True, rerun: bool = False
) -> Path:
    """Write ``tracking.png`` (``plots``), ``run.rrd`` (``rerun``), ``log.npz`` and ``run.json``.

    ``run.json`` is written last, so a folder that has it is complete.

    Args:
        result: The finished run.
        out: Output folder (created).
        plots: Draw ``tracking.png``.
        rerun: Write the rerun recording ``run.rrd``.

    Returns:
        ``out`` as a path.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if plots:
        from flexauto.viz.run_plots import plot_run

        plot_run(result, out / "tracking.png")
    if rerun:
        from flexauto.viz.run_rerun import log_run

        log_run(result, out / "run.rrd")
    return result.save(out)
