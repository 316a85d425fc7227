"""Synthesis outputs: ``synthesis.json``, ``report.md`` and the best robot's folder.

``DIR/synthesis.json`` keys: ``raw_orderings``, ``candidates`` (after rules), ``funnel``
(list of ``{stage, entered, eliminated, survived}``, with ``not_run`` and ``not_run_reason``
where a stage ran only some of the candidates that reached it: the closed loop runs the best
first until one tracks), ``eliminated`` (assembly -> ``{stage, reason}``),
``eliminated_truncated``, ``ranking`` (list of ``{assembly, objective,
value, duration}``, best first; at most ``max_listed``), ``ranking_truncated``, ``best``
(assembly string or null), ``objective``, ``task``, ``module_set``, ``closed_loop`` (assembly
-> ``{max_position_error_mm, rms_position_error_mm, eliminated}`` for the best few run in the
twin), ``notes``. Its content depends only on the inputs (no timings, no executor), so runs
with different executors give identical files. ``DIR/best/`` holds ``robot.xml``,
``robot.urdf``, ``dh.json``, ``assembly.json`` and ``joint_trajectory.npz`` (``t (N,)``
[s], ``q, qd, qdd (N, nq)`` in model joint order, ``tau (N, nq)`` from ``mj_inverse`` [N m]
/ [N], ``joint_names``, ``step (N,)`` (task step of each sample), ``task_time (N,)`` (the
task's own time at each sample: the time law ``flexauto run`` executes), ``task_span (2,)``
(first and last task time [s]), ``q_start (nq,)`` (the start configuration), ``q_samples (S, nq)``,
``sample_steps (S,)``, ``sample_time (S,)``, ``sample_position (S,
3)``, ``sample_quaternion (S, 4)``).
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.robot_dir import write_atomic
from flexauto.files import json_text
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.funnel_png import FunnelFigure, png
from flexauto.synthesis.pipeline import FunnelRow, SynthesisResult
from flexauto.synthesis.rank import OBJECTIVES
from flexauto.synthesis.task import SynthesisTask

__all__ = [
    "funnel_figure", "funnel_inputs", "result_json", "search_json", "timings_json", "write_outputs",
]  # fmt: skip


def _mm_or_none(metres: float) -> float | None:
    """An error [m] in mm for JSON; ``None`` (null) when the run gave no finite value."""
    return round(metres * 1e3, 6) if math.isfinite(metres) else None


def result_json(
    result: SynthesisResult, task: SynthesisTask, module_set: ModuleSet
) -> dict[str, Any]:
    """The content of ``synthesis.json``."""
    return {
        "raw_orderings": result.raw_orderings,
        "candidates": result.candidates,
        "funnel": [_funnel_row(f) for f in result.funnel],
        "eliminated": {
            seq: {"stage": st, "reason": why}
            for seq, (st, why) in sorted(result.eliminated.items())
        },
        "eliminated_truncated": result.eliminated_truncated,
        "ranking": [
            {
                "assembly": e.assembly,
                "objective": result.objective,
                "value": round(e.value, 9),
                "duration": round(e.duration, 9),
            }
            for e in result.ranking
        ],
        "ranking_truncated": result.ranking_truncated,
        "best": result.best,
        "objective": result.objective,
        "task": {
            "name": task.name,
            "source": task.source,
            "required_dof": task.required_dof,
            "samples": int(task.sample_indices.size),
        },
        "module_set": {"name": module_set.name, "end_effector": module_set.end_effector},
        "closed_loop": {
            seq: {
                "max_position_error_mm": _mm_or_none(r.max_error),
                "rms_position_error_mm": _mm_or_none(r.rms_error),
                "duration_s": round(r.duration, 9) if math.isfinite(r.duration) else None,
                "eliminated": bool(r.reason),
            }
            for seq, r in sorted(result.closed_loop.items())
        },
        "notes": result.notes,
        "complete": not result.stopped,
        "search": search_json(result),
        "top10": [
            {"rank": i, "assembly": e.assembly, "value": round(e.value, 9)}
            for i, e in enumerate(result.ranking[:10], 1)
        ],
    }


def _funnel_row(f: FunnelRow) -> dict[str, Any]:
    """One ``synthesis.json`` funnel row; ``not_run`` and ``not_run_reason`` only where the
    stage left some of the candidates that reached it untested (the closed loop)."""
    row: dict[str, Any] = {
        "stage": f.stage, "entered": f.entered, "eliminated": f.eliminated,
        "survived": f.survived,
    }  # fmt: skip
    if f.not_run:
        row.update(not_run=f.not_run, not_run_reason=f.not_run_reason)
    return row


def search_json(result: SynthesisResult) -> dict[str, Any]:
    """The tree search: nodes explored (and visited: twins walk once), cuts per reason,
    candidates eliminated per stage."""
    st = result.search
    return {
        "explored": st.explored,
        "visited": st.visited,
        "complete": st.complete,
        "rule_candidates": st.total,
        "cuts": dict(st.cuts),
        "eliminated_by_stage": dict(st.eliminated),
        "example_reasons": dict(sorted(st.reasons.items())),
    }


def timings_json(result: SynthesisResult) -> dict[str, Any]:
    """Per stage: candidates (tree nodes for ``search``), wall time [s] and per item [ms].

    Written to ``timings.json`` beside ``synthesis.json``, which stays free of anything
    that depends on the machine or the executor.
    """
    out: dict[str, Any] = {
        "elapsed_s": round(result.elapsed, 3), "executor": result.executor,
        "resumed": result.resumed,
    }  # fmt: skip
    for stage, (n, sec) in result.stage_times.items():
        out[stage] = {
            "n": n, "seconds": round(sec, 4), "ms_each": round(1e3 * sec / n, 4) if n else None,
        }  # fmt: skip
    return out


def funnel_inputs(result: SynthesisResult) -> FunnelFigure:
    """What ``funnel.png`` shows: candidates left after each stage, tree nodes and cuts."""
    return FunnelFigure.of(result.funnel, result.search)


def funnel_figure(result: SynthesisResult, path: Path) -> Path:
    """``funnel.png``: candidates left after each stage (log scale) with the eliminations."""
    write_atomic(path, png(funnel_inputs(result)))
    return path


def report_markdown(result: SynthesisResult, task: SynthesisTask, module_set: ModuleSet) -> str:
    """The content of ``report.md``: funnel, ranking, and what stopped each candidate."""
    head = (
        f"# Synthesis: task `{task.name}`, module set `{module_set.name}`\n\n"
        f"Task: {task.source}. Objective: {result.objective} [{OBJECTIVES[result.objective]}].\n\n"
    )
    parts = (_funnel_md(result), _search_md(result), _ranking_md(result),
             _closed_loop_md(result), _eliminated_md(result))  # fmt: skip
    return head + "".join(parts) + "".join(f"\nNote: {note}\n" for note in result.notes)


def _funnel_md(result: SynthesisResult) -> str:
    """``report.md``'s funnel table and line."""
    w = ["## Funnel\n\n| stage | entered | eliminated | survived |\n|---|---:|---:|---:|\n"]
    for f in result.funnel:
        w.append(f"| {f.stage} | {f.entered:,} | {f.eliminated:,} | {f.survived:,} |\n")
    counts = [result.funnel[0].entered] + [f.survived for f in result.funnel]
    w.append("\nFunnel: " + " -> ".join(f"{n:,}" for n in counts) + "\n\n")
    for f in result.funnel:
        if f.not_run:
            w.append(f"{f.stage}: ran {f.entered:,} of the {f.reached:,} that reached it; "
                     f"{f.not_run:,} not run: {f.not_run_reason}.\n\n")  # fmt: skip
    w.append("![funnel](funnel.png)\n\n")
    return "".join(w)


def _search_md(result: SynthesisResult) -> str:
    """``report.md``'s search section: the tree's cuts and each stage's time."""
    tree = result.search
    w = [f"## Search\n\nPruned tree: {tree.explored:,} nodes explored, {tree.complete:,} "
         f"complete candidates reached the expensive stages, of {tree.total:,} the rules "
         "allow.\n\n"]  # fmt: skip
    w.append("| cut | branches |\n|---|---:|\n")
    for why, n in tree.cuts.items():
        w.append(f"| {why} | {n:,} |\n")
    w.append("\n| stage | candidates | seconds | ms each |\n|---|---:|---:|---:|\n")
    for stage, (n, sec) in result.stage_times.items():
        each = f"{1e3 * sec / n:.3f}" if n else "-"
        w.append(f"| {stage} | {n:,} | {sec:.2f} | {each} |\n")
    if result.resumed:
        w.append(f"\n{result.resumed:,} outcomes were taken from the partial results of an "
                 "earlier run.\n")  # fmt: skip
    w.append("\n")
    return "".join(w)


def _ranking_md(result: SynthesisResult) -> str:
    """``report.md``'s ranking table and best assembly (or that none is feasible)."""
    if not result.ranking:
        return ("## Ranking\n\n**No feasible assembly.** Every candidate was eliminated; the "
                "stage and reason of each are listed below.\n\n")  # fmt: skip
    unit = OBJECTIVES[result.objective]
    w = [f"## Ranking\n\n| # | assembly | {result.objective} [{unit}] | duration [s] |\n"]
    w.append("|---:|---|---:|---:|\n")
    for i, e in enumerate(result.ranking, 1):
        w.append(f"| {i} | `{e.assembly}` | {e.value:.4g} | {e.duration:.3f} |\n")
    if result.ranking_truncated:
        w.append(f"\n(the best {len(result.ranking):,}; the funnel counts every feasible one)\n")
    w.append(f"\nBest: `{result.best}`.\n\n")
    return "".join(w)


def _closed_loop_md(result: SynthesisResult) -> str:
    """``report.md``'s closed-loop table (empty when the stage did not run)."""
    if not result.closed_loop:
        return ""
    w = ["## Closed loop (MuJoCo twin, generated controller)\n\n"]
    w.append("| assembly | max tcp error [mm] | RMS [mm] | result |\n|---|---:|---:|---|\n")
    for seq, r in sorted(result.closed_loop.items()):
        verdict = "eliminated" if r.reason else "tracks"
        w.append(f"| `{seq}` | {r.max_error * 1e3:.3f} | {r.rms_error * 1e3:.3f} | {verdict} |\n")
    w.append("\n")
    return "".join(w)


def _eliminated_md(result: SynthesisResult) -> str:
    """``report.md``'s eliminations: counts per stage, then up to 500 by name."""
    w = ["## Eliminated\n\n"]
    order = {f.stage: i for i, f in enumerate(result.funnel)}
    rows = sorted(result.eliminated.items(), key=lambda kv: (order.get(kv[1][0], 99), kv[0]))
    for f in result.funnel[1:]:
        if f.eliminated:
            w.append(f"- {f.stage}: {f.eliminated:,}\n")
    w.append("\n| assembly | stage | reason |\n|---|---|---|\n")
    for seq, (st, why) in rows[:500]:
        w.append(f"| `{seq}` | {st} | {why} |\n")
    if len(result.eliminated) > 500 or result.eliminated_truncated:
        w.append("\n(more eliminations in synthesis.json / the funnel counts)\n")
    return "".join(w)


def write_outputs(
    result: SynthesisResult, task: SynthesisTask, module_set: ModuleSet, out: Path | str
) -> dict[str, Path]:
    """Write ``synthesis.json``, ``report.md``, ``funnel.png`` and, when there is one,
    ``best/``."""
    out = Path(out)
    files = {"json": out / "synthesis.json", "report": out / "report.md"}
    write_atomic(files["json"], json_text(result_json(result, task, module_set)))
    files["timings"] = out / "timings.json"
    write_atomic(files["timings"], json_text(timings_json(result)))
    files["funnel"] = funnel_figure(result, out / "funnel.png")
    write_atomic(files["report"], report_markdown(result, task, module_set))
    if result.best is not None:
        cand = result.feasible[result.best]
        assembly = Assembly.from_string(result.best, module_set.library)
        from flexauto.assembly.export import write_robot_dir

        files.update(write_robot_dir(assembly, module_set.library, out / "best"))
        traj = cand.trajectory
        assert traj is not None and cand.q_samples is not None
        buf = io.BytesIO()
        np.savez(
            buf, t=traj["t"], q=traj["q"], qd=traj["qd"], qdd=traj["qdd"], tau=traj["tau"],
            step=traj["step"], task_time=traj["task_time"],
            task_span=np.array([task.t[0], task.t[-1]]), q_start=traj["q"][0],
            joint_names=np.array([j.name for j in assembly.joints]),
            q_samples=cand.q_samples, sample_steps=task.sample_indices,
            sample_time=task.t[task.sample_indices],
            sample_position=task.position[task.sample_indices],
            sample_quaternion=task.quaternion[task.sample_indices],
        )  # fmt: skip
        files["trajectory"] = out / "best" / "joint_trajectory.npz"
        write_atomic(files["trajectory"], buf.getvalue())
    return files
