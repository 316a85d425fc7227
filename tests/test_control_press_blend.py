"""Where the pressing reference reaches and leaves its depth (control/press_blend.py).

``min(s, touch)`` stepped the reference's velocity along the tool axis by the approach speed
``|ṡ|`` where the path crossed ``touch``: on the shipped door runs a 5-8.5 m/s², ~10 ms
spike, many times the joint accelerations the ranked path was timed with. The rounding is
C1, exact outside its window, never deeper than ``min`` and, over the blend length
:func:`blend_times` gives, within the joints' acceleration limits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import ContactPlan, SceneSetup
from flexauto.control import Clik, ClikState, ControlModel, Gains, TaskReference
from flexauto.control.press_blend import (
    BLEND_FRACTION,
    KERNEL_PEAK,
    MIN_SAMPLES,
    ROUNDING_DEPTH,
    blend_times,
    crossings,
    rounded_touch,
)
from flexauto.control.reference import load_traj
from flexauto.control.run import _reference
from flexauto.control.time_law import TimeLaw
from flexauto.geometry import quat_to_matrix

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"
SEED = np.array([0.0, 0.6, -1.2, 0.0, -0.9, 0.0])  # a start near the door's first pose
TOUCH = 1e-3
SPEED = 1.6  # the door task this much faster than its own timing (the ranked law: 1.74x)


def _dip(t: np.ndarray) -> np.ndarray:
    """A path that dives 3 mm through the surface at 0.1 m/s and comes back out: [m]."""
    return np.abs(t - 0.5) * 0.1 - 0.002


def test_the_crossings_and_their_rates() -> None:
    t = np.arange(0.0, 1.0 + 1e-9, 0.004)
    cross = crossings(t, _dip(t), TOUCH)
    np.testing.assert_allclose(cross.t, [0.47, 0.53], atol=1e-12)
    np.testing.assert_allclose(cross.rate, [0.1, 0.1], rtol=1e-9)
    empty = crossings(t, np.full(t.size, 0.01), TOUCH)
    assert empty.t.size == 0 and empty.rate.size == 0


def test_the_rounding_is_c1_exact_outside_and_never_deeper() -> None:
    t = np.arange(0.0, 1.0 + 1e-9, 1e-4)
    s = _dip(t)
    cross = crossings(t, s, TOUCH)
    length = np.array([0.02, 0.04])
    m = rounded_touch(t, s, TOUCH, cross, length)
    kinked = np.minimum(s, TOUCH)
    assert np.all(m <= kinked + 1e-15)  # never deeper than min(s, touch)
    outside = np.all(np.abs(t[:, None] - cross.t) >= 0.5 * length, axis=1)
    np.testing.assert_array_equal(m[outside], kinked[outside])
    # at most ROUNDING_DEPTH |ṡ| T shallower, reached at the crossing itself
    for tc, T in zip(cross.t, length, strict=True):
        near = np.abs(t - tc) < 0.5 * T
        assert np.max(kinked[near] - m[near]) == pytest.approx(ROUNDING_DEPTH * 0.1 * T, rel=1e-3)
    # C1: the velocity steps of min(s, touch) (0.1 m/s) are gone; the acceleration peaks at
    # KERNEL_PEAK |ṡ| / T
    # KERNEL_PEAK |ṡ| / T (the path's own kink at its bottom, t = 0.5, lies outside)
    v, vk = np.diff(m) / 1e-4, np.diff(kinked) / 1e-4
    for tc, T in zip(cross.t, length, strict=True):
        near = np.abs(t[1:-1] - tc) < 0.025
        assert np.max(np.abs(np.diff(vk)[near])) == pytest.approx(0.1, rel=1e-6)
        assert np.max(np.abs(np.diff(v)[near])) < 1e-3
        a = np.diff(m, 2)[near] / 1e-4**2
        assert np.max(np.abs(a)) == pytest.approx(KERNEL_PEAK * 0.1 / T, rel=2e-3)


@pytest.fixture(scope="module")
def arm() -> ControlModel:
    scene = SceneSetup.load("door")
    return ControlModel.from_assembly(Assembly.from_string(SEQ), scene.base_pose)


def _per_axis(arm: ControlModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``J⁺ z`` (n,) [rad/m] and the tool axis z (3,) at the arm configuration ``q``."""
    model, data, fid = arm.model, arm.model.createData(), arm.robot.tcp_frame
    qf = arm.full_q(q)
    J = pin.computeFrameJacobian(model, data, qf, fid, pin.LOCAL_WORLD_ALIGNED)[:, arm.arm]
    z = pin.updateFramePlacement(model, data, fid).rotation[:, 2]
    return np.linalg.pinv(J) @ np.concatenate([z, np.zeros(3)]), z


def test_the_blend_alone_needs_at_most_the_acceleration_limits(arm: ControlModel) -> None:
    q = np.zeros((2, arm.nq))
    q[:, arm.arm] = [SEED, SEED + 0.2]
    rate = np.array([0.08, 0.05])
    T = blend_times(arm, q, rate, 0.004)
    for qc, r, Tc in zip(q, rate, T, strict=True):
        per_axis, _ = _per_axis(arm, qc[arm.arm])
        need = np.abs(per_axis) * KERNEL_PEAK * r / Tc / arm.arm_acceleration  # (n,)
        assert np.max(need) == pytest.approx(BLEND_FRACTION)  # the worst joint at its limit
    half = blend_times(arm, q, rate, 0.004, fraction=0.5)
    np.testing.assert_allclose(half, 2 * T)
    # a crossing at (almost) no speed: no kink to round, the blend spans the grid's samples
    assert blend_times(arm, q[:1], [1e-9], 0.004)[0] == MIN_SAMPLES * 0.004


def _ranked_door(arm: ControlModel) -> tuple[TimeLaw, np.ndarray, np.ndarray]:
    """A ranked law of the door fixture ``SPEED`` times faster than its own timing: the
    CLIK's joint path along it, the pen compressed by ``c`` (20 N) all along with its tip on
    the path, as synthesis ranks it; and the fixture's time and positions."""
    data = load_traj(FIX / "door_traj.npz")
    t = (data["t"] - data["t"][0]) / SPEED
    c = arm.press_depth(20.0)
    z = np.array([quat_to_matrix(qk)[:, 2] for qk in data["quaternion"]])
    task = TaskReference.from_arrays(t, data["position"] + c * z, data["quaternion"], 0.002)
    clik, path = Clik(arm, Gains()), []
    state = ClikState.at_rest(clik.pose_ik(SEED, task.p[0], task.quat[0], iterations=200)[0])
    for row in np.hstack([task.p, task.a, task.wd, task.v, task.w, task.quat]).tolist():
        state = clik.step_row(state.q, state.qd, 0.002, row, guard=False)
        path.append(arm.full(state.q, press=20.0))
    q = np.array(path)  # (K, nq)
    law = TimeLaw(task.t, task.t / task.t[-1], q[0], "test", None, None, q)
    return law, data["t"], data


def test_the_ranked_reference_presses_within_the_joints_acceleration_limits(
    arm: ControlModel,
) -> None:
    """The run's ranked reference on a surface the path dives 2 mm through at ~0.07 m/s
    (a smooth distance, so only the press shapes the offset): with the press offset (the
    reference minus the ranked path's tcp, along the tool axis) the joints need no more
    acceleration than the ranked path alone anywhere (min(s, touch) stepped the offset's
    velocity by |ṡ| where the pen leaves its depth: 6.3x the ranked path's peak there), and in
    full contact, away from the blends, the offset is min(s, touch)'s."""
    law, t, data = _ranked_door(arm)
    tau = (t - t[0]) / (t[-1] - t[0])
    x = np.clip((tau[:, None] - [0.1, 0.8]) / 0.1, 0.0, 1.0)
    step = x**3 * (10 - 15 * x + 6 * x * x)  # (T, 2)
    s = 0.03 - 0.032 * (step[:, 0] - step[:, 1])  # [m] 30 mm -> -2 mm -> 30 mm
    u = np.clip((s - TOUCH) / (0.01 - TOUCH), 0.0, 1.0)
    weight = 1.0 - u**3 * (10 - 15 * u + 6 * u * u)  # as plan_contact weighs it
    c = arm.press_depth(20.0)
    depth = c + 0.002  # [m] (a calibrated depth)
    z = np.array([quat_to_matrix(qk)[:, 2] for qk in data["quaternion"]])
    offset = weight * (s + depth)
    plan = ContactPlan(s, weight, offset, data["position"] + offset[:, None] * z, depth, TOUCH)
    ref = _reference(law, t, plan.position, data["quaternion"], 0.002, {"contact": weight},
                     arm, plan)  # fmt: skip
    poses = [arm.tcp_pose(qk[arm.arm]) for qk in law.joint_path(ref.t)]
    ranked = np.array([T.translation for T in poses])
    axis = np.array([T.rotation[:, 2] for T in poses])
    pressed = np.sum((ref.p - ranked) * axis, axis=1)  # (K,) [m] the press offset
    # what the joints need: the ranked path's accelerations plus the offset's along the axis
    q = law.joint_path(ref.t)[:, arm.arm]
    qdd = np.gradient(np.gradient(q, ref.dt, axis=0), ref.dt, axis=0)  # (K, n)
    need = np.zeros(len(ref))
    for k in range(1, len(ref) - 1):
        per_axis, _ = _per_axis(arm, q[k])
        accel = (pressed[k - 1] - 2 * pressed[k] + pressed[k + 1]) / ref.dt**2  # [m/s²]
        need[k] = float(np.max(np.abs(qdd[k] + per_axis * accel) / arm.arm_acceleration))
    own = float(np.max(np.abs(qdd[1:-1]) / arm.arm_acceleration))  # the CLIK path: 8.5
    # no more than the ranked path needs by itself (min(s, touch): 53.6 where it leaves)
    assert np.max(need) <= 1.01 * own, (np.max(need), ref.t[np.argmax(need)], own)
    # in full contact, away from the blends, the depth is the plan's: the surface at the
    # calibrated depth, less synthesis' compression
    run_s = np.interp(ref.t * SPEED, t - t[0], s)  # (K,) [m]
    edges = crossings(ref.t, run_s, TOUCH).t
    far = np.all(np.abs(ref.t[:, None] - edges) > 0.3, axis=1)  # the blends: <= 0.26 s
    full = (run_s < -0.0015) & far
    assert full.sum() > 1000
    np.testing.assert_allclose(pressed[full], (run_s + depth - c)[full], atol=2e-5)
