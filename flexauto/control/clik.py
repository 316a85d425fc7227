"""Second-order closed-loop inverse kinematics (the paper's eqs. 1-2).

``q̈_d = J⁺(q_d) (ν − J̇(q_d, q̇_d) q̇_d) − κ (I − J⁺(q_d) J(q_d)) q̇_d`` with

``ν = [p̈_r + K_v (ṗ_r − J_p q̇_d) + K_p (p_r − p_fk(q_d));
      ω̇_r + K_ω (ω_r − J_ω q̇_d) + K_o e_o(q_d)]``,

``e_o = η_fk ε_r − η_r ε_fk − S(ε_r) ε_fk`` (the vector part of ``o_r ⊗ o_fk⁻¹``, world
axes). ``J`` is the tcp Jacobian in world-aligned axes; ``J̇ q̇`` is the tcp's classical
acceleration at zero joint acceleration. ``J⁺`` is the pseudo-inverse while the smallest
singular value ``σ_min ≥ σ_0`` and the damped least-squares inverse with
``λ² = (1 − (σ_min/σ_0)²) λ_max²`` below (Maciejewski-Klein variable damping), so it is
continuous at the switch. When the tool axis rotation is free (a 5-DOF task), the angular
rows are projected onto the plane normal to the tool axis.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg.lapack import dgesdd as _gesdd  # numpy's svd wrapper costs twice the SVD

from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.geometry import orientation_error

__all__ = ["Clik", "ClikState", "dls_inverse", "orientation_error"]


def dls_inverse(J: npt.ArrayLike, sigma0: float, lambda_max: float) -> tuple[np.ndarray, float]:
    """Pseudo-inverse, damped near singularities.

    Args:
        J: Task Jacobian.  # (m, n)
        sigma0: Singular value below which damping starts.
        lambda_max: Damping at ``σ_min = 0``.

    Returns:
        ``(J⁺, σ_min)``: the (damped) inverse  # (n, m)  and the smallest singular value.
    """
    U, s, Vt, info = _gesdd(np.asarray(J, dtype=float), full_matrices=0)
    if info != 0:  # LAPACK did not converge (never seen on finite input): numpy's path
        U, s, Vt = np.linalg.svd(np.asarray(J, dtype=float), full_matrices=False)
    smin = float(s[-1])
    lam2 = 0.0 if smin >= sigma0 else (1.0 - (smin / sigma0) ** 2) * lambda_max**2
    return (Vt.T * (s / (s * s + lam2))) @ U.T, smin


class ClikState(NamedTuple):
    """The CLIK's integrator state and outputs (arm joints).

    Attributes:
        q: ``q_d`` [rad].  # (n,)
        qd: ``q̇_d`` [rad/s].  # (n,)
        qdd: ``q̈_d`` [rad/s²].  # (n,)
        sigma_min: Smallest singular value of the task Jacobian at ``q_d``.
        limited: Whether a position or velocity limit clipped this step.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    sigma_min: float = np.inf
    limited: bool = False

    @classmethod
    def at_rest(cls, q: npt.ArrayLike) -> ClikState:
        """At ``q`` with zero velocity."""
        q = np.array(q, dtype=float)
        return cls(q, np.zeros_like(q), np.zeros_like(q))


class Clik:
    """The online second-order CLIK of one arm.

    Args:
        arm: The controller's model.
        gains: ``kp, kv, ko, kw, kappa, dls_sigma, dls_lambda`` are used.
        free_tool_axis: Ignore rotation about the tool (tcp z) axis (default: only when the
            arm has fewer than six joints).
        limit_margin: Margin kept from position limits [rad].
    """

    def __init__(
        self,
        arm: ControlModel,
        gains: Gains,
        free_tool_axis: bool | None = None,
        limit_margin: float = 0.02,
    ) -> None:
        self.arm = arm
        self.gains = gains
        self.free_tool_axis = arm.n < 6 if free_tool_axis is None else bool(free_tool_axis)
        self._data = arm.model.createData()
        self._q = arm.q_tool_nominal.copy()
        self._v = np.zeros(arm.nv)
        self._zero = np.zeros(arm.nv)
        idx = arm.arm
        self._lo = arm.lower[idx] + limit_margin
        self._hi = arm.upper[idx] - limit_margin
        self._vmax = arm.velocity[idx]

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm position limits the guarded step keeps to (module limits minus the margin)."""
        return self._lo, self._hi

    def kinematics(
        self, q: npt.ArrayLike, qd: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tcp position [m], quaternion, Jacobian (6, n) and ``J̇ q̇`` (6,) at arm ``q, q̇``."""
        m, d, arm = self.arm.model, self._data, self.arm.arm
        self._q[arm] = q
        self._v[arm] = qd
        pin.forwardKinematics(m, d, self._q, self._v, self._zero)
        pin.computeJointJacobians(m, d)
        pin.updateFramePlacements(m, d)
        fid = self.arm.robot.tcp_frame
        frame = pin.LOCAL_WORLD_ALIGNED
        J = pin.getFrameJacobian(m, d, fid, frame)[:, arm]
        acc = pin.getFrameClassicalAcceleration(m, d, fid, frame)
        M = d.oMf[fid]
        quat = pin.Quaternion(M.rotation)
        return (
            np.array(M.translation),
            np.array([quat.w, quat.x, quat.y, quat.z]),
            J,
            np.concatenate([acc.linear, acc.angular]),
        )

    def acceleration(
        self,
        state: ClikState,
        p_r: np.ndarray,
        v_r: np.ndarray,
        a_r: np.ndarray,
        quat_r: np.ndarray,
        w_r: np.ndarray,
        wd_r: np.ndarray,
    ) -> tuple[np.ndarray, float, np.ndarray]:
        """Eq. (1): ``q̈_d`` (n,), ``σ_min`` and the task error ``[p_r − p; e_o]`` (6,)."""
        g = self.gains
        p, quat, J, Jdqd = self.kinematics(state.q, state.qd)
        e_p = p_r - p
        e_o = orientation_error(quat_r, quat)
        twist = J @ state.qd
        nu = np.concatenate(
            [
                a_r + g.kv * (v_r - twist[:3]) + g.kp * e_p,
                wd_r + g.kw * (w_r - twist[3:]) + g.ko * e_o,
            ]
        )
        rhs = nu - Jdqd
        if self.free_tool_axis:
            z = self._tool_axis(quat)
            basis = np.linalg.svd(np.eye(3) - np.outer(z, z))[0][:, :2]  # (3, 2)
            P = np.zeros((5, 6))
            P[:3, :3] = np.eye(3)
            P[3:, 3:] = basis.T
            J, rhs = P @ J, P @ rhs
        Jinv, smin = dls_inverse(J, g.dls_sigma, g.dls_lambda)
        qdd = Jinv @ rhs
        if J.shape[0] < J.shape[1]:
            qdd -= g.kappa * (state.qd - Jinv @ (J @ state.qd))
        return qdd, smin, np.concatenate([e_p, e_o])

    @staticmethod
    def _tool_axis(quat: np.ndarray) -> np.ndarray:
        w, x, y, z = quat
        return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])

    def step(
        self,
        state: ClikState,
        dt: float,
        p_r: np.ndarray,
        v_r: np.ndarray,
        a_r: np.ndarray,
        quat_r: np.ndarray,
        w_r: np.ndarray,
        wd_r: np.ndarray,
        guard: bool = True,
    ) -> ClikState:
        """Integrate eq. (1) over ``dt`` [s] (semi-implicit Euler), guarding the limits
        (``guard=False``: unclipped, for dry runs that measure what the task needs)."""
        qdd, smin, _ = self.acceleration(state, p_r, v_r, a_r, quat_r, w_r, wd_r)
        qd = state.qd + dt * qdd
        limited = False
        if not guard:
            return ClikState(state.q + dt * qd, qd, qdd, smin, False)
        if (np.abs(qd) > self._vmax).any():
            qd = qd.clip(-self._vmax, self._vmax)
            limited = True
        q = state.q + dt * qd
        if (q < self._lo).any() or (q > self._hi).any():
            clipped = q.clip(self._lo, self._hi)
            qd = np.where(clipped != q, 0.0, qd)
            q, limited = clipped, True
        return ClikState(q, qd, (qd - state.qd) / dt, smin, limited)

    def solve_pose(
        self,
        q0: npt.ArrayLike,
        p_r: npt.ArrayLike,
        quat_r: npt.ArrayLike,
        dt: float = 0.002,
        max_steps: int = 5000,
    ) -> tuple[ClikState, int, float]:
        """Run eq. (1) at a fixed pose from rest until it converges (the start-up IK).

        Returns:
            ``(state, steps, error)``: the converged state, the steps taken and the final
            task error norm ([m] and [rad] combined).
        """
        p_r, quat_r = np.asarray(p_r, dtype=float), np.asarray(quat_r, dtype=float)
        zero = np.zeros(3)
        state = ClikState.at_rest(q0)
        err = np.inf
        for k in range(1, max_steps + 1):
            state = self.step(state, dt, p_r, zero, zero, quat_r, zero, zero)
            if k % 10 == 0:
                err = self.task_error(state.q, p_r, quat_r)
                if err < self.gains.ik_tolerance and float(np.abs(state.qd).max()) < 1e-4:
                    return ClikState.at_rest(state.q), k, err
        return ClikState.at_rest(state.q), max_steps, self.task_error(state.q, p_r, quat_r)

    def newton(
        self, q0: npt.ArrayLike, p_r: npt.ArrayLike, quat_r: npt.ArrayLike, iterations: int = 100
    ) -> tuple[np.ndarray, float]:
        """Levenberg-Marquardt IK on ``[p_r − p; e_o]`` within the position limits (adaptive
        damping: halved after a step that lowers the error, quadrupled after one that does
        not); fast seeds for the planner. Returns ``(q, error)``."""
        q = np.clip(np.array(q0, dtype=float), self._lo, self._hi)
        p_r, quat_r = np.asarray(p_r, dtype=float), np.asarray(quat_r, dtype=float)
        lam, tol = 1e-2, self.gains.ik_tolerance
        e, J = self._residual(q, p_r, quat_r)
        err = float(np.linalg.norm(e))
        for _ in range(iterations):
            if err < tol:
                break
            A = J @ J.T + lam * np.eye(J.shape[0])
            trial = np.clip(q + J.T @ np.linalg.solve(A, e), self._lo, self._hi)
            e_t, J_t = self._residual(trial, p_r, quat_r)
            err_t = float(np.linalg.norm(e_t))
            if err_t < err:
                q, e, J, err = trial, e_t, J_t, err_t
                lam = max(lam * 0.5, 1e-9)
            else:
                lam *= 4.0
                if lam > 1e4:
                    break
        return q, err

    def _residual(
        self, q: np.ndarray, p_r: np.ndarray, quat_r: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        p, quat, J, _ = self.kinematics(q, np.zeros(self.arm.n))
        e = np.concatenate([p_r - p, orientation_error(quat_r, quat)])
        if self.free_tool_axis:
            z = self._tool_axis(quat)
            P = np.eye(3) - np.outer(z, z)
            e[3:] = P @ e[3:]
            J = np.vstack([J[:3], P @ J[3:]])
        return e, J

    def task_error(self, q: npt.ArrayLike, p_r: npt.ArrayLike, quat_r: npt.ArrayLike) -> float:
        """Norm of ``[p_r − p_fk; e_o]`` at arm ``q`` (tool axis part dropped if free)."""
        p, quat, _, _ = self.kinematics(q, np.zeros(self.arm.n))
        e_o = orientation_error(quat_r, quat)
        if self.free_tool_axis:
            z = self._tool_axis(quat)
            e_o = e_o - (e_o @ z) * z
        return float(np.linalg.norm(np.concatenate([np.asarray(p_r) - p, e_o])))
