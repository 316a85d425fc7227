"""NE* (modified Newton-Euler) and the passivity property of the tracking law."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.control import ControlModel, Gains, ModifiedNewtonEuler, PassivityTracker

SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


@pytest.fixture(scope="module")
def arm() -> ControlModel:
    return ControlModel.from_assembly(Assembly.from_string(SEQ))


def test_arm_joints_exclude_tool(arm: ControlModel) -> None:
    assert arm.n == 6 and list(arm.arm) == [0, 1, 2, 3, 4, 5]
    assert list(arm.passive) == [6] and arm.grippers.size == 0
    assert arm.q_tool_nominal[6] == 0.0  # pen slide fully extended


def test_ne_star_reduces_to_inverse_dynamics(arm: ControlModel) -> None:
    ne = ModifiedNewtonEuler(arm, coulomb_smoothing=0.01)
    data = arm.model.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 7), rng.uniform(-3, 3, 7)
        expected = pin.rnea(arm.model, data, q, qd, qdd) + ne.friction(qd)
        np.testing.assert_allclose(ne(q, qd, qd, qdd), expected, atol=1e-10)


def test_ne_star_is_affine_in_the_auxiliary_velocity(arm: ControlModel) -> None:
    ne = ModifiedNewtonEuler(arm)
    rng = np.random.default_rng(1)
    q, qd = rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 7)
    a, b, qdd = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
    ta, tb = ne.terms(q, qd, a, qdd), ne.terms(q, qd, b, qdd)
    # the velocity-dependent part other than friction is C(q, q̇) q̇_a
    lhs = (ta.tau - ta.friction) - (tb.tau - tb.friction)
    np.testing.assert_allclose(lhs, ta.C @ (a - b), atol=1e-10)


def test_coriolis_matrix_makes_mdot_minus_2c_skew(arm: ControlModel) -> None:
    ne = ModifiedNewtonEuler(arm)
    rng = np.random.default_rng(2)
    q, qd = rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 7)
    eps = 1e-6
    Mdot = (ne.mass_matrix(q + eps * qd) - ne.mass_matrix(q - eps * qd)) / (2 * eps)
    S = Mdot - 2 * ne.terms(q, qd, qd, 0 * qd).C
    np.testing.assert_allclose(S, -S.T, atol=1e-6)


def test_mass_matrix_matches_mujoco_with_armature(arm: ControlModel) -> None:
    model = build_mjmodel(Assembly.from_string(SEQ))
    data = mujoco.MjData(model)
    q = np.random.default_rng(3).uniform(-2, 2, 7)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    M = np.zeros((7, 7))
    mujoco.mj_fullM(model, data, M)
    np.testing.assert_allclose(ModifiedNewtonEuler(arm).mass_matrix(q), M, atol=1e-9)


def test_payload_error_makes_the_tool_heavier() -> None:
    a = Assembly.from_string(SEQ)
    nominal = ControlModel.from_assembly(a)
    heavy = ControlModel.from_assembly(a, payload_error=0.3)
    tool_mass = a.modules[-1].mass
    added = sum(i.mass for i in heavy.model.inertias) - sum(i.mass for i in nominal.model.inertias)
    assert added == pytest.approx(0.3 * tool_mass, rel=1e-9)
    carried = ControlModel.from_assembly(a, payload_error=0.3, payload_mass=2.0)
    total = sum(i.mass for i in carried.model.inertias) - sum(
        i.mass for i in nominal.model.inertias
    )
    assert total == pytest.approx(0.3 * tool_mass + 1.3 * 2.0, rel=1e-9)


def test_passivity_v_decreases_in_free_motion(arm: ControlModel) -> None:
    """Exact model, no saturation: V = ½ rᵀ M r is non-increasing, V̇ ≈ −rᵀ K r."""
    gains = Gains(tracker_bandwidth=40.0, k_v=10.0)
    tracker = PassivityTracker(arm, gains)
    tracker.limit = np.full(arm.n, 1e6)  # the property is about the law, not saturation
    ne = tracker.ne
    idx = arm.arm
    q0 = np.array([0.3, 0.8, -0.5, 0.9, 0.4, -0.2])
    w = np.array([1.0, 0.7, 1.3, 0.9, 1.6, 1.1])

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return q0 + 0.3 * np.sin(w * t), 0.3 * w * np.cos(w * t), -0.3 * w**2 * np.sin(w * t)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        q, qd = arm.full_q(x[:6]), np.zeros(7)
        qd[idx] = x[6:]
        u = tracker(q, qd, *ref(t)).tau
        terms = ne.terms(q, qd, qd, np.zeros(7))
        # plant: locked tool joint, the same smooth friction the controller models
        rhs = u - (terms.C @ qd + terms.g + ne.friction(qd))[idx]
        qdd = np.linalg.solve(terms.M[np.ix_(idx, idx)], rhs)
        return np.concatenate([x[6:], qdd])

    x = np.concatenate([q0 + 0.05, np.zeros(6)])
    dt, V, rKr = 2e-4, [], []
    for k in range(2500):
        t = k * dt
        q_d, qd_d, _ = ref(t)
        r = (qd_d - x[6:]) + tracker.K_V * (q_d - x[:6])
        V.append(tracker.lyapunov(arm.full_q(x[:6]), r))
        rKr.append(float(r @ (tracker.K * r)))
        k1 = f(t, x)
        k2 = f(t + dt / 2, x + dt / 2 * k1)
        k3 = f(t + dt / 2, x + dt / 2 * k2)
        k4 = f(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    V_arr = np.array(V)
    assert np.all(np.diff(V_arr) <= 1e-9 * V_arr[0])
    assert V_arr[-1] < 1e-3 * V_arr[0]
    # V̇ ≤ −rᵀ K r (friction compensation at q̇_a only dissipates more)
    Vdot = np.gradient(V_arr, dt)[5:-5]
    assert np.all(Vdot <= -np.array(rKr)[5:-5] + 1e-6 * V_arr[0] / dt)
