"""The tracking tick fused into one pass (issue 13): the controller's fast path.

One control period while tracking is, in this order: eq. (1) at the CLIK state (the
library calls: forward kinematics with velocities, joint Jacobians, the tcp placement,
Jacobian and classical acceleration, one LAPACK SVD; on a redundant arm, J is 6 x n with
n > 6, also eq. (1)'s null-space damping), the guarded semi-implicit Euler step,
the half-period ZOH shift, the position and speed guards on the measurement, and the
passivity-based law ``u = NE*(q, q̇, q̇_a, q̈_a) + K r (+ Jᵀ w)`` with its saturation (CRBA,
the Coriolis matrix, gravity, the tcp Jacobian at the measured joints). The laws, their
gains and their proofs are the ones of :class:`~flexauto.control.clik.Clik`,
:class:`~flexauto.control.tracker.PassivityTracker` and
:class:`~flexauto.control.dynamics.ModifiedNewtonEuler`, which stay the readable, general
code; here the same operations run in the same order on Python floats (a numpy call on a
6-vector costs as much as the whole row in floats), the matrix products and the SVD with
BLAS/LAPACK on the same operands in the same memory layout, so the tick is bit-identical to
the general path (``tests/test_control_law_reference.py`` checks both against the plain
transcription in ``tests/reference_law.py``). The joints' vectors go through one loop as
floats, and the library functions and every constant (gains, limits, the reference's
wrench rows) are bound once, in closures, when the controller is built: like the rest of
the controller's set-up, they are not re-read if its parts are swapped afterwards.

The start-up move's ticks run the same law on the move's joint reference
(:func:`fused_move_tick`). The fast path covers the common case: a 6-DOF task (no free tool
axis) on an arm whose joints come first in the model. A tick where a limit would clip the
Euler step, a guard would trip or LAPACK does not converge returns ``None`` before any state
is written, and the controller runs the general path for it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesdd

from flexauto.control.clik import svd_work
from flexauto.control.jacobian import six_by_nv

if TYPE_CHECKING:
    from flexauto.control.controller import Command, Controller

__all__ = ["FusedMove", "FusedTick", "fused_applies", "fused_move_tick", "fused_tracking_tick"]

FusedTick = Callable[
    [np.ndarray, np.ndarray, int, Sequence[float], int, list[float], list[float]],
    "tuple[Command, list[float], list[float], float] | None",
]
"""``tick(q, q̇, k, row, phase, q0, q̇0)``: measured full-model ``q, q̇`` (nv,), reference
tick ``k`` and its row (19 floats, :meth:`Clik._eq1`), the phase to report, the CLIK state
as n floats each; returns ``(command, q1, q̇1, σ_min)`` (the CLIK state of tick ``k + 1``) or
``None`` (the general path must run this tick)."""


def fused_tracking_tick(ctl: Controller) -> FusedTick | None:
    """The fused tracking tick of ``ctl``, or ``None`` where it does not apply (a free tool
    axis, or arm joints that are not the model's first ``n``)."""
    if not fused_applies(ctl):
        return None
    return _with_torque(ctl, _reference_step(ctl))


def fused_applies(ctl: Controller) -> bool:
    """Whether ``ctl``'s tracking and start-up move ticks can take the fused path (no free
    tool axis, the arm's joints first in the model)."""
    clik, n = ctl.clik, ctl.arm.n
    return not (
        clik.free_tool_axis or not np.array_equal(ctl.arm.arm, np.arange(n)) or clik._qc is None
    )


_Step = tuple[
    list[float], list[float], float, list[float], list[float], list[float], list[float],
    list[float], list[float],
]  # fmt: skip


def _reference_step(ctl: Controller) -> Callable[..., _Step | None]:
    """Eq. (1) at the CLIK state, then per joint the guarded Euler step, the ZOH-shifted
    reference, the guards on the measurement and the tracker's ``r, q̇_a, q̈_a`` (arm
    entries); ``None`` where a limit clips, a guard trips or LAPACK does not converge."""
    clik, lwa, frame_acc = ctl.clik, pin.LOCAL_WORLD_ALIGNED, pin.getFrameClassicalAcceleration
    fk, jac, place = pin.forwardKinematics, pin.computeJointJacobians, pin.updateFramePlacement
    xyzquat, gesdd, fortran = pin.SE3ToXYZQUAT, dgesdd, np.asfortranarray
    m, d, fid, cols = clik._model, clik._data, clik._fid, slice(0, ctl.arm.n)
    frame_jac = six_by_nv(pin.getFrameJacobian, ctl.arm.nv)  # (6, nv) also when nv = 1
    q_full, v_full, zero, qc, vc = clik._q, clik._v, clik._zero, clik._qc, clik._vc
    assert qc is not None and vc is not None  # the arm columns are a slice
    g, square = clik.gains, int(ctl.arm.n <= 6)  # J is (6, n): a null space when n > 6
    lwork = svd_work(6, ctl.arm.n)  # the general path's LAPACK call, arguments positional
    kv, kw, kp, ko, sigma0, lambda2 = g.kv, g.kw, g.kp, g.ko, g.dls_sigma, g.dls_lambda**2
    k_v, dt, h = ctl.tracker._k_v, ctl.dt, 0.5 * ctl.dt  # h: the ZOH shift (torque held)
    c, bounds = 0.5 * h * h, _bounds(ctl)  # (n bounds' tuples: one zip item per joint)
    b, s2_buf, ws_buf, vw_buf, pinv_buf, qdd_buf = _operands(ctl.arm.n)
    multiply, divide = np.multiply, np.divide

    def step(
        q_f: list[float], qd_f: list[float], row: Sequence[float], q0: list[float], qd0: list[float]
    ) -> _Step | None:  # fmt: skip
        qc[...] = q0
        vc[...] = qd0
        fk(m, d, q_full, v_full, zero)
        jac(m, d)
        px_, py_, pz_, x, y, z, w = xyzquat(place(m, d, fid)).tolist()
        J = fortran(frame_jac(m, d, fid, lwa)[:, cols])  # (6, n), a Fortran-ordered copy
        j0, j1, j2, j3, j4, j5 = frame_acc(m, d, fid, lwa).vector.tolist()  # J̇ q̇_d
        px, py, pz, a0, a1, a2, a3, a4, a5, v0, v1, v2, v3, v4, v5, rw, rx, ry, rz = row
        if rw * w + rx * x + ry * y + rz * z < 0.0:  # the shorter rotation
            rw, rx, ry, rz = -rw, -rx, -ry, -rz
        t0, t1, t2, t3, t4, t5 = J.dot(vc).tolist()  # the tcp twist J q̇_d
        b[:] = (  # ν − J̇ q̇_d, with e_o = η_fk ε_r − η_r ε_fk − ε_r × ε_fk
            a0 + kv * (v0 - t0) + kp * (px - px_) - j0,
            a1 + kv * (v1 - t1) + kp * (py - py_) - j1,
            a2 + kv * (v2 - t2) + kp * (pz - pz_) - j2,
            a3 + kw * (v3 - t3) + ko * (w * rx - rw * x - (ry * z - rz * y)) - j3,
            a4 + kw * (v4 - t4) + ko * (w * ry - rw * y - (rz * x - rx * z)) - j4,
            a5 + kw * (v5 - t5) + ko * (w * rz - rw * z - (rx * y - ry * x)) - j5,
        )
        U, s, Vt, info = gesdd(J, 1, 0, lwork, square)  # (J kept for a null space)
        smin = s.tolist()[-1]
        # q̈_d = J⁺ (ν − J̇ q̇_d), J⁺ = V diag(σ / (σ² + λ²)) Uᵀ (λ² = 0 above σ_0: σ² + 0 is σ²)
        if smin >= sigma0:
            w_s = divide(s, multiply(s, s, s2_buf), ws_buf)
        else:
            w_s = s / (s * s + (1.0 - (smin / sigma0) ** 2) * lambda2)
        if square:  # (V diag(w_s)) Uᵀ b
            qdd = multiply(Vt.T, w_s, vw_buf).dot(U.T, pinv_buf).dot(b, qdd_buf).tolist()
        else:  # a redundant arm: with eq. (1)'s null-space damping
            qdd = _null_space_damped(J, b, U, Vt, w_s, qd0, g.kappa)
        out: _Step = ([], [], smin, [], [], [], [], [], [])
        q1, qd1, _, q_d, qd_d, qdd_d, r, qd_a, qdd_a = out
        for x0, v, a, xm, vm, (v_lo, v_hi, q_lo, q_hi, lo, hi, gv_lo, gv_hi) in zip(  # noqa: B905
            q0, qd0, qdd, q_f, qd_f, bounds
        ):
            u = v + dt * a
            y1 = x0 + dt * u
            if not (
                v_lo <= u <= v_hi and q_lo <= y1 <= q_hi and lo <= xm <= hi and gv_lo <= vm <= gv_hi
            ):
                return None  # a limit clips or a guard trips (or NaN): the general path
            a1 = (u - v) / dt
            q1.append(y1)
            qd1.append(u)
            xs = x0 + h * v + c * a1
            us = v + h * a1
            q_d.append(xs)
            qd_d.append(us)
            qdd_d.append(a1)
            e = xs - xm
            ed = us - vm
            ke = k_v * e
            r.append(ed + ke)
            qd_a.append(us + ke)
            qdd_a.append(a1 + k_v * ed)
        return out if info == 0 else None

    return step


def _operands(n: int) -> tuple[np.ndarray, ...]:
    """The tick's buffers, written in place each tick: ``ν − J̇ q̇_d`` (6,), and the
    ``J⁺ b`` products of an arm of ``n <= 6`` joints (the same ufuncs and BLAS calls on the
    same operands as with new arrays: only the allocations go), with k = n singular values:
    σ² (k,), σ / σ² (k,), ``V diag(σ / σ²)`` (n, k), that times Uᵀ (n, 6) and ``J⁺ b`` (n,)."""
    k = min(n, 6)
    return tuple(np.empty(shape) for shape in (6, k, k, (n, k), (n, 6), n))


def _null_space_damped(
    J: np.ndarray, b: np.ndarray, U: np.ndarray, Vt: np.ndarray, w_s: np.ndarray,
    qd0: list[float], kappa: float,
) -> list[float]:  # fmt: skip
    """``q̈_d = J⁺ b − κ (I − J⁺J) q̇_d`` with ``J⁺ = V diag(w_s) Uᵀ``: eq. (1) on a redundant
    arm (J (6, n), n > 6), the same products as :meth:`Clik._eq1`.  # (n,) floats"""
    Jinv = (Vt.T * w_s).dot(U.T)  # (n, 6)
    vq = np.array(qd0)
    return (Jinv.dot(b) - kappa * (vq - Jinv.dot(J.dot(vq)))).tolist()


def _bounds(ctl: Controller) -> list[tuple[float, ...]]:
    """Per arm joint its CLIK speed and position limits and its guards on the measured position
    and speed (the others' are ±inf), as (lower, upper) pairs of floats: ``lo <= x <= hi``
    exactly where clip leaves ``x`` as it is (and a guard does not trip). One tuple per joint
    (``v_lo, v_hi, q_lo, q_hi, x_lo, x_hi, v̇_lo, v̇_hi``): a joint loop zips one item instead
    of an iterator per bound."""
    clik, n = ctl.clik, ctl.arm.n
    g_lo, g_hi, g_v = (limits[:n] for limits in ctl._guard_limits_f)
    limits = ([-v for v in clik._vmax_f], clik._vmax_f, clik._lo_f, clik._hi_f)
    return list(zip(*limits, g_lo, g_hi, [-v for v in g_v], g_v, strict=False))  # (n each)


def _with_torque(ctl: Controller, reference: Callable[..., _Step | None]) -> FusedTick:
    """The tick: ``reference`` (eq. (1) and the joint loop), then the law (:func:`_torque`)
    and the command."""
    from flexauto.control.controller import Command  # (controller imports this module)

    torque, n = _torque(ctl), ctl.arm.n
    asarray, array, wrench_rows, last = np.asarray, np.array, ctl._wrench_rows, ctl._last
    new = tuple.__new__  # Command(...) without its Python-level __new__
    ndarray, f64 = np.ndarray, np.dtype(np.float64)

    def tick(
        q: np.ndarray, qd: np.ndarray, k: int, row: Sequence[float], phase: int,
        q0: list[float], qd0: list[float],
    ) -> tuple[Command, list[float], list[float], float] | None:  # fmt: skip
        if q.__class__ is not ndarray or q.dtype is not f64:  # (asarray costs more)
            q = asarray(q, dtype=float)
        if qd.__class__ is not ndarray or qd.dtype is not f64:
            qd = asarray(qd, dtype=float)
        q_f, qd_f = q.tolist(), qd.tolist()
        step = reference(q_f, qd_f, row, q0, qd0)
        if step is None:
            return None
        q1, qd1, smin, q_d, qd_d, qdd_d, r, qd_a, qdd_a = step
        qd_a += qd_f[n:]  # tool entries: the measured speeds
        tau, saturated = torque(q, qd, q_f, r, qd_a, qdd_a, wrench_rows[k if k < last else last])
        fields = (tau, array(q_d), array(qd_d), array(qdd_d), phase, k, saturated)
        return new(Command, fields), q1, qd1, smin

    return tick


FusedMove = Callable[
    [np.ndarray, np.ndarray, float, float, float, list[float], list[float]], "Command | None"
]
"""``move(q, q̇, h, ḣ, ḧ, q0, Δ)``: measured full-model ``q, q̇`` (nv,) and the start-up
move's reference as :meth:`StartupMove.blend_at` gives it (``q_d = q0 + h Δ``,
``q̇_d = ḣ Δ``, ``q̈_d = ḧ Δ``, n floats each); the tick's command (phase ``p2p``, no
reference tick, no wrench), or ``None`` (a guard trips: the general path)."""


def fused_move_tick(ctl: Controller) -> FusedMove | None:
    """The start-up move's tick of ``ctl``: per joint the reference (the products
    :meth:`StartupMove.__call__` computes with numpy, as floats), the guards on the
    measurement and the tracker's ``r, q̇_a, q̈_a``, then the law of the tracking tick
    (:func:`_torque`): bit for bit the general path's ``tracker.torque`` on the same
    reference. ``None`` where the fused path does not apply."""
    if not fused_applies(ctl):
        return None
    from flexauto.control.controller import PHASES, Command

    torque, n, k_v = _torque(ctl), ctl.arm.n, ctl.tracker._k_v
    guards = [bounds[4:] for bounds in _bounds(ctl)]  # each joint's 4 guard bounds
    asarray, array, new, p2p = np.asarray, np.array, tuple.__new__, PHASES.index("p2p")
    ndarray, f64 = np.ndarray, np.dtype(np.float64)

    def move(
        q: np.ndarray, qd: np.ndarray, h: float, hd: float, hdd: float, q0: list[float],
        delta: list[float],
    ) -> Command | None:  # fmt: skip
        if q.__class__ is not ndarray or q.dtype is not f64:
            q = asarray(q, dtype=float)
        if qd.__class__ is not ndarray or qd.dtype is not f64:
            qd = asarray(qd, dtype=float)
        q_f, qd_f = q.tolist(), qd.tolist()
        q_d: list[float] = []
        qd_d: list[float] = []
        qdd_d: list[float] = []
        r: list[float] = []
        qd_a: list[float] = []
        qdd_a: list[float] = []
        for x0, dx, xm, vm, (lo, hi, gv_lo, gv_hi) in zip(q0, delta, q_f, qd_f, guards):  # noqa: B905 (n: q0)
            if not (lo <= xm <= hi and gv_lo <= vm <= gv_hi):
                return None  # a guard trips (or NaN): the general path
            xs = x0 + h * dx  # the move's reference (StartupMove.__call__'s products)
            us = hd * dx
            a1 = hdd * dx
            q_d.append(xs)
            qd_d.append(us)
            qdd_d.append(a1)
            e = xs - xm  # (the tracking tick's joint loop, without its CLIK step)
            ed = us - vm
            ke = k_v * e
            r.append(ed + ke)
            qd_a.append(us + ke)
            qdd_a.append(a1 + k_v * ed)
        qd_a += qd_f[n:]  # tool entries: the measured speeds
        tau, saturated = torque(q, qd, q_f, r, qd_a, qdd_a, None)
        return new(Command, (tau, array(q_d), array(qd_d), array(qdd_d), p2p, -1, saturated))

    return move


def _torque(
    ctl: Controller,
) -> Callable[..., tuple[np.ndarray, bool]]:
    """``torque(q, q̇, q_f, r, q̇_a, q̈_a, w)``: ``u = NE*(q, q̇, q̇_a, q̈_a) + K r (+ Jᵀ w)``
    at the measured full-model ``q, q̇`` (arrays, nv; ``q_f``: q as floats), ``r`` (n floats),
    ``q̇_a`` (nv: the tool entries the measured speeds), ``q̈_a`` (n), the wrench ``w`` (6,)
    or None, saturated at the peak torques: ``(τ (nv,), whether a joint was clipped)``."""
    tr, n, nv = ctl.tracker, ctl.arm.n, ctl.arm.nv
    lwa, fid = pin.LOCAL_WORLD_ALIGNED, ctl.clik._fid
    crba, coriolis = pin.crba, pin.computeCoriolisMatrix
    gravity = pin.computeGeneralizedGravity
    jac_at = six_by_nv(pin.computeFrameJacobian, nv)  # (6, nv) also when nv = 1
    tanh, array, m = np.tanh, np.array, ctl.arm.model
    d_ne, d_jac = tr.ne._data, tr._data
    viscous, coulomb, smooth = tr.ne._viscous_f, tr.ne._coulomb_f, tr.ne.smoothing
    joint = list(zip(viscous, coulomb, tr._K_f, tr._limit_f, strict=False))  # n: per joint
    tail = [0.0] * (nv - n)  # tool entries of the torque
    # the operands of the products, written in place each tick (q̈_a's tool entries stay 0,
    # the Jacobian's configuration keeps the tool's nominal entries)
    qd_buf, th_buf, qdd_buf, q_jac = np.empty(nv), np.empty(nv), np.zeros(nv), tr._qn.copy()
    divide = np.divide
    smooth_row = np.full(nv, smooth)  # (nv,) the scale per row: the same IEEE quotients

    def torque(
        q: np.ndarray, qd: np.ndarray, q_f: list[float], r: list[float], qd_a: list[float],
        qdd_a: list[float], wrench: np.ndarray | None,
    ) -> tuple[np.ndarray, bool]:  # fmt: skip
        # NE* = M q̈_a + C q̇_a + g + f(q̇_a) at the measurement (ModifiedNewtonEuler)
        M = crba(m, d_ne, q)
        C = coriolis(m, d_ne, q, qd)
        grav = gravity(m, d_ne, q).tolist()
        qd_buf[:] = qd_a
        th = tanh(divide(qd_buf, smooth_row, th_buf), th_buf).tolist()  # (out positional: cheaper)
        qdd_buf[:n] = qdd_a
        mq, cq = M.dot(qdd_buf).tolist(), C.dot(qd_buf).tolist()
        tau: list[float] = []
        saturated = False
        if wrench is None:
            for t, ct, gj, va, tj, rj, (vi, co, kj, lim) in zip(  # noqa: B905 (n: r)
                mq, cq, grav, qd_a, th, r, joint
            ):
                t = t + ct + gj + (vi * va + co * tj) + kj * rj
                u = lim if t > lim else -lim if t < -lim else t  # clip at ±lim
                saturated = saturated or u != t
                tau.append(u)
        else:  # + Jᵀ w, the tcp Jacobian at the measured arm joints, tool nominal
            q_jac[:n] = q_f[:n]
            J = jac_at(m, d_jac, q_jac, fid, lwa)
            jw = J[:, :n].T.dot(wrench).tolist()  # (numpy: a contiguous copy, then BLAS)
            for t, ct, gj, va, tj, rj, wj, (vi, co, kj, lim) in zip(  # noqa: B905 (n: r)
                mq, cq, grav, qd_a, th, r, jw, joint
            ):
                t = t + ct + gj + (vi * va + co * tj) + kj * rj + wj
                u = lim if t > lim else -lim if t < -lim else t
                saturated = saturated or u != t
                tau.append(u)
        return array(tau + tail), saturated

    return torque
