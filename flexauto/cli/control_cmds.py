"""``flexauto run``: execute a task with the generated controller on a plant."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexauto.cli.outputs import StagedOutput
from flexauto.errors import ControlError
from flexauto.files import float_in_range, int_in_range

if TYPE_CHECKING:
    from flexauto.backends.base import Plant
    from flexauto.control import RunOptions

__all__ = ["BACKENDS", "register"]

BACKENDS = ("sim", "mujoco", "can-twin", "can")
MAX_CONTEXTS = 10_000  # most contexts `validate` draws


def _gain(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        number = float(value)
        if not abs(number) <= 1e9:  # NaN, inf and absurd values
            raise ValueError
        return name.strip(), number
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=VALUE with a finite VALUE (|VALUE| <= 1e9), e.g. k_v=40, got {text!r}"
        ) from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``validate``."""
    p = sub.add_parser(
        "run",
        help="run a task trajectory with the generated controller on the MuJoCo twin",
        description="Generate the controller of the robot in DIR from its module data and run "
        "the task trajectory at 500 Hz on the plant. Writes run.json, log.npz, tracking.png "
        "(and run.rrd with --rerun) into --out.",
    )
    _add_task_arguments(p)
    _add_plant_arguments(p)
    _add_controller_arguments(p)
    # the CAN backend adds its options (--config, --hardware, --inject, ...); python-can and
    # canopen are dependencies, and can_cmds imports them only inside its handlers
    from flexauto.cli.can_cmds import add_can_arguments

    add_can_arguments(p, run=True)
    p.set_defaults(func=_run)
    _add_validate(sub)


def _add_task_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s robot, task, scene, backend and output options."""
    p.add_argument("--robot", type=Path, required=True, help="robot folder (flexauto assemble)")
    p.add_argument("--task", type=Path, required=True, help="traj.npz (flexauto reproduce)")
    p.add_argument("--scene", help="scene name (door, pick_place) or folder; default: none")
    p.add_argument("--frames", type=Path, help="frames.json moving the scene (default: traj's)")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="sim",
        help="plant: sim (= mujoco, the MuJoCo twin; default), can-twin (the same twin behind "
        "simulated CiA 402 drives on a virtual CAN bus) or can (real drives, needs --hardware)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--rerun", action="store_true", help="also write run.rrd")


def _add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s disturbances, payload, model errors and measurement realism."""
    p.add_argument(
        "--disturb",
        action="append",
        default=[],
        metavar="F@T[:D[:AXIS]]",
        help="force pulse on the tool: F [N] at task time T [s] for D [s] (default 0.1) along "
        "AXIS (x, y, z, -y, or ax,ay,az; default y); repeatable",
    )
    p.add_argument(
        "--payload-error",
        type=float,
        default=0.0,
        help="controller's end-effector mass error, e.g. 0.3 = 30 %% too heavy",
    )
    p.add_argument(
        "--payload",
        type=float,
        default=0.0,
        metavar="KG",
        help="mass the tool carries in the plant [kg] (the controller knows it, up to "
        "--payload-error)",
    )
    p.add_argument("--friction-error", type=float, default=0.0, help="controller's friction error")
    p.add_argument(
        "--realistic",
        action="store_true",
        help="measurement noise and one period of delay (quantisation is always on)",
    )


def _add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s gains, pressing force, settling, timing and output verbosity."""
    p.add_argument(
        "--gain",
        type=_gain,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller gain (see flexauto.control.Gains); repeatable",
    )
    p.add_argument(
        "--press-force",
        type=float,
        metavar="N",
        help="pressing force of a spring-loaded tool [N] (default: the scene's task wrench)",
    )
    p.add_argument("--settle", type=float, default=0.5, help="hold after the task [s]")
    p.add_argument(
        "--timing",
        choices=("ranked", "task"),
        default="ranked",
        help="ranked (default): the time law and start configuration synthesis ranked the "
        "robot with (DIR/joint_trajectory.npz, when DIR is a synthesis' best/ and the task is "
        "the one it was ranked for); task: the trajectory's own timing",
    )
    p.add_argument("--quiet", action="store_true", help="print only the summary line")


def _add_validate(sub: argparse._SubParsersAction) -> None:
    """Add ``validate``."""
    v = sub.add_parser(
        "validate",
        help="run N random new task contexts through reproduce -> check -> run",
        description="Learn the scene's task from its demonstrations, draw N new task "
        "contexts inside the demonstrated region, reproduce, check and run each on one "
        "fixed assembly; report the success rate and the error distribution "
        "(validation.json in --out).",
    )
    v.add_argument("--scene", required=True, help="scene name (door, pick_place) or folder")
    v.add_argument("--contexts", type=int, default=10, help="number of contexts (default 10)")
    v.add_argument("--robot", type=Path, help="robot folder (default: the 6-DOF paper arm)")
    v.add_argument("--executor", choices=["local", "ray"], default="local")
    v.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    v.add_argument("--seed", type=int, default=0, help="context sampler seed")
    v.add_argument("--out", type=Path, required=True, help="output folder")
    v.set_defaults(func=_validate)


def _check_run_options(args: argparse.Namespace) -> None:
    """The numbers ``run`` takes, each within its accepted range (before anything runs)."""
    float_in_range(args.settle, "--settle", 0.0, 60.0, ControlError)
    float_in_range(args.payload, "--payload", 0.0, 100.0, ControlError)
    float_in_range(args.payload_error, "--payload-error", -1.0, 10.0, ControlError, open_low=True)
    float_in_range(args.friction_error, "--friction-error", -1.0, 10.0, ControlError,
                   open_low=True)  # fmt: skip
    if args.press_force is not None:
        float_in_range(args.press_force, "--press-force", 0.0, 1e4, ControlError)
    if getattr(args, "speed_scale", None) is not None:
        float_in_range(args.speed_scale, "--speed-scale", 0.0, 1.0, ControlError, open_low=True)


def _run(args: argparse.Namespace) -> int:
    _check_run_options(args)
    with StagedOutput.folder(args.out) as out:  # --out is as it was unless the run finishes
        return _run_into(args, out)


def _run_into(args: argparse.Namespace, out: StagedOutput) -> int:
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.control import run_task
    from flexauto.control.reference import load_traj
    from flexauto.viz import save_run

    if not args.task.is_file():
        raise ControlError(f"{args.task}: no such trajectory file")
    load_traj(args.task)  # every input is read (and refused) before anything is written
    assembly, library = load_robot(args.robot)
    if getattr(args, "dry_run", False) and args.backend in ("can-twin", "can"):
        from flexauto.cli.can_cmds import dry_run

        return dry_run(args, assembly)  # discovers and checks; enables no drive
    options = _run_options(args)
    law, why, eliminated = (
        _time_law(args, assembly, library)
        if args.timing == "ranked"
        else (None, "--timing task", "")
    )
    if eliminated:  # the verdict `flexauto check` gives: one truth for the task
        print(f"not run: {eliminated} (the verdict of flexauto check; --timing task runs the "
              "trajectory's own timing anyway)")  # fmt: skip
        return 3
    if not args.quiet and why:
        print(f"timing: {why}")
    options = dataclasses.replace(options, time_law=law)
    try:
        result = run_task(assembly, args.task, scene=args.scene, options=options)
    except Exception as exc:  # a plant fault mid-run carries the run up to it
        partial = getattr(exc, "result", None)
        if partial is None:
            raise
        result = partial
    save_run(result, out.path, plots=True, rerun=args.rerun)
    m = result.metrics
    if not args.quiet:
        _print_run(m)
    _say_unapplied_pulses(args.disturb, options.plant.pulses, m)
    status = "ok" if result.ok else f"FAILED ({result.failure})"
    print(f"run {status}{_path_note(m)}; wrote {args.out}/run.json, log.npz, tracking.png"
          + (", run.rrd" if args.rerun else ""))  # fmt: skip
    if result.error is not None:  # a plant fault stopped the run; the log up to it is saved
        print(f"flexauto run: {m['fault']}", file=sys.stderr)
        return int(getattr(result.error, "exit_code", 4))
    return 0 if result.ok else 3


def _path_note(m: dict[str, Any]) -> str:
    """The verdict line's path figure: the tick nearest its bar, or why none was judged."""
    path = m.get("path") or {}
    if str(m.get("failure", "")).startswith("off the path"):
        return ""  # the failure says it
    if not path.get("judged"):
        return f" (path not judged: {path['why']})" if path.get("why") else ""
    return (
        f" (path: {path['worst_error_mm']:.2f} mm off at t={path['worst_at_s']:.3f} s, "
        f"{path['worst_ratio']:.2f} of its bar {path['worst_bar_mm']:.1f} mm)"
    )


def _say_unapplied_pulses(texts: list[str], pulses: Any, m: dict[str, Any]) -> None:
    """A ``--disturb`` pulse that starts after the run's last tracking or holding tick was
    never applied (its time is known only once the time law is): said, not hidden."""
    phases = m.get("phases_s") or {}
    end = float(phases.get("track", 0.0)) + float(phases.get("hold", 0.0))
    for text, pulse in zip(texts, pulses, strict=True):
        if pulse.start >= end:
            print(
                f"warning: --disturb {text} starts at task time {pulse.start:g} s, after the "
                f"run's end ({end:.3f} s of task and hold): it was never applied"
            )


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


def _run_options(args: argparse.Namespace) -> RunOptions:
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
        from flexauto.cli.can_cmds import config_period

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


def _print_run(m: dict[str, Any]) -> None:
    """The run's figures from ``run.json``'s metrics ``m``, a line each."""
    tr = m["tracking"]
    print(
        f"robot {m['sequence']} in scene {m['scene']}: task {m['task_duration_s']:.2f} s "
        f"(time scale {m['time_scale']:.2f}), start-up {m['phases_s']['p2p']:.2f} s"
    )
    tl = m["time_law"]
    if tl["ranked_duration_s"] is not None:
        start = "from the ranked start" if tl["from_ranked_start"] else "NOT from the ranked start"
        print(f"timing: the ranked time law ({tl['ranked_duration_s']:.2f} s), {start}")
    if m["retime"]["limit"]:
        print(f"slower than ranked/planned: {m['retime']['limit']}")
    if m["collision"]:
        print(f"collision: {m['collision']}")
    if m.get("touch", {}).get("ticks"):  # a record: only deeper than 1 mm is a collision
        from flexauto.backends.collision import TOUCH_TOLERANCE

        within = "" if m["collision"] else (
            f" (touching: under the rule set's {TOUCH_TOLERANCE * 1e3:g} mm, no collision)"
        )  # fmt: skip
        print(f"touch: {m['touch']['text']}{within}")
    print(f"tracking: position RMS {tr['position_error_mm']['rms']:.3f} mm, max "
          f"{tr['position_error_mm']['max']:.3f} mm; orientation RMS "
          f"{tr['orientation_error_deg']['rms']:.3f} deg")  # fmt: skip
    if "contact_force" in m:
        cf = m["contact_force"]
        print(f"pressing: force {cf['mean_n']:.1f} N (min {cf['min_n']:.1f}, max "
              f"{cf['max_n']:.1f}), {100 * cf['fraction_within']:.1f} % within "
              f"{cf['target_n']:g} +- {cf['tolerance_n']:g} N")  # fmt: skip
    elif m.get("press", {}).get("touches") is False:
        print(
            f"pressing: none: the task presses {m['press']['target_n']:g} N, but its path "
            "never reaches a surface along the tool axis (is the workpiece elsewhere?)"
        )
    if "placement" in m:
        pl = m["placement"]
        print(f"placement: {pl['position_error_mm']:.2f} mm, {pl['angle_error_deg']:.2f} deg")
    ratio = max(m["torque"]["peak_over_limit"])
    free = sum(v is None or v == float("inf") for v in m["torque"].get("limit_nm", ()))
    if free:
        n = len(m["torque"]["limit_nm"])
        judged = f"peak torque {100 * ratio:.0f} % of limit" if free < n else "peak torque"
        print(f"{judged} ({free} of {n} joints have no torque limit: not judged); tick median "
              f"{m['timing']['tick_us_median']:.0f} us, p99 {m['timing']['tick_us_p99']:.0f} "
              f"us; loop {m['timing']['real_time_factor']:.1f}x real time, whole run "
              f"{m['timing']['run_real_time_factor']:.1f}x")  # fmt: skip
        return
    print(f"peak torque {100 * ratio:.0f} % of limit; tick median "
          f"{m['timing']['tick_us_median']:.0f} us, p99 {m['timing']['tick_us_p99']:.0f} us; "
          f"loop {m['timing']['real_time_factor']:.1f}x real time, whole run "
          f"{m['timing']['run_real_time_factor']:.1f}x")  # fmt: skip


def _time_law(args: argparse.Namespace, assembly: Any, library: Any) -> tuple[Any, str, str]:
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
    from flexauto.cli.can_cmds import run_plant_factory

    return run_plant_factory(args)  # type: ignore[return-value]


def _validate(args: argparse.Namespace) -> int:
    int_in_range(args.contexts, "--contexts", 1, MAX_CONTEXTS, ControlError)
    int_in_range(args.seed, "--seed", 0, 2**32 - 1, ControlError)  # numpy's seed range
    from flexauto.synthesis.executor import check_workers

    check_workers(args.workers)
    with StagedOutput.folder(args.out) as out:
        return _validate_into(args, out)


def _validate_into(args: argparse.Namespace, out: StagedOutput) -> int:
    from flexauto.pipeline.validate import ContextResult, validate_scene

    sequence, library = None, None
    if args.robot is not None:
        from flexauto.assembly.robot_dir import load_robot

        robot, modules = load_robot(args.robot)
        sequence, library = robot.sequence, (str(modules.root), bool(modules.repairs))

    def progress(r: ContextResult) -> None:
        status = "ok  " if r.success else "FAIL"
        figs = ", ".join(f"{k} {v:.3g}" for k, v in r.metrics.items())
        note = f" ({r.reason})" if r.reason else ""
        print(f"  context {r.index:3d}: {status} {figs}{note}", flush=True)

    report = validate_scene(args.scene, args.contexts, sequence, args.executor, args.workers,
                            args.seed, progress, library)  # fmt: skip
    path = out.final(report.save(out.path))
    for note in report.notes:  # what `flexauto learn` says about the task model
        print(f"  model: {note}")
    doc = report.as_dict()
    print(f"  check and twin agree on {doc['check_agrees']}/{doc['contexts']} contexts "
          f"(check refuses, the twin does the task: {doc['check_refuses_twin_ok']}; check "
          f"passes, the twin fails: {doc['check_passes_twin_fails']})")  # fmt: skip
    print(f"{doc['successes']}/{doc['contexts']} contexts succeeded "
          f"({100 * report.success_rate:.0f} %) with {report.sequence} in {report.scene}; "
          f"wrote {path}")  # fmt: skip
    return 0
