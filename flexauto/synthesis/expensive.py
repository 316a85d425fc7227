"""The expensive stages on one candidate: what a worker evaluates.

Each candidate runs the expensive stages in order (kinematic + static, collision, time scaling,
dynamics) until one eliminates it; the stages in ``CONTEXT_STAGES`` also run on every other
context of the task. :func:`evaluate` is a pure function of (candidate, task), so that any
executor (:mod:`flexauto.synthesis.executor`) can run it in any process.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Any

from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import Candidate, Elimination
from flexauto.synthesis.collision import CollisionStage
from flexauto.synthesis.dynamics import DynamicReplayStage
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import TimeScalingStage
from flexauto.synthesis.twins import library_twins

__all__ = [
    "CONTEXT_STAGES", "EXPENSIVE_STAGES", "EvalContext", "evaluate", "evaluate_group_timed",
    "evaluate_timed",
]  # fmt: skip

EXPENSIVE_STAGES = ("kinematic+static", "collision", "time scaling", "dynamics")
CONTEXT_STAGES = ("kinematic+static", "collision")  # also run on every other context
_libraries: dict[tuple[str, bool], ModuleLibrary] = {}
# Outcomes of the stages up to collision, by the assembly string with twins named alike
# (:mod:`flexauto.synthesis.twins`): twins get the same outcome there, and the search streams
# them together, so a few are enough. Per process; used only with the same context object.
SHARED_KEPT = 64
_shared: OrderedDict[str, tuple[EvalContext, tuple[str, ...], Candidate | Elimination]] = (
    OrderedDict()
)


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
    itself; the first context that fails eliminates the candidate at that stage. A candidate
    with twins (:mod:`flexauto.synthesis.twins`) whose twin was evaluated here with the same
    ``ctx`` takes that twin's outcome of those stages (renamed) instead of running them: they
    are not timed then.
    """
    library = ctx.library()
    collision = _JudgedOnce()  # also judges the kinematic stage's branches
    stages: list[Any] = [
        KinematicStaticStage(collision=collision), collision, TimeScalingStage(),
        DynamicReplayStage(),
    ]  # fmt: skip
    cand = Candidate(names)
    others = [Candidate(names) for _ in ctx.contexts]
    times: dict[str, float] = {}
    twins = library_twins(library)
    key = twins.sequence(names) if any(n in twins.first for n in names) else ""
    held = _shared.get(key) if key else None
    if held is not None and held[0] is ctx:  # a twin's outcome of the shared stages
        _shared.move_to_end(key)
        _, seen, outcome = held
        if isinstance(outcome, Elimination):
            why = twins.rename(outcome.reason, seen, names)
            return Elimination(cand.sequence, outcome.stage, why), times
        cand, stages = replace(outcome, names=names), stages[len(CONTEXT_STAGES) :]
        key = ""  # nothing more to keep
    for stage in stages:
        t0 = time.perf_counter()
        res, others = _apply(stage, cand, others, ctx, library)
        times[stage.name] = time.perf_counter() - t0
        last = stage.name == CONTEXT_STAGES[-1]
        if key and stage.name in CONTEXT_STAGES and (last or isinstance(res, Elimination)):
            _remember(key, ctx, names, res)
        if isinstance(res, Elimination):
            return res, times
        cand = res
    return cand, times


class _JudgedOnce(CollisionStage):
    """The collision stage of one evaluation, which the kinematic stage also asks about its
    branches: the joint path it found free there (the very array the kept candidate carries,
    for the task and each context) is not checked again when the stage itself runs."""

    def __init__(self) -> None:
        super().__init__()
        self._free: list[object] = []

    def check(self, cand: Candidate, task: SynthesisTask, library: object) -> str:
        if any(cand.q_path is q for q in self._free):
            return ""
        why = super().check(cand, task, library)
        if not why:
            self._free.append(cand.q_path)
        return why


def evaluate_group_timed(
    ctx: EvalContext, group: tuple[tuple[str, ...], ...]
) -> list[tuple[Candidate | Elimination, dict[str, float]]]:
    """:func:`evaluate_timed` on each candidate of ``group`` in turn, in one process: twins
    sent together (the search streams them one after the other) share the stages up to
    collision there."""
    return [evaluate_timed(ctx, names) for names in group]


def _remember(
    key: str, ctx: EvalContext, names: tuple[str, ...], outcome: Candidate | Elimination
) -> None:
    """Keep the outcome of the stages twins share (the newest ``SHARED_KEPT``)."""
    _shared[key] = (ctx, names, outcome)
    if len(_shared) > SHARED_KEPT:
        _shared.popitem(last=False)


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
