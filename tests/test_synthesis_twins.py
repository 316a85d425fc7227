"""Friction twins: the walk that visits one twin per branch against the walk that visits all;
twins' shared seed and shared outcome of kinematic+static and collision."""

from __future__ import annotations

import json
import re
import shutil
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.cli import main
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis import expensive
from flexauto.synthesis.candidate import Candidate, Elimination, candidate_seed
from flexauto.synthesis.expensive import EvalContext, evaluate_timed
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir
from flexauto.synthesis.twins import TwinClasses, content_name, twin_key, twin_seed

FIX = Path(__file__).resolve().parent / "fixtures" / "control"
TASKS = {
    "pen": (FIX / "door_traj.npz", scenes_dir() / "door" / "task.toml"),
    "gripper": (FIX / "pp_shipped.npz", scenes_dir() / "pick_place" / "task.toml"),
}


def _inventory(folder: Path, db: Path, counts: dict[str, int]) -> Path:
    path = folder / f"inv_{abs(hash(tuple(counts.items())))}.toml"
    path.write_text(
        f'library = "{db}"\nrepair_inertia = true\nend_effectors = ["pen", "gripper"]\n'
        '[tools]\nmount = "eef"\nsize = 1\n[modules]\nbase = 1\n'
        + "".join(f"{m} = {c}\n" for m, c in counts.items())
        + '[rules]\nfirst = ["base"]\nlast = ["eef"]\nafter_base = ["joint"]\n'
        'before_eef = ["link"]\nno_adjacent = [["joint", "joint"]]\n'
    )
    return path


def test_twin_classes_of_the_shipped_kits(library) -> None:
    kit = ModuleSet.load("improv_kit", ee="pen")
    search = PrunedSearch(kit, None)
    assert [[search.names[k] for k in g] for g in search.twins.classes] == [["21", "22", "29"]]
    lib = kit.library
    assert twin_key(lib["21"]) == twin_key(lib["22"]) != twin_key(lib["23"])
    assert lib["21"].joints[0].friction_coulomb != lib["22"].joints[0].friction_coulomb
    paper = ModuleSet.load("lwa4p_paper", library, ee="pen")
    assert not PrunedSearch(paper, None).twins  # no twins: the walk is the old one


def test_types_held_more_than_once_are_not_merged(improv_db: Path, tmp_path: Path) -> None:
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, {"PB21": 2, "PB22": 1, "L4": 1,
                                                          "L3": 1}), ee="pen")  # fmt: skip
    assert not PrunedSearch(kit, None).twins


def _walk(kit: ModuleSet, task: SynthesisTask | None, merge: bool) -> tuple[PrunedSearch, ...]:
    search = PrunedSearch(kit, task, rest=task is not None, wrist=task is not None,
                          tcp=task is not None)  # fmt: skip
    if not merge:
        search.twins = TwinClasses([], [])
    search.name_limit = 10**6
    named: list[tuple[str, str, str]] = []
    streamed = list(search.stream(lambda a, s, r: named.append((a, s, r))))
    return search, Counter(streamed), Counter(named)  # type: ignore[return-value]


@pytest.mark.parametrize(
    "modules",
    [
        ["PB21", "PB22", "PB23", "L1", "L4", "L2", "L3"],  # 390 candidates, 40 / 2 streamed
        ["PB21", "PB22", "PB24", "L1", "L4", "L8", "L2", "L3", "L10"],  # 5,478; 750 / 84
    ],
)
@pytest.mark.parametrize("ee", ["pen", "gripper"])
def test_merged_walk_equals_the_whole_walk(
    modules: list[str], ee: str, improv_db: Path, tmp_path: Path
) -> None:
    """Every cut on: the same candidates streamed, the same eliminations named (each once),
    the same counts per stage and per cut; fewer nodes visited."""
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, dict.fromkeys(modules, 1)), ee=ee)
    task = SynthesisTask.from_files(*TASKS[ee])
    merged, m_stream, m_named = _walk(kit, task, True)
    whole, w_stream, w_named = _walk(kit, task, False)
    assert merged.twins and not whole.twins
    assert m_stream == w_stream and set(m_stream.values()) == {1}
    assert m_named == w_named and set(m_named.values()) == {1}
    a, b = merged.stats, whole.stats
    assert (a.explored, a.complete, a.total, a.cuts, a.eliminated) == (
        b.explored, b.complete, b.total, b.cuts, b.eliminated,
    )  # fmt: skip
    assert b.visited == b.explored and a.visited < b.visited
    assert a.complete + sum(a.eliminated.values()) == a.total


def test_merged_walk_without_a_task_is_the_enumerators_set(improv_db: Path, tmp_path: Path) -> None:
    kit = ModuleSet.load(
        _inventory(tmp_path, improv_db, dict.fromkeys(["PB21", "PB22", "PB24", "L4", "L6",
                                                       "L3", "L10"], 1)), ee="pen",
    )  # fmt: skip
    merged, m_stream, _ = _walk(kit, None, True)
    whole, w_stream, _ = _walk(kit, None, False)
    assert m_stream == w_stream and merged.stats.cuts == whole.stats.cuts


@settings(max_examples=60, deadline=None)
@given(
    sizes=st.lists(st.integers(2, 4), min_size=1, max_size=2),
    seq=st.lists(st.integers(0, 9), min_size=1, max_size=8),
    cut=st.integers(0, 8),
)
def test_relabellings_are_distinct_and_counted_by_weight(
    sizes: list[int], seq: list[int], cut: int
) -> None:
    """Build classes over types 0..9, put the sequence's twins in walk order (the first
    unused of each class), then: ``relabel`` gives ``weight`` distinct sequences for the
    whole sequence, itself first, each a relabelling within the classes."""
    twins = TwinClasses.__new__(TwinClasses)
    twins.classes, start = [], 0
    for n in sizes:
        twins.classes.append(list(range(start, start + n)))
        start += n
    twins.of = [-1] * 10
    for i, g in enumerate(twins.classes):
        for k in g:
            twins.of[k] = i
    used: dict[int, int] = {}
    walk: list[int] = []
    for k in seq:  # a twin becomes the next unused of its class (skipped once all are used)
        c = twins.of[k]
        if c < 0:
            walk.append(k)
        elif used.get(c, 0) < len(twins.classes[c]):
            walk.append(twins.classes[c][used.get(c, 0)])
            used[c] = used.get(c, 0) + 1
    out = list(twins.relabel(walk, len(walk)))
    assert out[0] == tuple(walk)
    assert len(out) == len(set(out)) == twins.weight(walk)
    for other in out:
        assert [twins.of[k] for k in other] == [twins.of[k] for k in walk]
        for i in range(len(twins.classes)):
            mine = [k for k in other if twins.of[k] == i]
            assert len(mine) == len(set(mine))
    prefix = min(cut, len(walk))
    part = list(twins.relabel(walk, prefix))
    assert len(set(part)) == len(part) == twins.weight(walk[:prefix])


def test_twin_seed_is_the_strings_without_twins(library) -> None:
    paper = ModuleSet.load("lwa4p_paper", library, ee="pen")
    seq = ("base", "pb145", "link350", "pb145", "link350", "pb115", "pen")
    assert twin_seed(seq, paper.library) == candidate_seed(",".join(seq))
    lib = ModuleSet.load("improv_kit", ee="pen").library
    a = ("1", "21", "4", "22", "5", "23", "12", "pen")
    b = ("1", "22", "4", "29", "5", "23", "12", "pen")
    assert twin_seed(a, lib) == twin_seed(b, lib) == candidate_seed(",".join(a))  # a: first
    assert twin_seed(("1", "23", "4", "29", "12", "pen"), lib) == candidate_seed(
        "1,23,4,21,12,pen"
    )  # fmt: skip
    assert twin_seed(("1", "23", "4", "21", "12", "pen"), lib) != twin_seed(a, lib)


def _slower(library: ModuleLibrary, name: str, velocity: float) -> ModuleLibrary:
    """``library`` with module ``name``'s joints limited to ``velocity`` [rad/s]: no longer
    a twin of the modules it was a twin of (the database a user edits)."""
    m = library[name]
    joints = tuple(replace(j, velocity=velocity) for j in m.joints)
    return replace(library, modules={**library.modules, name: replace(m, joints=joints)})


def test_the_seed_reads_only_the_assemblys_modules() -> None:
    """PB21 slower in a database: assemblies without PB21 keep their seed, their kinematic
    verdict and check's verdict. Before, the seed was the first relabelling's among the
    database's twins (this assembly's '1,23,4,21,5,22' while PB21 was a twin, '1,23,4,22,5,
    29' once it was not), so 1,23,4,22,5,29,101,pen on the door was 'not reached' at step
    101 over the shipped database and feasible over the edited one, for check as for
    synthesis."""
    shipped = ModuleSet.load("improv_kit", ee="pen").library
    edited = _slower(shipped, "21", 1.0)
    assert twin_key(edited["21"]) != twin_key(shipped["21"]) == twin_key(shipped["22"])
    names = ("1", "23", "4", "22", "5", "29", "101", "pen")
    assert twin_seed(names, edited) == twin_seed(names, shipped) == candidate_seed(
        "1,23,4,21,5,22,101,pen"
    )  # fmt: skip
    with_21 = ("1", "23", "4", "21", "5", "22", "101", "pen")
    assert twin_seed(with_21, edited) != twin_seed(with_21, shipped)  # its own data changed
    traj, toml = TASKS["pen"]
    task = SynthesisTask.from_files(traj, toml)
    stage = [KinematicStaticStage().apply([Candidate(names)], task, x) for x in (shipped, edited)]
    why = [r.eliminated[0].reason if r.eliminated else "feasible" for r in stage]
    assert why[0] == why[1] and "(step 101) not reached" in why[0], why
    check = check_assembly(Assembly.from_names(names, edited), edited, task)  # flexauto check
    assert check.branch == why[0]


def test_check_over_an_edited_database_gives_synthesis_verdict(
    improv_db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``flexauto check`` through the CLI over a copy of the IMPROV database with PB21's
    speed limits lowered says of 1,23,4,22,5,29,101,pen (no PB21) what it says over the
    shipped kit, the verdict synthesis gives it (over the copy it passed the kinematic stage
    on another IK seed and said 'collision: m2_4 hits scene body world (102.9 mm) ... (step
    0)')."""
    db = tmp_path / "db"
    shutil.copytree(improv_db.parent / "STLfiles", db / "STLfiles")
    raw = json.loads(improv_db.read_text())
    for module in raw["modules"]:
        if str(module["header"]["ID"]) == "21":
            for joint in module["joints"]:
                joint["limits"]["velocity"] = 1.0
    (db / "modules.json").write_text(json.dumps(raw))
    kit = (scenes_dir().parent / "modules_xml" / "sets" / "improv_kit.toml").read_text()
    edited = tmp_path / "kit.toml"
    edited.write_text(re.sub(r'(?m)^library = "[^"]*"', f'library = "{db / "modules.json"}"',
                             kit, count=1))  # fmt: skip
    traj, toml = TASKS["pen"]
    said = []
    for modules in ("improv_kit", str(edited)):
        argv = ["check", "--sequence", "1,23,4,22,5,29,101,pen", "--modules", modules,
                "--task", str(traj), "--task-config", str(toml)]  # fmt: skip
        code = main(argv)
        said.append((code, capsys.readouterr().out.strip().splitlines()[-1]))
    assert said[0] == said[1], said
    assert said[0][0] == 3 and "(step 101) not reached" in said[0][1], said


def test_a_content_the_shipped_libraries_lack_is_named_by_a_digest() -> None:
    """Twins nobody shipped (PB23 slower, and a copy of it under another name) still share a
    seed, whatever else the database holds; a content the shipped data hold keeps its name."""
    shipped = ModuleSet.load("improv_kit", ee="pen").library
    slow = _slower(shipped, "23", 0.5)
    edited = replace(slow, modules={**slow.modules, "23b": replace(slow["23"], name="23b")})
    a, b = ("1", "21", "4", "23", "12", "pen"), ("1", "21", "4", "23b", "12", "pen")
    alone = replace(edited, modules={k: v for k, v in edited.modules.items() if k != "23"})
    assert twin_seed(a, edited) == twin_seed(b, edited) == twin_seed(b, alone)
    assert twin_seed(a, edited) != twin_seed(a, shipped)
    assert content_name(edited["23b"]).startswith("~")
    assert content_name(shipped["22"], 1) == "22"
    assert content_name(shipped["22"], 5) == "29"  # the class's last, repeated


def _same(x: Candidate | Elimination, y: Candidate | Elimination) -> None:
    assert type(x) is type(y)
    if isinstance(x, Elimination):
        assert isinstance(y, Elimination)
        assert (x.sequence, x.stage, x.reason) == (y.sequence, y.stage, y.reason)
        return
    assert isinstance(y, Candidate) and x.names == y.names and x.metrics == y.metrics
    assert x.q_samples is not None and y.q_samples is not None
    np.testing.assert_array_equal(x.q_samples, y.q_samples)
    assert x.trajectory is not None and y.trajectory is not None
    for k, v in x.trajectory.items():
        np.testing.assert_array_equal(v, y.trajectory[k])


@pytest.mark.parametrize(
    ("first", "other", "stage"),
    [  # door survivors of every cut: fails collision, fails kinematic+static, feasible
        ("1,21,6,14,22,4,29,15,23,101,pen", "1,29,6,14,21,4,22,15,23,101,pen", "collision"),
        ("1,21,4,6,23,7,8,22,5,15,29,101,pen", "1,22,4,6,23,7,8,21,5,15,29,101,pen",
         "kinematic+static"),
        ("1,29,14,8,23,15,5,21,6,16,pen", "1,22,14,8,23,15,5,29,6,16,pen", ""),
    ],
)  # fmt: skip
def test_a_twins_shared_outcome_is_its_own(first: str, other: str, stage: str) -> None:
    """Evaluated after its twin (kinematic+static and collision taken from the twin's outcome,
    reasons renamed), a candidate gets what it gets evaluated alone."""
    kit = ModuleSet.load("improv_kit", ee="pen")
    task = SynthesisTask.from_files(*TASKS["pen"])
    ctx = EvalContext(task, str(kit.library.root), bool(kit.library.repairs))
    a, b = tuple(first.split(",")), tuple(other.split(","))
    expensive._shared.clear()
    alone, spent = evaluate_timed(ctx, b)
    assert "kinematic+static" in spent
    assert getattr(alone, "stage", "") == stage
    expensive._shared.clear()
    evaluate_timed(ctx, a)
    after, spent = evaluate_timed(ctx, b)
    assert "kinematic+static" not in spent and "collision" not in spent  # shared
    _same(alone, after)
    expensive._shared.clear()
