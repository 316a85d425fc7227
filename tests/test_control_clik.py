"""The CLIK of eqs. (1)-(2): quaternion error, DLS switch, tracking, null-space damping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.control import Clik, ClikState, ControlModel, Gains, TaskReference
from flexauto.control.clik import dls_inverse, orientation_error
from flexauto.control.metrics import orientation_errors
from flexauto.control.planner import plan_start
from flexauto.geometry import qmul

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"

unit_quat = (
    st.lists(st.floats(-1, 1), min_size=4, max_size=4)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: np.array(v) / np.linalg.norm(v))
)


@pytest.fixture(scope="module")
def arm() -> ControlModel:
    return ControlModel.from_assembly(Assembly.from_string(SEQ))


@settings(max_examples=60, deadline=None)
@given(unit_quat, unit_quat)
def test_orientation_error_is_the_vector_part_of_the_relative_rotation(a, b) -> None:
    e = orientation_error(a, b)
    rel = qmul(a, b * [1, -1, -1, -1])
    rel = rel if rel[0] >= 0 else -rel
    np.testing.assert_allclose(e, rel[1:], atol=1e-12)
    if abs(a @ b) > 1e-6:  # at exactly 180° both signs are the shorter rotation
        np.testing.assert_allclose(orientation_error(-a, b), e, atol=1e-12)  # o, −o: one pose
    # |e_o| = sin(θ/2) for the rotation angle θ between them
    theta = orientation_errors(a[None], b[None])[0]
    assert np.linalg.norm(e) == pytest.approx(np.sin(theta / 2), abs=1e-9)


def test_dls_is_the_pseudo_inverse_away_from_singularities_and_bounded_near_them() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 6))
    inv, smin = dls_inverse(J, 0.02, 0.05)
    assert smin > 0.02
    np.testing.assert_allclose(inv, np.linalg.pinv(J), atol=1e-10)
    U, s, Vt = np.linalg.svd(J)
    s[-1] = 1e-9  # nearly singular
    Js = (U * s) @ Vt
    inv_s, _ = dls_inverse(Js, 0.02, 0.05)
    assert np.linalg.norm(inv_s, 2) <= 1.0 / (2 * 0.05) + 1e-9  # max of σ/(σ²+λ²)
    # continuous at the switch σ_min = σ0
    s[-1] = 0.02
    a, _ = dls_inverse((U * s) @ Vt, 0.02, 0.05)
    s[-1] = 0.02 * (1 - 1e-9)
    b, _ = dls_inverse((U * s) @ Vt, 0.02, 0.05)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_clik_follows_the_door_reference(arm: ControlModel) -> None:
    ref = TaskReference.from_npz(FIX / "door_traj.npz")
    clik = Clik(arm, Gains())
    plan = plan_start(arm, ref, np.zeros(6))
    assert plan.chosen.sigma_min > Gains().dls_sigma  # a branch clear of singularities
    q0, err = clik.pose_ik(plan.seed, ref.p[0], ref.quat[0])
    assert err < 1e-6
    state = ClikState.at_rest(q0)
    pos, ang = [], []
    for k in range(len(ref)):
        s = ref.sample(k)
        pose = arm.tcp_pose(state.q)  # the state of tick k, before eq. (1) steps it to k + 1
        pos.append(np.linalg.norm(pose.translation - s.p))
        ang.append(orientation_errors(s.quat[None], pose.quaternion[None])[0])
        state = clik.step(state, ref.dt, *s, guard=False)
    assert max(pos) < 0.1e-3  # [m], at the un-retimed speed of the reproduction
    assert np.rad2deg(max(ang)) < 0.05


def test_start_up_ik_converges_at_the_first_pose(arm: ControlModel) -> None:
    ref = TaskReference.from_npz(FIX / "door_traj.npz")
    clik = Clik(arm, Gains())
    seed, err0 = clik.pose_ik(np.zeros(6), ref.p[0], ref.quat[0])
    q, err = clik.pose_ik(seed + 0.05, ref.p[0], ref.quat[0])
    assert err0 < 2 * Gains().ik_tolerance and err < 2 * Gains().ik_tolerance
    pose = arm.tcp_pose(q)  # checked by forward kinematics
    assert np.linalg.norm(pose.translation - ref.p[0]) < 1e-6
    lo, hi = clik.limits
    assert np.all(q >= lo) and np.all(q <= hi)


def test_null_space_damping_stops_self_motion(arm: ControlModel) -> None:
    """A 5-D task (tool axis free) on 6 joints: κ damps motion in the null space."""
    p = arm.tcp_pose(np.array([0.3, 1.0, 0.8, -0.4, 1.2, 0.3]))
    zero = np.zeros(3)
    speeds = {}
    for kappa in (10.0, 1e-9):
        clik = Clik(arm, Gains(kappa=kappa), free_tool_axis=True)
        q0 = np.array([0.3, 1.0, 0.8, -0.4, 1.2, 0.3])
        _, _, J, _ = clik.kinematics(q0, np.zeros(6))
        P = np.zeros((5, 6))
        P[:3, :3] = np.eye(3)
        z = p.rotation[:, 2]
        P[3:, 3:] = np.linalg.svd(np.eye(3) - np.outer(z, z))[0][:, :2].T
        null = np.linalg.svd(P @ J)[2][-1]  # the one null-space direction
        state = ClikState(q0, 0.2 * null, np.zeros(6))
        for _ in range(250):  # 0.5 s
            state = clik.step(state, 0.002, p.translation, zero, zero, p.quaternion, zero, zero)
        speeds[kappa] = float(np.linalg.norm(state.qd))
    assert speeds[10.0] < 0.2 * np.exp(-10.0 * 0.5) * 1.5
    assert speeds[1e-9] > 0.1  # without damping the self-motion floats on


def test_limits_are_guarded(arm: ControlModel) -> None:
    clik = Clik(arm, Gains())
    far = arm.tcp_pose(np.array([0.3, 1.0, 0.8, -0.4, 1.2, 0.3]))
    zero = np.zeros(3)
    state = ClikState.at_rest(np.zeros(6))
    for _ in range(200):
        state = clik.step(state, 0.002, far.translation, zero, zero, far.quaternion, zero, zero)
        assert np.all(np.abs(state.qd) <= arm.velocity[arm.arm] + 1e-12)
        assert np.all(state.q <= arm.upper[arm.arm]) and np.all(state.q >= arm.lower[arm.arm])


def test_the_explicit_svd_work_size_is_the_wrappers_default_call() -> None:
    """``svd_work`` (the general path's and the fused tick's LAPACK work size, passed
    positionally) gives what scipy's ``dgesdd`` wrapper gives by default, bit for bit, on
    the shapes eq. (1) meets (6 x n, 5 x n with a free tool axis) and others."""
    from scipy.linalg.lapack import dgesdd

    from flexauto.control.clik import svd_work

    rng = np.random.default_rng(3)
    for m, n in [(6, 6), (6, 7), (6, 8), (5, 6), (5, 7), (6, 5), (3, 9)]:
        for _ in range(50):
            J = np.asfortranarray(rng.normal(size=(m, n)) * rng.uniform(1e-3, 1.0, n))
            default = dgesdd(J, full_matrices=0)
            explicit = dgesdd(J, 1, 0, svd_work(m, n), 0)
            for a, b in zip(default, explicit, strict=True):
                assert np.array_equal(a, b)
