"""Synthesis benchmarks.

1. ``flexauto synthesize --scene door`` and ``--scene pick_place`` end to end, each as a
   fresh process (process start to report), ``--workers 2``: the stage and per-candidate
   times the command prints, and the median wall time against the targets (3 s, 5 s).
   ``--demo`` also times ``flexauto demo --scene all`` (target 30 s). Every command runs
   with ``FLEXAUTO_CACHE`` on a new empty folder: the first run is cold (the scene's
   demonstrations are learned and reproduced), the others warm (the cached scene
   trajectory and, for the demo, the cached task models); the first run and the median of
   the others are printed, each with the CPU time of all its processes (user + system,
   workers included: on a loaded machine the wall time says little) and the load.
   ``--stage-cpu`` runs each synthesis once more as a fresh process with ``--workers 1``
   (everything in one process, the scene task learned in it too: no ``scene_prefetch``
   child) and prints the CPU time [s] of each part -- imports, the
   scene task (learned on an empty cache, then cached), every expensive stage (per
   candidate too), the closed loop, the outputs, the rest (search, ranking, command line)
   -- beside its wall time and the load.
2. Cheap-filter throughput (rules = streaming enumerator, DOF, reach) on an enlarged module
   set with more than 10 million candidates.

``--cold N`` adds N interleaved cold pairs per scene: a new empty cache (the scene task learned
in the background, ``flexauto/synthesis/scene_prefetch.py``) against ``FLEXAUTO_CACHE=off``
(learned first, in the command's process): medians and their ratio, in the same run.

Bytecode: the first line says how many of flexauto's modules have no up-to-date ``.pyc``. With
``PYTHONDONTWRITEBYTECODE=1`` (set in this project's shells) the editable checkout never gets
any, so every fresh process compiles the ~115 modules ``synthesize`` imports from source
(about 0.2 s of CPU in the command's process); a regular ``pip install`` writes them.
``--bytecode`` compiles them first (``python -m compileall flexauto``, into the ignored
``__pycache__`` folders), as such an install would.

Run: ``python benchmarks/bench_synthesis.py [--skip-e2e] [--skip-cheap] [--demo] [--runs N]
[--cold N] [--limit N] [--bytecode]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from flexauto.assembly.enumerate import count_assemblies
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis import DofStage, ModuleTable, ReachStage, RulesStage, SynthesisTask

BIG = {"base": 1, "pb145": 5, "pb115": 5, "link350": 9, "pen": 1}


TARGETS = {"door": 3.0, "pick_place": 5.0}  # [s] end to end on 2 cores (issue 13)


def _children_cpu() -> float:
    """CPU time [s] (user + system) of every finished child process so far, workers included
    (the wall time on a loaded machine says little; this does not depend on the load)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _timed_runs(
    args: list[str], runs: int
) -> tuple[list[float], list[float], list[float], str, int]:
    """Run ``flexauto ARGS --out <temp>`` ``runs`` times on one new empty cache folder (the
    first run cold, the others warm): wall times [s], CPU times of all processes [s], the
    1-minute load before each run, the last run's stdout and exit code."""
    walls, cpus, loads, text, code = [], [], [], "", 0
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, FLEXAUTO_CACHE=cache)
        for _ in range(runs):
            with tempfile.TemporaryDirectory() as out:
                loads.append(os.getloadavg()[0])
                t, c = time.perf_counter(), _children_cpu()
                proc = subprocess.run(
                    [sys.executable, "-m", "flexauto.cli", *args, "--out", out],
                    capture_output=True, text=True, check=False, env=env,
                )  # fmt: skip
                walls.append(time.perf_counter() - t)
                cpus.append(_children_cpu() - c)
            text, code = proc.stdout.strip(), proc.returncode
    return walls, cpus, loads, text, code


def _summary(walls: list[float], cpus: list[float], loads: list[float]) -> str:
    first = f"first run (cold cache) {walls[0]:.2f} s, CPU {cpus[0]:.2f} s, load {loads[0]:.2f}"
    if len(walls) < 2:
        return first
    return (
        f"{first}; warm (median of {len(walls) - 1}) {np.median(walls[1:]):.2f} s, CPU "
        f"{np.median(cpus[1:]):.2f} s, load {min(loads[1:]):.2f}-{max(loads[1:]):.2f}"
    )


def cold_pairs(scene: str, pairs: int, workers: int) -> None:
    """Cold runs, ``pairs`` times interleaved: on a new empty cache (the scene task learned by
    the ``scene_prefetch`` child while the command imports) and with ``FLEXAUTO_CACHE=off``
    (learned in the command's own process first, as before the child): medians, same run."""
    args = ["synthesize", "--scene", scene, "--workers", str(workers)]
    child, off, loads = [], [], []
    for _ in range(pairs):
        loads.append(os.getloadavg()[0])
        child.append(_timed_runs(args, 1)[0][0])
        with tempfile.TemporaryDirectory() as out:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "flexauto.cli", *args, "--out", out],
                           capture_output=True, check=False,
                           env=dict(os.environ, FLEXAUTO_CACHE="off"))  # fmt: skip
            off.append(time.perf_counter() - t)
    a, b = float(np.median(child)), float(np.median(off))
    target = TARGETS.get(scene, float("nan"))
    print(f"synthesis {scene} cold ({workers} workers, median of {pairs}): new empty cache "
          f"{a:.2f} s (target {target:.1f} s, {a / target:.2f}x) | reference FLEXAUTO_CACHE=off "
          f"{b:.2f} s | {b / a:.2f}x | load {min(loads):.2f}-{max(loads):.2f}")  # fmt: skip


def end_to_end(scene: str, runs: int, workers: int) -> None:
    """``flexauto synthesize --scene SCENE`` as a fresh process, ``runs`` times: prints the
    stage and per-candidate times of the last run and one line with the wall and CPU times
    (first run cold, the others warm)."""
    args = ["synthesize", "--scene", scene, "--workers", str(workers)]
    walls, cpus, loads, text, code = _timed_runs(args, runs)
    timing = [ln for ln in text.splitlines() if " x, " in ln or ln.startswith("funnel")]
    print("\n".join(timing))
    wall = float(np.median(walls[1:] or walls))
    target = TARGETS.get(scene, float("nan"))
    print(f"synthesis {scene} end to end ({workers} workers): warm {wall:.2f} s | target "
          f"{target:.1f} s | ratio {wall / target:.2f}x | {_summary(walls, cpus, loads)} | "
          f"exit code {code} | load now {os.getloadavg()[0]:.2f}")  # fmt: skip


def demo(runs: int) -> None:
    """``flexauto demo --scene all`` (the whole chain on both scenes): wall and CPU times,
    first run cold, the others warm."""
    walls, cpus, loads, _, code = _timed_runs(["demo", "--scene", "all"], runs)
    wall = float(np.median(walls[1:] or walls))
    print(
        f"flexauto demo --scene all: warm {wall:.2f} s | target 30 s | ratio "
        f"{wall / 30.0:.2f}x | {_summary(walls, cpus, loads)} | exit code {code} | load now "
        f"{os.getloadavg()[0]:.2f}"
    )


_PARTS = (
    ("scene task", "flexauto.synthesis.task", "SynthesisTask", "from_scene"),
    ("kinematic+static", "flexauto.synthesis.kinematic", "KinematicStaticStage", "apply"),
    ("collision", "flexauto.synthesis.collision", "CollisionStage", "apply"),
    ("time scaling", "flexauto.synthesis.timing", "TimeScalingStage", "apply"),
    ("dynamics", "flexauto.synthesis.dynamics", "DynamicReplayStage", "apply"),
    ("closed loop", "flexauto.synthesis.closed_loop", "ClosedLoopStage", "run"),
    ("outputs", "flexauto.synthesis.report", None, "write_outputs"),
)


def _stage_cpu_child(scene: str) -> None:
    """In this process: ``flexauto synthesize --scene SCENE --workers 1`` with each part's
    CPU and wall time accumulated; prints one line per part."""
    import importlib

    w0 = time.perf_counter()
    from flexauto.cli import main as cli_main  # what the command imports before it runs
    from flexauto.cli import synthesis_cmds  # noqa: F401
    from flexauto.synthesis import closed_loop, pipeline, report  # noqa: F401

    # CPU since the process started (the interpreter and this script's imports included);
    # wall from here only
    spent = {"start + imports": [0, time.process_time(), time.perf_counter() - w0]}

    def timed(name: str, fn):  # type: ignore[no-untyped-def]
        def wrapper(*args, **kwargs):  # type: ignore[no-untyped-def]
            c, w = time.process_time(), time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                row = spent.setdefault(name, [0, 0.0, 0.0])
                row[0] += 1
                row[1] += time.process_time() - c
                row[2] += time.perf_counter() - w

        return wrapper

    # everything in this process: no background learning of the scene task (scene_prefetch),
    # so the scene task's CPU is counted where it is spent
    import flexauto.synthesis.scene_prefetch as prefetch

    prefetch.prefetch_scene = lambda name: prefetch._nothing  # type: ignore[assignment]
    for name, module, cls, attr in _PARTS:
        owner = importlib.import_module(module)
        owner = getattr(owner, cls) if cls else owner
        fn = owner.__dict__[attr]
        if isinstance(fn, classmethod):
            setattr(owner, attr, classmethod(timed(name, fn.__func__)))
        else:
            setattr(owner, attr, timed(name, fn))
    with tempfile.TemporaryDirectory() as out:
        c1, w1 = time.process_time(), time.perf_counter()
        code = cli_main(["synthesize", "--scene", scene, "--out", out, "--workers", "1",
                         "--quiet"])  # fmt: skip
        total_c, total_w = time.process_time() - c1, time.perf_counter() - w1
    inner = [v for k, v in spent.items() if k != "start + imports"]
    spent["rest (search, ranking, CLI)"] = [
        0, total_c - sum(v[1] for v in inner), total_w - sum(v[2] for v in inner)
    ]  # fmt: skip
    for name, (n, cpu, wall) in spent.items():
        each = f", {1e3 * cpu / n:8.1f} ms CPU per call" if n else ""
        print(f"  {name:>28}: CPU {cpu:6.2f} s, wall {wall:6.2f} s{each} (x{n})")
    start_c, start_w = spent["start + imports"][1:]
    print(f"  {'total':>28}: CPU {total_c + start_c:6.2f} s, wall {total_w + start_w:6.2f} s "
          f"(wall of the imports only) | exit code {code}")  # fmt: skip


def stage_cpu(scene: str) -> None:
    """CPU per part of one ``synthesize --scene SCENE --workers 1`` (fresh process), on an
    empty cache (cold) and again (warm)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, FLEXAUTO_CACHE=cache)
        for label in ("cold", "warm"):
            load = os.getloadavg()[0]
            proc = subprocess.run(
                [sys.executable, __file__, "--_stage-cpu-child", scene],
                capture_output=True, text=True, check=False, env=env,
            )  # fmt: skip
            print(f"synthesis {scene} CPU per part, 1 process, {label} cache (load {load:.2f} "
                  f"-> {os.getloadavg()[0]:.2f}):")  # fmt: skip
            print(proc.stdout.rstrip() or proc.stderr.strip()[-2000:])


def cheap_filters(limit: int | None) -> None:
    base = ModuleSet.load("lwa4p_paper", ee="pen")
    big = dataclasses.replace(base, counts=dict(BIG), name="lwa4p_big")
    n_total = count_assemblies(big)
    task = SynthesisTask.from_files(
        os.path.join(os.path.dirname(__file__), "..", "scenes", "door", "ground_truth.npz"),
        os.path.join(os.path.dirname(__file__), "..", "scenes", "door", "task.toml"),
    )
    table = ModuleTable.of(big)
    dof, reach = DofStage(table, task), ReachStage(table, task)
    n = passed = 0
    t = time.perf_counter()
    for names in RulesStage(big).stream():
        n += 1
        if not dof.reason(names) and not reach.reason(names):
            passed += 1
        if limit is not None and n >= limit:
            break
    dt = time.perf_counter() - t
    print(f"module set {BIG}: {n_total:,} candidates under the rules")
    print(f"cheap filters (enumerate + DOF + reach): {n:,} candidates in {dt:.2f} s = "
          f"{n / dt:,.0f} candidates/s, {passed:,} survive")  # fmt: skip


def bytecode(compile_first: bool) -> None:
    """Print how many of flexauto's modules lack an up-to-date ``.pyc``; ``compile_first``:
    compile them first (``compileall``, as a regular install does)."""
    import compileall
    import importlib.util
    from pathlib import Path

    import flexauto

    root = Path(flexauto.__file__).parent
    if compile_first:
        compileall.compile_dir(str(root), quiet=1)
    files = sorted(root.rglob("*.py"))

    def stale(src: Path) -> bool:
        pyc = Path(importlib.util.cache_from_source(str(src)))
        return not pyc.is_file() or pyc.stat().st_mtime < src.stat().st_mtime

    n = sum(stale(f) for f in files)
    how = "compiled first: --bytecode" if compile_first else "each process compiles them"
    flag = os.environ.get("PYTHONDONTWRITEBYTECODE", "")
    print(f"bytecode: {n} of {len(files)} flexauto modules without an up-to-date .pyc ({how}); "
          f"PYTHONDONTWRITEBYTECODE={flag!r}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--skip-e2e", action="store_true")
    ap.add_argument("--skip-cheap", action="store_true")
    ap.add_argument("--demo", action="store_true", help="also time `flexauto demo --scene all`")
    ap.add_argument(
        "--stage-cpu",
        action="store_true",
        help="also print the CPU time per part of one synthesis (1 process)",
    )
    ap.add_argument("--_stage-cpu-child", dest="child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cold", type=int, default=0, help="also N interleaved cold run pairs")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="stop the stream after N candidates")
    ap.add_argument(
        "--bytecode", action="store_true",
        help="compile flexauto's .pyc first, as a regular pip install does (see the docstring)",
    )  # fmt: skip
    args = ap.parse_args()
    if args.child:
        _stage_cpu_child(args.child)
        return
    bytecode(args.bytecode)
    if not args.skip_e2e:
        for scene in ("door", "pick_place"):
            end_to_end(scene, args.runs, args.workers)
            if args.cold:
                cold_pairs(scene, args.cold, args.workers)
    if args.stage_cpu:
        for scene in ("door", "pick_place"):
            stage_cpu(scene)
    if args.demo:
        demo(args.runs)
    if not args.skip_cheap:
        cheap_filters(args.limit)


if __name__ == "__main__":
    main()
