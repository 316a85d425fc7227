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
        self._qdd_a = np.zeros(arm.nv)  # tool entries stay 0
        self._qn = arm.q_tool_nominal.copy()  # the tcp Jacobian's configuration
        idx = arm.arm
        contiguous = bool(np.all(np.diff(idx) == 1))
        self._cols: slice | np.ndarray = slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx
        # the same, as floats for the fused tick (K_V is one gain for every joint)
        self._k_v = float(gains.k_v)
        self._K_f = self.K.tolist()
        self._limit_f = self.limit.tolist()

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        wrench: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The law on float arrays (no conversions): ``(tau, tau_raw, r)``, each (n,).

        Args as :meth:`__call__`. ``M`` comes from pinocchio's ``crba`` binding, which
        returns the full symmetric matrix (the test against ``tests/reference_law.py``
        checks it over a recorded run).
        """
        c, K_V = self._cols, self.K_V
        e = q_d - q[c]
        ed = qd_d - qd[c]
        r = ed + K_V * e
        qd_a, qdd_a = self._qd_a, self._qdd_a
        qd_a[:] = qd
        qd_a[c] = qd_d + K_V * e
        qdd_a[c] = qdd_d + K_V * ed
        tau = self.ne.tau_fast(q, qd, qd_a, qdd_a)[c] + self.K * r
        if wrench is not None:
            tau += self._jacobian(q).T @ wrench
        sat = np.minimum(np.maximum(tau, -self.limit), self.limit)  # (n,)
        return sat, tau, r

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
        sat, tau, r = self.torque(
            np.asarray(q, dtype=float),
            np.asarray(qd, dtype=float),
            np.asarray(q_d, dtype=float),
            np.asarray(qd_d, dtype=float),
            np.asarray(qdd_d, dtype=float),
            None if wrench is None else np.asarray(wrench, dtype=float),
        )
        return TrackerOutput(sat, tau, r, bool((sat != tau).any()))

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        """Tcp Jacobian (world-aligned, arm columns) at the measured arm joints, tool nominal."""
        qn, c = self._qn, self._cols
        qn[c] = q[c]
        m, fid = self.arm.model, self.arm.robot.tcp_frame
        J = pin.computeFrameJacobian(m, self._data, qn, fid, pin.LOCAL_WORLD_ALIGNED)
        # a copy in the layout the column index gives (Fortran order): BLAS then sums as it
        # always has, bit for bit
        return np.array(J[:, c], order="F")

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
