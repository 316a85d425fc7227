"""What ``flexauto learn`` and ``flexauto reproduce`` print and check beyond their steps:
learn's held-out generalization table and each frame's context figures; reproduce's check
that the new frames are in metres near the demonstrated ones, the task's events from
``--task-config``, and the trajectory, figure and recording it writes."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np

from flexauto.cli.outputs import StagedOutput
from flexauto.errors import PbdError
from flexauto.pbd.events import TaskEvent
from flexauto.pbd.model import TaskModel
from flexauto.pbd.trajectory import TaskTrajectory

__all__ = ["check_units", "print_context", "print_heldout", "reproduce_outputs", "task_events"]


def print_context(model: TaskModel) -> None:
    """Per frame, where the other frames' poses explain its view of the motion."""
    spans = model.report.get("context_explained")
    if not spans:
        return
    print("each frame's view of the motion conditioned on where the other frames are "
          "(share of the spread across demonstrations they explain, held out):")  # fmt: skip
    for name, e in spans.items():
        if e["from_phase"] is None:
            where = "nowhere above 50 %"
        else:
            where = f"above 50 % over phases {e['from_phase']:.2f}-{e['to_phase']:.2f}"
        print(f"  frame {name}: up to {100 * e['max_explained']:.0f} %, {where}")


def print_heldout(model: TaskModel) -> None:
    from flexauto.pbd.validation import CALIBRATION_LEVEL

    rows = model.report["heldout"]
    print("generalization, each demonstration left out and reproduced for its own frames:")
    print("  demonstration      start mm  deg     end mm  deg    path mm   in 2σ tube")
    for r in rows:
        print(f"  {r['name']:<16} {r['start_mm']:>8.1f} {r['start_deg']:>4.1f} "
              f"{r['end_mm']:>10.1f} {r['end_deg']:>4.1f} {r['path_mm']:>10.1f} "
              f"{100 * r['tube']:>10.0f} %")  # fmt: skip
    worst = max(max(r["start_mm"], r["end_mm"]) for r in rows)
    print(f"  worst start/end {worst:.1f} mm; held-out points inside the 2σ tube: "
          f"{100 * model.report['tube']:.1f} % as estimated, "
          f"{100 * model.report.get('tube_calibrated', model.report['tube']):.1f} % after "
          f"scaling its covariance by {model.tube_scale:.3g} (calibrated on the held-out "
          f"points' {100 * CALIBRATION_LEVEL:g} % quantile; each left-out demonstration judged "
          "by the others' scale, on models fitted on one demonstration fewer: new "
          "demonstrations fall inside more often)")  # fmt: skip


def check_units(path: Path, poses: dict, model: TaskModel) -> None:
    """Each new frame lies within ``MAX_FRAME_DISTANCE`` of where some demonstration put it
    (the units check ``learn`` applies to the tool): frames in millimetres were reproduced
    530 m away, exit 0.

    Raises:
        PbdError: A frame farther from every demonstrated pose of it.
    """
    from flexauto.demos.demoset import MAX_FRAME_DISTANCE

    shown = model.report.get("demo_frames", {})  # demonstration -> frame -> [x, y, z, q...]
    for name, pose in poses.items():
        seen = np.array([f[name][:3] for f in shown.values() if name in f], dtype=float)
        if not len(seen):
            continue
        gaps = np.linalg.norm(seen - pose.translation, axis=1)
        if gaps.min() > MAX_FRAME_DISTANCE:
            near = np.round(seen[int(np.argmin(gaps))], 3).tolist()
            raise PbdError(
                f"{path}: frame {name!r} at {np.round(pose.translation, 3).tolist()} is "
                f"{gaps.min():.1f} m from every demonstrated pose of it (nearest {near}); "
                f"positions are in metres and must lie within {MAX_FRAME_DISTANCE:g} m of one "
                "(millimetres?)"
            )


def task_events(config: Path | None) -> tuple[TaskEvent, ...]:
    """The ``[[task.events]]`` of ``--task-config`` (none without one)."""
    if config is None:
        return ()
    from flexauto.pbd.events import events_from_task
    from flexauto.task_toml import read_task_toml

    return events_from_task(read_task_toml(config, PbdError).get("task", {}), str(config))


def reproduce_outputs(
    args: argparse.Namespace,
    stage: StagedOutput,
    model: TaskModel,
    traj: TaskTrajectory,
    plot: Callable[[TaskModel, TaskTrajectory, Path], Path],
) -> None:
    out, png = Path(args.out), Path(args.out).with_suffix(".png")
    if not (np.all(np.isfinite(traj.position)) and np.all(np.isfinite(traj.covariance))):
        raise PbdError(f"{args.model}: the model reproduces NaN/inf poses; relearn it")
    traj.save(stage.file(out))
    plot(model, traj, stage.file(png))
    sd = np.sqrt(np.trace(traj.covariance[:, :3, :3], axis1=1, axis2=2) / 3.0)
    print(f"{len(traj)} steps over {traj.duration:.2f} s; position std "
          f"{1e3 * sd.min():.1f}..{1e3 * sd.max():.1f} mm; extras {list(traj.extras)}")  # fmt: skip
    print(f"wrote {out} and {png}")
    if args.rerun:
        from flexauto.viz.pbd_rerun import record

        record(stage.file(args.rerun), model, traj)
        print(f"wrote {args.rerun}")
