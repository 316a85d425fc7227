"""The running state of one synthesis, as candidates stream through the stages.

Funnel counts and eliminations are collected as results come back (in input order), feasible
candidates are ranked as they come back. Memory stays bounded: at most ``max_listed``
eliminations and ``max_listed`` ranking entries are kept by name (the funnel counts every one),
and only the best few feasible candidates (those the closed loop and ``best/`` need) are kept,
with their arrays. The stream stops at the run's time limit.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import Candidate, Elimination
from flexauto.synthesis.closed_loop import ClosedLoopOutcome, closed_loop_stage, not_run_reason
from flexauto.synthesis.executor import LocalExecutor, RayExecutor, SerialExecutor
from flexauto.synthesis.expensive import EXPENSIVE_STAGES, EvalContext, evaluate
from flexauto.synthesis.expensive import evaluate_group_timed as evaluate_group
from flexauto.synthesis.journal import Journal
from flexauto.synthesis.rank import RankEntry, rank, rank_key
from flexauto.synthesis.result import FunnelRow, SynthesisResult
from flexauto.synthesis.search import SEARCH_STAGES, PrunedSearch
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.twins import library_twins

__all__ = ["FUNNEL_STAGES", "Progress"]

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
            if self.progress is not None and self.search.stats.visited % 4096 == 0:
                self.report_search()

    def groups(self) -> Iterator[tuple[tuple[str, ...], ...]]:
        """:meth:`stream` with consecutive twins (:mod:`flexauto.synthesis.twins`: the same
        first relabelling) in one group: one worker evaluates them, sharing the stages up to
        collision. Without twins every group holds one candidate."""
        twins = library_twins(self.library)
        group: list[tuple[str, ...]] = []
        key = ""
        for names in self.stream():
            k = twins.sequence(names)
            if group and k != key:
                yield tuple(group)
                group = []
            group.append(names)
            key = k
        if group:
            yield tuple(group)

    def evaluate_stream(
        self,
        executor: SerialExecutor | LocalExecutor | RayExecutor,
        ctx: EvalContext,
        log: Journal | None,
    ) -> None:
        """Run the expensive stages on the streamed candidates and settle each outcome."""
        try:
            for outcomes in executor.map(evaluate_group, ctx, self.groups()):
                for res, spent in outcomes:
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
        self.times["search"][0] = st.visited  # the walk's cost per node it visits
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
        # Best first, until the best tracks within the tolerance or ``closed_loop`` have run.
        # A run that had to re-time the task (the CLIK's joint speeds on a redundant arm are
        # not the ranked path's) is ranked at the duration it ran: what is ranked is what runs.
        ranking = list(ranking)
        while len(closed) < closed_loop:
            entry = next((e for e in ranking if e.assembly not in closed), None)
            if entry is None or (closed and ranking[0].assembly in closed):
                break
            ranked = self.feasible[entry.assembly].trajectory
            res = stage.run(tuple(entry.assembly.split(",")), self.task, self.library, ranked)
            closed[res.sequence] = res
            if self.progress is not None:
                ran = len(closed)
                self.progress(stage.name, ran, ran - sum(1 for r in closed.values() if r.reason))
            if res.reason:
                self.drop(Elimination(res.sequence, stage.name, res.reason))
                del self.feasible[res.sequence]
                ranking.remove(entry)
            elif res.retime:
                ranking = self._ran_at(ranking, entry, res, notes)
        k = sum(1 for r in closed.values() if r.reason)
        ran = len(closed)
        why = not_run_reason(ranking[0].assembly if ranking else None, closed, closed_loop)
        funnel.append(FunnelRow(stage.name, ran, k, ran - k, n_before - ran, why))
        ranking = [e for e in ranking if not (e.assembly in closed and closed[e.assembly].reason)]
        if n_before > len(closed):
            notes.append(
                f"closed loop run for the best {len(closed)} of {n_before} feasible "
                "assemblies (best first, until one tracks); the others are kept untested"
            )
        return ranking, closed

    def _ran_at(
        self, ranking: list[RankEntry], entry: RankEntry, res: ClosedLoopOutcome,
        notes: list[str],
    ) -> list[RankEntry]:  # fmt: skip
        """``ranking`` with ``entry`` at the duration its closed-loop run took (the value too
        for the time objective), re-sorted; the note says why."""
        ran = entry.duration * res.retime_factor  # the ranked law stretched as the run did
        moved = entry._replace(value=ran if self.objective == "time" else entry.value,
                               duration=ran)  # fmt: skip
        notes.append(
            f"{entry.assembly}: the closed-loop run re-timed the task ({res.retime}); ranked at "
            f"the {ran:.3f} s it ran instead of {entry.duration:.3f} s"
        )
        return sorted([moved if e is entry else e for e in ranking], key=rank_key)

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
