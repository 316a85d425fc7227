"""The tcp-collision cut (:mod:`flexauto.synthesis.tcp_group`): every candidate it charges
fails the collision stage, and the contacts it predicts at a tcp pose are there in the
assembled model of every configuration that puts the tcp within the IK's tolerances of it."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL
from flexauto.backends.collision import ROBOT, SCENE, TOUCH_TOLERANCE, WELDED
from flexauto.geometry import quat_to_matrix, rot_z
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination
from flexauto.synthesis.collision import CollisionStage, SceneModel
from flexauto.synthesis.executor import LocalExecutor
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.pipeline import EvalContext, evaluate
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir
from flexauto.synthesis.tcp_group import TcpGroup, _moved
from flexauto.synthesis.wrist import WristPoses

FIX = Path(__file__).resolve().parent / "fixtures" / "control"
# Full-kit candidates the cut charges (sampled survivors of every other cut) that the IK
# reaches: PB23's distal body in the door at the first waypoint (free pen axis), the core ball
# of PB22's middle body in the pick shelf (gripper, full pose).
CASES = {
    "door": ("1,21,4,6,22,7,5,23,8,14,15,16,pen", "m7_23_body_3 hits door"),
    "pick": ("1,23,14,29,8,21,5,7,6,22,4,15,101,gripper", "m9_22_body_2 hits pick_shelf"),
}


@pytest.fixture(scope="module")
def tasks() -> dict[str, SynthesisTask]:
    return {
        "door": SynthesisTask.from_files(
            FIX / "door_traj.npz", scenes_dir() / "door" / "task.toml"
        ),
        "pick": SynthesisTask.from_files(
            FIX / "pp_shipped.npz", scenes_dir() / "pick_place" / "task.toml"
        ),
    }


def _kit(name: str) -> ModuleSet:
    return ModuleSet.load("improv_kit", ee="pen" if name == "door" else "gripper")


def _group(kit: ModuleSet, task: SynthesisTask, sequence: str) -> tuple[TcpGroup, list[int]]:
    search = PrunedSearch(kit, task, tcp=True)
    assert search.tcp is not None
    return search.tcp, [search.names.index(n) for n in sequence.split(",")]


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_cut_candidate_fails_the_collision_stage_where_the_cut_says(
    name: str, tasks: dict[str, SynthesisTask]
) -> None:
    """The cut names the waypoint and the pair; the IK reaches every waypoint (if another
    IK stops reaching it, pick another sampled case), and at the configuration it returns
    for that waypoint the tcp group collides (so the collision stage fails): in the named
    pair for the full pose; with the free pen axis, at the IK's own turn, some pair."""
    sequence, pair = CASES[name]
    task, kit = tasks[name], _kit(name)
    group, seq = _group(kit, task, sequence)
    why = group.reason(seq)
    assert why.startswith("tcp group at the pose of t=0.000 s (step 0)") and pair in why, why
    assert group.reason(seq) == why and group.checks == 1  # memoised
    # no limit margin: the cut judges geometry, the IK's configuration only has to reach the
    # pose (the pick case's branch sits inside the run's margin, which the stage passes over)
    stage = KinematicStaticStage(margin=(0.0, 0.0))
    out = stage.apply([Candidate(tuple(sequence.split(",")))], task, kit.library)
    assert out.survivors, out.eliminated
    cand = out.survivors[0]
    assert cand.q_path is not None
    assert CollisionStage().check(cand, task, kit.library)
    assembly = Assembly.from_names(cand.names, kit.library)
    sm = SceneModel.build(
        assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames
    )
    data = mujoco.MjData(sm.model)
    assert sm.rules.verdict(cand.q_path[0], data)
    shape = group.shape(seq)
    assert shape is not None
    body, other = pair.split(" hits ")
    mine = {body} if not task.free_tool_axis else set(shape.names)
    tip = sm.rules.tip_tolerance(cand.q_path[0])
    over = [-dist - (tip if sm.rules.tip[a] and sm.rules.role[b] == SCENE else TOUCH_TOLERANCE)
            for (g1, g2), dist in zip(data.contact.geom, data.contact.dist, strict=True)
            for a, b in ((g1, g2), (g2, g1))
            if _body(sm.model, a) in mine and sm.rules.role[b] in (SCENE, WELDED)
            and (task.free_tool_axis or _body(sm.model, b) == other)]  # fmt: skip
    assert max(over) > 0.0  # deeper than the rules allow


def _body(model: mujoco.MjModel, geom: int) -> str:
    b = int(model.geom_bodyid[geom])
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "world"


def _tilt(rng: np.random.Generator, angle: float) -> np.ndarray:
    """A rotation of ``angle`` [rad] about a random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("name", sorted(CASES))
def test_predicted_contacts_are_in_the_assembled_model(
    name: str, tasks: dict[str, SynthesisTask]
) -> None:
    """At random configurations: a waypoint within the IK's tolerances of the tcp (moved by
    up to ``POSITION_TOL``, tilted by up to ``ROTATION_TOL``, turned about the tool axis when it
    is free). When the cut says every pose there collides, the configuration's own model has
    a contact between the tcp group and the scene or the base deeper than the rules allow."""
    sequence, _ = CASES[name]
    task, kit = tasks[name], _kit(name)
    group, seq = _group(kit, task, sequence)
    assembly = Assembly.from_names(tuple(sequence.split(",")), kit.library)
    arm = CandidateArm.for_task(assembly, task)
    sm = SceneModel.build(
        assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames
    )
    data = mujoco.MjData(sm.model)
    shape = group.shape(seq)
    assert shape is not None
    mine_bodies = set(shape.names)
    assert any(b.startswith(f"m{len(seq) - 1}_") for b in mine_bodies)  # the tool
    rng = np.random.default_rng(14)
    fired = named = 0
    role, m = sm.rules.role, sm.model
    for _ in range(150):
        q = arm.full(rng.uniform(arm.lower, arm.upper))
        tcp = arm.robot.tcp_pose(q)
        p = tcp.translation + rng.uniform(0.0, 0.999 * POSITION_TOL) * _unit(rng)
        R = _tilt(rng, rng.uniform(0.0, 0.999 * ROTATION_TOL)) @ tcp.rotation
        turn = rot_z(rng.uniform(-np.pi, np.pi)) if task.free_tool_axis else np.eye(3)
        poses = WristPoses(p[None], (R @ turn)[None], task.free_tool_axis, np.zeros(1, int),
                           np.zeros(1))  # fmt: skip
        sm.rules.verdict(q, data)
        contacts = [(_body(m, g1), _body(m, g2), g1, g2, -dist) for (g1, g2), dist
                    in zip(data.contact.geom, data.contact.dist, strict=True)]  # fmt: skip
        if group.check(seq, poses):
            fired += 1
            tip = sm.rules.tip_tolerance(q)
            found = False
            for b1, b2, g1, g2, depth in contacts:
                for a, b, body in ((g1, g2, b1), (g2, g1, b2)):
                    if role[a] != ROBOT or body not in mine_bodies:
                        continue
                    limit = tip if role[b] == SCENE and sm.rules.tip[a] else TOUCH_TOLERANCE
                    found |= role[b] in (SCENE, WELDED) and depth > limit
            assert found, (q, group.check(seq, poses))
        # Without the turn, the pair the cut names at the waypoint is in contact at ``q``
        # about as deep (within what the tolerances move it) as the cut measured.
        poses = replace(poses, rotation=R[None])
        why = group.check(seq, poses)
        if why:
            named += 1
            body, rest = why.split(": ", 1)[1].split(" hits ")
            other, claimed = (
                rest.split(" (the base's rigid group)")[0].split(" (")[0],
                float(rest.rsplit("(", 1)[1].split(" mm")[0]),
            )
            depth = max(d for b1, b2, *_, d in contacts if {b1, b2} == {body, other})
            assert depth * 1e3 > claimed - 1.2, (why, depth)
    assert fired >= 5 and named >= 5, (fired, named)  # not vacuous (door 80, pick 62 of 150)


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def test_every_charged_candidate_fails_through_the_stages(
    improv_inventory: Path, tasks: dict[str, SynthesisTask]
) -> None:
    """The door with every waypoint 8 mm into it (the pen's tip 10.5 mm deep where the path
    bends, its slide leaves 10 mm; for 4 the last PowerBall's core ball in the floor first):
    the cut charges every candidate that passes the other cuts, and each one fails the
    expensive stages (the kinematic stage reaches the poses; the
    collision stage finds the tip in the door). Without the cut the same ones stream. At 6 mm
    the tip presses less deep than its slide travels: nothing is charged."""
    door = tasks["door"]
    R = np.array([quat_to_matrix(q) for q in door.quaternion])
    kit = ModuleSet.load(improv_inventory, ee="pen")
    less = replace(door, position=door.position + 6e-3 * R[:, :, 2])
    search = PrunedSearch(kit, less, rest=True, wrist=True, tcp=True)
    assert sum(1 for _ in search.stream()) == 42 and search.stats.eliminated["tcp collision"] == 0
    into = replace(door, position=door.position + 8e-3 * R[:, :, 2])
    search = PrunedSearch(kit, into, rest=True, wrist=True, tcp=True)
    search.name_limit = 10**9
    named: dict[str, tuple[str, str]] = {}
    streamed = list(search.stream(lambda a, s, w: named.setdefault(a, (s, w))))
    charged = [a for a, (s, _) in named.items() if s == "tcp collision"]
    assert not streamed and len(charged) == search.stats.eliminated["tcp collision"] == 42
    without = {",".join(n) for n in PrunedSearch(kit, into, rest=True, wrist=True).stream()}
    assert without == set(charged)
    tip = [a for a in charged if "_tip hits door" in named[a][1]]
    floor = [a for a in charged if "_body_2 hits world" in named[a][1]]  # a core ball
    assert len(tip) == 38 and len(floor) == 4
    ctx = EvalContext(into, str(kit.library.root), True)
    outcomes = list(LocalExecutor(2).map(evaluate, ctx, [tuple(a.split(",")) for a in charged]))
    assert all(isinstance(o, Elimination) for o in outcomes)
    stages = {o.stage for o in outcomes if isinstance(o, Elimination)}
    assert "collision" in stages and stages <= {"kinematic+static", "collision"}
    assert any("tip hits scene body door" in o.reason for o in outcomes
               if isinstance(o, Elimination))  # fmt: skip


def test_tcp_group_claims_nothing_it_cannot_hold(tasks: dict[str, SynthesisTask]) -> None:
    """No arm joint, or a tcp pose nothing is near: no verdict."""
    kit = _kit("door")
    group, seq = _group(kit, tasks["door"], CASES["door"][0])
    assert group.shape(seq[:1] + seq[-1:]) is None  # base and tool: no arm joint
    far = WristPoses(np.array([[0.0, 0.0, 3.0]]), np.eye(3)[None], True, np.zeros(1, int),
                     np.zeros(1))  # fmt: skip
    assert group.check(seq, far) == ""
    assert "TcpGroup(" in repr(group) and "GroupShape(" in repr(group.shape(seq))


def test_a_shared_verdict_names_the_bodies_of_each_assembly() -> None:
    """One verdict serves assemblies whose last joint module sits at another position: the
    tcp group's bodies are renamed, the base's are not."""
    why = "m8_29_body_3 hits m1_21_body_1 (the base's rigid group) (3.0 mm"
    assert _moved(why, 8, 6) == "m6_29_body_3 hits m1_21_body_1 (the base's rigid group) (3.0 mm"
    assert _moved(why, 8, 8) == why
