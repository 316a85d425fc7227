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

Speed (issue 13): eq. (1) here is the library calls the law needs (forward kinematics with
velocities, joint Jacobians, the tcp placement, Jacobian and classical acceleration, one
LAPACK SVD) around Python-float arithmetic for the 6-vectors of ``ν`` (one numpy call on a
6-vector costs as much as the whole row in floats); the matrix products stay with BLAS on
the operands of the plain law, in the same memory layout; the reference is stacked once per
reference (:meth:`step_row`'s row). The arithmetic is the same, operation by operation, as
the plain transcription kept in ``tests/reference_law.py`` (tested equal to 1e-12; over the
recorded door run the torques are bit-identical). The controller's tracking tick runs the
same operations fused with the tracker's (:mod:`flexauto.control.fused_tick`).

The start-up IK (the branches of the first pose) is the one IK core,
:class:`~flexauto.assembly.ik.PoseIK`, on the CLIK's guarded limits: :attr:`Clik.ik`.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import gt as _gt
from operator import lt as _lt
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg.lapack import dgesdd as _gesdd  # numpy's svd wrapper costs twice the SVD

from flexauto.assembly.ik import PoseIK
from flexauto.assembly.limit_margin import CLIK_MARGIN
from flexauto.assembly.limit_margin import limit_margin as margin_rule
from flexauto.control.gains import Gains
from flexauto.control.jacobian import six_by_nv
from flexauto.control.model import ControlModel
from flexauto.geometry import SE3, orientation_error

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


_max = np.maximum.reduce  # the ufunc reduction itself (ndarray.max adds a Python wrapper)


def svd_work(m: int, n: int) -> int:
    """The work size scipy's ``dgesdd`` wrapper takes by default for an (m, n) matrix with
    U and Vᵀ (``4 k² + max(m, n) + 9 k``, ``k = min(m, n)``). Given explicitly, the call is
    the default one with every argument positional (no keyword parsing per call), and the
    general path and the fused tick ask LAPACK the same whatever scipy's default."""
    k = min(m, n)
    return 4 * k * k + max(m, n) + 9 * k


# the library calls of one tick, bound once
_fk = pin.forwardKinematics
_joint_jacobians = pin.computeJointJacobians
_frame_placement = pin.updateFramePlacement
_frame_jacobian = pin.getFrameJacobian
_classical_acc = pin.getFrameClassicalAcceleration
_xyz_quat = pin.SE3ToXYZQUAT  # [p; x, y, z, w]: Eigen's quaternion of the rotation
_LWA = pin.LOCAL_WORLD_ALIGNED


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
        limit_margin: Margin kept from position limits, per joint or one for all [rad] or
            [m] (default: :func:`~flexauto.assembly.limit_margin.limit_margin` with
            :data:`~flexauto.assembly.limit_margin.CLIK_MARGIN`: 0.02 rad on every revolute
            joint of a range over 0.4 rad, 5 % of a shorter range or stroke).  # (n,)

    Attributes:
        ik: The start-up IK (the one IK core) within the guarded limits.
        margin: The margin kept from each arm joint's limits [rad] or [m].  # (n,)
    """

    def __init__(
        self,
        arm: ControlModel,
        gains: Gains,
        free_tool_axis: bool | None = None,
        limit_margin: float | npt.ArrayLike | None = None,
    ) -> None:
        self.arm = arm
        self.gains = gains
        self.free_tool_axis = arm.n < 6 if free_tool_axis is None else bool(free_tool_axis)
        idx = arm.arm
        if limit_margin is None:
            limit_margin = margin_rule(arm.lower[idx], arm.upper[idx], *CLIK_MARGIN)
        limit_margin = np.broadcast_to(np.asarray(limit_margin, dtype=float), (arm.n,))
        self.margin = limit_margin  # (n,)
        self.ik = PoseIK(arm, self.free_tool_axis, 100, limit_margin, give_up=False)
        self._model = arm.model
        self._data = arm.model.createData()
        self._fid = arm.robot.tcp_frame
        # pinocchio's frame Jacobian as (6, nv) also when nv = 1 (its binding gives (6,))
        self._frame_jacobian = six_by_nv(_frame_jacobian, arm.nv)
        self._q = arm.q_tool_nominal.copy()
        self._v = np.zeros(arm.nv)
        self._zero = np.zeros(arm.nv)
        contiguous = bool(np.all(np.diff(idx) == 1))
        self._cols: slice | np.ndarray = slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx
        # views of the arm columns of the kinematics' inputs (None: the columns are no slice)
        self._qc = self._q[self._cols] if contiguous else None
        self._vc = self._v[self._cols] if contiguous else None
        self._lo = arm.lower[idx] + limit_margin
        self._hi = arm.upper[idx] - limit_margin
        self._vmax = arm.velocity[idx]
        self._vmax_f = self._vmax.tolist()
        self._lo_f, self._hi_f = self._lo.tolist(), self._hi.tolist()
        self._dt, self._dtv = 0.0, np.zeros(arm.n)  # the step's dt, as a vector

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm position limits the guarded step keeps to (module limits minus the margin)."""
        return self._lo, self._hi

    def _forward(self, q: np.ndarray, qd: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
        """Kinematics at arm ``q, q̇``: the tcp placement and its Jacobian (world-aligned)."""
        m, d, fid = self._model, self._data, self._fid
        self._q[self._cols] = q
        self._v[self._cols] = qd
        pin.forwardKinematics(m, d, self._q, self._v, self._zero)
        pin.computeJointJacobians(m, d)
        M = pin.updateFramePlacement(m, d, fid)
        # a copy of the arm columns (not a strided view): BLAS then sums J q̇ and the SVD
        # sees J exactly as the law always has, bit for bit
        J = self._frame_jacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:, self.arm.arm]
        return M, J

    def kinematics(
        self, q: npt.ArrayLike, qd: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tcp position [m], quaternion, Jacobian (6, n) and ``J̇ q̇`` (6,) at arm ``q, q̇``."""
        M, J = self._forward(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        acc = pin.getFrameClassicalAcceleration(
            self._model, self._data, self._fid, pin.LOCAL_WORLD_ALIGNED
        )
        x, y, z, w = pin.Quaternion(M.rotation).coeffs().tolist()
        return np.array(M.translation), np.array([w, x, y, z]), J, acc.vector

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
        qdd, smin, err = self._acceleration(
            state.q,
            state.qd,
            np.asarray(p_r, dtype=float),
            np.concatenate([a_r, wd_r]),
            np.concatenate([v_r, w_r]),
            np.asarray(quat_r, dtype=float),
        )
        return qdd, smin, err

    def _acceleration(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        p_r: np.ndarray,
        acc_r: np.ndarray,
        vel_r: np.ndarray,
        quat_r: np.ndarray,
    ) -> tuple[np.ndarray, float, np.ndarray]:
        """Eq. (1) with the reference stacked: ``acc_r = [p̈_r; ω̇_r]``, ``vel_r = [ṗ_r; ω_r]``"""
        row = p_r.tolist() + acc_r.tolist() + vel_r.tolist() + quat_r.tolist()
        qdd, smin, err = self._eq1(q, qd, row)
        return qdd, smin, np.array(err)

    def _eq1(
        self, q: np.ndarray | list[float], qd: np.ndarray | list[float], ref: Sequence[float]
    ) -> tuple[np.ndarray, float, tuple[float, ...]]:
        """Eq. (1) at arm ``q, q̇`` (float arrays or lists) for the reference given as one row
        of 19 floats ``[p_r (3); p̈_r, ω̇_r (6); ṗ_r, ω_r (6); quat_r (4)]``:
        ``(q̈_d (n,), σ_min, the task error [p_r − p; e_o] as 6 floats)``.

        The 6-vectors of ``ν`` are Python floats (one numpy call on a 6-vector costs as much
        as the whole row in floats); the matrix products and the SVD stay with BLAS/LAPACK
        on the same operands as always, so every operation is the one of the plain law.
        """
        g = self.gains
        m, d, fid = self._model, self._data, self._fid
        qc, vc = self._qc, self._vc
        if qc is None or vc is None:
            self._q[self._cols] = q
            self._v[self._cols] = qd
        else:  # the arm columns are one slice: write through views
            qc[...] = q
            vc[...] = qd
        _fk(m, d, self._q, self._v, self._zero)
        _joint_jacobians(m, d)
        px_, py_, pz_, x, y, z, w = _xyz_quat(_frame_placement(m, d, fid)).tolist()
        # the arm columns in the layout the column index gives (Fortran order): BLAS then
        # sums J q̇ and the SVD sees J exactly as the law always has, bit for bit
        J = np.asfortranarray(self._frame_jacobian(m, d, fid, _LWA)[:, self._cols])
        j0, j1, j2, j3, j4, j5 = _classical_acc(m, d, fid, _LWA).vector.tolist()
        px, py, pz, a0, a1, a2, a3, a4, a5, v0, v1, v2, v3, v4, v5, rw, rx, ry, rz = ref
        if rw * w + rx * x + ry * y + rz * z < 0.0:  # the shorter rotation
            rw, rx, ry, rz = -rw, -rx, -ry, -rz
        e0, e1, e2 = px - px_, py - py_, pz - pz_
        # e_o = η_fk ε_r − η_r ε_fk − ε_r × ε_fk
        e3 = w * rx - rw * x - (ry * z - rz * y)
        e4 = w * ry - rw * y - (rz * x - rx * z)
        e5 = w * rz - rw * z - (rx * y - ry * x)
        # q̇_d as an array (n,): the one given, else the view just written, else a new one
        vq = qd if isinstance(qd, np.ndarray) else vc if vc is not None else np.array(qd)
        t0, t1, t2, t3, t4, t5 = J.dot(vq).tolist()  # the tcp twist J q̇_d
        kv, kw, kp, ko = g.kv, g.kw, g.kp, g.ko
        # ν − J̇ q̇_d, row by row
        rhs = [
            a0 + kv * (v0 - t0) + kp * e0 - j0,
            a1 + kv * (v1 - t1) + kp * e1 - j1,
            a2 + kv * (v2 - t2) + kp * e2 - j2,
            a3 + kw * (v3 - t3) + ko * e3 - j3,
            a4 + kw * (v4 - t4) + ko * e4 - j4,
            a5 + kw * (v5 - t5) + ko * e5 - j5,
        ]
        err = (e0, e1, e2, e3, e4, e5)
        if self.free_tool_axis:
            zax = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
            basis = np.linalg.svd(np.eye(3) - np.outer(zax, zax))[0][:, :2]  # (3, 2)
            P = np.zeros((5, 6))
            P[:3, :3] = np.eye(3)
            P[3:, 3:] = basis.T
            J, b = P @ J, P @ np.array(rhs)
        else:
            b = np.array(rhs)
        square = J.shape[0] >= J.shape[1]  # no null space: J is not needed after the SVD,
        # so LAPACK may work in it (it is our Fortran-ordered copy; same result, no copy)
        U, s, Vt, info = _gesdd(J, 1, 0, svd_work(*J.shape), int(square))
        if info != 0:  # LAPACK did not converge (never seen on finite input): numpy's path
            J = np.array(self._frame_jacobian(m, d, fid, _LWA)[:, self._cols], order="F")
            if self.free_tool_axis:
                J = P @ J
            U, s, Vt = np.linalg.svd(J, full_matrices=False)
        sv = s.tolist()
        smin = sv[-1]
        sigma0 = g.dls_sigma
        lam2 = 0.0 if smin >= sigma0 else (1.0 - (smin / sigma0) ** 2) * g.dls_lambda**2
        # J⁺ = V diag(σ / (σ² + λ²)) Uᵀ  (n, m)
        Jinv = (Vt.T * np.array([si / (si * si + lam2) for si in sv])).dot(U.T)
        qdd = Jinv.dot(b)
        if not square:
            qdd -= g.kappa * (vq - Jinv.dot(J.dot(vq)))
        return qdd, smin, err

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
        return self.step_stacked(
            state,
            dt,
            np.asarray(p_r, dtype=float),
            np.concatenate([a_r, wd_r]),
            np.concatenate([v_r, w_r]),
            np.asarray(quat_r, dtype=float),
            guard,
        )

    def step_stacked(
        self,
        state: ClikState,
        dt: float,
        p_r: np.ndarray,
        acc_r: np.ndarray,
        vel_r: np.ndarray,
        quat_r: np.ndarray,
        guard: bool = True,
    ) -> ClikState:
        """:meth:`step` with the reference stacked: ``acc_r = [p̈_r; ω̇_r]`` (6,),
        ``vel_r = [ṗ_r; ω_r]`` (6,) (what the controller keeps per reference tick)."""
        row = p_r.tolist() + acc_r.tolist() + vel_r.tolist() + quat_r.tolist()
        qdd, smin, _ = self._eq1(state.q, state.qd, row)
        return self._integrate(state.q, state.qd, qdd, smin, dt, guard)

    def _integrate(
        self,
        q0: np.ndarray,
        qd0: np.ndarray,
        qdd: np.ndarray,
        smin: float,
        dt: float,
        guard: bool = True,
    ) -> ClikState:
        """Semi-implicit Euler from ``q0, q̇0`` with ``q̈_d``, the limits guarded."""
        if dt != self._dt:  # dt as a vector: array × array skips numpy's scalar conversion
            self._dt, self._dtv = dt, np.full(self.arm.n, dt)
        dtv = self._dtv
        qd = qd0 + dtv * qdd
        if not guard:
            return ClikState(q0 + dtv * qd, qd, qdd, smin, False)
        limited = False
        # the tests on floats, exactly where clip changes a value
        if any(map(_gt, map(abs, qd.tolist()), self._vmax_f)):  # |q̇| > v_max anywhere
            qd = qd.clip(-self._vmax, self._vmax)
            limited = True
        q = q0 + dtv * qd
        q_f = q.tolist()
        if any(map(_lt, q_f, self._lo_f)) or any(map(_gt, q_f, self._hi_f)):
            clipped = q.clip(self._lo, self._hi)
            qd = np.where(clipped != q, 0.0, qd)
            q, limited = clipped, True
        return ClikState(q, qd, (qd - qd0) / dtv, smin, limited)

    def step_row(
        self, q0: np.ndarray, qd0: np.ndarray, dt: float, ref: Sequence[float], guard: bool = True
    ) -> ClikState:
        """:meth:`step_stacked` with the reference as the 19 floats of :meth:`_eq1` (the
        controller keeps one such row per reference tick; the planner's dry run, unguarded,
        one per dry-run step)."""
        qdd, smin, _ = self._eq1(q0, qd0, ref)
        return self._integrate(q0, qd0, qdd, smin, dt, guard)

    def pose_ik(
        self, q0: npt.ArrayLike, p_r: npt.ArrayLike, quat_r: npt.ArrayLike, iterations: int = 100
    ) -> tuple[np.ndarray, float]:
        """The start-up IK at one pose, from ``q0`` [rad], by the one IK core (:attr:`ik`,
        within the guarded limits, to ``ik_tolerance``). Returns ``(q, task_error)``."""
        tol = self.gains.ik_tolerance
        target = SE3.from_pos_quat(p_r, quat_r)
        res = self.ik.solve(target, q0, None, iterations, tol, 2.0 * tol)  # |e_o| ≈ θ/2
        return res.q, self.task_error(res.q, p_r, quat_r)

    def task_error(self, q: npt.ArrayLike, p_r: npt.ArrayLike, quat_r: npt.ArrayLike) -> float:
        """Norm of ``[p_r − p_fk; e_o]`` at arm ``q`` (tool axis part dropped if free)."""
        p, quat, _, _ = self.kinematics(q, np.zeros(self.arm.n))
        e_o = orientation_error(quat_r, quat)
        if self.free_tool_axis:
            z = self._tool_axis(quat)
            e_o = e_o - (e_o @ z) * z
        return float(np.linalg.norm(np.concatenate([np.asarray(p_r) - p, e_o])))
