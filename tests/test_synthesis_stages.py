"""Stages on hand-made tasks: infeasible results, error messages, tables and IK."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import iter_assemblies
from flexauto.cli import main
from flexauto.errors import SynthesisError
from flexauto.geometry import SE3
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis import IKSolver, ModuleTable, SynthesisTask, fk_batch, make_executor
from flexauto.synthesis.candidate import CandidateArm
from flexauto.synthesis.task import scenes_dir

DOOR = scenes_dir() / "door"


def _door_traj(tmp_path: Path, offset: tuple[float, float, float] = (0, 0, 0)) -> Path:
    gt = np.load(DOOR / "ground_truth.npz")
    path = tmp_path / "traj.npz"
    np.savez(
        path, t=gt["t"], position=gt["position"] + np.array(offset), quaternion=gt["quaternion"]
    )
    return path


def _config(tmp_path: Path, **task: object) -> Path:
    base = (DOOR / "task.toml").read_text()
    for key, val in task.items():
        lines = [ln for ln in base.splitlines() if not ln.startswith(f"{key} ")]
        idx = lines.index("[task]") + 1
        lines.insert(idx, f"{key} = {json.dumps(val)}")
        base = "\n".join(lines)
    base = base.replace('mjcf = "scene.xml"', f'mjcf = "{DOOR / "scene.xml"}"')
    path = tmp_path / "task.toml"
    path.write_text(base)
    return path


def test_out_of_reach_is_a_result_naming_reach(tmp_path: Path) -> None:
    traj = _door_traj(tmp_path, (3.0, 0.0, 0.0))
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    code = main(["synthesize", "--task", str(traj), "--task-config", str(cfg), "--out", str(out),
                 "--workers", "1", "--quiet"])  # fmt: skip
    assert code == 3
    doc = json.loads((out / "synthesis.json").read_text())
    assert doc["best"] is None and doc["ranking"] == []
    assert {v["stage"] for v in doc["eliminated"].values()} == {"dof", "reach"}
    report = (out / "report.md").read_text()
    assert "No feasible assembly" in report and "reach" in report
    assert not (out / "best").exists()


@pytest.mark.slow
def test_too_large_wrench_names_the_static_stage(tmp_path: Path) -> None:
    traj = _door_traj(tmp_path)
    # 2000 N sideways (along the pen axis the pen's spring refuses it first: 10..30 N)
    cfg = _config(tmp_path, wrench=[2000.0, 0.0, 20.0, 0.0, 0.0, 0.0])
    out = tmp_path / "out"
    code = main(["synthesize", "--task", str(traj), "--task-config", str(cfg), "--out", str(out),
                 "--workers", "1", "--quiet"])  # fmt: skip
    assert code == 3
    doc = json.loads((out / "synthesis.json").read_text())
    reasons = [v["reason"] for v in doc["eliminated"].values() if v["stage"] == "kinematic+static"]
    assert any("static torque" in r for r in reasons)
    assert "static torque" in (out / "report.md").read_text()


def test_bad_inputs_raise_errors_naming_the_value(tmp_path: Path) -> None:
    traj = _door_traj(tmp_path)
    with pytest.raises(SynthesisError, match="required_dof = 9"):
        SynthesisTask.from_files(traj, _config(tmp_path, required_dof=9))
    with pytest.raises(SynthesisError, match="no_such_scene"):
        SynthesisTask.from_scene("no_such_scene")
    with pytest.raises(SynthesisError, match="missing array"):
        bad = tmp_path / "bad.npz"
        np.savez(bad, t=np.arange(3.0))
        SynthesisTask.from_files(bad)
    with pytest.raises(SynthesisError, match="'bogus'"):
        make_executor("bogus")
    code = main(["synthesize", "--scene", "nowhere", "--out", str(tmp_path / "x"), "--quiet"])
    assert code == 2


def test_module_table_matches_assemblies() -> None:
    s = ModuleSet.load("lwa4p_paper", ee="gripper")
    table = ModuleTable.of(s)
    for names in iter_assemblies(s):
        a = Assembly.from_names(names, s.library)
        assert table.assembly_dof(names) == a.dof
        assert table.assembly_reach(names) == pytest.approx(a.reach, abs=1e-12)


def test_ik_reaches_random_reachable_poses_within_tolerance() -> None:
    s = ModuleSet.load("lwa4p_paper", ee="pen")
    arm = CandidateArm.build(
        Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", s.library)
    )
    ik = IKSolver(arm, table_size=4096)
    rng = np.random.default_rng(7)
    qs = rng.uniform(arm.lower, arm.upper, size=(40, arm.n))
    T = fk_batch(arm, arm.full_path(qs))
    np.testing.assert_allclose(T[3], arm.robot.tcp_pose(arm.full(qs[3])).as_matrix(), atol=1e-12)
    ok = 0
    for k in range(len(qs)):
        r = ik.solve_seeded(SE3.from_matrix(T[k]), starts=16)
        if r.success:
            ok += 1
            got = ik.tcp(r.q)
            assert np.linalg.norm(got.translation - T[k, :3, 3]) <= 1e-4
            assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper)
    assert ok >= 36


def test_ik_is_deterministic() -> None:
    s = ModuleSet.load("lwa4p_paper", ee="pen")
    a = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", s.library)
    target = CandidateArm.build(a).robot.tcp_pose(CandidateArm.build(a).full(np.full(6, 0.3)))
    r1 = IKSolver(CandidateArm.build(a), free_axis=True).solve_seeded(target)
    r2 = IKSolver(CandidateArm.build(a), free_axis=True).solve_seeded(target)
    assert r1.success and np.array_equal(r1.q, r2.q)


def test_rank_objectives_and_ties() -> None:
    from flexauto.synthesis import Candidate, rank

    s = ModuleSet.load("lwa4p_paper", ee="pen")
    a = Candidate(
        ("base", "pb145", "link350", "pb145", "pen"), metrics={"duration": 2.0, "energy": 5.0}
    )
    b = Candidate(("base", "pb145", "pb115", "pen"), metrics={"duration": 1.0, "energy": 9.0})
    c = Candidate(("base", "pb115", "pb145", "pen"), metrics={"duration": 1.0, "energy": 9.0})
    order = [e.assembly for e in rank([a, b, c], "time", s.library)]
    assert order == [c.sequence, b.sequence, a.sequence]  # ties by duration, then by name
    assert rank([a, b], "energy", s.library)[0].assembly == a.sequence
    assert rank([a, b], "modules", s.library)[0].assembly == b.sequence
    mass = rank([a, b], "mass", s.library)
    assert mass[0].value == pytest.approx(sum(s.library[n].mass for n in b.names))
    with pytest.raises(SynthesisError, match="'speed'"):
        rank([a], "speed", s.library)


def test_ray_missing_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` raise ImportError
    with pytest.raises(SynthesisError, match=r"pip install flexauto\[ray\]"):
        make_executor("ray")


def test_pen_spring_balances_the_contact_in_the_replay(tmp_path: Path) -> None:
    from flexauto.synthesis import (
        Candidate,
        DynamicReplayStage,
        KinematicStaticStage,
        TimeScalingStage,
    )

    s = ModuleSet.load("lwa4p_paper", ee="pen")
    task = SynthesisTask.from_files(_door_traj(tmp_path), DOOR / "task.toml")
    cand = Candidate(tuple(["base", "pb145", "link350", "pb145", "link350", "pb115", "pen"]))
    for stage in (KinematicStaticStage(), TimeScalingStage(), DynamicReplayStage()):
        out = stage.apply([cand], task, s.library)
        assert out.survivors, out.eliminated
        cand = out.survivors[0]
    # the slide's spring (20 N at mid travel) carries the task's 20 N pressing force
    assert cand.metrics["passive_residual"] < 0.5
    assert cand.metrics["torque_model_gap"] < 1e-6  # pinocchio and MuJoCo agree


def test_collision_detection_self_and_scene() -> None:
    import mujoco

    from flexauto.synthesis.collision import SceneModel, find_collision

    s = ModuleSet.load("lwa4p_paper", ee="pen")
    a = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", s.library)
    sm = SceneModel.build(a, DOOR / "scene.xml", SE3.identity(), ("door", "door_stand"))
    d = mujoco.MjData(sm.model)
    free = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.01]
    assert find_collision(sm, np.array(free), d) == ""
    folded = [0.813, -1.366, -2.724, -2.869, 1.859, 2.449, -0.01]  # the links fold onto each other
    assert find_collision(sm, np.array(folded), d).startswith(
        "self-collision between m2_link and m4_link"
    )
    into_door = [-0.506, 1.391, 1.253, 2.564, -2.285, 1.359, -0.01]
    assert "m4_link hits scene body door" in find_collision(sm, np.array(into_door), d)
    with pytest.raises(SynthesisError, match="'wall'"):
        SceneModel.build(a, DOOR / "scene.xml", SE3.identity(), ("wall",))


def test_the_collision_stage_model_gives_the_full_worlds_verdicts() -> None:
    """``SceneModel.build(collision_only=True)`` (what the collision stage checks on: no
    visual geoms, explicit pairs) names the same first collision as the full world."""
    import mujoco

    from flexauto.synthesis.collision import SceneModel, find_collision

    s = ModuleSet.load("lwa4p_paper", ee="pen")
    a = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", s.library)
    bodies = ("door", "door_stand")
    full = SceneModel.build(a, DOOR / "scene.xml", SE3.identity(), bodies)
    only = SceneModel.build(a, DOOR / "scene.xml", SE3.identity(), bodies, collision_only=True)
    assert only.model.ngeom < full.model.ngeom and not only.model.geom_contype.any()
    assert np.array_equal(only.qpos, full.qpos)
    with pytest.raises(SynthesisError, match="'wall'"):
        SceneModel.build(a, DOOR / "scene.xml", SE3.identity(), ("wall",), collision_only=True)
    d1, d2 = mujoco.MjData(full.model), mujoco.MjData(only.model)
    rng = np.random.default_rng(3)
    lo, hi = full.model.jnt_range[:6].T
    said = set()
    for q6 in rng.uniform(lo, hi, size=(300, 6)):
        q = np.append(q6, -0.01)
        said.add(got := find_collision(only, q, d2))
        assert got == find_collision(full, q, d1), q
    assert "" in said and len(said) > 10  # free and many different collisions


def test_bounded_elimination_list_keeps_the_counts(tmp_path: Path) -> None:
    from flexauto.synthesis import synthesize

    task = SynthesisTask.from_files(_door_traj(tmp_path, (3.0, 0.0, 0.0)), _config(tmp_path))
    result = synthesize(task, ModuleSet.load("lwa4p_paper", ee="pen"), max_listed=5)
    assert result.best is None and result.eliminated_truncated and len(result.eliminated) == 5
    assert sum(f.eliminated for f in result.funnel[1:]) == 83


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(2, 6), st.just(4)),
           elements=st.floats(-3.0, 3.0, allow_nan=False)),
    st.floats(0.005, 0.5),
)  # fmt: skip
def test_dense_path_steps_are_bounded(q_path: np.ndarray, resolution: float) -> None:
    from flexauto.synthesis.collision import dense_path

    configs, segment = dense_path(q_path, resolution)
    assert np.array_equal(configs[0], q_path[0]) and np.allclose(configs[-1], q_path[-1])
    assert np.all(np.abs(np.diff(configs, axis=0)) <= resolution + 1e-12)
    assert np.all(np.diff(segment) >= 0) and segment[-1] == len(q_path) - 1
