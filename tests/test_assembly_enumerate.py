"""The enumerator reproduces the paper's counts and agrees with brute force."""

from __future__ import annotations

import itertools
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.assembly.enumerate import count_assemblies, iter_assemblies, raw_orderings
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import AssemblyRules, ModuleSet

KINDS = ("base", "joint", "link", "eef")


def test_paper_counts(library: ModuleLibrary) -> None:
    for ee in ("pen", "gripper"):
        module_set = ModuleSet.load("lwa4p_paper", library, ee=ee)
        assert raw_orderings(module_set) == 9_864_100
        listed = list(iter_assemblies(module_set))
        assert len(listed) == len(set(listed)) == 83
        assert count_assemblies(module_set) == 83
        assert all(a[0] == "base" and a[-1] == ee for a in listed)


def test_no_adjacent_joints_rule_gives_47(library: ModuleLibrary) -> None:
    paper = ModuleSet.load("lwa4p_paper", library)
    rules = AssemblyRules.from_dict({"no_adjacent": [["joint", "joint"]]}, "test")
    strict = ModuleSet("strict", paper.counts, library, rules, "pen", Path("test"))
    assert count_assemblies(strict) == len(list(iter_assemblies(strict))) == 47


def _brute_force(module_set: ModuleSet) -> set[tuple[str, ...]]:
    """Every distinct ordering of every sub-multiset, filtered by the rules as written."""
    lib, rules = module_set.library, module_set.rules
    pool = [n for n, c in module_set.counts.items() for _ in range(c)]
    kind = {n: lib[n].kind for n in module_set.counts}
    found = set()
    for k in range(2, len(pool) + 1):
        for seq in set(itertools.permutations(pool, k)):
            kinds = [kind[n] for n in seq]
            if kinds[0] not in rules.first or kinds[-1] not in rules.last:
                continue
            if kinds[1] not in rules.after_base or kinds[-2] not in rules.before_eef:
                continue
            if any((a, b) in rules.no_adjacent for a, b in itertools.pairwise(kinds)):
                continue
            # Only a module with a distal connector can be followed, only one with a
            # proximal connector can follow.
            mods = [lib[n] for n in seq]
            if any(m.connector("distal") is None for m in mods[:-1]):
                continue
            if any(m.connector("proximal") is None for m in mods[1:]):
                continue
            found.add(seq)
    return found


kind_sets = st.sets(st.sampled_from(KINDS), min_size=1).map(sorted)


@settings(max_examples=40, deadline=None)
@given(
    counts=st.fixed_dictionaries(
        {
            "base": st.integers(0, 1),
            "pb145": st.integers(0, 2),
            "pb115": st.integers(0, 1),
            "link350": st.integers(0, 2),
            "pen": st.integers(0, 1),
            "gripper": st.integers(0, 1),
        }
    ),
    first=kind_sets,
    last=kind_sets,
    after_base=kind_sets,
    before_eef=kind_sets,
    no_adjacent=st.lists(st.tuples(st.sampled_from(KINDS), st.sampled_from(KINDS)), max_size=2),
)
def test_rules_against_brute_force(
    library: ModuleLibrary,
    counts: dict[str, int],
    first: list[str],
    last: list[str],
    after_base: list[str],
    before_eef: list[str],
    no_adjacent: list[tuple[str, str]],
) -> None:
    rules = AssemblyRules.from_dict(
        {
            "first": first,
            "last": last,
            "after_base": after_base,
            "before_eef": before_eef,
            "no_adjacent": [list(p) for p in no_adjacent],
        },
        "test",
    )
    module_set = ModuleSet("small", counts, library, rules, None, Path("test"))
    expected = _brute_force(module_set)
    listed = list(iter_assemblies(module_set))
    assert len(listed) == len(set(listed))
    assert set(listed) == expected
    assert count_assemblies(module_set) == len(expected)
    n = sum(counts.values())
    assert raw_orderings(module_set) == sum(
        len(list(itertools.permutations(range(n), k))) for k in range(1, n + 1)
    )
