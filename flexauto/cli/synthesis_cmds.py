"""``flexauto synthesize`` and ``flexauto check``.

Exit codes: 0 a feasible assembly was found (``synthesize``) / the task is feasible
(``check``); 3 none is feasible — a result, with a report saying which stage stopped each
candidate; 2 bad input (from the dispatcher).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from flexauto.cli.outputs import StagedOutput
from flexauto.cli.synthesis_inputs import (
    DEFAULT_SET,
    add_inventory_arguments,
    check_tool,
    inventory_flags,
    load_inventory,
    load_task,
    other_situations,
    task_config,
    task_tool,
)
from flexauto.errors import SynthesisError
from flexauto.files import float_in_range, int_in_range

__all__ = ["DEFAULT_SET", "EXIT_INFEASIBLE", "inventory_flags", "load_inventory", "register"]

EXIT_INFEASIBLE = 3


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``synthesize`` and ``check`` to the subcommands."""
    p = sub.add_parser(
        "synthesize",
        help="find the best modular robot assembly for a task",
        description="Hierarchical synthesis: rules -> DOF -> reach -> kinematic+static -> "
        "collision -> time scaling -> dynamics -> rank. Exit code 3: no feasible assembly.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scene", help="a shipped scene under scenes/ (door, pick_place)")
    src.add_argument("--task", type=Path, help="traj.npz written by `flexauto reproduce`")
    p.add_argument("--task-config", type=Path, help="task.toml to go with --task")
    p.add_argument(
        "--also", type=Path, action="extend", nargs="+", default=[], metavar="TRAJ",
        help="another situation the robot will run: the task reproduced for other frames "
        "(traj.npz of `flexauto reproduce --frames`), read with the same task.toml; every "
        "assembly must also pass kinematic+static and collision there (one or more; repeatable)",
    )  # fmt: skip
    add_inventory_arguments(p)
    p.add_argument("--ee", help="end-effector of the set (default: the scene's tool)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument(
        "--time-limit", type=float, metavar="S",
        help="stop evaluating after S seconds and report the best so far; the partial "
        "results stay in OUT.partial.jsonl for --resume",
    )  # fmt: skip
    p.add_argument(
        "--resume", action="store_true",
        help="take the outcomes an interrupted run left in OUT.partial.jsonl instead of "
        "evaluating those candidates again",
    )  # fmt: skip
    p.add_argument("--objective", default="time", choices=["time", "energy", "modules", "mass"])
    p.add_argument("--executor", default="local", choices=["local", "ray"])
    p.add_argument("--workers", type=int, default=None, help="processes (default: cores)")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument(
        "--closed-loop", type=int, default=3, metavar="N",
        help="run up to N of the best feasible assemblies closed loop in the MuJoCo twin, "
        "best first, until one tracks (default 3; 0: skip)",
    )  # fmt: skip
    p.add_argument(
        "--tolerance", type=float, default=1.0,
        help="largest closed-loop tcp position error [mm] (default 1.0)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument(
        "--log-every", type=float, default=None, metavar="S",
        help="seconds between plain progress lines when stderr is not a terminal (a log file, "
        "a batch job; default 60; 0: every update)",
    )  # fmt: skip
    p.set_defaults(func=_synthesize)

    c = sub.add_parser(
        "check",
        help="check a fixed robot against a (new) task: kinematics, statics, collisions, "
        "time scaling, dynamics",
        description="Runs synthesis' stages for one assembly: kinematic, static and collision "
        "pose by pose (which sampled poses fail and why), then the time scaling and the MuJoCo "
        "dynamics replay (the duration synthesis would rank and run runs). Exit code 3: "
        "infeasible.",
    )
    what = c.add_mutually_exclusive_group(required=True)
    what.add_argument("--robot", type=Path, help="robot folder (assembly.json)")
    what.add_argument(
        "--sequence", help="assembly string over --modules / --module-db + --inventory"
    )
    add_inventory_arguments(c)
    c.add_argument("--task", type=Path, required=True, help="traj.npz")
    c.add_argument("--task-config", type=Path, help="task.toml (base pose, wrench, scene)")
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.set_defaults(func=_check)


def _synthesize(args: argparse.Namespace) -> int:
    from flexauto.synthesis.executor import check_workers

    check_workers(args.workers)
    int_in_range(args.closed_loop, "--closed-loop", 0, 1000, SynthesisError)
    float_in_range(args.tolerance, "--tolerance", 0.0, 1000.0, SynthesisError, open_low=True)
    if args.time_limit is not None:
        float_in_range(args.time_limit, "--time-limit", 0.0, 1e7, SynthesisError, open_low=True)
    if args.log_every is not None:
        float_in_range(args.log_every, "--log-every", 0.0, 1e7, SynthesisError)
    if args.address is not None and args.executor != "ray":  # was silently ignored
        raise SynthesisError(
            f"--address {args.address} names a Ray cluster, but the executor is "
            f"{args.executor!r}; add --executor ray, or drop --address"
        )
    learning = None
    if args.scene and args.task_config is None:  # learn the scene's task while we import
        from flexauto.synthesis.scene_prefetch import prefetch_scene

        learning = prefetch_scene(args.scene)
    with StagedOutput.folder(args.out) as out:  # --out is as it was unless synthesis finishes
        return _synthesize_into(args, out, learning)


def _synthesize_into(
    args: argparse.Namespace, out: StagedOutput, learning: Callable[[], None] | None = None
) -> int:
    from flexauto.synthesis.executor import make_executor
    from flexauto.synthesis.pipeline import synthesize
    from flexauto.synthesis.progress import LOG_INTERVAL, StageProgress
    from flexauto.synthesis.report import write_outputs

    if args.task_config is not None and args.task is None:
        raise SynthesisError("--task-config goes with --task traj.npz")
    tool = task_tool(task_config(args))
    if args.ee is not None and tool is not None and args.ee != tool:  # was exit 3: infeasible
        raise SynthesisError(
            f"--ee {args.ee!r}, but {task_config(args)}: [task] tool = {tool!r}; drop --ee "
            f"(the task's tool is used) or give --ee {tool!r}"
        )
    ee = args.ee if args.ee is not None else tool
    module_set = load_inventory(args, ee)
    for line in module_set.library.repairs:
        print(f"repaired inertia: {line}", file=sys.stderr)
    others = other_situations(args)  # (cheap, and its errors come before any learning)
    task = load_task(args, learning)
    executor = make_executor(args.executor, args.workers, args.address)
    journal = Path(f"{args.out}.partial.jsonl")
    every = LOG_INTERVAL if args.log_every is None else args.log_every
    with StageProgress(enabled=not args.quiet, interval=every) as progress:
        result = synthesize(
            task, module_set, args.objective, executor, progress.update,
            closed_loop=args.closed_loop, tolerance=args.tolerance * 1e-3,
            journal=journal, resume=args.resume, time_limit=args.time_limit,
            contexts=others,
        )  # fmt: skip
    write_outputs(result, task, module_set, out.path)
    counts = " -> ".join(
        f"{f.survived} ({f.not_run} not run)" if f.not_run else str(f.survived)
        for f in result.funnel
    )  # fmt: skip
    st = result.search
    cuts = ", ".join(f"{k} {v:,}" for k, v in st.cuts.items())
    print(f"search: {st.explored:,} nodes explored, {st.complete:,} of {st.total:,} rule "
          f"candidates complete; cuts: {cuts}; resumed {result.resumed:,}")  # fmt: skip
    for stage, (n, sec) in result.stage_times.items():
        each = f"{1e3 * sec / n:.3f} ms each" if n else "-"
        print(f"  {stage:>18}: {n:>10,} x, {sec:8.2f} s, {each}")
    top = next((r for r in result.ranking if r.assembly == result.best), None)
    ranked = "" if top is None else f" (task {top.duration:.2f} s)"
    print(f"funnel {result.raw_orderings} -> {counts}; best: {result.best or 'none'}{ranked}; "
          f"synthesis took {result.elapsed:.2f} s; wrote {args.out}/synthesis.json, "
          "report.md")  # fmt: skip
    if result.best is None and not result.stopped:
        last = next((f.stage for f in reversed(result.funnel) if f.entered and not f.survived), "")
        print(f"no feasible assembly: the {last or 'rules'} stage eliminated the last candidates")
    if result.stopped:
        print(f"{result.notes[-1]}: run it again with --resume (partial results in {journal})")
    else:
        journal.unlink(missing_ok=True)  # the run finished: nothing to resume
    return 0 if result.best is not None else EXIT_INFEASIBLE


def _check(args: argparse.Namespace) -> int:
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.synthesis.feasibility import check_assembly

    if args.robot is not None:
        from flexauto.cli.modules_cmds import robot_alone

        robot_alone(args)
        assembly, library = load_robot(args.robot)
    else:
        from flexauto.assembly.assembly import Assembly

        module_set = load_inventory(args, None)
        library = module_set.library
        assembly = Assembly.from_string(args.sequence, library)
    task = load_task(args)
    check_tool(assembly.names[-1], library.resolve, task_config(args))
    rep = check_assembly(assembly, library, task)
    if args.json:
        doc = {
            "assembly": rep.assembly, "feasible": rep.feasible, "branch": rep.branch,
            "collision": rep.collision, "timing": rep.timing, "duration": rep.duration,
            "poses": [p.__dict__ for p in rep.poses],
        }  # fmt: skip
        print(json.dumps(doc, indent=2))
    else:
        print(f"{rep.assembly}: {'feasible' if rep.feasible else 'NOT feasible'}")
        for p in rep.poses:
            status = p.problem or (f"ok ({p.position_error * 1e3:.3f} mm, "
                                   f"torque {p.torque_ratio:.0%} of peak)")  # fmt: skip
            print(f"  pose step {p.step:4d} t={p.t:7.3f} s: {status}")
        if rep.branch:
            print(f"  branch: {rep.branch}")
        if rep.collision:
            print(f"  collision: {rep.collision}")
        if rep.timing:
            print(f"  {rep.timing}")
        elif rep.duration is not None:
            print(f"  time scaling and dynamics: ok, {rep.duration:.3f} s (the duration "
                  "synthesis ranks and run runs)")  # fmt: skip
        sys.stdout.flush()
    return 0 if rep.feasible else EXIT_INFEASIBLE
