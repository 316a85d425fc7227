"""The start-up planner judges the branch synthesis ranked by the joint path synthesis
verified (its ``q, q̇, q̈``), not by the dry run's coarse CLIK steps: on the IMPROV door best
(8 arm joints) the dry run said 1.18 of the peak torques at a 10 ms acceleration spike of the
pressing reference, the ranked path needs 0.87, and the run started on another branch."""

from __future__ import annotations

import numpy as np
import pytest

from flexauto.assembly.arm import TORQUE_FRACTION
from flexauto.assembly.assembly import Assembly
from flexauto.backends import SceneSetup
from flexauto.control import Clik, ClikState, ControlModel, Gains, TaskReference, plan_start
from flexauto.control.planner import RANKED_DRIFT
from flexauto.control.time_law import TimeLaw
from flexauto.modules.sets import ModuleSet

SEQ = "1,21,4,22,5,23,6,8,14,29,15,12,pen"  # IMPROV kit door best: 8 arm joints, 6-DOF task
START = np.array([0.17644, 0.02344, -0.97756, 1.11763, 1.74841, -0.34178, 0.09506, 1.11337])
SWING = np.array([0.2, -0.15, 0.2, 0.25, -0.2, 0.1, 0.3, -0.2])  # [rad] over the task


@pytest.fixture(scope="module")
def task():  # type: ignore[no-untyped-def]
    """The arm, a 1 s rest-to-rest tcp motion, the joint path the CLIK follows along it at the
    2 ms period (as synthesis' IK path: the CLIK keeps to it) and the reference the run
    tracks: the same motion with a 2 mm, 10 ms step along the tool axis at 0.5 s (like the
    pressing reference reaching its depth) that the ranked path does not have."""
    scene = SceneSetup.load("door")
    library = ModuleSet.load("improv_kit", ee="pen").library
    arm = ControlModel.from_assembly(Assembly.from_string(SEQ, library), scene.base_pose)
    t = np.arange(0.0, 1.0 + 1e-9, 0.002)
    s = 0.5 * (1.0 - np.cos(np.pi * t))
    poses = [arm.tcp_pose(q) for q in START + np.outer(s, SWING)]
    pos = np.array([T.translation for T in poses])
    quat = np.array([T.quaternion for T in poses])
    axis = np.array([T.rotation[:, 2] for T in poses])
    smooth = TaskReference.from_arrays(t, pos, quat, 0.002, {})
    clik, state, path = Clik(arm, Gains()), ClikState.at_rest(START), []
    ref = smooth
    for row in np.hstack([ref.p, ref.a, ref.wd, ref.v, ref.w, ref.quat]).tolist():
        state = clik.step_row(state.q, state.qd, 0.002, row, guard=False)
        path.append((state.q, state.qd, state.qdd))
    q, qd, qdd = (np.array(a) for a in zip(*path, strict=True))  # (T, 8) each
    x = np.clip((t - 0.5) / 0.01, 0.0, 1.0)
    step = 0.002 * x**3 * (10 - 15 * x + 6 * x * x)  # [m]
    run_ref = TaskReference.from_arrays(t, pos + step[:, None] * axis, quat, 0.002, {})
    return arm, t, q, qd, qdd, run_ref


def law_of(arm: ControlModel, t: np.ndarray, *joint: np.ndarray) -> TimeLaw:
    """A ranked time law on joint paths ``q, q̇, q̈`` (T, 8) of the arm joints."""
    full = []
    for a in joint:
        f = np.zeros((t.size, arm.nq))
        f[:, arm.arm] = a
        full.append(f)
    return TimeLaw(t, t / t[-1], full[0][0], "test", None, None, *full)


def test_the_ranked_branch_of_a_redundant_arm_is_chosen_at_start_up(task) -> None:  # type: ignore[no-untyped-def]
    arm, t, q, qd, qdd, ref = task
    rest = np.zeros(arm.n)
    plan = plan_start(arm, ref, rest, n_seeds=4, preferred=q[0], ranked=law_of(arm, t, q, qd, qdd))
    chosen = plan.chosen
    assert np.abs(chosen.q_start - q[0]).max() < 1e-2 and chosen.feasible
    # the dry run overstates the step's torque; the ranked path's own is what judges it
    assert chosen.torque_ratio > TORQUE_FRACTION
    assert chosen.ranked_torque_ratio is not None
    assert chosen.ranked_torque_ratio < 0.7 and chosen.judged_torque_ratio < TORQUE_FRACTION
    # judged on the dry run alone (the old rating), another branch was started on
    dry = plan_start(arm, ref, rest, n_seeds=4, preferred=q[0]).chosen
    assert dry.ranked_torque_ratio is None and np.abs(dry.q_start - q[0]).max() > 1.0


def test_a_ranked_path_the_dry_run_leaves_is_not_what_judges_the_branch(task) -> None:  # type: ignore[no-untyped-def]
    """A joint path whose self-motion the CLIK does not take (the 8-joint arm swung through
    its null space, > RANKED_DRIFT from the dry run) is no estimate of the run's torques."""
    arm, t, q, qd, qdd, ref = task
    off = np.outer(np.sin(np.pi * t), [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, -0.3])
    assert off.max() > RANKED_DRIFT
    law = law_of(arm, t, q + off, qd, qdd)
    plan = plan_start(arm, ref, np.zeros(arm.n), n_seeds=4, preferred=q[0], ranked=law)
    assert all(r.ranked_torque_ratio is None for r in plan.ratings)
    assert np.abs(plan.chosen.q_start - q[0]).max() > 1.0


def test_the_time_law_carries_the_ranked_velocities_and_stretches_them(task) -> None:  # type: ignore[no-untyped-def]
    _, t, q, qd, qdd, _ = task
    law = TimeLaw.from_joint_trajectory({
        "t": t, "task_time": t, "task_span": np.array([0.0, 1.0]), "q": q, "qd": qd, "qdd": qdd,
    })  # fmt: skip
    assert law.qd is not None and law.qdd is not None
    assert np.array_equal(law.qd, qd) and np.array_equal(law.qdd, qdd)
    slow = law.stretched(2.0)
    assert slow.qd is not None and slow.qdd is not None
    assert np.allclose(slow.qd, qd / 2) and np.allclose(slow.qdd, qdd / 4)
    bare = TimeLaw.from_joint_trajectory({
        "t": t, "task_time": t, "task_span": np.array([0.0, 1.0]), "q": q,
    })  # fmt: skip
    assert bare.qd is None and bare.stretched(2.0).qdd is None
