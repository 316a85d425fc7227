"""What ``flexauto run`` runs, from its command line: the run options (plant, gains, frames
checked against the trajectory's, the backend's plant factory) and the time law (the one the
synthesis stages rank this robot with on this task now, or the robot folder's)."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from flexauto.errors import ControlError

if TYPE_CHECKING:
    from flexauto.backends.base import Plant
    from flexauto.control import RunOptions

__all__ = ["choose_time_law", "run_options"]


def _frames_in_metres(args: argparse.Namespace, frames: dict[str, Any]) -> None:
    """``--frames`` lie within ``MAX_FRAME_DISTANCE`` of the frames the trajectory was
    reproduced for (else the scene's own): the door frame given in mm moved the scene 634 m
    away and the run pressed on nothing, 'run ok' (exit 0).

    Raises:
        ControlError: A frame farther, naming the file, the frame and both positions.
    """
    import numpy as np

    from flexauto.backends.scene import SceneSetup
    from flexauto.control.reference import trajectory_frames
    from flexauto.demos.demoset import MAX_FRAME_DISTANCE
    from flexauto.pbd.traj_file import read_traj

    known, source = trajectory_frames(read_traj(args.task, ControlError)), str(args.task)
    if not known and args.scene:
        setup = SceneSetup.load(args.scene)
        known, source = setup.frames, f"the scene {setup.name}"
    for name, pose in frames.items():
        if name not in known:
            continue
        gap = float(np.linalg.norm(pose.translation - known[name].translation))
        if gap > MAX_FRAME_DISTANCE:
            raise ControlError(
                f"--frames {args.frames}: frame {name!r} at "
                f"{np.round(pose.translation, 3).tolist()} is {gap:.1f} m from where "
                f"{source} has it ({np.round(known[name].translation, 3).tolist()}); positions "
                f"are in metres and must lie within {MAX_FRAME_DISTANCE:g} m of it (millimetres?)"
            )


def run_options(args: argparse.Namespace) -> RunOptions:
    """``RunOptions`` from the command line, without the time law (every option read and
    checked before the task is ranked)."""
    from flexauto.backends import ForcePulse, PlantOptions
    from flexauto.control import Gains, RunOptions
    from flexauto.demos.io import read_frames_json

    pulses = tuple(ForcePulse.parse(text) for text in args.disturb)
    plant = PlantOptions.realistic(pulses) if args.realistic else PlantOptions(pulses=pulses)
    if args.payload:
        plant = dataclasses.replace(plant, payload_mass=args.payload)
    gains = Gains.from_mapping(dict(args.gain)) if args.gain else Gains()
    frames = None
    if args.frames is not None:
        frames = read_frames_json(args.frames)
        _frames_in_metres(args, frames)
    factory = _plant_factory(args)
    if factory is not None:  # a CAN backend: the loop runs at the config's control rate
        from flexauto.cli.can_run import config_period

        plant = dataclasses.replace(plant, control_period=config_period(args))
    return RunOptions(
        gains=gains,
        plant=plant,
        payload_error=args.payload_error,
        friction_error=args.friction_error,
        settle=args.settle,
        frames=frames,
        press_force=args.press_force,
        plant_factory=factory,
    )


def choose_time_law(args: argparse.Namespace, assembly: Any, library: Any) -> tuple[Any, str, str]:
    """The time law to run: with a scene, the synthesis stages rank this robot on this task
    now (with the scene's ``task.toml``: the verdict ``check`` gives) and the robot folder's
    law (its ``joint_trajectory.npz``) runs when it is the law they rank (the same task,
    scene and base); without a scene the folder's law when the trajectory is the one it was
    ranked for; else none. Returns ``(TimeLaw | None, what was decided, why the stages
    eliminate the robot or "")``."""
    from flexauto.backends.scene import find_scene
    from flexauto.control.reference import load_traj
    from flexauto.control.time_law import ranked_time_law
    from flexauto.synthesis.candidate import Elimination
    from flexauto.synthesis.closed_loop import ranked_law
    from flexauto.synthesis.pipeline import EvalContext, evaluate
    from flexauto.synthesis.task import SynthesisTask

    traj = load_traj(args.task)
    law, why = ranked_time_law(args.robot, traj["t"], traj["position"])
    config = None if args.scene is None else find_scene(args.scene) / "task.toml"
    if config is None or not config.is_file():
        if law is not None:
            return law, "", ""
        missing = "" if config is None else f"; {config} missing: cannot rank it now"
        return None, f"the task's own ({why}{missing})", ""
    task = SynthesisTask.from_files(args.task, config)
    ctx = EvalContext(task, str(library.root), bool(library.repairs))
    ranked = evaluate(ctx, assembly.names)
    if isinstance(ranked, Elimination):
        return (
            None,
            "",
            f"the {ranked.stage} stage eliminates this robot on this task: {ranked.reason}",
        )
    assert ranked.trajectory is not None
    now = ranked_law(ranked.trajectory, task)
    if law is not None and _same_law(law, now):
        return law, "", ""
    if law is not None:  # the folder's law was ranked for another scene or base
        why = f"{args.robot}'s joint_trajectory.npz was ranked for another scene or base"
    return now, f"ranked now for this task ({now.duration:.2f} s; {why})", ""


def _same_law(a: Any, b: Any, tol: float = 1e-6) -> bool:
    """Whether two time laws run the same joint path on the same times (``tol`` [s, rad])."""
    import numpy as np

    if a.q is None or b.q is None or a.q.shape != b.q.shape or a.t.shape != b.t.shape:
        return False
    return bool(np.abs(a.t - b.t).max() <= tol and np.abs(a.q - b.q).max() <= tol)


def _plant_factory(args: argparse.Namespace) -> Callable[..., Plant] | None:
    """``RunOptions.plant_factory`` for ``--backend`` (None: the MuJoCo plant); the CAN
    options are checked there (one line, exit 2, before any bus traffic)."""
    from flexauto.cli.can_run import run_plant_factory

    return run_plant_factory(args)  # type: ignore[return-value]
