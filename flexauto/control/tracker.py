"""The passivity-based tracking law and the tool (gripper) law.

``u = NE*(q, q̇, q̇_a, q̈_a) + K r`` with ``q̇_a = q̇_d + K_V (q_d − q)``,
``q̈_a = q̈_d + K_V (q̇_d − q̇)`` and ``r = (q̇_d − q̇) + K_V (q_d − q)``. With an exact
model the closed loop is ``M ṙ + C r + K r = 0``, so ``V = ½ rᵀ M r`` has
``V̇ = −rᵀ K r ≤ 0`` (``Ṁ − 2C`` skew-symmetric) and ``q → q_d`` (Slotine-Li).
Torques saturate at each joint's peak torque.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.control.dynamics import ModifiedNewtonEuler
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel

__all__ = ["GripperLaw", "PassivityTracker", "TrackerOutput"]


class TrackerOutput(NamedTuple):
    """One evaluation of the tracking law (arm joints).

    Attributes:
        tau: Saturated torque [N m].  # (n,)
        tau_raw: Torque before saturation [N m].  # (n,)
        r: ``r`` [rad/s].  # (n,)
        saturated: Whether any joint hit its peak torque.
    """

    tau: np.ndarray
    tau_raw: np.ndarray
    r: np.ndarray
    saturated: bool


class PassivityTracker:
    """``u = NE* + K r`` on the arm joints of an assembly.

    Args:
        arm: The controller's model.
        gains: ``tracker_bandwidth``, ``k_v`` and ``coulomb_smoothing`` are used.
        q_rest: Full-model configuration at which ``K = bandwidth · diag(M)`` is taken
            (default: tool nominal, arm zero).  # (nv,)
    """

    def __init__(
        self, arm: ControlModel, gains: Gains, q_rest: npt.ArrayLike | None = None
    ) -> None:
        self.arm = arm
        self.ne = ModifiedNewtonEuler(arm, gains.coulomb_smoothing)
        q0 = arm.q_tool_nominal if q_rest is None else np.asarray(q_rest, dtype=float)
        self.K = gains.tracker_bandwidth * np.diag(self.ne.mass_matrix(q0))[arm.arm]  # (n,)
        self.K_V = np.full(arm.n, gains.k_v)  # (n,)
        self.limit = arm.peak_torque[arm.arm]  # (n,)
        self._data = arm.model.createData()
        self._qd_a = np.zeros(arm.nv)
        self._qdd_a = np.zeros(arm.nv)

    def __call__(
        self,
        q: npt.ArrayLike,
        qd: npt.ArrayLike,
        q_d: npt.ArrayLike,
        qd_d: npt.ArrayLike,
        qdd_d: npt.ArrayLike,
        wrench: npt.ArrayLike | None = None,
    ) -> TrackerOutput:
        """The torque for measured full-model ``q, q̇`` and arm references ``q_d, q̇_d, q̈_d``.

        Args:
            q: Measured positions, all model joints [rad], [m].  # (nv,)
            qd: Measured velocities [rad/s].  # (nv,)
            q_d, qd_d, qdd_d: Arm references.  # (n,)
            wrench: Expected wrench the tool exerts on the environment, world axes
                ``[f (N); τ (N m)]`` at the tcp; ``Jᵀ wrench`` is added.  # (6,)
        """
        idx = self.arm.arm
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        e = np.asarray(q_d, dtype=float) - q[idx]
        ed = np.asarray(qd_d, dtype=float) - qd[idx]
        r = ed + self.K_V * e
        qd_a, qdd_a = self._qd_a, self._qdd_a
        qd_a[:] = qd
        qd_a[idx] = np.asarray(qd_d, dtype=float) + self.K_V * e
        qdd_a[:] = 0.0
        qdd_a[idx] = np.asarray(qdd_d, dtype=float) + self.K_V * ed
        tau = self.ne(q, qd, qd_a, qdd_a)[idx] + self.K * r
        if wrench is not None:
            tau = tau + self._jacobian(q).T @ np.asarray(wrench, dtype=float)
        sat = np.clip(tau, -self.limit, self.limit)  # (n,)
        return TrackerOutput(sat, tau, r, bool(np.any(sat != tau)))

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        m, d = self.arm.model, self._data
        qn = self.arm.full_q(q[self.arm.arm])
        J = pin.computeFrameJacobian(m, d, qn, self.arm.robot.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
        return J[:, self.arm.arm]

    def lyapunov(self, q: npt.ArrayLike, r: npt.ArrayLike) -> float:
        """``V = ½ rᵀ M_arm(q) r`` [J] for the passivity check (full-model ``q``)."""
        idx = self.arm.arm
        M = self.ne.mass_matrix(q)[np.ix_(idx, idx)]
        r = np.asarray(r, dtype=float)
        return float(0.5 * r @ M @ r)


class GripperLaw:
    """Finger slides follow the task's ``grip`` signal (0 open, 1 closed).

    A PD law towards ``lower + grip · (upper − lower)``, force-limited at ``grip_force``:
    closing on an object the fingers stall on it and squeeze with that force [N].
    """

    def __init__(self, arm: ControlModel, gains: Gains) -> None:
        self.idx = arm.grippers
        self.lower = arm.lower[self.idx]
        self.upper = arm.upper[self.idx]
        self.kp, self.kd = gains.grip_kp, gains.grip_kd
        self.limit = np.minimum(gains.grip_force, arm.peak_torque[self.idx])

    def __call__(self, q: npt.ArrayLike, qd: npt.ArrayLike, grip: float) -> np.ndarray:
        """Finger forces [N] for measured full-model ``q, q̇``.  # (g,)"""
        if self.idx.size == 0:
            return np.zeros(0)
        g = float(np.clip(grip, 0.0, 1.0))
        target = self.lower + g * (self.upper - self.lower)
        pos = np.asarray(q, dtype=float)[self.idx]
        vel = np.asarray(qd, dtype=float)[self.idx]
        return np.clip(self.kp * (target - pos) - self.kd * vel, -self.limit, self.limit)
