"""Pruned tree search: assemblies grown module by module from the base, branches cut early.

The rules stage lists every assembly the set's rules and connectors allow; on a real kit that
is far too many (IMPROV: 1.5e8). This search walks the same tree depth first over module
*types* (identical modules are interchangeable, as in :mod:`flexauto.assembly.enumerate`) and
cuts a branch as soon as no completion of it can pass a stage:

* ``connector``: the next module's proximal connector does not mate with the distal one
  (type, gender, size from the module data);
* ``rules``: the set's kind rules (first, after_base, no_adjacent, last / before_eef);
* ``dof``: the prefix's DOF plus the DOF of every remaining module is below the task's need;
* ``reach``: the prefix's reach bound plus the longest completion the remaining modules allow
  (all remaining non-tool modules plus the longest remaining tool) is shorter than the
  distance from the base to the farthest sampled pose.

Every bound is an upper bound of what any completion achieves, so a cut never loses an
assembly the flat stages would pass (the tests compare with brute force). A static-torque
lower bound is not used: without the joint configuration the gravity and task torques of a
joint can be zero (the arm can hold its load over the joint axis), so the only sound bound
is 0. Complete candidates that pass are streamed; memory stays proportional to the depth.

Cut subtrees are counted, not listed: :func:`completions` counts the rule-allowed complete
assemblies below a node by a memoised recursion, so the funnel still says how many
candidates each stage eliminated. A subtree cut by a bound is charged to that stage (DOF is
tested before reach), which is how the funnel rows for ``dof`` and ``reach`` are counted.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cache
from itertools import islice

import numpy as np

from flexauto.assembly.assembly import module_length
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.task import SynthesisTask

__all__ = ["CUT_REASONS", "PrunedSearch", "SearchStats"]

CUT_REASONS = ("connector", "rules", "dof", "reach")


@dataclass
class SearchStats:
    """What the search did so far.

    Attributes:
        explored: Tree nodes (prefixes) visited.
        complete: Complete candidates that passed every bound (streamed to the stages).
        cuts: Branches cut, by reason.
        eliminated: Rule-allowed complete candidates removed, by stage (``dof``, ``reach``).
        reasons: The first elimination reason seen per stage (an example for the report).
        total: Rule-allowed complete candidates in the whole tree.
    """

    explored: int = 0
    complete: int = 0
    cuts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CUT_REASONS, 0))
    eliminated: dict[str, int] = field(default_factory=lambda: {"dof": 0, "reach": 0})
    reasons: dict[str, str] = field(default_factory=dict)
    total: int = 0

    @property
    def done(self) -> int:
        """Rule-allowed candidates settled by the search (streamed or eliminated)."""
        return self.complete + sum(self.eliminated.values())


class PrunedSearch:
    """The pruned tree of one module set for one task.

    Args:
        module_set: Modules, counts and rules.
        task: The task (required DOF, sampled poses, base pose); None: no bounds, only the
            rules and connectors (the rules stage alone).
    """

    def __init__(self, module_set: ModuleSet, task: SynthesisTask | None) -> None:
        lib, rules = module_set.library, module_set.rules
        self.names = [n for n, c in module_set.counts.items() if c > 0]
        mods = [lib[n] for n in self.names]
        self.kinds = [m.kind for m in mods]
        self.counts = tuple(module_set.counts[n] for n in self.names)
        n = len(mods)
        self.first = [
            k in rules.first and m.connector("distal") is not None
            for k, m in zip(self.kinds, mods, strict=True)
        ]
        self.last = [k in rules.last for k in self.kinds]
        self.after_base = [k in rules.after_base for k in self.kinds]
        self.before_eef = [k in rules.before_eef for k in self.kinds]
        self.extendable = [m.connector("distal") is not None for m in mods]
        # mates[i][j]: connectors allow j after i; kinds_ok[i][j]: no_adjacent allows it.
        self.mates = [[False] * n for _ in range(n)]
        self.kinds_ok = [[True] * n for _ in range(n)]
        for i, a in enumerate(mods):
            out = a.connector("distal")
            for j, b in enumerate(mods):
                into = b.connector("proximal")
                self.mates[i][j] = out is not None and into is not None and out.mates_with(into)
                self.kinds_ok[i][j] = (self.kinds[i], self.kinds[j]) not in rules.no_adjacent
        self.dof = [0 if m.kind == "eef" else sum(not j.passive for j in m.joints) for m in mods]
        self.length = [  # a module that ends nothing (no distal connector, no tcp) spans 0
            module_length(m, first=False)
            if m.connector("proximal") is not None
            and (m.connector("distal") is not None or m.tcp is not None)
            else 0.0
            for m in mods
        ]
        self.length_first = [
            module_length(m, first=True) if m.connector("distal") is not None else 0.0 for m in mods
        ]
        self.tool = [
            k in rules.last and not e for k, e in zip(self.kinds, self.extendable, strict=True)
        ]
        self.bounds = task is not None
        self.required = task.required_dof if task is not None else 0
        self.distance, self.step, self.time = 0.0, 0, 0.0
        if task is not None:
            p = task.position[task.sample_indices] - task.base_pose.translation
            d = np.linalg.norm(p, axis=1)
            k = int(np.argmax(d))
            self.distance = float(d[k])
            self.step = int(task.sample_indices[k])
            self.time = float(task.t[self.step])
        self._none = (0,) * n
        self.name_limit = 0  # cut candidates still to be named through ``on_eliminated``
        self.stats = SearchStats()
        self._completions = cache(self._count)
        self._short = cache(self._count_short)
        self.stats.total = self.total()

    # -- counting ----------------------------------------------------------------------------

    def _allowed(self, prev: int, j: int, depth: int) -> bool:
        return self.mates[prev][j] and self.kinds_ok[prev][j] and (depth != 1 or self.after_base[j])

    def _is_complete(self, prev: int, j: int) -> bool:
        return self.last[j] and self.before_eef[prev]

    def _count(self, remaining: tuple[int, ...], prev: int, depth: int) -> int:
        """Rule-allowed complete extensions of a prefix ending in ``prev`` (length depth)."""
        if not self.extendable[prev]:
            return 0
        total = 0
        for j, left in enumerate(remaining):
            if left and self._allowed(prev, j, depth):
                rest = (*remaining[:j], left - 1, *remaining[j + 1 :])
                total += self._is_complete(prev, j) + self._completions(rest, j, depth + 1)
        return total

    def total(self) -> int:
        """Rule-allowed complete candidates (equals :func:`count_assemblies`)."""
        out = 0
        for s, ok in enumerate(self.first):
            if ok:
                rest = tuple(c - (k == s) for k, c in enumerate(self.counts))
                out += self._completions(rest, s, 1)
        return out

    def count_complete(self) -> int:
        """Complete candidates :meth:`stream` yields, counted without listing them.

        The DOF and the reach bound of a prefix depend only on which modules it uses and
        which came first, so a memoised recursion over (first, remaining, last module) counts
        them (the reach sums add in type order, not sequence order: a bound within rounding
        of the task distance could count differently).
        """

        def values(first: int, rem: tuple[int, ...]) -> tuple[int, float]:
            used = [c - r for c, r in zip(self.counts, rem, strict=True)]
            dof = sum(u * d for u, d in zip(used, self.dof, strict=True))
            used[first] -= 1
            reach = self.length_first[first] + sum(
                u * ln for u, ln in zip(used, self.length, strict=True)
            )
            return dof, reach

        @cache
        def below(first: int, remaining: tuple[int, ...], prev: int, depth: int) -> int:
            total = 0
            for j, left in enumerate(remaining):
                if not left or not self._allowed(prev, j, depth):
                    continue
                rem = (*remaining[:j], left - 1, *remaining[j + 1 :])
                dof, reach = values(first, rem)
                ext, here = self.extendable[j], self._is_complete(prev, j)
                cut = self._bound(dof, reach, rem) if ext else ""
                if not cut and here:
                    exact = self._bound(dof, reach, self._none)
                    total += not exact
                    cut = exact if not ext else ""
                if not cut and ext:
                    total += below(first, rem, j, depth + 1)
            return total

        out = 0
        for s, ok in enumerate(self.first):
            if ok and self.extendable[s]:
                rest = tuple(c - (k == s) for k, c in enumerate(self.counts))
                out += below(s, rest, s, 1)
        return out

    def _count_short(self, remaining: tuple[int, ...], prev: int, depth: int, need: int) -> int:
        """Rule-allowed complete extensions of a prefix that add fewer than ``need`` DOF."""
        if need <= 0 or not self.extendable[prev]:
            return 0
        total = 0
        for j, left in enumerate(remaining):
            if left and self._allowed(prev, j, depth):
                rest = (*remaining[:j], left - 1, *remaining[j + 1 :])
                total += (self._is_complete(prev, j) and self.dof[j] < need) + self._short(
                    rest, j, depth + 1, need - self.dof[j]
                )
        return total

    def _short_of_dof(
        self, cut: str, dof: int, remaining: tuple[int, ...], prev: int, depth: int, here: bool
    ) -> int:
        """Of a subtree cut by reach, the complete candidates that also lack DOF."""
        if cut != "reach":
            return 0
        need = self.required - dof
        return int(here and need > 0) + self._short(remaining, prev, depth, need)

    def _stage_of(self, names: tuple[str, ...], cut: str, why: str) -> tuple[str, str]:
        """The flat stage that eliminates one cut candidate: DOF before reach."""
        dof = sum(self.dof[self.names.index(n)] for n in names)
        if cut == "reach" and dof < self.required:
            return "dof", f"{dof} DOF < {self.required} required by the task"
        return cut, why

    # -- bounds ------------------------------------------------------------------------------

    def _max_dof(self, remaining: tuple[int, ...]) -> int:
        return sum(c * d for c, d in zip(remaining, self.dof, strict=True))

    def _longest(self, remaining: tuple[int, ...]) -> float:
        """Longest completion: every remaining non-tool module plus the longest tool."""
        links = sum(
            c * ln for c, ln, t in zip(remaining, self.length, self.tool, strict=True) if not t
        )
        tools = [ln for c, ln, t in zip(remaining, self.length, self.tool, strict=True) if c and t]
        return links + max(tools, default=0.0)

    def _bound(self, dof: int, reach: float, remaining: tuple[int, ...]) -> str:
        """The stage no completion of the prefix passes ("" when some may)."""
        if not self.bounds:
            return ""
        if dof + self._max_dof(remaining) < self.required:
            return "dof"
        if reach + self._longest(remaining) < self.distance:
            return "reach"
        return ""

    def _why(self, stage: str, dof: int, reach: float, rem: tuple[int, ...]) -> str:
        """Why ``stage`` cuts: the exact value at a complete node, the bound of a subtree."""
        whole = "" if rem == self._none else "at most "
        if stage == "dof":
            return f"{whole}{dof + self._max_dof(rem)} DOF < {self.required} required by the task"
        return (
            f"reach {whole}{reach + self._longest(rem):.3f} m < {self.distance:.3f} m from the "
            f"base to the pose at t={self.time:.3f} s (step {self.step})"
        )

    # -- the walk ----------------------------------------------------------------------------

    def stream(
        self, on_eliminated: Callable[[str, str, str], None] | None = None
    ) -> Iterator[tuple[str, ...]]:
        """Complete candidates that pass every bound, depth first, types in set-file order.

        Args:
            on_eliminated: Called with (assembly, stage, reason) for each complete candidate
                a bound eliminates: always for a complete node, for the candidates of a cut
                subtree while :attr:`name_limit` allows (else they are only counted).
        """
        st = self.stats
        remaining = list(self.counts)
        for s, ok in enumerate(self.first):
            if not ok:
                st.cuts["rules"] += 1
                continue
            remaining[s] -= 1
            yield from self._walk([s], remaining, self.dof[s], self.length_first[s], on_eliminated)
            remaining[s] += 1

    def _drop(
        self,
        stage: str,
        seq: list[int],
        why: str,
        lost: int,
        on_eliminated: Callable[[str, str, str], None] | None,
    ) -> None:
        """Charge ``lost`` complete candidates to ``stage``; name the node if it is one."""
        st = self.stats
        st.cuts[stage] += 1
        st.eliminated[stage] += lost
        st.reasons.setdefault(stage, why)
        if on_eliminated is not None:
            on_eliminated(",".join(self.names[k] for k in seq), stage, why)

    def _subtree(
        self, seq: list[int], remaining: list[int], here: bool
    ) -> Iterator[tuple[str, ...]]:
        """Every rule-allowed complete candidate of the node ``seq`` (itself included)."""
        if here:
            yield tuple(self.names[k] for k in seq)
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

    def _walk(
        self,
        seq: list[int],
        remaining: list[int],
        dof: int,
        reach: float,
        on_eliminated: Callable[[str, str, str], None] | None,
    ) -> Iterator[tuple[str, ...]]:
        st = self.stats
        st.explored += 1
        prev, depth = seq[-1], len(seq)
        rem = tuple(remaining)
        ext = self.extendable[prev]
        if depth > 1:
            here = self._is_complete(seq[-2], prev)
            cut = self._bound(dof, reach, rem) if ext else ""  # the node and its extensions
            if not cut and here:
                cut = self._bound(dof, reach, self._none)  # the node itself
                if cut and ext:  # only the node goes; its extensions may still pass
                    self._drop(cut, seq, self._why(cut, dof, reach, self._none), 1, on_eliminated)
                    cut = ""
                elif not cut:
                    st.complete += 1
                    yield tuple(self.names[k] for k in seq)
            if cut:
                lost = here + (self._completions(rem, prev, depth) if ext else 0)
                why = self._why(cut, dof, reach, rem if ext else self._none)
                short = self._short_of_dof(cut, dof, rem if ext else self._none, prev, depth, here)
                if short:  # the flat stages test DOF before reach: those are DOF's
                    self.stats.eliminated["dof"] += short
                    fewer = f"fewer than {self.required} DOF, required by the task"
                    self.stats.reasons.setdefault("dof", fewer)
                self._drop(cut, seq, why, lost - short, None)
                if on_eliminated is not None and self.name_limit > 0:
                    # Name cut candidates while the limit allows (small sets list them all).
                    # copies: an abandoned walk would leave its in-place edits behind
                    walk = self._subtree(list(seq), list(remaining), here)
                    for names in islice(walk, self.name_limit):
                        self.name_limit -= 1
                        on_eliminated(",".join(names), *self._stage_of(names, cut, why))
                return
        if not self.extendable[prev]:
            return
        for j, left in enumerate(remaining):
            if not left:
                continue
            if not self.mates[prev][j]:
                st.cuts["connector"] += 1
                continue
            if not (self.kinds_ok[prev][j] and (depth != 1 or self.after_base[j])):
                st.cuts["rules"] += 1
                continue
            remaining[j] -= 1
            seq.append(j)
            yield from self._walk(
                seq, remaining, dof + self.dof[j], reach + self.length[j], on_eliminated
            )
            seq.pop()
            remaining[j] += 1
