"""The hierarchical synthesis: candidates stream through increasingly expensive stages.

The rules stage (the enumerator) streams candidates; the cheap stages (DOF, reach) filter them
in this process; the survivors go to the executor, where each candidate runs the expensive
stages in order (kinematic + static, collision, time scaling, dynamics) until one eliminates it
(:mod:`flexauto.synthesis.expensive`). Funnel counts and eliminations are collected as results
come back (in input order), feasible candidates are ranked as they come back
(:mod:`flexauto.synthesis.run_state`). Memory stays bounded: candidates are never listed,
at most a few per worker are in flight, at most ``max_listed`` eliminations and ``max_listed``
ranking entries are kept by name (the funnel counts every one), and only the best few feasible
candidates (those the closed loop and ``best/`` need) are kept, with their arrays. The outcome
is a :class:`~flexauto.synthesis.result.SynthesisResult`; the names of those modules are also
importable from here.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.cheap import RulesStage
from flexauto.synthesis.closed_loop import DEFAULT_TOLERANCE, ClosedLoopOutcome
from flexauto.synthesis.executor import LocalExecutor, RayExecutor, SerialExecutor
from flexauto.synthesis.expensive import (
    CONTEXT_STAGES,
    EXPENSIVE_STAGES,
    EvalContext,
    evaluate,
    evaluate_timed,
)
from flexauto.synthesis.journal import Journal, inputs_digest, read_journal
from flexauto.synthesis.rank import OBJECTIVES, RankEntry
from flexauto.synthesis.result import FunnelRow, SynthesisResult
from flexauto.synthesis.run_state import FUNNEL_STAGES, Progress, _SynthesisRun
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask

__all__ = [
    "CONTEXT_STAGES", "EXPENSIVE_STAGES", "FUNNEL_STAGES", "EvalContext", "FunnelRow", "Progress",
    "SynthesisResult", "evaluate", "evaluate_timed", "synthesize",
]  # fmt: skip

MAX_LISTED = 100_000


def synthesize(
    task: SynthesisTask,
    module_set: ModuleSet,
    objective: str = "time",
    executor: SerialExecutor | LocalExecutor | RayExecutor | None = None,
    progress: Progress | None = None,
    max_listed: int = MAX_LISTED,
    closed_loop: int = 0,
    tolerance: float = DEFAULT_TOLERANCE,
    journal: Path | None = None,
    resume: bool = False,
    time_limit: float | None = None,
    contexts: Mapping[str, SynthesisTask] | None = None,
) -> SynthesisResult:
    """Find every assembly of ``module_set`` that can do ``task`` and rank them.

    Args:
        task: The task.
        module_set: Modules and rules.
        objective: ``time``, ``energy``, ``modules`` or ``mass``.
        executor: Where the expensive stages run (default: in this process).
        progress: Called with (stage, entered, survived) as counts change.
        max_listed: Eliminations kept by name.
        closed_loop: Run up to this many of the best feasible assemblies closed loop in the
            twin, best first, until one tracks within ``tolerance`` (0: skip the stage).
        tolerance: Largest closed-loop tcp position error [m].
        journal: File the expensive stages' outcomes are appended to as they come back
            (:mod:`flexauto.synthesis.journal`; None: none).
        resume: Take the outcomes already in ``journal`` instead of evaluating them again.
        time_limit: Stop feeding the expensive stages after this many seconds [s] (None: no
            limit); the stopped result (``stopped``) ranks what was evaluated, ``resume``
            with the same ``journal`` continues it.
        contexts: Other situations the robot will run in, by name (the task reproduced for
            other frame poses): a feasible assembly must also pass the kinematic + static
            and collision stages on each (an elimination there names the context), so that
            a robot at the edge of its workspace on ``task`` alone is not ranked. The
            ranking (time scaling, dynamics, closed loop) is on ``task``.

    Raises:
        SynthesisError: Unknown objective, a stage rejects the task configuration, or the
            journal to resume belongs to another run.
    """
    from flexauto.errors import SynthesisError

    if objective not in OBJECTIVES:
        raise SynthesisError(f"objective {objective!r}; choose one of {sorted(OBJECTIVES)}")
    start = time.perf_counter()
    executor = executor or SerialExecutor()
    library = module_set.library
    rules = RulesStage(module_set)
    search = PrunedSearch(module_set, task, rest=True, wrist=True, tcp=True)
    others = tuple((contexts or {}).items())
    run_id = _run_id(task, module_set, objective, others)
    done = read_journal(journal, run_id) if journal is not None and resume else {}
    log = Journal(journal, run_id, append=resume) if journal is not None else None
    search.name_limit = max_listed
    keep = max(closed_loop, 0) + 1  # candidates whose arrays are kept (the best ones)
    run = _SynthesisRun(
        task, library, search, objective, max_listed, keep, progress, done, start, time_limit
    )
    ctx = EvalContext(task, str(Path(library.root)), bool(library.repairs), others)
    run.evaluate_stream(executor, ctx, log)
    run.count_search_stages()
    run.report_search()
    raw = rules.raw_orderings
    funnel = run.funnel(raw)
    notes = _context_notes(others)
    ranking, closed = _rank_and_close(run, ctx, funnel, notes, closed_loop, tolerance)
    return run.result(raw, funnel, ranking, closed, notes, repr(executor))


def _run_id(
    task: SynthesisTask,
    module_set: ModuleSet,
    objective: str,
    others: tuple[tuple[str, SynthesisTask], ...],
) -> dict[str, Any]:
    """What a journal belongs to: task, module set, end effector, objective (and contexts),
    and the digest of their content (:func:`~flexauto.synthesis.journal.inputs_digest`)."""
    run_id = {
        "task": task.name, "module_set": module_set.name,
        "end_effector": module_set.end_effector, "objective": objective,
    }  # fmt: skip
    if others:
        run_id["contexts"] = ",".join(name for name, _ in others)
    run_id["inputs"] = inputs_digest(module_set, [task, *(t for _, t in others)])
    return run_id


def _context_notes(others: tuple[tuple[str, SynthesisTask], ...]) -> list[str]:
    """The result's first notes: which stages also checked the other contexts."""
    if not others:
        return []
    return [
        f"{' and '.join(CONTEXT_STAGES)} also checked on the contexts "
        f"{', '.join(name for name, _ in others)}; ranked on the task itself"
    ]


def _rank_and_close(
    run: _SynthesisRun,
    ctx: EvalContext,
    funnel: list[FunnelRow],
    notes: list[str],
    closed_loop: int,
    tolerance: float,
) -> tuple[list[RankEntry], dict[str, ClosedLoopOutcome]]:
    """The ranking (the best few with their arrays) after the closed-loop stage, which
    updates ``funnel``; what was skipped or stopped is appended to ``notes``."""
    ranking = list(run.ranking)
    run.restore_best_arrays(ctx, ranking)  # arrays of the best few, when resumed runs lack them
    closed: dict[str, ClosedLoopOutcome] = {}
    if closed_loop > 0 and ranking:
        ranking, closed = run.run_closed_loop(ranking, closed_loop, tolerance, funnel, notes)
    elif closed_loop == 0:
        notes.append("simulation in the loop not run (--closed-loop 0)")
    if run.stopped:
        notes.append(run.stopped_note())
    best = run.feasible.get(ranking[0].assembly) if ranking else None
    held = best.metrics.get("task_speed_joints") if best is not None else None
    if best is not None and held:  # timing.task_speeds: nothing of the data bounded them
        notes.append(
            f"best {best.sequence}: joints {', '.join(held)} have no velocity limit (inf in the "
            "module data) and no other limit bounds their motion: the time law holds each to "
            "its own peak speed at the task's own timing"
        )
    return ranking, closed
