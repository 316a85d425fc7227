"""Feasible candidates stream into a bounded ranking: the same ranking and best as sorting
them all, while only the best few are kept with their arrays (memory does not grow with the
feasible set beyond ``max_listed`` small entries)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.synthesis.candidate import Candidate
from flexauto.synthesis.pipeline import FUNNEL_STAGES, _SynthesisRun
from flexauto.synthesis.rank import rank


def _run(keep: int, max_listed: int) -> _SynthesisRun:
    return _SynthesisRun(
        task=None, library=None, search=None, objective="time",  # type: ignore[arg-type]
        max_listed=max_listed, keep=keep, progress=None, done={}, start=0.0, time_limit=None,
    )  # fmt: skip


def _candidate(i: int, duration: float) -> Candidate:
    arrays = {"t": np.array([0.0, duration]), "q": np.zeros((2, 3))}
    return Candidate(("base", f"j{i}", "pen"), np.zeros((2, 3)), np.zeros((2, 3)), arrays,
                     {"duration": duration})  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.sampled_from([4.0, 4.5, 5.0, 5.25, 6.0, 7.5]), max_size=40),
    st.integers(1, 4),
    st.integers(1, 12),
)
def test_streamed_ranking_is_the_sorted_one(durations: list[float], keep: int, listed: int) -> None:
    """Ties included (the order breaks them by name, as :func:`rank` does)."""
    run = _run(keep, listed)
    cands = [_candidate(i, d) for i, d in enumerate(durations)]
    for c in cands:
        run.settle(c)
    full = rank(cands, "time", None)  # type: ignore[arg-type]
    limit = max(listed, keep)
    assert run.ranking == full[:limit]
    assert run.ranking_truncated is (len(full) > limit)
    best = {e.assembly for e in full[:keep]}
    assert set(run.feasible) == best  # only the best few are kept, with their arrays
    by_name = {c.sequence: c for c in cands}
    for seq, kept in run.feasible.items():
        assert kept is by_name[seq] and kept.trajectory is not None
    assert run.entered["dynamics"] == len(cands)  # the funnel still counts every one


def test_memory_held_is_bounded_by_max_listed() -> None:
    run = _run(keep=2, max_listed=50)
    for i in range(5000):
        run.settle(_candidate(i, 10.0 - i * 1e-3))  # each new one is the best so far
    assert len(run.ranking) == 50 and run.ranking_truncated
    assert set(run.feasible) == {"base,j4999,pen", "base,j4998,pen"}
    assert run.ranking[0].assembly == "base,j4999,pen"


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(FUNNEL_STAGES), max_size=300), st.integers(0, 60))
def test_eliminations_listed_are_bounded_and_every_stage_keeps_its_share(
    stages: list[str], max_listed: int
) -> None:
    """Millions of cheap cuts must not crowd the expensive stages' reasons out of the list."""
    run = _run(keep=1, max_listed=max_listed)
    for i, stage in enumerate(stages):
        run.name(f"a{i}", stage, f"why {i}")
    share = max_listed // len(FUNNEL_STAGES)
    assert len(run.eliminated) == min(len(stages), max_listed)
    assert run.truncated is (len(stages) > max_listed)
    for stage in FUNNEL_STAGES:
        seen = [f"a{i}" for i, s in enumerate(stages) if s == stage]
        kept = [seq for seq, (s, _) in run.eliminated.items() if s == stage]
        assert set(kept) <= set(seen) and len(kept) >= min(len(seen), share)
        assert sorted(run.listed.get(stage, [])) == sorted(kept)
    for seq, (stage, why) in run.eliminated.items():
        assert why == f"why {seq[1:]}" and stages[int(seq[1:])] == stage


class _StubStage:
    """A closed-loop stage whose runs re-time (factor > 1) or fail (reason) as told."""

    name = "closed loop"

    def __init__(self, outcomes: dict[str, tuple[float, str]]) -> None:
        self.outcomes, self.ran = outcomes, []

    def run(self, names, task, library, trajectory):
        from flexauto.synthesis.closed_loop import ClosedLoopOutcome

        seq = ",".join(names)
        self.ran.append(seq)
        factor, reason = self.outcomes.get(seq, (1.0, ""))
        why = f"velocity needs {factor:.3f}x" if factor > 1 else ""
        return ClosedLoopOutcome(seq, 1e-4, 1e-4, reason, 0.0, factor, why)


def test_a_closed_loop_run_that_re_times_is_ranked_at_the_time_it_ran(monkeypatch) -> None:
    """The best's closed-loop run needed the task 1.031x slower (the CLIK on a redundant
    IMPROV arm: 2.018 s ranked, 2.081 s run): synthesis ranked it at 2.018 s, best, while the
    run took 2.081 s. It is now ranked at the time it ran and the new best is run too."""
    import flexauto.synthesis.run_state as run_state
    from flexauto.synthesis.result import FunnelRow

    run = _run(keep=4, max_listed=10)
    for i, d in enumerate([2.018, 2.034, 2.101]):
        run.settle(_candidate(i, d))
    first, second, third = (e.assembly for e in run.ranking)
    stage = _StubStage({first: (1.031, "")})
    monkeypatch.setattr(run_state, "closed_loop_stage", lambda task, tol: stage)
    notes: list[str] = []
    funnel = [FunnelRow("dynamics", 3, 0, 3)]
    ranking, closed = run.run_closed_loop(list(run.ranking), 3, 1e-3, funnel, notes)
    assert [e.assembly for e in ranking] == [second, first, third]
    assert ranking[1].duration == ranking[1].value == pytest.approx(2.018 * 1.031)
    assert stage.ran == [first, second] and set(closed) == {first, second}
    assert any(first in n and "ranked at the 2.081 s it ran instead of 2.018 s" in n for n in notes)
    # a failure is dropped as before; the budget (closed_loop) bounds the runs
    stage = _StubStage({second: (1.0, "tracking error"), first: (1.5, "")})
    monkeypatch.setattr(run_state, "closed_loop_stage", lambda task, tol: stage)
    ranking, closed = run.run_closed_loop(list(run.ranking), 2, 1e-3, funnel, [])
    assert stage.ran == [first, second]
    assert [e.assembly for e in ranking] == [third, first]


def test_the_closed_loop_row_counts_the_runs_and_says_where_the_others_went(
    monkeypatch,
) -> None:
    """Only the best runs closed loop when it tracks: the row said 'entered 3 survived 3'
    (every feasible one, as if all had run); it counts the 1 run and the 2 not run, and why."""
    import flexauto.synthesis.run_state as run_state
    from flexauto.synthesis.result import FunnelRow

    run = _run(keep=4, max_listed=10)
    for i, d in enumerate([2.0, 2.1, 2.2]):
        run.settle(_candidate(i, d))
    first, second, _ = (e.assembly for e in run.ranking)
    stage = _StubStage({})
    monkeypatch.setattr(run_state, "closed_loop_stage", lambda task, tol: stage)
    funnel = [FunnelRow("dynamics", 3, 0, 3)]
    run.run_closed_loop(list(run.ranking), 3, 1e-3, funnel, [])
    assert stage.ran == [first]
    assert funnel[-1] == FunnelRow(
        "closed loop", 1, 0, 1, not_run=2, not_run_reason="ranked below the best, which tracks"
    )
    assert (funnel[-1].reached, funnel[-1].left) == (3, 3)
    # the budget ends the runs: the best fails, the new best is not run
    stage = _StubStage({first: (1.0, "tracking error")})
    monkeypatch.setattr(run_state, "closed_loop_stage", lambda task, tol: stage)
    funnel = [FunnelRow("dynamics", 3, 0, 3)]
    ranking, _ = run.run_closed_loop(list(run.ranking), 1, 1e-3, funnel, [])
    assert stage.ran == [first] and ranking[0].assembly == second
    assert funnel[-1] == FunnelRow(
        "closed loop", 1, 1, 0, not_run=2,
        not_run_reason="ranked below the 1 that ran (--closed-loop 1)",
    )  # fmt: skip
