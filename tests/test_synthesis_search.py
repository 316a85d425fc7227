"""The pruned tree search against brute force (the flat rules -> DOF -> reach stages)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexauto.assembly.enumerate import count_assemblies, iter_assemblies
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.cheap import DofStage, ModuleTable, ReachStage
from flexauto.synthesis.progress import StageProgress, eta_seconds
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir

FIX = Path(__file__).resolve().parent / "fixtures" / "control"
KIT = ["PB21", "PB22", "PB23", "PB24", "L1", "L2", "L4", "L6", "L8", "L9", "L3", "L10", "L7"]


@pytest.fixture(scope="module")
def door() -> SynthesisTask:
    return SynthesisTask.from_files(FIX / "door_traj.npz", scenes_dir() / "door" / "task.toml")


@pytest.fixture(scope="module")
def pick() -> SynthesisTask:
    return SynthesisTask.from_files(
        FIX / "pp_shipped.npz", scenes_dir() / "pick_place" / "task.toml"
    )


def _inventory(
    folder: Path, db: Path, modules: list[str], no_adjacent: str = '[["joint", "joint"]]'
) -> Path:
    path = folder / f"inv_{abs(hash((tuple(modules), no_adjacent)))}.toml"
    path.write_text(
        f'library = "{db}"\nrepair_inertia = true\nend_effectors = ["pen", "gripper"]\n'
        '[tools]\nmount = "eef"\nsize = 1\n[modules]\nbase = 1\n'
        + "".join(f"{m} = 1\n" for m in modules)
        + '[rules]\nfirst = ["base"]\nlast = ["eef"]\nafter_base = ["joint"]\n'
        f'before_eef = ["link"]\nno_adjacent = {no_adjacent}\n'
    )
    return path


def _flat(module_set: ModuleSet, task: SynthesisTask) -> tuple[set[str], dict[str, str]]:
    """Brute force: every rule-allowed candidate through the flat DOF and reach stages."""
    table = ModuleTable.of(module_set)
    stages = [DofStage(table, task), ReachStage(table, task)]
    passed, dropped = set(), {}
    for names in iter_assemblies(module_set):
        why = next(((s.name, r) for s in stages if (r := s.reason(names))), None)
        if why is None:
            passed.add(",".join(names))
        else:
            dropped[",".join(names)] = why[0]
    return passed, dropped


def _check_against_flat(module_set: ModuleSet, task: SynthesisTask) -> PrunedSearch:
    search = PrunedSearch(module_set, task)
    search.name_limit = 10**9
    named: dict[str, str] = {}
    streamed = [",".join(n) for n in search.stream(lambda s, st_, _: named.setdefault(s, st_))]
    passed, dropped = _flat(module_set, task)
    assert set(streamed) == passed and len(streamed) == len(passed)  # no loss, no duplicate
    assert named == dropped  # every cut candidate is one the flat stages drop, at that stage
    stats = search.stats
    assert stats.total == count_assemblies(module_set) == len(passed) + len(dropped)
    assert stats.complete == len(passed) == PrunedSearch(module_set, task).count_complete()
    assert sum(stats.eliminated.values()) == len(dropped)
    # A subtree cut by reach charges its candidates that also lack DOF to DOF, as the flat
    # stages do (DOF is tested first): the funnel rows equal the flat stages' counts.
    for stage in ("dof", "reach"):
        assert stats.eliminated[stage] == sum(1 for s in dropped.values() if s == stage), stage
    return search


def test_without_bounds_it_is_the_enumerator(library, improv_db: Path, tmp_path: Path) -> None:
    for ee in ("pen", "gripper"):
        paper = ModuleSet.load("lwa4p_paper", library, ee=ee)
        search = PrunedSearch(paper, None)
        assert list(search.stream()) == list(iter_assemblies(paper))
        assert search.stats.total == 83 and search.stats.cuts["dof"] == 0
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, [*KIT[:3], *KIT[4:7], "L3"]), ee="pen")
    search = PrunedSearch(kit, None)
    assert list(search.stream()) == list(iter_assemblies(kit))
    assert search.stats.cuts["connector"] > 0 and search.stats.cuts["rules"] > 0


@pytest.mark.parametrize(
    "modules",
    [
        ["PB21", "PB23", "L1", "L2", "L4", "L6", "L3", "L10"],  # 2 joints, 4 links, 2 flanges
        ["PB21", "PB22", "PB23", "L1", "L4", "L2", "L3"],
        ["PB21", "PB22", "PB23", "PB24", "L4", "L6", "L3", "L7", "L11"],
    ],
)
def test_pruned_equals_brute_force_on_reduced_improv(
    modules: list[str], improv_db: Path, tmp_path: Path, door: SynthesisTask, pick
) -> None:
    for ee, task in (("pen", door), ("gripper", pick)):
        kit = ModuleSet.load(_inventory(tmp_path, improv_db, modules), ee=ee)
        _check_against_flat(kit, task)


def test_bounds_cut_subtrees(improv_db: Path, tmp_path: Path, door: SynthesisTask) -> None:
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, [*KIT[:3], "L4", "L6", "L3"]), ee="pen")
    far = replace(door, position=door.position * 3.0)  # out of every assembly's reach
    search = _check_against_flat(kit, far)
    assert search.stats.complete == 0 and search.stats.cuts["reach"] > 0
    # Cut early: far fewer nodes than complete candidates under the rules.
    assert search.stats.explored < search.stats.total
    assert "reach" in search.stats.reasons["reach"]
    greedy = replace(door, required_dof=7)  # 3 PowerBalls give 6
    search = _check_against_flat(kit, greedy)
    assert search.stats.complete == 0 and search.stats.explored < 10
    assert search.stats.reasons["dof"] == "at most 6 DOF < 7 required by the task"


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    pick_mods=st.lists(st.sampled_from(KIT), min_size=2, max_size=7, unique=True),
    dof=st.integers(1, 8),
    scale=st.floats(0.2, 2.5),
    adjacent=st.booleans(),
)
def test_pruned_equals_brute_force_random(
    pick_mods: list[str], dof: int, scale: float, adjacent: bool, improv_db: Path,
    tmp_path: Path, door: SynthesisTask,
) -> None:  # fmt: skip
    rule = "[]" if adjacent else '[["joint", "joint"]]'
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, pick_mods, rule), ee="pen")
    base = door.base_pose.translation
    task = replace(door, required_dof=dof, position=base + (door.position - base) * scale)
    _check_against_flat(kit, task)


def test_paper_set_on_door(library, door: SynthesisTask) -> None:
    paper = ModuleSet.load("lwa4p_paper", library, ee="pen")
    search = _check_against_flat(paper, door)
    assert search.stats.total == 83 and search.stats.complete > 0


def test_eta_and_display() -> None:
    assert eta_seconds(10.0, 0, 100) is None
    assert eta_seconds(10.0, 25, 100) == pytest.approx(30.0)
    assert eta_seconds(10.0, 100, 100) == 0.0
    with StageProgress(enabled=True) as p:
        p.update("search", 10, 3)
        p.update("cut dof", 4, 0)
        p.update("settled", 5, 20)
        p.update("kinematic+static", 3, 1)
        assert set(p._tasks) == {"search", "cut dof", "time left", "kinematic+static"}
    with StageProgress(enabled=False) as q:
        q.update("search", 1, 1)
        assert not q._tasks
    assert np.isfinite(eta_seconds(1.0, 1, 2) or np.nan)
