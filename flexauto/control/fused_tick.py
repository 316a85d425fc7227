"""The tracking tick fused into one pass (issue 13): the controller's fast path.

One control period while tracking is, in this order: eq. (1) at the CLIK state (the
library calls: forward kinematics with velocities, joint Jacobians, the tcp placement,
Jacobian and classical acceleration, one LAPACK SVD), the guarded semi-implicit Euler step,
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

The fast path covers the common case: a 6-DOF task (no free tool axis) on an arm whose
joints come first in the model. A tick where a limit would clip the Euler step, a guard
would trip or LAPACK does not converge returns ``None`` before any state is written, and
the controller runs the general path for it.

The CLIK's part (eq. (1) at the CLIK state, the Euler step, the ZOH shift: :func:`clik_step`)
reads no measurement, so a loop whose plant steps without holding Python's GIL can have it
computed for the next tick while the plant steps (:class:`~flexauto.control.ahead.ClikAhead`);
the tick then starts at the guards on the measurement. The same operations on the same
operands: the commands are the same bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesdd

if TYPE_CHECKING:
    from flexauto.control.controller import Command, Controller

__all__ = [
    "ClikStep",
    "FusedMove",
    "FusedTick",
    "clik_step",
    "fused_applies",
    "fused_move_tick",
    "fused_tracking_tick",
]

FusedTick = Callable[
    [np.ndarray, np.ndarray, int, Sequence[float], int, list[float], list[float],
     "ClikStep | None"],
    "tuple[Command, list[float], list[float], float] | None",
]  # fmt: skip
"""``tick(q, q̇, k, row, phase, q0, q̇0, ahead)``: measured full-model ``q, q̇`` (nv,),
reference tick ``k`` and its row (19 floats, :meth:`Clik._eq1`), the phase to report, the
CLIK state as n floats each, and the CLIK's step from that state if it was computed ahead
(:func:`clik_step`'s result on the same row and state; None: the tick computes it); returns
``(command, q1, q̇1, σ_min)`` (the CLIK state of tick ``k + 1``) or ``None`` (the general
path must run this tick)."""

ClikStep = tuple[
    list[float], list[float], float, list[float], list[float], list[float],
    np.ndarray, np.ndarray, np.ndarray,
]  # fmt: skip
"""The CLIK's step from its state, which needs no measurement: ``(q1, q̇1, σ_min, q_d, q̇_d,
q̈_d, q_d, q̇_d, q̈_d)``, the next CLIK state and the ZOH-shifted reference for the tracker
(n floats each), the reference again as arrays (the command's fields)."""


def fused_tracking_tick(ctl: Controller) -> FusedTick | None:
    """The fused tracking tick of ``ctl``, or ``None`` where it does not apply (a free tool
    axis, or arm joints that are not the model's first ``n``)."""
    if not fused_applies(ctl):
        return None
    return _with_torque(ctl, clik_step(ctl))


def fused_applies(ctl: Controller) -> bool:
    """Whether ``ctl``'s tracking ticks can take the fused path (no free tool axis, arm
    joints first in the model)."""
    clik, n = ctl.clik, ctl.arm.n
    return bool(
        not clik.free_tool_axis
        and np.array_equal(ctl.arm.arm, np.arange(n))
        and clik._qc is not None
    )


def clik_step(ctl: Controller, own_data: bool = False) -> Callable[..., ClikStep | None]:
    """``step(row, q0, q̇0)``: eq. (1) at the CLIK state, then per joint the guarded Euler
    step and the ZOH-shifted reference; ``None`` where a limit clips or LAPACK does not
    converge. It reads no measurement, so it can run before the tick's measurement exists
    (:class:`~flexauto.control.ahead.ClikAhead`). ``own_data``: on a pinocchio ``Data`` and
    configuration buffers of its own (for another thread; the results are the same: the
    kinematics overwrite every field they read), else on the CLIK's."""
    clik, lwa = ctl.clik, pin.LOCAL_WORLD_ALIGNED
    fk, jac, place = pin.forwardKinematics, pin.computeJointJacobians, pin.updateFramePlacement
    frame_jac, frame_acc = pin.getFrameJacobian, pin.getFrameClassicalAcceleration
    xyzquat, array, gesdd = pin.SE3ToXYZQUAT, np.array, dgesdd
    m, fid, n = clik._model, clik._fid, ctl.arm.n
    d, q_full, v_full, zero = clik._data, clik._q, clik._v, clik._zero
    if own_data:
        d, q_full, v_full, zero = m.createData(), q_full.copy(), v_full.copy(), zero.copy()
    cols = slice(0, n)
    qc, vc = q_full[cols], v_full[cols]  # (the arm columns: views)
    g = clik.gains
    kv, kw, kp, ko, sigma0, lambda2 = g.kv, g.kw, g.kp, g.ko, g.dls_sigma, g.dls_lambda**2
    limits, _ = _bounds(ctl)
    dt, h = ctl.dt, 0.5 * ctl.dt  # h: the ZOH shift (torque held)
    c = 0.5 * h * h

    def step(row: Sequence[float], q0: list[float], qd0: list[float]) -> ClikStep | None:
        qc[...] = q0
        vc[...] = qd0
        fk(m, d, q_full, v_full, zero)
        jac(m, d)
        px_, py_, pz_, x, y, z, w = xyzquat(place(m, d, fid)).tolist()
        J = array(frame_jac(m, d, fid, lwa)[:, cols], order="F")  # (6, n)
        j0, j1, j2, j3, j4, j5 = frame_acc(m, d, fid, lwa).vector.tolist()  # J̇ q̇_d
        px, py, pz, a0, a1, a2, a3, a4, a5, v0, v1, v2, v3, v4, v5, rw, rx, ry, rz = row
        if rw * w + rx * x + ry * y + rz * z < 0.0:  # the shorter rotation
            rw, rx, ry, rz = -rw, -rx, -ry, -rz
        t0, t1, t2, t3, t4, t5 = J.dot(vc).tolist()  # the tcp twist J q̇_d
        b = array(  # ν − J̇ q̇_d, with e_o = η_fk ε_r − η_r ε_fk − ε_r × ε_fk
            [
                a0 + kv * (v0 - t0) + kp * (px - px_) - j0,
                a1 + kv * (v1 - t1) + kp * (py - py_) - j1,
                a2 + kv * (v2 - t2) + kp * (pz - pz_) - j2,
                a3 + kw * (v3 - t3) + ko * (w * rx - rw * x - (ry * z - rz * y)) - j3,
                a4 + kw * (v4 - t4) + ko * (w * ry - rw * y - (rz * x - rx * z)) - j4,
                a5 + kw * (v5 - t5) + ko * (w * rz - rw * z - (rx * y - ry * x)) - j5,
            ]
        )
        U, s, Vt, info = gesdd(J, 1, 0, overwrite_a=1)
        if info != 0:
            return None  # LAPACK did not converge: the general path
        smin = s.tolist()[-1]
        # q̈_d = J⁺ (ν − J̇ q̇_d), J⁺ = V diag(σ / (σ² + λ²)) Uᵀ (λ² = 0 above σ_0: σ² + 0 is σ²)
        if smin >= sigma0:
            w_s = s / (s * s)
        else:
            w_s = s / (s * s + (1.0 - (smin / sigma0) ** 2) * lambda2)
        qdd = (Vt.T * w_s).dot(U.T).dot(b).tolist()
        q1: list[float] = []
        qd1: list[float] = []
        q_d: list[float] = []
        qd_d: list[float] = []
        qdd_d: list[float] = []
        for x0, v, a, v_lo, v_hi, q_lo, q_hi in zip(q0, qd0, qdd, *limits):  # noqa: B905
            u = v + dt * a
            y1 = x0 + dt * u
            if not (v_lo <= u <= v_hi and q_lo <= y1 <= q_hi):
                return None  # a limit clips (or NaN): the general path
            a1 = (u - v) / dt
            q1.append(y1)
            qd1.append(u)
            q_d.append(x0 + h * v + c * a1)
            qd_d.append(v + h * a1)
            qdd_d.append(a1)
        return q1, qd1, smin, q_d, qd_d, qdd_d, array(q_d), array(qd_d), array(qdd_d)

    return step


def _bounds(ctl: Controller) -> tuple[tuple[list[float], ...], tuple[list[float], ...]]:
    """The CLIK's speed and position limits and the guards on the measured position and speed
    (arm joints; the others' are ±inf) as (lower, upper) pairs of n floats: ``lo <= x <= hi``
    exactly where clip leaves ``x`` as it is (and a guard does not trip)."""
    clik, n = ctl.clik, ctl.arm.n
    g_lo, g_hi, g_v = (limits[:n] for limits in ctl._guard_limits_f)
    limits = ([-v for v in clik._vmax_f], clik._vmax_f, clik._lo_f, clik._hi_f)
    return limits, (g_lo, g_hi, [-v for v in g_v], g_v)


def _with_torque(ctl: Controller, clik: Callable[..., ClikStep | None]) -> FusedTick:
    """The tick: ``clik`` (eq. (1), the Euler step, the ZOH shift) unless it was computed
    ahead, then the law on the measurement (:func:`_law`) and the command."""
    from flexauto.control.controller import Command  # (controller imports this module)

    law = _law(ctl)
    new = tuple.__new__  # Command(...) without its Python-level __new__
    wrench_rows, last = ctl._wrench_rows, ctl._last

    def tick(
        q: np.ndarray, qd: np.ndarray, k: int, row: Sequence[float], phase: int,
        q0: list[float], qd0: list[float], ahead: ClikStep | None = None,
    ) -> tuple[Command, list[float], list[float], float] | None:  # fmt: skip
        step = clik(row, q0, qd0) if ahead is None else ahead
        if step is None:
            return None
        q1, qd1, smin, q_d, qd_d, qdd_d, q_d_a, qd_d_a, qdd_d_a = step
        torque = law(q, qd, q_d, qd_d, qdd_d, wrench_rows[k if k < last else last])
        if torque is None:
            return None
        fields = (torque[0], q_d_a, qd_d_a, qdd_d_a, phase, k, torque[1])
        return new(Command, fields), q1, qd1, smin

    return tick


FusedMove = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], "Command | None"]
"""``move(q, q̇, q_d, q̇_d, q̈_d)``: the point-to-point tick's command (phase ``p2p``, no
reference tick, no wrench) for the joint reference (n,) each, or ``None`` (a guard trips:
the general path)."""


def fused_move_tick(ctl: Controller) -> FusedMove | None:
    """The start-up move's tick of ``ctl`` on the fused law (the general path's
    ``tracker.torque`` on the same reference, bit for bit), or ``None`` where the fused path
    does not apply."""
    if not fused_applies(ctl):
        return None
    from flexauto.control.controller import PHASES, Command

    law, new, p2p = _law(ctl), tuple.__new__, PHASES.index("p2p")

    def move(
        q: np.ndarray, qd: np.ndarray, q_d: np.ndarray, qd_d: np.ndarray, qdd_d: np.ndarray
    ) -> Command | None:
        torque = law(q, qd, q_d.tolist(), qd_d.tolist(), qdd_d.tolist(), None)
        if torque is None:
            return None
        return new(Command, (torque[0], q_d, qd_d, qdd_d, p2p, -1, torque[1]))

    return move


_Law = Callable[
    [np.ndarray, np.ndarray, list[float], list[float], list[float], "np.ndarray | None"],
    "tuple[np.ndarray, bool] | None",
]


def _law(ctl: Controller) -> _Law:
    """``law(q, q̇, q_d, q̇_d, q̈_d, w)``: the guards on the measured full-model ``q, q̇``
    (nv,), the tracker's ``r, q̇_a, q̈_a`` for the joint reference (n floats each), then
    ``u = NE*(q, q̇, q̇_a, q̈_a) + K r (+ Jᵀ w)``, saturated: ``(τ (nv,), saturated)``, or
    ``None`` where a guard trips."""
    tr, n, nv = ctl.tracker, ctl.arm.n, ctl.arm.nv
    lwa, fid = pin.LOCAL_WORLD_ALIGNED, ctl.clik._fid
    crba, coriolis = pin.crba, pin.computeCoriolisMatrix
    gravity, jac_at = pin.computeGeneralizedGravity, pin.computeFrameJacobian
    tanh, array, asarray, m = np.tanh, np.array, np.asarray, ctl.arm.model
    d_ne, d_jac, tool_nominal = tr.ne._data, tr._data, tr._qn[n:].tolist()
    gain, limit, k_v = tr._K_f, tr._limit_f, tr._k_v
    viscous, coulomb, smooth = tr.ne._viscous_f, tr.ne._coulomb_f, tr.ne.smoothing
    _, guards = _bounds(ctl)
    tail = [0.0] * (nv - n)  # tool entries of the torque and of q̈_a
    ndarray, f64 = np.ndarray, np.dtype(np.float64)

    def law(
        q: np.ndarray, qd: np.ndarray, q_d: list[float], qd_d: list[float],
        qdd_d: list[float], wrench: np.ndarray | None,
    ) -> tuple[np.ndarray, bool] | None:  # fmt: skip
        if q.__class__ is not ndarray or q.dtype is not f64:  # (asarray costs more)
            q = asarray(q, dtype=float)
        if qd.__class__ is not ndarray or qd.dtype is not f64:
            qd = asarray(qd, dtype=float)
        q_f, qd_f = q.tolist(), qd.tolist()
        r: list[float] = []
        qd_a: list[float] = []
        qdd_a: list[float] = []
        for xs, us, a1, xm, vm, lo, hi, gv_lo, gv_hi in zip(  # noqa: B905 (n: q_d)
            q_d, qd_d, qdd_d, q_f, qd_f, *guards
        ):
            if not (lo <= xm <= hi and gv_lo <= vm <= gv_hi):
                return None  # a guard trips (or NaN): the general path
            e = xs - xm
            ed = us - vm
            ke = k_v * e
            r.append(ed + ke)
            qd_a.append(us + ke)
            qdd_a.append(a1 + k_v * ed)
        qd_a += qd_f[n:]  # tool entries: the measured speeds
        # NE* = M q̈_a + C q̇_a + g + f(q̇_a) at the measurement (ModifiedNewtonEuler)
        M = crba(m, d_ne, q)
        C = coriolis(m, d_ne, q, qd)
        grav = gravity(m, d_ne, q).tolist()
        qd_arr = array(qd_a)
        th = tanh(qd_arr / smooth).tolist()
        mq, cq = M.dot(array(qdd_a + tail)).tolist(), C.dot(qd_arr).tolist()
        tau: list[float] = []
        saturated = False
        if wrench is None:
            for t, ct, gj, vi, va, co, tj, kj, rj, lim in zip(  # noqa: B905 (n: r)
                mq, cq, grav, viscous, qd_a, coulomb, th, gain, r, limit
            ):
                t = t + ct + gj + (vi * va + co * tj) + kj * rj
                u = lim if t > lim else -lim if t < -lim else t  # clip at ±lim
                saturated = saturated or u != t
                tau.append(u)
        else:  # + Jᵀ w, the tcp Jacobian at the measured arm joints, tool nominal
            J = jac_at(m, d_jac, array(q_f[:n] + tool_nominal), fid, lwa)
            jw = J[:, :n].T.dot(wrench).tolist()  # (numpy: a contiguous copy, then BLAS)
            for t, ct, gj, vi, va, co, tj, kj, rj, wj, lim in zip(  # noqa: B905 (n: r)
                mq, cq, grav, viscous, qd_a, coulomb, th, gain, r, jw, limit
            ):
                t = t + ct + gj + (vi * va + co * tj) + kj * rj + wj
                u = lim if t > lim else -lim if t < -lim else t
                saturated = saturated or u != t
                tau.append(u)
        return array(tau + tail), saturated

    return law
