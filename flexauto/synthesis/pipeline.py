"""The hierarchical synthesis: candidates stream through increasingly expensive stages.

The rules stage (the enumerator) streams candidates; the cheap stages (DOF, reach) filter them
in this process; the survivors go to the executor, where each candidate runs the expensive
stages in order (kinematic + static, collision, time scaling, dynamics) until one eliminates it.
Funnel counts and eliminations are collected as results come back (in input order), feasible
candidates are ranked as they come back. Memory stays bounded: candidates are never listed,
at most a few per worker are in flight, at most ``max_listed`` eliminations and ``max_listed``
ranking entries are kept by name (the funnel counts every one), and only the best few feasible
candidates (those the closed loop and ``best/`` need) are kept, with their arrays.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable, Iterator, Mapping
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
from flexauto.synthesis.journal import Journal, inputs_digest, read_journal
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.rank import OBJECTIVES, RankEntry, rank, rank_key
from flexauto.synthesis.search import SEARCH_STAGES, PrunedSearch, SearchStats
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import TimeScalingStage

__all__ = [
    "EXPENSIVE_STAGES", "FunnelRow", "SynthesisResult", "evaluate", "evaluate_timed", "synthesize",
]  # fmt: skip

EXPENSIVE_STAGES = ("kinematic+static", "collision", "time scaling", "dynamics")
CONTEXT_STAGES = ("kinematic+static", "collision")  # also run on every other context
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
        contexts: Other situations of the same task the robot will also be run in, by name
            (e.g. never-demonstrated frame poses, reproduced): each must pass the stages in
            ``CONTEXT_STAGES`` too. The ranking is on ``task``.
    """

    task: SynthesisTask
    library_root: str
    repair: bool
    contexts: tuple[tuple[str, SynthesisTask], ...] = ()

    def library(self) -> ModuleLibrary:
        """The module library, loaded once per process."""
        key = (self.library_root, self.repair)
        if key not in _libraries:
            _libraries[key] = ModuleLibrary.load(self.library_root, repair=self.repair)
        return _libraries[key]


def evaluate(ctx: EvalContext, names: tuple[str, ...]) -> Candidate | Elimination:
    """Run the expensive stages on one candidate; a pure function of (candidate, task)."""
    return evaluate_timed(ctx, names)[0]


def evaluate_timed(
    ctx: EvalContext, names: tuple[str, ...]
) -> tuple[Candidate | Elimination, dict[str, float]]:
    """:func:`evaluate` with the wall time each stage took [s] (the stage results are the same).

    The stages in ``CONTEXT_STAGES`` also run on every one of ``ctx.contexts`` after the task
    itself; the first context that fails eliminates the candidate at that stage.
    """
    library = ctx.library()
    stages: list[Any] = [
        KinematicStaticStage(), CollisionStage(), TimeScalingStage(), DynamicReplayStage(),
    ]  # fmt: skip
    cand = Candidate(names)
    others = [Candidate(names) for _ in ctx.contexts]
    times: dict[str, float] = {}
    for stage in stages:
        t0 = time.perf_counter()
        res, others = _apply(stage, cand, others, ctx, library)
        times[stage.name] = time.perf_counter() - t0
        if isinstance(res, Elimination):
            return res, times
        cand = res
    return cand, times


def _apply(
    stage: Any, cand: Candidate, others: list[Candidate], ctx: EvalContext, library: ModuleLibrary
) -> tuple[Candidate | Elimination, list[Candidate]]:
    """``stage`` on the task, then (a ``CONTEXT_STAGES`` stage) on each of ``ctx.contexts``.

    Returns:
        The candidate after the stage, or the elimination (a context's reason starts with
        ``context <name>:``), and the candidates of the contexts after it.
    """
    out = stage.apply([cand], ctx.task, library)
    if out.eliminated:
        return out.eliminated[0], others
    if stage.name not in CONTEXT_STAGES:
        return out.survivors[0], others
    after = []
    for (label, task), other in zip(ctx.contexts, others, strict=True):
        res = stage.apply([other], task, library)
        if res.eliminated:
            e = res.eliminated[0]
            return replace(e, reason=f"context {label}: {e.reason}"), others
        after.append(res.survivors[0])
    return out.survivors[0], after


@dataclass
class SynthesisResult:
    """The outcome of a synthesis (also when nothing is feasible).

    Attributes:
        raw_orderings: Orderings of all subsets of the set's physical modules.
        candidates: Assemblies the rules allow.
        funnel: One row per stage, in order.
        eliminated: Assembly -> (stage, reason), for up to ``MAX_LISTED`` assemblies.
        eliminated_truncated: Whether more eliminations happened than are listed.
        ranking: Feasible assemblies, best first (the best ``max_listed``).
        objective: The ranking objective.
        feasible: The best few feasible candidates by assembly string, with their arrays
            (the best, and those the closed loop ran).
        elapsed: Wall time of the synthesis [s].
        executor: Description of the executor.
        notes: Remarks for the report (e.g. stages not run).
        closed_loop: Closed-loop outcomes by assembly string (the best few).
        search: The pruned tree search: nodes explored, cuts per reason, candidates
            eliminated per stage.
        stage_times: Stage -> (candidates it ran on, wall time [s]) in this run.
        resumed: Candidates whose outcome came from the partial results of an earlier run.
        stopped: Whether the run stopped at its time limit before every candidate was settled.
        ranking_truncated: Whether more assemblies were feasible than ``ranking`` lists.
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
    ranking_truncated: bool = False

    @property
    def best(self) -> str | None:
        """The best assembly string, or None when no assembly is feasible."""
        return self.ranking[0].assembly if self.ranking else None


Progress = Callable[[str, int, int], None]  # (stage, entered, survived)
FUNNEL_STAGES = ("rules", *SEARCH_STAGES, *EXPENSIVE_STAGES)


@dataclass
class _SynthesisRun:
    """The running state of one synthesis: counts, listed eliminations, feasible candidates.

    Attributes:
        task: The task.
        library: The module library.
        search: The pruned tree search that streams the candidates.
        objective: The ranking objective.
        max_listed: Eliminations, and ranking entries, kept by name.
        keep: Feasible candidates kept with their arrays (the best ones).
        progress: Called with (stage, entered, survived) as counts change (None: silent).
        done: Outcomes of an earlier run by assembly string (resumed, not evaluated again).
        start: ``time.perf_counter()`` when the synthesis started [s].
        time_limit: Stop streaming candidates after this many seconds [s] (None: no limit).
        entered: Stage -> candidates that entered it.
        out: Stage -> candidates it eliminated.
        eliminated: Assembly -> (stage, reason), for up to ``max_listed`` assemblies.
        listed: Stage -> the assemblies of ``eliminated`` it eliminated, in listing order.
        truncated: Whether more eliminations happened than are listed.
        feasible: The best ``keep`` feasible candidates by assembly string.
        ranking: The best ``max(max_listed, keep)`` feasible assemblies, best first.
        ranking_truncated: Whether a feasible assembly fell off the end of ``ranking``.
        times: Stage -> [candidates it ran on, wall time [s]].
        resumed: Candidates settled from ``done``.
        stopped: Whether the stream stopped at the time limit.
    """

    task: SynthesisTask
    library: ModuleLibrary
    search: PrunedSearch
    objective: str
    max_listed: int
    keep: int
    progress: Progress | None
    done: dict[str, Candidate | Elimination]
    start: float
    time_limit: float | None
    entered: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FUNNEL_STAGES, 0))
    out: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FUNNEL_STAGES, 0))
    eliminated: dict[str, tuple[str, str]] = field(default_factory=dict)
    listed: dict[str, list[str]] = field(default_factory=dict)
    truncated: bool = False
    feasible: dict[str, Candidate] = field(default_factory=dict)
    ranking: list[RankEntry] = field(default_factory=list)
    ranking_truncated: bool = False
    times: dict[str, list[float]] = field(
        default_factory=lambda: {s: [0, 0.0] for s in ("search", *EXPENSIVE_STAGES)}
    )
    resumed: int = 0
    stopped: bool = False

    def name(self, seq: str, stage: str, why: str) -> None:
        """List an elimination by name, at most ``max_listed`` in all.

        When the list is full, a stage with fewer than its share (``max_listed`` over the
        funnel's stages) takes the place of the newest entry of the stage listed most: on a
        large kit the millions of cheap cuts would otherwise leave no room for the reasons
        the expensive stages give.
        """
        mine = self.listed.setdefault(stage, [])
        if len(self.eliminated) >= self.max_listed:
            self.truncated = True
            if len(mine) >= self.max_listed // len(FUNNEL_STAGES):
                return
            most = max(self.listed.values(), key=len)
            del self.eliminated[most.pop()]
        mine.append(seq)
        self.eliminated[seq] = (stage, why)

    def drop(self, e: Elimination) -> None:
        """Count an elimination at its stage and list it by name."""
        self.out[e.stage] = self.out.get(e.stage, 0) + 1
        self.name(e.sequence, e.stage, e.reason)

    def settle(self, res: Candidate | Elimination) -> None:
        """Count the outcome of the expensive stages for one candidate."""
        self.entered[EXPENSIVE_STAGES[0]] += 1
        if isinstance(res, Elimination):
            self.drop(res)
            k = EXPENSIVE_STAGES.index(res.stage)
        else:
            self.rank_in(res)
            k = len(EXPENSIVE_STAGES)
        for s in EXPENSIVE_STAGES[1 : k + 1]:
            self.entered[s] += 1

    def rank_in(self, cand: Candidate) -> None:
        """Insert a feasible candidate into the ranking; keep it (with its arrays) while it is
        among the best ``keep``, and the ranking at most ``max(max_listed, keep)`` long."""
        entry = rank([cand], self.objective, self.library)[0]
        at = bisect.bisect(self.ranking, rank_key(entry), key=rank_key)
        self.ranking.insert(at, entry)
        if at < self.keep:
            self.feasible[cand.sequence] = cand
            if len(self.ranking) > self.keep:  # the one pushed out of the best few
                self.feasible.pop(self.ranking[self.keep].assembly, None)
        if len(self.ranking) > max(self.max_listed, self.keep):
            self.ranking.pop()
            self.ranking_truncated = True

    def settled(self) -> int:
        """Candidates settled so far (eliminated by the search or through the expensive stages)."""
        return sum(self.search.stats.eliminated.values()) + self.entered[EXPENSIVE_STAGES[0]]

    def report_stage(self, stage: str) -> None:
        """Report one stage's counts to ``progress``."""
        if self.progress is not None:
            self.progress(stage, self.entered[stage], self.entered[stage] - self.out[stage])

    def report_search(self) -> None:
        """Report the search's counts (explored, cuts, settled) to ``progress``."""
        if self.progress is None:
            return
        st = self.search.stats
        self.progress("search", st.explored, st.complete)
        for why, n in st.cuts.items():
            self.progress(f"cut {why}", n, 0)
        self.progress("settled", self.settled(), st.total)

    def stream(self) -> Iterator[tuple[str, ...]]:
        """The candidates to evaluate, until the search ends or the time limit passes.

        Candidates with an outcome in ``done`` are settled from it instead of yielded.
        """
        walk = self.search.stream(self.name)
        while True:
            if self.time_limit is not None and time.perf_counter() - self.start > self.time_limit:
                self.stopped = True
                break
            t0 = time.perf_counter()
            names_ = next(walk, None)
            self.times["search"][1] += time.perf_counter() - t0
            if names_ is None:
                break
            seq = ",".join(names_)
            earlier = self.done.pop(seq, None)  # settled once: the journal's copy is let go
            if earlier is not None:  # evaluated by the run being resumed
                self.resumed += 1
                self.settle(earlier)
                continue
            yield names_
            if self.progress is not None and self.search.stats.explored % 4096 == 0:
                self.report_search()

    def evaluate_stream(
        self,
        executor: SerialExecutor | LocalExecutor | RayExecutor,
        ctx: EvalContext,
        log: Journal | None,
    ) -> None:
        """Run the expensive stages on the streamed candidates and settle each outcome."""
        try:
            for res, spent in executor.map(evaluate_timed, ctx, self.stream()):
                self.settle(res)
                if log is not None:
                    log.record(res)
                for s, sec in spent.items():
                    self.times[s][0] += 1
                    self.times[s][1] += sec
                if self.progress is not None:
                    self.report_search()
                    for s in EXPENSIVE_STAGES:
                        self.report_stage(s)
        finally:
            if log is not None:
                log.close()

    def count_search_stages(self) -> None:
        """Take the rules and the search's stage counts (DOF, reach, rest collision, wrist
        reach, tcp collision) from the search once it has ended."""
        st = self.search.stats
        entered, out = self.entered, self.out
        self.times["search"][0] = st.explored
        entered["rules"] = left = st.total
        for stage in SEARCH_STAGES:
            entered[stage], out[stage] = left, st.eliminated[stage]
            left -= out[stage]
        listed = sum(1 for stage, _ in self.eliminated.values() if stage in SEARCH_STAGES)
        self.truncated = self.truncated or listed < sum(out[s] for s in SEARCH_STAGES)

    def funnel(self, raw: int) -> list[FunnelRow]:
        """One row per stage up to dynamics, from ``raw`` orderings to the feasible ones."""
        candidates = self.entered["rules"]
        rows = [FunnelRow("rules", raw, raw - candidates, candidates)]
        entered, out = self.entered, self.out
        rows += [FunnelRow(s, entered[s], out[s], entered[s] - out[s]) for s in FUNNEL_STAGES[1:]]
        return rows

    def restore_best_arrays(self, ctx: EvalContext, ranking: list[RankEntry]) -> None:
        """Evaluate again the best ``keep`` candidates whose arrays a resumed run lacks."""
        for entry in ranking[: self.keep]:
            kept = self.feasible.get(entry.assembly)
            if kept is None or kept.trajectory is None:
                again = evaluate(ctx, tuple(entry.assembly.split(",")))
                assert isinstance(again, Candidate), "stages are deterministic"
                self.feasible[entry.assembly] = again

    def run_closed_loop(
        self,
        ranking: list[RankEntry],
        closed_loop: int,
        tolerance: float,
        funnel: list[FunnelRow],
        notes: list[str],
    ) -> tuple[list[RankEntry], dict[str, ClosedLoopOutcome]]:
        """Run the best assemblies closed loop until one tracks within ``tolerance``.

        Appends the closed-loop funnel row and notes; returns the ranking without the
        assemblies that failed closed loop, and the outcomes by assembly string.
        """
        closed: dict[str, ClosedLoopOutcome] = {}
        n_before = funnel[-1].survived  # every feasible assembly (the ranking may list fewer)
        stage = closed_loop_stage(self.task, tolerance)
        if isinstance(stage, str):
            notes.append(stage)
            return ranking, closed
        # Best first, until one tracks within the tolerance or ``closed_loop`` have run.
        for entry in ranking[:closed_loop]:
            ranked = self.feasible[entry.assembly].trajectory
            res = stage.run(tuple(entry.assembly.split(",")), self.task, self.library, ranked)
            closed[res.sequence] = res
            if self.progress is not None:
                ran = len(closed)
                self.progress(stage.name, ran, ran - sum(1 for r in closed.values() if r.reason))
            if not res.reason:
                break
            self.drop(Elimination(res.sequence, stage.name, res.reason))
            del self.feasible[res.sequence]
        k = sum(1 for r in closed.values() if r.reason)
        funnel.append(FunnelRow(stage.name, n_before, k, n_before - k))
        ranking = [e for e in ranking if not (e.assembly in closed and closed[e.assembly].reason)]
        if n_before > len(closed):
            notes.append(
                f"closed loop run for the best {len(closed)} of {n_before} feasible "
                "assemblies (best first, until one tracks); the others are kept untested"
            )
        return ranking, closed

    def stopped_note(self) -> str:
        """The report's note for a run stopped at its time limit."""
        return (
            f"stopped at the time limit ({self.time_limit:g} s) after {self.settled():,} of "
            f"{self.search.stats.total:,} candidates: the ranking and best are of the "
            "candidates evaluated so far, the funnel counts are partial; resume from the "
            "partial results to continue"
        )

    def result(
        self,
        raw: int,
        funnel: list[FunnelRow],
        ranking: list[RankEntry],
        closed: dict[str, ClosedLoopOutcome],
        notes: list[str],
        executor: str,
    ) -> SynthesisResult:
        """The synthesis result, with the wall time since ``start``."""
        return SynthesisResult(
            raw_orderings=raw,
            candidates=self.entered["rules"],
            funnel=funnel,
            eliminated=self.eliminated,
            eliminated_truncated=self.truncated,
            ranking=ranking,
            objective=self.objective,
            feasible=self.feasible,
            elapsed=time.perf_counter() - self.start,
            executor=executor,
            notes=notes,
            closed_loop=closed,
            search=self.search.stats,
            stage_times={k: (int(n), float(sec)) for k, (n, sec) in self.times.items()},
            resumed=self.resumed,
            stopped=self.stopped,
            ranking_truncated=self.ranking_truncated,
        )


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
    return ranking, closed
