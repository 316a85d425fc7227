"""``flexauto run``: execute a task with the generated controller on a plant."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from flexauto.cli.outputs import StagedOutput
from flexauto.cli.run_args import (
    BACKENDS,
    add_controller_arguments,
    add_plant_arguments,
    add_task_arguments,
    check_run_options,
)
from flexauto.cli.run_options import choose_time_law, run_options
from flexauto.cli.run_report import path_note, print_run, say_unapplied_pulses
from flexauto.errors import ControlError
from flexauto.files import int_in_range

__all__ = ["BACKENDS", "register"]

MAX_CONTEXTS = 10_000  # most contexts `validate` draws


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``validate``."""
    p = sub.add_parser(
        "run",
        help="run a task trajectory with the generated controller on the MuJoCo twin",
        description="Generate the controller of the robot in DIR from its module data and run "
        "the task trajectory at 500 Hz on the plant. Writes run.json, log.npz, tracking.png "
        "(and run.rrd with --rerun) into --out.",
    )
    add_task_arguments(p)
    add_plant_arguments(p)
    add_controller_arguments(p)
    # the CAN backend adds its options (--config, --hardware, --inject, ...); python-can and
    # canopen are dependencies, and can_run imports them only inside its functions
    from flexauto.cli.can_run import add_can_arguments

    add_can_arguments(p, run=True)
    p.set_defaults(func=_run)
    _add_validate(sub)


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


def _run(args: argparse.Namespace) -> int:
    check_run_options(args)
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
        from flexauto.cli.can_run import dry_run

        return dry_run(args, assembly)  # discovers and checks; enables no drive
    options = run_options(args)
    law, why, eliminated = (
        choose_time_law(args, assembly, library)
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
        print_run(m)
    say_unapplied_pulses(args.disturb, options.plant.pulses, m)
    status = "ok" if result.ok else f"FAILED ({result.failure})"
    print(f"run {status}{path_note(m)}; wrote {args.out}/run.json, log.npz, tracking.png"
          + (", run.rrd" if args.rerun else ""))  # fmt: skip
    if result.error is not None:  # a plant fault stopped the run; the log up to it is saved
        print(f"flexauto run: {m['fault']}", file=sys.stderr)
        return int(getattr(result.error, "exit_code", 4))
    return 0 if result.ok else 3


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
