"""The pruned tree search against brute force (the flat rules -> DOF -> reach stages)."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import count_assemblies, iter_assemblies
from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL
from flexauto.errors import SynthesisError
from flexauto.geometry import SE3, quat_to_matrix, rot_z
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate
from flexauto.synthesis.centre_chain import CentreChain, ModuleGeometry, _closest
from flexauto.synthesis.cheap import DofStage, ModuleTable, ReachStage
from flexauto.synthesis.collision import SceneModel
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.progress import StageProgress, eta_seconds
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir
from flexauto.synthesis.twins import TwinClasses
from flexauto.synthesis.wrist import WristPoses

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
    search = PrunedSearch(kit, None)  # PB21 and PB22 are twins: relabellings come together
    assert sorted(search.stream()) == sorted(iter_assemblies(kit))
    assert search.stats.cuts["connector"] > 0 and search.stats.cuts["rules"] > 0
    search = PrunedSearch(kit, None)
    search.twins = TwinClasses([], [])  # without merging: the enumerator's order
    assert list(search.stream()) == list(iter_assemblies(kit))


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


# -- the cuts beyond the flat stages: rest collision, wrist reach ------------------------------

REDUCED = ["PB21", "PB22", "PB23", "L1", "L4", "L2", "L3"]  # 390 rule candidates, 144 pass DOF
CHAINS = [  # joint modules with straight, U-turn and elbow links between them; pen and gripper
    "1,21,14,22,6,23,12,pen",
    "1,23,5,15,29,4,7,22,8,16,pen",
    "1,22,4,21,14,15,12,gripper",
    "1,21,4,15,14,23,5,29,7,16,pen",
    "1,29,8,21,5,22,101,gripper",
]


@pytest.fixture(scope="module")
def kit_library() -> ModuleLibrary:
    """The IMPROV database with our pen and gripper (the shipped ``improv_kit``)."""
    return ModuleSet.load("improv_kit", ee="pen").library


def _world_centres(assembly: Assembly, arm: ArmModel, q: np.ndarray) -> tuple[list, SE3]:
    """Centres of the joint modules (where their two axes meet), from pinocchio at ``q``."""
    model, data = arm.robot.model, arm.robot.model.createData()
    pin.forwardKinematics(model, data, q)
    axes: dict[int, list] = {}
    for info in assembly.joints:
        if assembly.modules[info.module_index].kind != "eef":
            M = data.oMi[model.getJointId(info.name)]
            axes.setdefault(info.module_index, []).append((M.translation, M.rotation[:, 2]))
    centres = []
    for (p, u), (c, v) in axes.values():
        a, b = _closest(p, u, c, v)
        assert np.linalg.norm(a - b) < 1e-12  # the PowerBall's axes do meet
        centres.append((a, v))
    return centres, arm.robot.tcp_pose(q, data)


def _mid_tool(assembly: Assembly, arm: ArmModel) -> np.ndarray:
    q = arm.q_open.copy()
    for i, info in enumerate(assembly.joints):
        if assembly.modules[info.module_index].kind == "eef":
            q[i] = 0.5 * (info.joint.lower + info.joint.upper)
    return q


def test_chain_of_centres_is_invariant(kit_library: ModuleLibrary) -> None:
    """First centre fixed in the world, centre-to-centre lengths constant, wrist fixed in the
    tcp frame, and the segment into the wrist inside its cone: at random configurations."""
    rng = np.random.default_rng(3)
    base = SE3(rot_z(0.7), [0.3, -0.2, 0.1])
    for text in CHAINS:
        assembly = Assembly.from_string(text, kit_library)
        chain = CentreChain.of([ModuleGeometry.of(m) for m in assembly.modules], base)
        assert chain.supported and chain.zone is not None
        assert len(chain.elbows) == sum(m.kind == "joint" for m in assembly.modules) - 2
        arm = ArmModel.from_assembly(assembly, base)
        lengths = [d for d in chain.lengths if d > 0]
        i, lo, hi, _ = chain.zone
        for _ in range(25):
            q = _mid_tool(assembly, arm)
            q[arm.arm] = rng.uniform(arm.arm_lower, arm.arm_upper)
            centres, tcp = _world_centres(assembly, arm, q)
            pts = [c for c, _ in centres]
            assert np.allclose(pts[0], chain.first, atol=1e-12)
            d = [float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(pts)]
            assert np.allclose(d, lengths, atol=1e-12)
            assert np.allclose(tcp.inverse().apply(pts[-1]), chain.wrist, atol=1e-12)
            back = pts[-2] - pts[-1]
            angle = np.arccos(back @ centres[-1][1] / np.linalg.norm(back))
            assert lo - 1e-9 <= angle <= hi + 1e-9
            assert chain.lengths[i] == pytest.approx(np.linalg.norm(back), abs=1e-12)
            for k, (_, _, near, far) in enumerate(chain.elbows, start=1):  # middle centres
                elbow = np.arccos(
                    (pts[k - 1] - pts[k])
                    @ (pts[k + 1] - pts[k])
                    / np.linalg.norm(pts[k - 1] - pts[k])
                    / np.linalg.norm(pts[k + 1] - pts[k])
                )
                assert near - 1e-9 <= elbow <= far + 1e-9


def _poses_of(tcps: list[SE3], free: bool) -> WristPoses:
    n = len(tcps)
    return WristPoses(
        np.array([t.translation for t in tcps]), np.array([t.rotation for t in tcps]), free,
        np.arange(n), np.arange(n, dtype=float),
    )  # fmt: skip


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(which=st.integers(0, len(CHAINS) - 1), seed=st.integers(0, 2**31), free=st.booleans())
def test_wrist_reach_never_cuts_reachable_poses(
    which: int, seed: int, free: bool, kit_library: ModuleLibrary
) -> None:
    """Poses the arm reaches (then moved by up to the IK's tolerances; with a free tool axis,
    also turned about it) never meet the wrist-reach cut: the bounds are necessary."""
    rng = np.random.default_rng(seed)
    assembly = Assembly.from_string(CHAINS[which], kit_library)
    arm = ArmModel.from_assembly(assembly)
    chain = CentreChain.of([ModuleGeometry.of(m) for m in assembly.modules], SE3.identity())
    tcps = []
    for _ in range(6):
        q = arm.q_open.copy()
        for i, info in enumerate(assembly.joints):  # the tool anywhere in its travel
            if assembly.modules[info.module_index].kind == "eef":
                q[i] = rng.uniform(info.joint.lower, info.joint.upper)
        q[arm.arm] = rng.uniform(arm.arm_lower, arm.arm_upper)
        tcp = arm.robot.tcp_pose(q)
        axis = rng.normal(size=3)
        turn = pin.exp3(axis / np.linalg.norm(axis) * ROTATION_TOL * rng.uniform())
        spin = rot_z(rng.uniform(-np.pi, np.pi)) if free else np.eye(3)
        shift = rng.normal(size=3)
        shift *= POSITION_TOL * rng.uniform() / np.linalg.norm(shift)
        tcps.append(SE3(turn @ tcp.rotation @ spin, tcp.translation + shift))
    assert _poses_of(tcps, free).verdict(chain) == ""


def test_wrist_reach_cuts_what_no_arm_reaches(kit_library: ModuleLibrary) -> None:
    """A pose beyond the chain's span, and one the wrist's cone excludes, are cut."""
    assembly = Assembly.from_string(CHAINS[0], kit_library)
    chain = CentreChain.of([ModuleGeometry.of(m) for m in assembly.modules], SE3.identity())
    far = SE3(np.eye(3), [2.0, 0.0, 0.5])
    assert "span only" in _poses_of([far], False).verdict(chain)
    # the wrist exactly at its span from the first centre, but turned so that the segment
    # into it would have to leave its cone: found by the cone test only
    arm = ArmModel.from_assembly(assembly)
    q = arm.q_open.copy()
    q[arm.arm] = 0.3
    tcp = arm.robot.tcp_pose(q)
    assert _poses_of([tcp], False).verdict(chain) == ""
    tilted = [SE3(tcp.rotation @ pin.exp3(np.array([a, 0.0, 0.0])), tcp.translation)
              for a in np.linspace(0.2, 3.0, 15)]  # fmt: skip
    reasons = [_poses_of([t], False).verdict(chain) for t in tilted]
    assert any(r for r in reasons)


def _real_rest(module_set: ModuleSet, task: SynthesisTask) -> dict[str, str]:
    """Brute force: every rule-allowed candidate's assembled model at rest, the rules' verdict."""
    out = {}
    for names in iter_assemblies(module_set):
        assembly = Assembly.from_names(names, module_set.library)
        sm = SceneModel.build(
            assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames
        )
        arm = ArmModel.from_assembly(assembly, task.base_pose)
        out[",".join(names)] = sm.rules.verdict(
            arm.full_q(np.zeros(arm.n)), mujoco.MjData(sm.model)
        )
    return out


def test_rest_cut_equals_the_assembled_models(
    improv_db: Path, tmp_path: Path, door: SynthesisTask
) -> None:
    """The rest-collision cut against every candidate's own MuJoCo model (390 candidates):
    it cuts exactly the candidates whose rest configuration the collision rules reject."""
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, REDUCED), ee="pen")
    search = PrunedSearch(kit, door, rest=True)
    search.name_limit = 10**9
    named: dict[str, tuple[str, str]] = {}
    streamed = {",".join(n) for n in search.stream(lambda a, s, w: named.setdefault(a, (s, w)))}
    real = _real_rest(kit, door)
    passed, _ = _flat(kit, door)
    cut = {a for a, (s, _) in named.items() if s == "rest collision"}
    assert cut and all(real[a] for a in cut)  # sound: each one collides in its own model
    assert streamed == {a for a in passed if not real[a]}  # and nothing colliding is missed
    assert search.stats.eliminated["rest collision"] == len(cut)
    assert "at rest (every arm joint 0)" in next(iter(named[a][1] for a in cut))


def _brute_all(module_set: ModuleSet, task: SynthesisTask) -> dict[str, str]:
    """Brute force through every cut, each candidate alone: flat DOF and reach, then its
    modules placed one by one at rest, then the wrist reach, then the tcp group at the
    waypoints (not memoised); the first that fails, or ""."""
    passed, dropped = _flat(module_set, task)
    ref = PrunedSearch(module_set, task, rest=True, wrist=True, tcp=True)
    kinds = {n: k for k, n in enumerate(ref.names)}
    out = {}
    for names in iter_assemblies(module_set):
        key = ",".join(names)
        if key not in passed:
            out[key] = dropped[key]
            continue
        seq = [kinds[n] for n in names]
        frame, joints, used, why = task.base_pose, 0, {}, ""
        assert ref.rest is not None and ref.wrist is not None
        for pos, k in enumerate(seq):
            c = used[k] = used.get(k, -1) + 1
            ref.rest.place(k, c, pos, frame, joints)
            why = why or (ref.rest.collision(k, c) if pos else "")
            frame, joints = frame @ ref.rest.info[k].through, joints + ref.rest.info[k].joints
        for k, c in list(ref.rest._placed):
            ref.rest.park(k, c)
        assert ref.tcp is not None
        out[key] = (
            "rest collision" if why else "wrist reach" if ref.wrist.reason(seq)
            else "tcp collision" if ref.tcp.check(seq) else ""
        )  # fmt: skip
    return out


def _check_all_cuts(module_set: ModuleSet, task: SynthesisTask) -> PrunedSearch:
    search = PrunedSearch(module_set, task, rest=True, wrist=True, tcp=True)
    search.name_limit = 10**9
    named: dict[str, str] = {}
    streamed = [",".join(n) for n in search.stream(lambda a, s, _: named.setdefault(a, s))]
    brute = _brute_all(module_set, task)
    assert set(streamed) == {a for a, s in brute.items() if not s}
    assert len(streamed) == len(set(streamed)) == search.stats.complete
    # every cut candidate is named once, and truly fails the stage it is charged to
    assert set(named) | set(streamed) == set(brute) and not set(named) & set(streamed)
    for a, stage in named.items():
        if stage in ("dof", "reach"):
            assert brute[a] in ("dof", "reach"), a
        elif stage == "rest collision":
            assert brute[a] in ("dof", "reach", "rest collision"), a
        else:
            assert brute[a] == stage, a  # wrist reach, tcp collision: the node itself
    stats = search.stats
    assert stats.complete + sum(stats.eliminated.values()) == stats.total == len(brute)
    for stage in ("wrist reach", "tcp collision"):
        assert sum(1 for s in named.values() if s == stage) == stats.eliminated[stage]
    again = PrunedSearch(module_set, task, rest=True, wrist=True, tcp=True)
    assert again.count_complete() == len(streamed)
    return search


def test_all_cuts_against_brute_force_on_reduced_improv(
    improv_db: Path, tmp_path: Path, door: SynthesisTask, pick: SynthesisTask
) -> None:
    for ee, task in (("pen", door), ("gripper", pick)):
        kit = ModuleSet.load(_inventory(tmp_path, improv_db, REDUCED), ee=ee)
        search = _check_all_cuts(kit, task)
        assert search.stats.eliminated["rest collision"] > 0
    assert search.stats.eliminated["wrist reach"] > 0  # the gripper on pick-and-place


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    pick_mods=st.lists(st.sampled_from(KIT), min_size=3, max_size=7, unique=True),
    scale=st.floats(0.5, 1.5),
    gripper=st.booleans(),
)
def test_all_cuts_against_brute_force_random(
    pick_mods: list[str], scale: float, gripper: bool, improv_db: Path, tmp_path: Path,
    door: SynthesisTask, pick: SynthesisTask,
) -> None:  # fmt: skip
    task = pick if gripper else door
    kit = ModuleSet.load(
        _inventory(tmp_path, improv_db, pick_mods), ee="gripper" if gripper else "pen"
    )
    base = task.base_pose.translation
    _check_all_cuts(kit, replace(task, position=base + (task.position - base) * scale))


def test_all_cuts_against_brute_force_where_the_tcp_cut_acts(
    improv_db: Path, tmp_path: Path, door: SynthesisTask
) -> None:
    """The door with its waypoints 8 mm into it: the tcp-collision cut charges the 42 that
    pass the other cuts (the stages fail them too: tests/test_synthesis_tcp_group.py), and
    the walk's accounting matches per-candidate brute force."""
    R = np.array([quat_to_matrix(q) for q in door.quaternion])
    into = replace(door, position=door.position + 8e-3 * R[:, :, 2])
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, REDUCED), ee="pen")
    search = _check_all_cuts(kit, into)
    assert search.stats.eliminated["tcp collision"] == 42 and search.stats.complete == 0


def test_wrist_cut_candidates_fail_the_kinematic_stage(
    improv_db: Path, tmp_path: Path, pick: SynthesisTask
) -> None:
    """What the wrist-reach cut removes, the IK stage cannot do either (a sample)."""
    kit = ModuleSet.load(_inventory(tmp_path, improv_db, REDUCED), ee="gripper")
    search = PrunedSearch(kit, pick, wrist=True)
    search.name_limit = 10**9
    cut: list[str] = []
    for _ in search.stream(lambda a, s, _w: cut.append(a) if s == "wrist reach" else None):
        pass
    assert len(cut) >= 6
    stage = KinematicStaticStage()
    out = stage.apply([Candidate(tuple(a.split(","))) for a in cut[:: len(cut) // 6][:6]], pick,
                      kit.library)  # fmt: skip
    assert not out.survivors
    assert all("static torque" not in e.reason for e in out.eliminated)


def test_rest_cut_names_a_collision_body_missing_from_the_scene(
    library: ModuleLibrary, door: SynthesisTask
) -> None:
    """The rest-collision scene refuses an unknown collision body as the collision stage's
    scene model does: the name and the scene file."""
    paper = ModuleSet.load("lwa4p_paper", library, ee="pen")
    with pytest.raises(SynthesisError, match=r"\[scene\] collision_bodies \(scene .*door.*'nope'"):
        PrunedSearch(paper, replace(door, collision_bodies=("nope",)), rest=True)
