"""Counting and streaming the assemblies of a module set.

Written by hand: no library enumerates multiset permutations under adjacency rules. The stream
is an iterative depth-first search over module *types* (identical modules are
interchangeable, so every sequence is produced once), in memory proportional to the longest
assembly. Counts use a memoised recursion over (remaining counts, previous module).
"""

from __future__ import annotations

from collections.abc import Iterator
from functools import cache
from math import perm

from flexauto.modules.sets import ModuleSet

__all__ = ["count_assemblies", "iter_assemblies", "raw_orderings"]


def raw_orderings(module_set: ModuleSet) -> int:
    """Orderings of all non-empty subsets of the set's physical modules (each module
    distinct): ``sum_k n! / (n - k)!``; 9,864,100 for the paper's 10 modules."""
    n = module_set.size
    return sum(perm(n, k) for k in range(1, n + 1))


class _Tables:
    """Per-type facts the search needs, indexed by position in ``names``."""

    def __init__(self, module_set: ModuleSet) -> None:
        lib, rules = module_set.library, module_set.rules
        self.names = [n for n, c in module_set.counts.items() if c > 0]
        mods = [lib[n] for n in self.names]
        kinds = [m.kind for m in mods]
        self.counts = [module_set.counts[n] for n in self.names]
        n = len(mods)
        self.first = [
            k in rules.first and m.connector("distal") is not None
            for k, m in zip(kinds, mods, strict=True)
        ]
        self.last = [k in rules.last for k in kinds]
        self.after_base = [k in rules.after_base for k in kinds]
        self.before_eef = [k in rules.before_eef for k in kinds]
        self.extendable = [m.connector("distal") is not None for m in mods]
        # follows[i][j]: module j may be attached after module i.
        self.follows = [[False] * n for _ in range(n)]
        for i, a in enumerate(mods):
            out = a.connector("distal")
            for j, b in enumerate(mods):
                into = b.connector("proximal")
                self.follows[i][j] = (
                    out is not None
                    and into is not None
                    and out.mates_with(into)
                    and (kinds[i], kinds[j]) not in rules.no_adjacent
                )
        # An assembly needs at least two modules (a first and a last one).


def iter_assemblies(module_set: ModuleSet) -> Iterator[tuple[str, ...]]:
    """Stream every distinct assembly that satisfies the set's rules, as module names.

    Order is deterministic (depth first, types in the order of the set file).
    """
    t = _Tables(module_set)
    n = len(t.names)
    remaining = list(t.counts)
    seq: list[int] = []
    choice: list[int] = []  # next candidate type to try at each depth
    names = t.names
    for s in range(n):
        if not t.first[s]:
            continue
        remaining[s] -= 1
        seq[:] = [s]
        choice[:] = [0]
        while seq:
            depth = len(seq)
            prev = seq[-1]
            j = choice[-1]
            advanced = False
            if t.extendable[prev]:
                while j < n:
                    if remaining[j] and t.follows[prev][j] and (depth != 1 or t.after_base[j]):
                        choice[-1] = j + 1
                        remaining[j] -= 1
                        seq.append(j)
                        choice.append(0)
                        if t.last[j] and t.before_eef[prev]:
                            yield tuple(map(names.__getitem__, seq))
                        advanced = True
                        break
                    j += 1
            if not advanced:
                remaining[seq.pop()] += 1
                choice.pop()
        # the first module was returned by the final pop


def count_assemblies(module_set: ModuleSet) -> int:
    """Number of assemblies :func:`iter_assemblies` yields, without listing them."""
    t = _Tables(module_set)
    n = len(t.names)

    @cache
    def completions(remaining: tuple[int, ...], prev: int, depth: int) -> int:
        if not t.extendable[prev]:
            return 0
        total = 0
        for j in range(n):
            if remaining[j] and t.follows[prev][j] and (depth != 1 or t.after_base[j]):
                rest = (*remaining[:j], remaining[j] - 1, *remaining[j + 1 :])
                if t.last[j] and t.before_eef[prev]:
                    total += 1
                total += completions(rest, j, depth + 1)
        return total

    total = 0
    for s in range(n):
        if t.first[s]:
            rest = tuple(c - (k == s) for k, c in enumerate(t.counts))
            total += completions(rest, s, 1)
    return total
