"""What the pruned search counts: its statistics, and the charging of a cut subtree to the
stage that cut it, once for each twin relabelling, with its candidates named.

Cut subtrees are counted, not listed: :func:`completions` counts the rule-allowed complete
assemblies below a node by a memoised recursion, so the funnel still says how many
candidates each stage eliminated. A subtree cut by a bound is charged to that stage (DOF is
tested before reach), which is how the funnel rows for ``dof`` and ``reach`` are counted.

Funnel accounting: a cut subtree is charged to the cut that removed it in the walk (the
bounds first, then rest collision for the subtree, then wrist reach and tcp collision for
the node itself); each charged candidate really fails that stage (the tests check it
candidate by candidate). With ``rest``, ``wrist`` or ``tcp`` the counts depend on the module
order, so :meth:`~flexauto.synthesis.search.PrunedSearch.count_complete` walks the tree
instead of the memoised count.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import islice

from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.search_tree import SearchTree
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.twins import TwinClasses

__all__ = ["CUT_REASONS", "SEARCH_STAGES", "ChargedTree", "SearchStats"]

CUT_REASONS = (
    "connector", "rules", "dof", "reach", "rest collision", "wrist reach", "tcp collision",
)  # fmt: skip
SEARCH_STAGES = ("dof", "reach", "rest collision", "wrist reach", "tcp collision")  # settled


@dataclass
class SearchStats:
    """What the search did so far.

    Attributes:
        explored: Tree nodes (prefixes) settled: visited, or stood for by a visited twin
            relabelling (:mod:`flexauto.synthesis.twins`).
        visited: Tree nodes the walk visited (``explored`` without twins).
        complete: Complete candidates that passed every bound (streamed to the stages).
        cuts: Branches cut, by reason.
        eliminated: Rule-allowed complete candidates removed, by stage (``dof``, ``reach``).
        reasons: The first elimination reason seen per stage (an example for the report).
        total: Rule-allowed complete candidates in the whole tree.
    """

    explored: int = 0
    visited: int = 0
    complete: int = 0
    cuts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CUT_REASONS, 0))
    eliminated: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SEARCH_STAGES, 0))
    reasons: dict[str, str] = field(default_factory=dict)
    total: int = 0

    @property
    def done(self) -> int:
        """Rule-allowed candidates settled by the search (streamed or eliminated)."""
        return self.complete + sum(self.eliminated.values())


class ChargedTree(SearchTree):
    """A :class:`~flexauto.synthesis.search_tree.SearchTree` that keeps the search's
    :class:`SearchStats`: charges cut subtrees to their stage and names their candidates,
    counting each node once for every twin relabelling (:mod:`flexauto.synthesis.twins`).

    Args:
        module_set: Modules, counts and rules.
        task: The task (required DOF, sampled poses, base pose); None: no bounds, only the
            rules and connectors (the rules stage alone).
    """

    def __init__(self, module_set: ModuleSet, task: SynthesisTask | None) -> None:
        super().__init__(module_set, task)
        self.twins = TwinClasses(
            self.modules, self.counts
        )  # walked once, counted for each relabelling
        self.name_limit = 0  # cut candidates still to be named through ``on_eliminated``
        self.stats = SearchStats()
        self.stats.total = self.total()

    def _drop(
        self,
        stage: str,
        seq: list[int],
        why: str,
        lost: int,
        on_eliminated: Callable[[str, str, str], None] | None,
    ) -> None:
        """Charge ``lost`` complete candidates to ``stage`` for the node and each of its twin
        relabellings; name the node (and its relabellings) if it is one."""
        st = self.stats
        w = self._weight(seq)
        st.cuts[stage] += w
        st.eliminated[stage] += lost * w
        st.reasons.setdefault(stage, why)
        if on_eliminated is not None:
            for other in self._relabel(seq, len(seq)):
                named = ",".join(self.names[k] for k in other)
                on_eliminated(named, stage, self._rename(why, seq, other))

    def _weight(self, seq: list[int]) -> int:
        """Tree nodes the node ``seq`` stands for (1 without twins)."""
        return self.twins.weight(seq) if self.twins else 1

    def _relabel(self, seq: list[int], prefix: int) -> Iterator[tuple[int, ...]]:
        """``seq`` and its twin relabellings in its first ``prefix`` positions."""
        if self.twins:
            yield from self.twins.relabel(seq, prefix)
        else:
            yield tuple(seq)

    def _rename(self, why: str, seq: list[int] | tuple[int, ...], other: tuple[int, ...]) -> str:
        """``why`` as it reads for ``other``, a twin relabelling of ``seq``."""
        return why if tuple(seq) == other else self.twins.rename(why, seq, other)

    def _subtree(
        self, seq: list[int], remaining: list[int], here: bool
    ) -> Iterator[tuple[int, ...]]:
        """Every rule-allowed complete candidate of the node ``seq`` (itself included), as
        type indices."""
        if here:
            yield tuple(seq)
        prev, depth = seq[-1], len(seq)
        if not self.extendable[prev]:
            return
        for j, left in enumerate(remaining):
            if left and self._allowed(prev, j, depth):
                remaining[j] -= 1
                seq.append(j)
                yield from self._subtree(seq, remaining, self._is_complete(prev, j))
                seq.pop()
                remaining[j] += 1

    def _cut(
        self,
        cut: str,
        why: str,
        seq: list[int],
        remaining: list[int],
        dof: int,
        here: bool,
        on_eliminated: Callable[[str, str, str], None] | None,
    ) -> None:
        """Charge a cut subtree (the node itself when it is complete, and every rule-allowed
        completion) to ``cut``, its DOF-short candidates to DOF when ``cut`` is reach."""
        prev, depth = seq[-1], len(seq)
        ext = self.extendable[prev]
        rem = tuple(remaining) if ext else self._none
        lost = here + (self._completions(rem, prev, depth) if ext else 0)
        short = self._short_of_dof(cut, dof, rem, prev, depth, here)
        if short:  # the flat stages test DOF before reach: those are DOF's
            self.stats.eliminated["dof"] += short * self._weight(seq)
            fewer = f"fewer than {self.required} DOF, required by the task"
            self.stats.reasons.setdefault("dof", fewer)
        self._drop(cut, seq, why, lost - short, None)
        if on_eliminated is not None and self.name_limit > 0:
            # Name cut candidates while the limit allows (small sets list them all).
            # copies: an abandoned walk would leave its in-place edits behind
            walk = self._subtree(list(seq), list(remaining), here)
            for kinds in islice(walk, self.name_limit):
                for other in self._relabel(list(kinds), depth):  # and the twin subtrees' copies
                    if self.name_limit <= 0:
                        break
                    self.name_limit -= 1
                    named = tuple(self.names[k] for k in other)
                    stage, reason = self._stage_of(named, cut, why)
                    on_eliminated(",".join(named), stage, self._rename(reason, kinds, other))
