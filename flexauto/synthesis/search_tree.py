"""The tree of one module set for one task: which module may follow which, what each adds.

The tables the pruned search (:mod:`flexauto.synthesis.search`) walks: the connector and
``no_adjacent`` adjacency, the rules' first / last / after-base / before-eef flags, each
module type's DOF and length; the memoised count of rule-allowed complete candidates below a
prefix (the ``rules`` stage's count, without listing them) and of those short of the task's
DOF; the DOF and reach bounds of a prefix and their reasons.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from functools import cache

import numpy as np

from flexauto.assembly.assembly import module_length
from flexauto.geometry import SE3
from flexauto.modules.data import ModuleData
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.task import SynthesisTask

__all__ = ["SearchTree"]


def _adjacency(
    mods: Sequence[ModuleData], kinds: Sequence[str], no_adjacent: Collection[tuple[str, str]]
) -> tuple[list[list[bool]], list[list[bool]]]:
    """Which module may follow which: ``mates[i][j]``, the connectors allow ``j`` after
    ``i``; ``kinds_ok[i][j]``, the ``no_adjacent`` rule allows it."""
    n = len(mods)
    mates = [[False] * n for _ in range(n)]
    kinds_ok = [[True] * n for _ in range(n)]
    for i, a in enumerate(mods):
        out = a.connector("distal")
        for j, b in enumerate(mods):
            into = b.connector("proximal")
            mates[i][j] = out is not None and into is not None and out.mates_with(into)
            kinds_ok[i][j] = (kinds[i], kinds[j]) not in no_adjacent
    return mates, kinds_ok


def _farthest_sample(task: SynthesisTask | None) -> tuple[float, int, float]:
    """The sampled task position farthest from the base: its distance [m], step and time
    [s] (zeros without a task)."""
    if task is None:
        return 0.0, 0, 0.0
    p = task.position[task.sample_indices] - task.base_pose.translation
    d = np.linalg.norm(p, axis=1)
    k = int(np.argmax(d))
    step = int(task.sample_indices[k])
    return float(d[k]), step, float(task.t[step])


class SearchTree:
    """The tables, counts and bounds of the tree of one module set for one task.

    Args:
        module_set: Modules, counts and rules.
        task: The task (required DOF, sampled poses, base pose); None: no bounds, only the
            rules and connectors (the rules stage alone).
    """

    def __init__(self, module_set: ModuleSet, task: SynthesisTask | None) -> None:
        lib, rules = module_set.library, module_set.rules
        self.names = [n for n, c in module_set.counts.items() if c > 0]
        mods = [lib[n] for n in self.names]
        self.modules = mods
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
        self.mates, self.kinds_ok = _adjacency(mods, self.kinds, rules.no_adjacent)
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
        self.distance, self.step, self.time = _farthest_sample(task)
        self._none = (0,) * n
        self.base_pose = task.base_pose if task is not None else SE3.identity()
        self._completions = cache(self._count)
        self._short = cache(self._count_short)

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

    def _count_bounded(self) -> int:
        """Complete candidates that pass the DOF and reach bounds, counted without listing
        them.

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
