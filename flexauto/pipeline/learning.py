"""How the pipelines learn a scene's task: as ``flexauto learn`` does, with its report.

``flexauto demo`` and ``flexauto validate`` fit the scene's demonstrations with
:meth:`TaskModel.fit <flexauto.pbd.model.TaskModel.fit>`'s defaults — the estimator that
shrinks covariances by the number of demonstrations, and the component count chosen on
held-out demonstrations — which are ``flexauto learn``'s defaults too, then check the fit by
leaving each demonstration out (:meth:`TaskModel.validate
<flexauto.pbd.model.TaskModel.validate>`), as ``learn`` does unless ``--no-validate``. The
warnings ``learn`` prints (EM at its cap, a component search at its end, frames the
demonstrations did not move relative to each other) and its held-out figures come back as
lines for the pipeline's output and summary.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from flexauto.demos.demoset import DemoSet
from flexauto.errors import PbdError
from flexauto.pbd.model import TaskModel

__all__ = ["heldout_line", "learn_scene", "learning_notes"]


_SETTINGS = "TaskModel.fit(demos) defaults, then validate(demos) (every 4th sample)"


def learn_scene(demos_dir: Path, cache: bool = False) -> tuple[DemoSet, TaskModel]:
    """The demonstrations in ``demos_dir`` and the task model ``flexauto learn`` would fit.

    Args:
        demos_dir: The demonstrations folder.
        cache: Reuse the model learned from the same files by the same code (and store it
            when there is none): :func:`flexauto.synthesis.scene_cache.model_key`. The
            stored ``model.npz`` holds every array, the notes and the report, so the model
            reproduces, saves and reports exactly as the freshly learned one.

    Raises:
        DemoError: A demonstration is missing or malformed (the message names the file).
        PbdError: The fit fails.
    """
    demos = DemoSet.from_folder(demos_dir)
    path = _cache_path(demos_dir) if cache else None
    if path is not None and path.is_file():
        with contextlib.suppress(PbdError):
            return demos, TaskModel.load(path)
    model = TaskModel.fit(demos).validate(demos)
    if path is not None:
        with contextlib.suppress(OSError):  # a read-only cache is skipped
            model.save(path)
    return demos, model


def _cache_path(demos_dir: Path) -> Path | None:
    """The cache file of the model learned from ``demos_dir``, None when the cache is off or
    a file cannot be read."""
    from flexauto.synthesis import scene_cache

    try:
        return scene_cache.model_path(scene_cache.model_key(Path(demos_dir), _SETTINGS))
    except OSError:
        return None


def heldout_line(model: TaskModel) -> str:
    """``learn``'s summary of the leave-one-demonstration-out check, or "" when not run."""
    rows = model.report.get("heldout")
    if not rows:
        return ""
    worst = max(max(r["start_mm"], r["end_mm"]) for r in rows)
    path = max(r["path_mm"] for r in rows)
    report = model.report
    calibrated = report.get("tube_calibrated", report["tube"])
    return (
        f"each of {len(rows)} demonstrations left out and reproduced: worst start/end "
        f"{worst:.1f} mm, worst path {path:.1f} mm; {100 * report['tube']:.1f} % of "
        f"held-out points inside the 2σ tube as estimated, {100 * calibrated:.1f} % after "
        f"scaling its covariance by {model.tube_scale:.3g}"
    )


def learning_notes(model: TaskModel) -> list[str]:
    """The fit's warnings (``learn``'s ``warning:`` lines), then :func:`heldout_line`."""
    line = heldout_line(model)
    return [f"warning: {n}" for n in model.notes] + ([line] if line else [])
