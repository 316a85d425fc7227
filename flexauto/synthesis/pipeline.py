"""The hierarchical synthesis: candidates stream through increasingly expensive stages.

The rules stage (the enumerator) streams candidates; the cheap stages (DOF, reach) filter them
in this process; the survivors go to the executor, where each candidate runs the expensive
stages in order (kinematic + static, collision, time scaling, dynamics) until one eliminates it.
Funnel counts and eliminations are collected as results come back (in input order), feasible
candidates are ranked. Memory stays bounded: candidates are never listed, at most a few per
worker are in flight, and at most ``max_listed`` eliminations are kept by name (the funnel
counts every one).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, Elimination
from flexauto.synthesis.cheap import RulesStage
from flexauto.synthesis.closed_loop import (
    DEFAULT_TOLERANCE,
    ClosedLoopOutcome,
    closed_loop_stage,
)
from flexauto.synthesis.collision import CollisionStage
from flexauto.synthesis.dynamics import DynamicReplayStage
from flexauto.synthesis.executor import LocalExecutor, RayExecutor, SerialExecutor
from flexauto.synthesis.journal import Journal, read_journal
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.rank import OBJECTIVES, RankEntry, rank
from flexauto.synthesis.search import PrunedSearch, SearchStats
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import TimeScalingStage

__all__ = [
    "EXPENSIVE_STAGES", "FunnelRow", "SynthesisResult", "evaluate", "evaluate_timed", "synthesize",
]  # fmt: skip

EXPENSIVE_STAGES = ("kinematic+static", "collision", "time scaling", "dynamics")
MAX_LISTED = 100_000
_libraries: dict[tuple[str, bool], ModuleLibrary] = {}


@dataclass(frozen=True)
class FunnelRow:
    """One stage of the funnel: ``entered = eliminated + survived``."""

    stage: str
    entered: int
    eliminated: int
    survived: int


@dataclass(frozen=True)
class EvalContext:
    """What a worker needs to evaluate candidates (sent once per worker).

    Attributes:
        task: The task.
        library_root: Module library folder or database (reloaded in each process).
        repair: Whether the library repairs inertias.
    """

    task: SynthesisTask
    library_root: str
    repair: bool

    def library(self) -> ModuleLibrary:
        """The module library, loaded once per process."""
        key = (self.library_root, self.repair)
        if key not in _libraries:
            _libraries[key] = ModuleLibrary.load(self.library_root, repair=self.repair)
        return _libraries[key]


def evaluate(ctx: EvalContext, names: tuple[str, ...]) -> Candidate | Elimination:
    """Run the expensive stages on one candidate; a pure function of (candidate, task)."""
    library = ctx.library()
    stages: list[Any] = [
        KinematicStaticStage(), CollisionStage(), TimeScalingStage(), DynamicReplayStage(),
    ]  # fmt: skip
    cand = Candidate(names)
    for stage in stages:
        out = stage.apply([cand], ctx.task, library)
        if out.eliminated:
            return out.eliminated[0]
        cand = out.survivors[0]
    return cand


def evaluate_timed(
    ctx: EvalContext, names: tuple[str, ...]
) -> tuple[Candidate | Elimination, dict[str, float]]:
    """:func:`evaluate` with the wall time each stage took [s] (the stage results are the same)."""
    library = ctx.library()
    stages: list[Any] = [
        KinematicStaticStage(), CollisionStage(), TimeScalingStage(), DynamicReplayStage(),
    ]  # fmt: skip
    cand = Candidate(names)
    times: dict[str, float] = {}
    for stage in stages:
        t0 = time.perf_counter()
        out = stage.apply([cand], ctx.task, library)
        times[stage.name] = time.perf_counter() - t0
        if out.eliminated:
            return out.eliminated[0], times
        cand = out.survivors[0]
    return cand, times


@dataclass
class SynthesisResult:
    """The outcome of a synthesis (also when nothing is feasible).

    Attributes:
        raw_orderings: Orderings of all subsets of the set's physical modules.
        candidates: Assemblies the rules allow.
        funnel: One row per stage, in order.
        eliminated: Assembly -> (stage, reason), for up to ``MAX_LISTED`` assemblies.
        eliminated_truncated: Whether more eliminations happened than are listed.
        ranking: Feasible assemblies, best first.
        objective: The ranking objective.
        feasible: Feasible candidates by assembly string (arrays kept for the best few).
        elapsed: Wall time of the synthesis [s].
        executor: Description of the executor.
        notes: Remarks for the report (e.g. stages not run).
        closed_loop: Closed-loop outcomes by assembly string (the best few).
        search: The pruned tree search: nodes explored, cuts per reason, candidates
            eliminated per stage.
        stage_times: Stage -> (candidates it ran on, wall time [s]) in this run.
        resumed: Candidates whose outcome came from the partial results of an earlier run.
        stopped: Whether the run stopped at its time limit before every candidate was settled.
    """

    raw_orderings: int
    candidates: int
    funnel: list[FunnelRow]
    eliminated: dict[str, tuple[str, str]]
    eliminated_truncated: bool
    ranking: list[RankEntry]
    objective: str
    feasible: dict[str, Candidate] = field(default_factory=dict)
    elapsed: float = 0.0
    executor: str = ""
    notes: list[str] = field(default_factory=list)
    closed_loop: dict[str, ClosedLoopOutcome] = field(default_factory=dict)
    search: SearchStats = field(default_factory=SearchStats)
    stage_times: dict[str, tuple[int, float]] = field(default_factory=dict)
    resumed: int = 0
    stopped: bool = False

    @property
    def best(self) -> str | None:
        """The best assembly string, or None when no assembly is feasible."""
        return self.ranking[0].assembly if self.ranking else None


Progress = Callable[[str, int, int], None]  # (stage, entered, survived)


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
            (see :mod:`flexauto.synthesis.journal`); None: none.
        resume: Take the outcomes already in ``journal`` instead of evaluating them again.
        time_limit: Stop feeding candidates to the expensive stages after this many seconds
            [s] (None: run to the end). A stopped result ranks what was evaluated
            (``stopped``); ``resume`` with the same ``journal`` continues it.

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
    search = PrunedSearch(module_set, task)
    names = ["rules", "dof", "reach", *EXPENSIVE_STAGES]
    entered = dict.fromkeys(names, 0)
    out = dict.fromkeys(names, 0)
    eliminated: dict[str, tuple[str, str]] = {}
    truncated = False
    times: dict[str, list[float]] = {s: [0, 0.0] for s in ("search", *EXPENSIVE_STAGES)}
    run_id = {
        "task": task.name, "module_set": module_set.name,
        "end_effector": module_set.end_effector, "objective": objective,
    }  # fmt: skip
    done = read_journal(journal, run_id) if journal is not None and resume else {}
    log = Journal(journal, run_id, append=resume) if journal is not None else None
    resumed = 0
    stopped = False

    def drop(e: Elimination) -> None:
        nonlocal truncated
        out[e.stage] = out.get(e.stage, 0) + 1
        if len(eliminated) < max_listed:
            eliminated[e.sequence] = (e.stage, e.reason)
        else:
            truncated = True

    def report(stage: str) -> None:
        if progress is not None:
            progress(stage, entered[stage], entered[stage] - out[stage])

    def show_search() -> None:
        if progress is None:
            return
        st = search.stats
        progress("search", st.explored, st.complete)
        for why, n in st.cuts.items():
            progress(f"cut {why}", n, 0)
        settled = sum(st.eliminated.values()) + entered[EXPENSIVE_STAGES[0]]
        progress("settled", settled, st.total)

    def named(seq: str, stage: str, why: str) -> None:
        nonlocal truncated
        if len(eliminated) < max_listed:
            eliminated[seq] = (stage, why)
        else:
            truncated = True

    search.name_limit = max_listed

    def stream() -> Iterator[tuple[str, ...]]:
        nonlocal resumed, stopped
        walk = search.stream(named)
        while True:
            if time_limit is not None and time.perf_counter() - start > time_limit:
                stopped = True
                break
            t0 = time.perf_counter()
            names_ = next(walk, None)
            times["search"][1] += time.perf_counter() - t0
            if names_ is None:
                break
            seq = ",".join(names_)
            if seq in done:  # evaluated by the run being resumed
                resumed += 1
                settle(done[seq])
                continue
            yield names_
            if progress is not None and search.stats.explored % 4096 == 0:
                show_search()

    ctx = EvalContext(task, str(Path(library.root)), bool(library.repairs))
    feasible: dict[str, Candidate] = {}
    keep = max(closed_loop, 0) + 1  # candidates whose arrays are kept (the best ones)

    def settle(res: Candidate | Elimination) -> None:
        entered[EXPENSIVE_STAGES[0]] += 1
        if isinstance(res, Elimination):
            drop(res)
            k = EXPENSIVE_STAGES.index(res.stage)
        else:
            feasible[res.sequence] = res
            _keep_best(feasible, keep, objective, library)
            k = len(EXPENSIVE_STAGES)
        for s in EXPENSIVE_STAGES[1 : k + 1]:
            entered[s] += 1

    try:
        for res, spent in executor.map(evaluate_timed, ctx, stream()):
            settle(res)
            if log is not None:
                log.record(res)
            for s, sec in spent.items():
                times[s][0] += 1
                times[s][1] += sec
            if progress is not None:
                show_search()
                for s in EXPENSIVE_STAGES:
                    report(s)
    finally:
        if log is not None:
            log.close()
    st = search.stats
    times["search"][0] = st.explored
    entered["rules"] = st.total
    entered["dof"] = st.total
    out["dof"] = st.eliminated["dof"]
    entered["reach"] = st.total - out["dof"]
    out["reach"] = st.eliminated["reach"]
    listed = sum(1 for stage, _ in eliminated.values() if stage in ("dof", "reach"))
    truncated = truncated or listed < out["dof"] + out["reach"]
    if progress is not None:
        show_search()
    candidates = entered["rules"]
    raw = rules.raw_orderings
    funnel = [FunnelRow("rules", raw, raw - candidates, candidates)]
    funnel += [FunnelRow(s, entered[s], out[s], entered[s] - out[s]) for s in names[1:]]
    notes: list[str] = []
    ranking = rank(list(feasible.values()), objective, library)
    for entry in ranking[:keep]:  # arrays of the best few, when a resumed run lacks them
        if feasible[entry.assembly].trajectory is None:
            again = evaluate(ctx, tuple(entry.assembly.split(",")))
            assert isinstance(again, Candidate), "stages are deterministic"
            feasible[entry.assembly] = again
    closed: dict[str, ClosedLoopOutcome] = {}
    if closed_loop > 0 and ranking:
        stage = closed_loop_stage(task, tolerance)
        if isinstance(stage, str):
            notes.append(stage)
        else:
            # Best first, until one tracks within the tolerance or ``closed_loop`` have run.
            for entry in ranking[:closed_loop]:
                ranked = feasible[entry.assembly].trajectory
                res = stage.run(tuple(entry.assembly.split(",")), task, library, ranked)
                closed[res.sequence] = res
                if progress is not None:
                    ran = len(closed)
                    progress(stage.name, ran, ran - sum(1 for r in closed.values() if r.reason))
                if not res.reason:
                    break
                drop(Elimination(res.sequence, stage.name, res.reason))
                del feasible[res.sequence]
            k = sum(1 for r in closed.values() if r.reason)
            n_before = len(ranking)
            funnel.append(FunnelRow(stage.name, n_before, k, n_before - k))
            ranking = [e for e in ranking if e.assembly in feasible]
            if n_before > len(closed):
                notes.append(
                    f"closed loop run for the best {len(closed)} of {n_before} feasible "
                    "assemblies (best first, until one tracks); the others are kept untested"
                )
    elif closed_loop == 0:
        notes.append("simulation in the loop not run (--closed-loop 0)")
    if stopped:
        settled = sum(st.eliminated.values()) + entered[EXPENSIVE_STAGES[0]]
        notes.append(
            f"stopped at the time limit ({time_limit:g} s) after {settled:,} of {st.total:,} "
            "candidates: the ranking and best are of the candidates evaluated so far, the "
            "funnel counts are partial; resume from the partial results to continue"
        )
    return SynthesisResult(
        raw_orderings=raw,
        candidates=candidates,
        funnel=funnel,
        eliminated=eliminated,
        eliminated_truncated=truncated,
        ranking=ranking,
        objective=objective,
        feasible=feasible,
        elapsed=time.perf_counter() - start,
        executor=repr(executor),
        notes=notes,
        closed_loop=closed,
        search=search.stats,
        stage_times={k: (int(n), float(sec)) for k, (n, sec) in times.items()},
        resumed=resumed,
        stopped=stopped,
    )


def _keep_best(
    feasible: dict[str, Candidate], keep: int, objective: str, library: ModuleLibrary
) -> None:
    """Drop the arrays of all but the ``keep`` best feasible candidates (bounded memory)."""
    with_arrays = [c for c in feasible.values() if c.trajectory is not None]
    if len(with_arrays) <= keep:
        return
    for entry in rank(with_arrays, objective, library)[keep:]:
        c = feasible[entry.assembly]
        feasible[entry.assembly] = replace(c, q_samples=None, q_path=None, trajectory=None)
