"""The passivity-based tracking law (the tool law, :class:`GripperLaw`, is in ``gripper.py``).

``u = NE*(q, q̇, q̇_a, q̈_a) + K r`` with ``q̇_a = q̇_d + K_V (q_d − q)``,
``q̈_a = q̈_d + K_V (q̇_d − q̇)`` and ``r = (q̇_d − q̇) + K_V (q_d − q)``. With an exact
model the closed loop is ``M ṙ + C r + K r = 0``, so ``V = ½ rᵀ M r`` has
``V̇ = −rᵀ K r ≤ 0`` (``Ṁ − 2C`` skew-symmetric) and ``q → q_d`` (Slotine-Li).
Torques saturate at each joint's peak torque.

Sampled at the control period ``dt`` with the torque held, the fast (velocity) mode of that
loop is ``ė_{k+1} = (I − dt (M⁻¹K + K_V)) ė_k``: it diverges once
``g = dt (λ_max(M⁻¹K) + K_V)`` passes 2. ``K = bandwidth · diag(M)`` keeps ``g`` near 1 where
``M`` is diagonal-dominant (reflected rotor inertia: every LWA-4P arm measured has
``g <= 1.13`` at 500 Hz), but an arm without armature has a far-from-diagonal ``M`` whose
effective inertias ``1/(M⁻¹)_ii`` are a fraction of ``M_ii`` (timor's geometric-primitive
arm ``base,J2,J2,J2,J1,J2,i_30,J2,eef,pen``: ``g = 8.1``, ``ė`` × −7 per tick). With ``dt``
given, ``K`` is scaled down (all joints by one factor, its shape kept) to ``g =``
:data:`STABILITY_BUDGET` when it would exceed it; below, ``K`` is the bandwidth one, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.control.dynamics import ModifiedNewtonEuler
from flexauto.control.gains import Gains
from flexauto.control.gripper import GripperLaw
from flexauto.control.jacobian import six_by_nv
from flexauto.control.model import ControlModel
from flexauto.errors import ControlError

__all__ = ["STABILITY_BUDGET", "GripperLaw", "PassivityTracker", "TrackerOutput", "sampled_gain"]

STABILITY_BUDGET = 1.5
"""Largest ``dt (λ_max(M⁻¹K) + K_V)`` the tracker's gains are given: the ZOH bound is 2; 1.5
keeps the fast mode's pole within 0.5 and 25 % for ``M``'s change along the path."""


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
        dt: Control period [s]: ``K`` is capped by the sampled-data bound at that period
            (see the module docstring); None: no cap.

    Attributes:
        K: The gain ``K`` [N m s/rad].  # (n,)
        stability: ``dt (λ_max(M⁻¹K) + K_V)`` with the bandwidth ``K`` (NaN without ``dt``).
        capped: Whether ``K`` was scaled down to :data:`STABILITY_BUDGET`.
    """

    def __init__(
        self,
        arm: ControlModel,
        gains: Gains,
        q_rest: npt.ArrayLike | None = None,
        dt: float | None = None,
    ) -> None:
        self.arm = arm
        self.ne = ModifiedNewtonEuler(arm, gains.coulomb_smoothing)
        q0 = arm.q_tool_nominal if q_rest is None else np.asarray(q_rest, dtype=float)
        M = self.ne.mass_matrix(q0)
        self.K = gains.tracker_bandwidth * np.diag(M)[arm.arm]  # (n,)
        self.stability, self.capped = float("nan"), False
        if dt is not None:
            M_arm = M[np.ix_(arm.arm, arm.arm)]
            self.K, self.stability = sampled_gain(M_arm, self.K, gains.k_v, dt)
            self.capped = self.stability > STABILITY_BUDGET
        self.K_V = np.full(arm.n, gains.k_v)  # (n,)
        self.limit = arm.peak_torque[arm.arm]  # (n,)
        self._data = arm.model.createData()
        self._qd_a = np.zeros(arm.nv)
        self._qdd_a = np.zeros(arm.nv)  # tool entries stay 0
        self._qn = arm.q_tool_nominal.copy()  # the tcp Jacobian's configuration
        self._frame_jacobian = six_by_nv(pin.computeFrameJacobian, arm.nv)  # (6, nv)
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
        J = self._frame_jacobian(m, self._data, qn, fid, pin.LOCAL_WORLD_ALIGNED)
        # a copy in the layout the column index gives (Fortran order): BLAS then sums as it
        # always has, bit for bit
        return np.array(J[:, c], order="F")

    def lyapunov(self, q: npt.ArrayLike, r: npt.ArrayLike) -> float:
        """``V = ½ rᵀ M_arm(q) r`` [J] for the passivity check (full-model ``q``)."""
        idx = self.arm.arm
        M = self.ne.mass_matrix(q)[np.ix_(idx, idx)]
        r = np.asarray(r, dtype=float)
        return float(0.5 * r @ M @ r)


def sampled_gain(
    M: npt.ArrayLike, K: npt.ArrayLike, k_v: float, dt: float
) -> tuple[np.ndarray, float]:
    """``K`` capped by the sampled-data bound: ``(K', g)`` with ``g = dt (λ_max(M⁻¹K) + k_v)``
    for the given ``K``; ``K' = K`` (the same array) when ``g <= STABILITY_BUDGET``, else
    ``K`` scaled so that ``dt (λ_max(M⁻¹K') + k_v) = STABILITY_BUDGET``.

    Args:
        M: Arm mass matrix [kg m²] (symmetric positive definite).  # (n, n)
        K: Diagonal of the tracker's ``K`` [N m s/rad] (positive).  # (n,)
        k_v: ``K_V`` [1/s].
        dt: Control period [s].

    Raises:
        ControlError: ``dt`` is not positive, or ``k_v · dt`` alone exceeds the budget.
    """
    K = np.asarray(K, dtype=float)
    if not dt > 0:
        raise ControlError(f"control period dt={dt!r} s must be positive")
    floor = STABILITY_BUDGET / dt - k_v  # the largest λ_max(M⁻¹K) the budget leaves
    if not floor > 0:
        raise ControlError(
            f"k_v={k_v} 1/s at dt={dt} s leaves no stable tracker gain: dt·k_v must be below "
            f"{STABILITY_BUDGET}"
        )
    s = np.sqrt(K)  # λ(M⁻¹K) = λ(K^½ M⁻¹ K^½), symmetric
    lam = float(np.linalg.eigvalsh(s[:, None] * np.linalg.inv(np.asarray(M, dtype=float)) * s)[-1])
    g = dt * (lam + k_v)
    if g <= STABILITY_BUDGET:
        return K, g
    return K * (floor / lam), g
