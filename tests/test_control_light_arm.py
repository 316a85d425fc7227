"""A light arm without rotor inertia (timor-format fixture: motorInertia 0, gear 1, light links,
a 0.06 m prismatic stroke), like timor's geometric-primitive modules: the tracker's gain cap and
the per-joint limit margin that check and run share."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from test_modules_timor_formats import FLIP, _at, _conn, _joint, _module

import flexauto.control.tracker as tracker_module
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.limit_margin import limit_margin, margin_depth
from flexauto.control.clik import Clik
from flexauto.control.controller import Controller
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.run import RunOptions, run_task
from flexauto.control.tracker import STABILITY_BUDGET, PassivityTracker, sampled_gain
from flexauto.errors import AssemblyError, ControlError
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.task import SynthesisTask

SEQUENCE = "base,rv,rv,rv,pr,rv,rv,tip"
Q_REST = (0.0, 0.0, 0.0, 0.03, 0.0, 0.0)  # mid-stroke (the prismatic joint's 0 is its limit)


def _turned(z: float) -> list[list[float]]:
    """A connector at ``z`` turned 90 deg about x: the next joint axis is normal to this one."""
    return [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, z], [0, 0, 0, 1]]


def _body(bid: str, mass: float, conns: list[dict], half: float) -> dict:
    inertia = np.diag([mass * 0.002, mass * 0.002, mass * 0.001]).tolist()
    return {"ID": bid, "mass": mass, "inertia": inertia, "r_com": [0, 0, half],
            "connectors": conns, "collision": []}  # fmt: skip


@pytest.fixture(scope="module")
def light(tmp_path_factory: pytest.TempPathFactory) -> tuple[Assembly, ModuleLibrary]:
    rev = {"positionLower": -3.0, "positionUpper": 3.0, "peakTorque": 40.0,
           "velocity": 3.0, "acceleration": 20.0}  # fmt: skip
    pri = {"positionLower": 0.0, "positionUpper": 0.06, "peakTorque": 200.0,
           "velocity": 0.3, "acceleration": 2.0}  # fmt: skip
    modules = [
        _module("base", [_body("base", 0.0, [_conn("b", FLIP, "f", "base"),
                                            _conn("out", _at(0.05), "m")], 0.025)]),
        _module("rv", [_body("rv_p", 0.3, [_conn("in", FLIP, "f")], 0.025),
                       _body("rv_d", 0.3, [_conn("out", _turned(0.1), "m")], 0.05)],
                [_joint("rz", "revolute", "rv_p", "rv_d", rev)]),
        _module("pr", [_body("pr_p", 0.3, [_conn("in", FLIP, "f")], 0.025),
                       _body("pr_d", 0.2, [_conn("out", _at(0.08), "m")], 0.04)],
                [_joint("pz", "prismatic", "pr_p", "pr_d", pri)]),
        _module("tip", [_body("tip", 0.0, [_conn("in", FLIP, "f"),
                                          _conn("tcp", _at(0.04), "m", "eef")], 0.02)]),
    ]  # fmt: skip
    path = tmp_path_factory.mktemp("light") / "modules.json"
    path.write_text(json.dumps(modules))
    library = ModuleLibrary.from_timor_json(path)
    return Assembly.from_string(SEQUENCE, library), library


def _task(arm: ControlModel, slide_start: float) -> dict[str, np.ndarray]:
    """Tcp poses of a smooth joint move whose slide goes from ``slide_start`` up by 0.04 m."""
    q0 = np.zeros(arm.robot.model.nq)
    q0[:6] = [0.3, 0.5, -0.4, slide_start, 0.6, -0.3]
    q1 = q0.copy()
    q1[:6] += [0.2, -0.2, 0.3, 0.04, -0.3, 0.2]
    s = np.linspace(0.0, 1.0, 40)
    poses = [arm.robot.tcp_pose(q0 + a * (q1 - q0)) for a in 3 * s**2 - 2 * s**3]
    return {"t": np.linspace(0.0, 2.0, 40),
            "position": np.array([p.translation for p in poses]),
            "quaternion": np.array([p.quaternion for p in poses])}  # fmt: skip


def test_gain_cap_is_active_on_the_light_arm_and_the_law_holds_its_bound(light) -> None:
    arm = ControlModel.from_assembly(light[0])
    free = PassivityTracker(arm, Gains())
    capped = PassivityTracker(arm, Gains(), dt=0.002)
    assert capped.capped and capped.stability > 2.0  # diverges uncapped (ZOH bound 2)
    ratio = capped.K / free.K
    assert np.allclose(ratio, ratio[0]) and 0 < ratio[0] < 1  # one factor, shape kept
    M = free.ne.mass_matrix(arm.q_tool_nominal)[np.ix_(arm.arm, arm.arm)]
    lam = np.linalg.eigvals(np.linalg.solve(M, np.diag(capped.K))).real.max()
    assert 0.002 * (lam + Gains().k_v) == pytest.approx(STABILITY_BUDGET, rel=1e-9)


def test_gain_cap_is_inactive_on_a_shipped_arm(library) -> None:
    # The door's best LWA-4P arm: armature keeps M diagonal-dominant, g = 0.91 at 500 Hz
    arm = ControlModel.from_assembly(
        Assembly.from_string("base,pb145,link350,pb115,link350,pb145,pen", library)
    )
    tr = PassivityTracker(arm, Gains(), dt=0.002)
    assert not tr.capped and 0.5 < tr.stability < STABILITY_BUDGET
    assert np.array_equal(tr.K, PassivityTracker(arm, Gains()).K)  # bit for bit


def test_sampled_gain_errors_name_the_values() -> None:
    M, K = np.eye(2), np.ones(2)
    with pytest.raises(ControlError, match=r"dt=0\.0"):
        sampled_gain(M, K, 100.0, 0.0)
    with pytest.raises(ControlError, match="k_v=1000"):
        sampled_gain(M, K, 1000.0, 0.002)


def test_light_arm_tracks_in_the_twin_only_with_the_cap(light, monkeypatch) -> None:
    assembly, _ = light
    traj = _task(ControlModel.from_assembly(assembly), 0.01)
    opts = RunOptions(q_rest=Q_REST, retime=False)
    res = run_task(assembly, traj, None, opts)
    assert res.metrics["fault"] == ""
    assert res.metrics["tracking"]["position_error_mm"]["max"] < 0.1
    monkeypatch.setattr(tracker_module, "STABILITY_BUDGET", np.inf)  # the law before the cap
    before = run_task(assembly, traj, None, opts)
    assert before.metrics["fault"].startswith("velocity guard")


def test_limit_margin_rule() -> None:
    m = limit_margin([-3.0, 0.0, -0.1], [3.0, 0.06, 0.1])
    assert m.tolist() == [0.02, 0.05 * 0.06, 0.05 * 0.2]
    with pytest.raises(AssemblyError, match=r"fraction=0\.5"):
        limit_margin([0.0], [1.0], 0.02, 0.5)
    with pytest.raises(AssemblyError, match="cap=-1"):
        limit_margin([0.0], [1.0], -1.0)
    with pytest.raises(AssemblyError, match=r"joint 1: upper limit -0\.1 below lower 0\.1"):
        limit_margin([0.0, 0.1], [1.0, -0.1])


def test_margin_is_per_joint_in_its_unit(light) -> None:
    arm = ControlModel.from_assembly(light[0])
    clik = Clik(arm, Gains())
    assert clik.margin.tolist() == [0.02, 0.02, 0.02, 0.003, 0.02, 0.02]
    lo, hi = clik.limits
    assert (lo[3], hi[3]) == (0.003, 0.06 - 0.003)
    ctl = Controller(arm, TaskReference.from_arrays(**_task(arm, 0.01), dt=0.002))
    assert ctl._lo[arm.arm][3] == -0.0075 and ctl._lo[arm.arm][0] == -3.05  # guard


def test_check_and_run_agree_on_the_slide_near_its_limit(light) -> None:
    assembly, library = light
    arm = ControlModel.from_assembly(assembly)
    config = {"task": {"required_dof": 6, "samples": 6}}
    for start, feasible in ((0.01, True), (0.001, False)):
        traj = _task(arm, start)
        task = SynthesisTask.from_arrays(traj["t"], traj["position"], traj["quaternion"], config)
        rep = check_assembly(assembly, library, task)
        assert rep.feasible is feasible, (start, rep)
        if feasible:  # the old fixed 0.02 m margin could not start there
            first = arm.robot.tcp_pose(np.r_[0.3, 0.5, -0.4, start, 0.6, -0.3])
            old = Clik(arm, Gains(), limit_margin=0.02).ik.solve(first, np.array(Q_REST))
            assert not old.success
            res = run_task(assembly, traj, None, RunOptions(q_rest=Q_REST, retime=False))
            assert res.metrics["fault"] == ""
        else:
            # the slide's solution, 1 mm from its lower limit (the pose solved afresh: the
            # kinematic stage keeps no branch inside the margin since 3da59d8, and says so)
            why = rep.poses[0].problem
            assert re.match(r"reached only with m4_pz at 0\.001(0\d*)?\b, within the run's limit "
                            r"margin 0\.003 of its range \[0, 0\.06\]", why), why  # fmt: skip
            assert re.match(r"branch within the run's limit margin at t=0\.000 s \(step 0\): "
                            r"joint m4_pz at 0\.001", rep.branch), rep.branch  # fmt: skip
            with pytest.raises(ControlError, match="start-up IK found no solution"):
                run_task(assembly, traj, None, RunOptions(q_rest=Q_REST, retime=False))


def test_dry_run_of_a_short_task_steps_at_least_dry_steps_times(light) -> None:
    # A 0.04 s task: the 10 ms dry run would step 4 times and rate the speeds on those steps
    from flexauto.control.planner import plan_start

    arm = ControlModel.from_assembly(light[0])
    traj = _task(arm, 0.01)
    ref = TaskReference.from_arrays(traj["t"] * 0.02, traj["position"], traj["quaternion"])
    assert len(ref) == 21  # 10 ms steps: 5, fewer than planner.DRY_STEPS (20)
    q_rest = np.array(Q_REST)
    coarse = plan_start(arm, ref, q_rest, n_seeds=2, dry_dt=0.01).chosen
    fine = plan_start(arm, ref, q_rest, n_seeds=2, dry_dt=ref.dt).chosen
    assert coarse.speed_ratio == fine.speed_ratio > 0


def test_margin_depth_is_positive_inside_the_margin_and_beyond_the_limit() -> None:
    lo, hi, m = np.array([-1.0, 0.0]), np.array([1.0, 0.06]), np.array([0.02, 0.003])
    q = np.array([[0.0, 0.03], [0.99, 0.001], [-1.01, 0.0599]])  # (3, 2)
    d = margin_depth(q, lo, hi, m)
    assert d.shape == (3, 2)
    assert np.allclose(d, [[-0.98, -0.027], [0.01, 0.002], [0.03, 0.0029]])
    assert (d[0] < 0).all() and (d[1:] > 0).all()
    assert margin_depth(q[0], lo, hi, m).shape == (2,)
