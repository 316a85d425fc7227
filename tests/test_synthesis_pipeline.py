"""End-to-end synthesis on the shipped door scene, verified independently in MuJoCo."""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from flexauto.assembly.mjcf import compile_spec, place_in_scene
from flexauto.assembly.robot_dir import load_robot
from flexauto.cli import main
from flexauto.geometry import quat_to_matrix
from flexauto.synthesis.funnel_png import FunnelFigure, png
from flexauto.synthesis.result import FunnelRow
from flexauto.synthesis.task import SynthesisTask, scenes_dir
from flexauto.synthesis.timing import REST_SPEED

DOOR = scenes_dir() / "door"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def door_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("door")
    assert (
        main(["synthesize", "--scene", "door", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    )
    return out


def test_door_funnel(door_run: Path) -> None:
    doc = json.loads((door_run / "synthesis.json").read_text())
    assert doc["raw_orderings"] == 9_864_100
    assert doc["candidates"] == 83
    funnel = doc["funnel"]
    assert [f["stage"] for f in funnel][:3] == ["rules", "dof", "reach"]
    for f in funnel:
        assert f["entered"] == f["eliminated"] + f["survived"]
    for a, b in itertools.pairwise(funnel):  # the closed loop runs the best first: not all
        assert b["entered"] + b.get("not_run", 0) == a["survived"]
    assert funnel[0]["survived"] == 83
    assert doc["best"] is not None and doc["ranking"][0]["assembly"] == doc["best"]
    assert len(doc["eliminated"]) == 83 - funnel[-1]["survived"] - funnel[-1].get("not_run", 0)
    # only the best ran closed loop (it tracks); the row says so, not 'entered 3 survived 3'
    assert funnel[-1] == {
        "stage": "closed loop", "entered": 1, "eliminated": 0, "survived": 1,
        "not_run": funnel[-2]["survived"] - 1,
        "not_run_reason": "ranked below the best, which tracks",
    }  # fmt: skip
    durations = [r["value"] for r in doc["ranking"]]
    assert durations == sorted(durations)
    report = (door_run / "report.md").read_text()
    assert "| rules | 9,864,100 |" in report and doc["best"] in report


def _verify_best(out: Path, task: SynthesisTask) -> None:
    """FK, collisions and limits of DIR/best, recomputed with MuJoCo only."""
    best = out / "best"
    assembly, _ = load_robot(best)
    joints = {j["name"]: j for j in json.loads((best / "assembly.json").read_text())["joints"]}
    tr = np.load(best / "joint_trajectory.npz")
    names = [str(n) for n in tr["joint_names"]]
    spec = place_in_scene(assembly, task.scene_xml, task.base_pose)
    m = compile_spec(spec, "test")
    d = mujoco.MjData(m)
    adr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in names]
    dof = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in names]
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    # 1. every sampled pose reached with the reported q (0.1 mm, 0.1 deg on the constrained axes)
    for q, p, quat in zip(
        tr["q_samples"], tr["sample_position"], tr["sample_quaternion"], strict=True
    ):
        d.qpos[adr] = q
        mujoco.mj_kinematics(m, d)
        assert np.linalg.norm(d.site_xpos[site] - p) <= 1e-4
        R, Rd = d.site_xmat[site].reshape(3, 3), quat_to_matrix(quat)
        if task.free_tool_axis:
            ang = np.arccos(np.clip(R[:, 2] @ Rd[:, 2], -1, 1))
        else:
            ang = np.arccos(np.clip((np.trace(Rd.T @ R) - 1) / 2, -1, 1))
        assert np.rad2deg(ang) <= 0.1 + 1e-9
    # 1b. the exported robot.xml itself (robot alone, base at the origin) gives the same tcp
    if np.allclose(task.base_pose.as_matrix(), np.eye(4)):
        alone = mujoco.MjModel.from_xml_path(str(best / "robot.xml"))
        da = mujoco.MjData(alone)
        ids = [mujoco.mj_name2id(alone, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        tcp = mujoco.mj_name2id(alone, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        for q, p in zip(tr["q_samples"], tr["sample_position"], strict=True):
            da.qpos[[alone.jnt_qposadr[i] for i in ids]] = q
            mujoco.mj_kinematics(alone, da)
            assert np.linalg.norm(da.site_xpos[tcp] - p) <= 1e-4
    # 2. no contact between non-adjacent modules or with the scene bodies along the trajectory
    module = {}
    for b in range(m.nbody):
        head = (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "").split("_", 1)[0]
        module[b] = int(head[1:]) if head[:1] == "m" and head[1:].isdigit() else -1
    scene = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in task.collision_bodies}
    tip = int(m.site_bodyid[site])
    for q in tr["q"][::5]:
        d.qpos[adr] = q
        mujoco.mj_forward(m, d)
        for c in d.contact[: d.ncon]:
            b1, b2 = (int(m.geom_bodyid[g]) for g in c.geom)
            if module[b1] >= 0 and module[b2] >= 0:
                assert abs(module[b1] - module[b2]) <= 1 or c.dist > -1e-3, (b1, b2)
            elif {b1, b2} & scene and tip not in (b1, b2) and max(module[b1], module[b2]) > 0:
                assert c.dist > -1e-3, (b1, b2, c.dist)
    # 3. velocity, acceleration and torque limits (torques from mj_inverse + task wrench)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(
        mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    )
    coulomb = np.array([info.joint.friction_coulomb for info in assembly.joints])
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for i in range(0, len(tr["t"]), 3):
        d.qpos[adr], d.qvel[:] = tr["q"][i], 0.0
        d.qvel[dof] = tr["qd"][i]
        mujoco.mj_forward(m, d)
        d.qacc[:] = 0.0
        d.qacc[dof] = tr["qdd"][i]
        mujoco.mj_inverse(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        F = task.world_wrench(int(tr["step"][i]), d.site_xmat[site].reshape(3, 3))
        qd = tr["qd"][i]  # dry friction: none at rest (|q̇| <= REST_SPEED, rounding residue)
        friction = coulomb * np.sign(qd) * (np.abs(qd) > REST_SPEED)
        tau = (d.qfrc_inverse + jacp.T @ F[:3] + jacr.T @ F[3:])[dof] + friction
        np.testing.assert_allclose(tr["tau"][i], tau, atol=1e-6)
        for k, n in enumerate(names):
            j = joints[n]
            if j["passive"]:
                continue
            assert abs(tr["qd"][i][k]) <= j["velocity"] * (1 + 1e-6)
            assert (
                abs(tr["qdd"][i][k]) <= j["acceleration"] * (1 + 1e-6) or j["kind"] == "prismatic"
            )
            assert abs(tr["tau"][i][k]) <= j["peak_torque"] * (1 + 1e-6)


def test_door_best_verified_in_mujoco(door_run: Path) -> None:
    _verify_best(door_run, SynthesisTask.from_scene("door"))


def test_same_inputs_same_result_any_executor(door_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "pool"
    assert (
        main(["synthesize", "--scene", "door", "--out", str(out), "--workers", "2", "--quiet"]) == 0
    )
    assert (out / "synthesis.json").read_text() == (door_run / "synthesis.json").read_text()


def test_ray_gives_the_same_result(door_run: Path, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="ray is an optional extra (pip install flexauto[ray])")
    out = tmp_path / "ray"
    try:
        code = main(["synthesize", "--scene", "door", "--out", str(out), "--executor", "ray",
                     "--workers", "2", "--quiet"])  # fmt: skip
    finally:
        ray.shutdown()
    assert code == 0
    assert (out / "synthesis.json").read_text() == (door_run / "synthesis.json").read_text()


def test_check_fixed_robot(
    door_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the task the robot was ranked for (the generator's ground-truth path differs from the
    # reproduced one by millimetres: with this robot it brushes the floor by ~1 mm, which the
    # one collision rule set counts, in check and in the run alike)
    gt = np.load(DOOR / "ground_truth.npz")
    ranked = SynthesisTask.from_scene("door")
    traj = tmp_path / "traj.npz"
    np.savez(traj, t=ranked.t, position=ranked.position, quaternion=ranked.quaternion)
    code = main(["check", "--robot", str(door_run / "best"), "--task", str(traj),
                 "--task-config", str(DOOR / "task.toml"), "--json"])  # fmt: skip
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["feasible"], doc
    assert len(doc["poses"]) == 20 and all(p["reached"] for p in doc["poses"])
    far = tmp_path / "far.npz"
    np.savez(far, t=gt["t"], position=gt["position"] + [2.0, 0, 0], quaternion=gt["quaternion"])
    code = main(["check", "--robot", str(door_run / "best"), "--task", str(far),
                 "--task-config", str(DOOR / "task.toml")])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 3 and "NOT feasible" in text and "not reached" in text
    # a task for another tool: refused, not judged with the pen
    shutil.copytree(DOOR, tmp_path / "door")  # the scene files the task file names
    gripper = tmp_path / "door" / "task.toml"
    gripper.write_text(gripper.read_text().replace('tool = "pen"', 'tool = "gripper"'))
    assert 'tool = "gripper"' in gripper.read_text()
    code = main(["check", "--robot", str(door_run / "best"), "--task", str(traj),
                 "--task-config", str(gripper)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "tool = 'gripper', but the robot ends in 'pen'" in err, err


def test_pick_and_place_with_gripper(tmp_path: Path) -> None:
    out = tmp_path / "pp"
    code = main(
        ["synthesize", "--scene", "pick_place", "--out", str(out), "--workers", "1", "--quiet"]
    )
    doc = json.loads((out / "synthesis.json").read_text())
    assert doc["raw_orderings"] == 9_864_100 and doc["candidates"] == 83
    for f in doc["funnel"]:
        assert f["entered"] == f["eliminated"] + f["survived"]
    assert code == 0, (out / "report.md").read_text()
    assert doc["best"].endswith(",gripper")
    _verify_best(out, SynthesisTask.from_scene("pick_place"))


def _handmade_pick_place(folder: Path) -> tuple[Path, Path]:
    """A reachable pick-and-place task in the shipped pick_place scene: the tcp path is the
    forward kinematics of a minimum-jerk joint motion of a 6-DOF gripper arm; the gripper
    closes (grip = 1) between t = 1 s and 5 s and holds the 0.1 kg object meanwhile."""
    from flexauto.assembly.assembly import Assembly
    from flexauto.geometry import matrix_to_quat
    from flexauto.modules.sets import ModuleSet
    from flexauto.synthesis import fk_batch
    from flexauto.synthesis.candidate import CandidateArm

    s = ModuleSet.load("lwa4p_paper", ee="gripper")
    seq = "base,pb145,link350,pb145,link350,pb115,gripper"
    arm = CandidateArm.build(Assembly.from_string(seq, s.library))
    qa, qb = np.array([-0.6, 0.5, 1.2, 0.0, 1.0, 0.0]), np.array([0.6, 0.5, 1.2, 0.0, 1.0, 0.3])
    t = np.linspace(0.0, 6.0, 241)
    x = t / 6.0
    T = fk_batch(arm, arm.full_path(qa + (qb - qa) * (x**3 * (10 - 15 * x + 6 * x**2))[:, None]))
    quat = np.array([matrix_to_quat(R) for R in T[:, :3, :3]])
    for k in range(1, len(quat)):
        quat[k] *= np.sign(quat[k] @ quat[k - 1])
    grip = ((t > 1.0) & (t < 5.0)).astype(float)
    traj = folder / "traj.npz"
    np.savez(traj, t=t, position=T[:, :3, 3], quaternion=quat, grip=grip)
    cfg = folder / "task.toml"
    scene = scenes_dir() / "pick_place" / "scene.xml"
    cfg.write_text(
        '[task]\nname = "handmade_pick_place"\ntool = "gripper"\nrequired_dof = 6\n'
        "free_tool_axis_rotation = false\nwrench = [0, 0, -0.981, 0, 0, 0]\n"
        'wrench_while = "grip"\nsamples = 20\n[robot]\nbase_position = [0.0, 0.0, 0.0]\n'
        f'base_quaternion = [1.0, 0.0, 0.0, 0.0]\n[scene]\nmjcf = "{scene}"\n'
        'collision_bodies = ["table", "pick_shelf", "place_shelf"]\n'
    )
    return traj, cfg


def test_handmade_pick_and_place_with_gripper(tmp_path: Path) -> None:
    traj, cfg = _handmade_pick_place(tmp_path)
    out = tmp_path / "out"
    code = main(["synthesize", "--task", str(traj), "--task-config", str(cfg), "--out", str(out),
                 "--workers", "1", "--quiet"])  # fmt: skip
    assert code == 0
    doc = json.loads((out / "synthesis.json").read_text())
    assert doc["raw_orderings"] == 9_864_100 and doc["candidates"] == 83
    for f in doc["funnel"]:
        assert f["entered"] == f["eliminated"] + f["survived"]
    assert doc["best"].endswith(",gripper")
    task = SynthesisTask.from_files(traj, cfg)
    assert task.wrench_active.any() and not task.wrench_active.all()
    _verify_best(out, task)
    tr = np.load(out / "best" / "joint_trajectory.npz")
    names = [str(n) for n in tr["joint_names"]]
    finger = names.index(next(n for n in names if n.endswith("finger_l")))
    closed = task.grip[tr["step"]] > 0.5
    assert np.all(tr["q"][closed, finger] > tr["q"][~closed, finger].max())


def test_closed_loop_stage_in_the_twin(door_run: Path, tmp_path: Path) -> None:
    doc = json.loads((door_run / "synthesis.json").read_text())
    assert doc["funnel"][-1]["stage"] == "closed loop"
    runs = doc["closed_loop"]
    assert list(runs) == [doc["best"]] and runs[doc["best"]]["max_position_error_mm"] <= 1.0
    out = tmp_path / "tight"
    code = main(["synthesize", "--scene", "door", "--out", str(out), "--workers", "1", "--quiet",
                 "--closed-loop", "1", "--tolerance", "0.001"])  # fmt: skip
    tight = json.loads((out / "synthesis.json").read_text())
    first = doc["ranking"][0]["assembly"]
    assert tight["eliminated"][first]["stage"] == "closed loop"
    assert "closed-loop tracking error" in tight["eliminated"][first]["reason"]
    assert tight["best"] != first
    assert tight["funnel"][-1]["entered"] == 1 and tight["funnel"][-1]["eliminated"] == 1
    assert tight["funnel"][-1]["not_run_reason"] == "ranked below the 1 that ran (--closed-loop 1)"
    assert code == (0 if tight["best"] else 3)
    # funnel.png shows the final funnel (door_run: the best tracks; tight: it was eliminated)
    for run, doc_ in ((door_run, doc), (out, tight)):
        rows = [FunnelRow(**f) for f in doc_["funnel"]]
        figure = FunnelFigure.of(rows, SimpleNamespace(**doc_["search"]))  # type: ignore[arg-type]
        assert (run / "funnel.png").read_bytes() == png(figure)
