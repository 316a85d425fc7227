"""The outcome of a synthesis: the funnel, the eliminations, the ranking, the best few."""

from __future__ import annotations

from dataclasses import dataclass, field

from flexauto.synthesis.candidate import Candidate
from flexauto.synthesis.closed_loop import ClosedLoopOutcome
from flexauto.synthesis.rank import RankEntry
from flexauto.synthesis.search import SearchStats

__all__ = ["FunnelRow", "SynthesisResult"]


@dataclass(frozen=True)
class FunnelRow:
    """One stage of the funnel: ``entered = eliminated + survived``.

    A stage that runs on only some of the candidates the previous stage passed (the closed
    loop runs best first until one tracks) counts those it ran as ``entered`` and the rest
    as ``not_run``, with why in ``not_run_reason``: ``entered + not_run`` is what reached it.
    """

    stage: str
    entered: int
    eliminated: int
    survived: int
    not_run: int = 0
    not_run_reason: str = ""

    @property
    def reached(self) -> int:
        """Candidates the previous stage passed to this one (run or not)."""
        return self.entered + self.not_run

    @property
    def left(self) -> int:
        """Candidates still in after this stage: the survivors and those it did not run."""
        return self.survived + self.not_run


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
