"""The generated controller: start-up, CLIK and passivity-based tracking, one tick at a time.

Phases (the paper's start-up, footnote 1): ``ik`` holds the rest pose while eq. (1) runs at
the first reference pose until it converges; ``p2p`` moves in joint space from rest to that
solution (through the planner's waypoints when the direct move would collide); ``track``
runs the online CLIK on the reference and the passivity-based law on its output; after the
reference ends the last pose is held. A tripped position or velocity guard switches to
``stopped``: the arm holds where it was (no further motion commanded).

The controller only sees joint positions and velocities, so the same object drives the
MuJoCo plant or CAN drives (:class:`flexauto.backends.Plant`).

Tracking and hold ticks run the fused tick of :mod:`flexauto.control.fused_tick` (the same
operations in one pass, bit for bit) when the arm allows it, and so do the start-up move's
ticks but its last (the fused law on the move's reference); every other tick, and a tick
where a limit clips or a guard trips, runs the general path (:meth:`_step`).
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import gt as _gt
from operator import lt as _lt
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.limit_margin import GUARD_MARGIN, limit_margin
from flexauto.control.clik import Clik, ClikState
from flexauto.control.fused_tick import fused_move_tick, fused_tracking_tick
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.startup import StartupMove
from flexauto.control.tracker import GripperLaw, PassivityTracker
from flexauto.geometry import SE3, qmatrix

__all__ = ["PHASES", "Command", "Controller"]

PHASES = ("ik", "p2p", "track", "hold", "stopped")


class Command(NamedTuple):
    """One control tick's output.

    Attributes:
        tau: Torques / forces for every model joint (0 for passive ones) [N m], [N].  # (nv,)
        q_d, qd_d, qdd_d: Arm joint reference [rad], [rad/s], [rad/s²].  # (n,)
        phase: Index into :data:`PHASES`.
        ref_index: Reference tick (−1 before tracking).
        saturated: Whether a joint torque was clipped at its peak torque.
    """

    tau: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    phase: int
    ref_index: int
    saturated: bool


class Controller:
    """Generated from module data: ``Controller.from_assembly(assembly, reference)``.

    Args:
        arm: The controller's model.
        reference: The task-space reference on the control grid.
        gains: Gains (defaults documented in :class:`Gains`).
        wrench_tcp: Wrench the tool exerts on the environment, tcp axes, weighted by the
            reference's ``contact`` signal and fed forward through ``Jᵀ``.  # (6,)
        free_tool_axis: See :class:`Clik`.
        guard_margin: Largest excursion beyond a position limit before stopping [rad] or
            [m]: each joint allows ``min(guard_margin, 12.5 % of its range)`` (the cap of
            :data:`~flexauto.assembly.limit_margin.GUARD_MARGIN`; 0.05 rad on every revolute
            joint of a range over 0.4 rad, 7.5 mm beyond a 0.06 m stroke).
        guard_velocity: Stop when a speed exceeds this factor times its limit.
        ik_seed: Where the start-up IK starts (default: the measured rest pose); a
            :class:`~flexauto.control.planner.StartPlan` picks it.  # (n,)
        startup_via: Waypoints the start-up move passes between rest and the IK solution
            (the planned route around the scene, ``StartPlan.chosen.via``).  # each (n,)
    """

    def __init__(
        self,
        arm: ControlModel,
        reference: TaskReference,
        gains: Gains | None = None,
        wrench_tcp: npt.ArrayLike | None = None,
        free_tool_axis: bool | None = None,
        guard_margin: float = 0.05,
        guard_velocity: float = 1.5,
        ik_seed: npt.ArrayLike | None = None,
        startup_via: Sequence[npt.ArrayLike] = (),
    ) -> None:
        self.arm = arm
        self.reference = reference
        self.gains = gains or Gains()
        self.dt = reference.dt
        self.clik = Clik(arm, self.gains, free_tool_axis)
        self.tracker = PassivityTracker(arm, self.gains, dt=self.dt)
        self.gripper = GripperLaw(arm, self.gains)
        self.wrench_tcp = None if wrench_tcp is None else np.asarray(wrench_tcp, dtype=float)
        self._set_guards(guard_margin, guard_velocity)
        idx = arm.arm
        contiguous = bool(np.all(np.diff(idx) == 1))
        self._cols: slice | np.ndarray = slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx
        self._nv = arm.nv
        self._has_grippers = bool(arm.grippers.size)
        self._set_reference_rows()
        self.phase = 0
        self.fault = ""
        self.ik_steps = 0
        self.ik_error = float("nan")
        self.p2p: StartupMove | None = None
        self.startup_via = tuple(np.asarray(w, dtype=float) for w in startup_via)
        self.ik_max_steps = 20000
        self.ik_seed = None if ik_seed is None else np.asarray(ik_seed, dtype=float)
        self._tick = 0
        self._phase_start = 0
        self._q_rest = np.zeros(arm.n)
        self._ik = ClikState.at_rest(np.zeros(arm.n))
        self._state = self._ik  # held when stopped: rest (start-up IK failed), else the guard's
        # the tracking CLIK's state as floats (q_d, q̇_d), and its last σ_min / limit flag
        self._track_q: list[float] = [0.0] * arm.n
        self._track_qd: list[float] = [0.0] * arm.n
        self.sigma_min = float("inf")
        self.limited = False
        self._fused = fused_tracking_tick(self)  # the tracking tick's fast path, or None
        self._fused_move = fused_move_tick(self)  # the start-up move's, or None

    def _set_guards(self, margin: float, velocity: float) -> None:
        """The joint-limit and speed guards of the arm joints, as arrays and as floats."""
        arm = self.arm
        margins = limit_margin(arm.lower, arm.upper, margin, GUARD_MARGIN[1])  # (nv,)
        self._lo = arm.lower - margins
        self._hi = arm.upper + margins
        self._vmax = velocity * arm.velocity
        self._guarded = np.zeros(arm.nv, dtype=bool)
        self._guarded[arm.arm] = True
        # the guard on floats, joint by joint: index, low, high, speed (unguarded: never)
        inf = float("inf")
        self._guard_f = list(range(arm.nv))
        self._guard_limits_f = (
            np.where(self._guarded, self._lo, -inf).tolist(),
            np.where(self._guarded, self._hi, inf).tolist(),
            np.where(self._guarded, self._vmax, inf).tolist(),
        )

    def _set_reference_rows(self) -> None:
        """The reference stacked once for eq. (1), as floats per tick: [p; p̈; ω̇; ṗ; ω; quat]
        (Clik._eq1's row), held after the end at the last pose at rest; and per tick
        the wrench row fed forward, or None (no contact): one list index in the tick."""
        ref = self.reference
        rows = np.hstack([ref.p, ref.a, ref.wd, ref.v, ref.w, ref.quat])  # (K, 19)
        self._rows: list[list[float]] = rows.tolist()
        self._last = len(ref) - 1
        self._hold_row = self._rows[-1][:3] + [0.0] * 12 + self._rows[-1][15:]
        table = self._wrench_table()  # (K, 6) or None
        self._wrench_rows: list[np.ndarray | None] = (
            [None] * len(ref)
            if table is None
            else [None if row[0] != row[0] else row for row in table]  # NaN: no contact
        )

    @classmethod
    def from_assembly(
        cls,
        assembly: Assembly,
        reference: TaskReference,
        gains: Gains | None = None,
        base_pose: SE3 | None = None,
        payload_error: float = 0.0,
        friction_error: float = 0.0,
        **kwargs: object,
    ) -> Controller:
        """Generate the controller of ``assembly`` (no user step; see :class:`ControlModel`)."""
        arm = ControlModel.from_assembly(assembly, base_pose, payload_error, friction_error)
        return cls(arm, reference, gains, **kwargs)  # type: ignore[arg-type]

    @property
    def phase_name(self) -> str:
        """The current phase."""
        return PHASES[self.phase]

    def reset(self, q: npt.ArrayLike) -> None:
        """Start from the measured rest configuration ``q`` (all model joints)."""
        self._q_rest = np.asarray(q, dtype=float)[self.arm.arm].copy()
        self._ik = ClikState.at_rest(self._q_rest if self.ik_seed is None else self.ik_seed)
        self._state = ClikState.at_rest(self._q_rest)
        self.phase, self._tick, self._phase_start, self.fault = 0, 0, 0, ""
        self.ik_steps = 0

    def step(self, q: npt.ArrayLike, qd: npt.ArrayLike, ik_iterations: int = 200) -> Command:
        """One control period from measured full-model ``q`` [rad], ``q̇`` [rad/s]."""
        phase = self.phase
        if (phase == 2 or phase == 3) and self._fused is not None:  # track, hold: fast path
            k = self._tick - self._phase_start
            row, phase = (self._hold_row, 3) if k >= self._last else (self._rows[k], phase)
            out = self._fused(q, qd, k, row, phase, self._track_q, self._track_qd)  # type: ignore[arg-type]
            if out is not None:
                cmd, self._track_q, self._track_qd, self.sigma_min = out
                self.phase, self.limited = phase, False
                if self._has_grippers:
                    grip = self.reference.signal("grip", k)
                    cmd.tau[self.arm.grippers] = self.gripper(q, qd, grip)
                self._tick += 1
                return cmd
        elif phase == 1 and self._fused_move is not None:  # p2p (not its last tick): fast path
            assert self.p2p is not None
            t = (self._tick - self._phase_start + 1) * self.dt
            if t < self.p2p.duration:
                moved = self._fused_move(q, qd, *self.p2p.blend_at(t))  # type: ignore[arg-type]
                if moved is not None:
                    if self._has_grippers:
                        moved.tau[self.arm.grippers] = self.gripper(
                            q, qd, self.reference.signal("grip", 0)
                        )
                    self._tick += 1
                    return moved
        return self._step(np.asarray(q, dtype=float), np.asarray(qd, dtype=float), ik_iterations)

    def _step(self, q: np.ndarray, qd: np.ndarray, ik_iterations: int) -> Command:
        """:meth:`step` on the general path (every phase; arrays)."""
        if self._tick == 0 and self.ik_steps == 0 and self.phase == 0:
            self.reset(q)
        if self.phase < 4:
            self._check_guards(q.tolist(), qd.tolist())
        ref_index = -1
        phase = self.phase
        if phase == 2 or phase == 3:  # track, hold
            ref_index = self._tick - self._phase_start
            q_d, qd_d, qdd_d = self._track(ref_index)
        else:
            if phase == 0:  # ik
                self._advance_ik(ik_iterations)
                state = ClikState.at_rest(self._q_rest)
            elif phase == 1:  # p2p
                assert self.p2p is not None
                t = (self._tick - self._phase_start + 1) * self.dt
                state = ClikState(*self.p2p(t))
                if t >= self.p2p.duration:
                    self._enter(2)
                    self._track_q, self._track_qd = self.p2p.q1.tolist(), [0.0] * self.arm.n
            else:  # stopped: hold the configuration where the guard tripped
                state = self._state
            q_d, qd_d, qdd_d = np.array(state.q), np.array(state.qd), np.array(state.qdd)
        wrench = self._wrench_rows[min(ref_index, self._last)] if ref_index >= 0 else None
        sat, raw, _ = self.tracker.torque(q, qd, q_d, qd_d, qdd_d, wrench)
        tau = np.zeros(self._nv)
        tau[self._cols] = sat
        if self._has_grippers:
            grip = self.reference.signal("grip", max(ref_index, 0))
            tau[self.arm.grippers] = self.gripper(q, qd, grip)
        self._tick += 1
        saturated = bool((sat != raw).any())
        return Command(tau, q_d, qd_d, qdd_d, self.phase, ref_index, saturated)

    def _track(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eq. (1) at reference tick ``k``; the state handed to the tracker (ZOH-shifted),
        ``(q_d, q̇_d, q̈_d)`` (n,) each."""
        if k >= self._last:
            row = self._hold_row
            self.phase = 3
        else:
            row = self._rows[k]
        # the CLIK state is aligned with reference tick k; eq. (1) at k gives q̈_d(t_k)
        # and integrates to the state of tick k + 1. The torque is held for the whole
        # period, so the tracker gets the reference half a period ahead (ZOH delay).
        q0, qd0 = np.array(self._track_q), np.array(self._track_qd)
        new = self.clik.step_row(q0, qd0, self.dt, row)
        self._track_q, self._track_qd = new.q.tolist(), new.qd.tolist()
        self.sigma_min, self.limited = new.sigma_min, new.limited
        h = 0.5 * self.dt
        return q0 + h * qd0 + (0.5 * h * h) * new.qdd, qd0 + h * new.qdd, new.qdd

    def _enter(self, phase: int) -> None:
        self.phase = phase
        self._phase_start = self._tick + 1

    def _advance_ik(self, iterations: int) -> None:
        if self.ik_steps >= self.ik_max_steps:
            self.fault = (
                f"start-up IK did not converge in {self.ik_steps} steps (error "
                f"{self.ik_error:.2e}); plan the start with flexauto.control.plan_start"
            )
            self.phase = 4
            return
        s = self.reference.sample(0)
        z = np.zeros(3)
        tol = self.gains.ik_tolerance
        for _ in range(iterations):
            self._ik = self.clik.step(self._ik, self.dt, s.p, z, z, s.quat, z, z)
            self.ik_steps += 1
            if self.ik_steps % 10 == 0:
                self.ik_error = self.clik.task_error(self._ik.q, s.p, s.quat)
                if self.ik_error < tol and float(np.abs(self._ik.qd).max()) < 1e-4:
                    g = self.gains
                    self.p2p = StartupMove.within_limits(
                        [self._q_rest, *self.startup_via, self._ik.q],
                        self.arm.velocity[self.arm.arm],
                        self.arm.acceleration[self.arm.arm],
                        g.p2p_speed_scale,
                    )
                    self._enter(1)
                    return

    def _wrench_table(self) -> np.ndarray | None:
        """The fed-forward wrench in world axes per reference tick (NaN rows: none).  # (K, 6)"""
        if self.wrench_tcp is None or not self.gains.contact_feedforward:
            return None
        weight = self.reference.signals.get("contact")
        if weight is None:
            return None
        weight = np.asarray(weight, dtype=float)
        table = np.full((len(self.reference), 6), np.nan)
        rows = np.flatnonzero(weight != 0.0)
        # quat_to_matrix and R @ w row by row, stacked: each quaternion over its own norm
        # (the same 1-D norm), the same elementwise formula (qmatrix), the same products
        # (tests/test_control_wrench_table.py: bit for bit)
        quat = np.asarray(self.reference.quat, dtype=float)[rows]  # (m, 4)
        norms = np.array([np.linalg.norm(q) for q in quat]).reshape(-1, 1)  # (m, 1)
        R = qmatrix(quat / norms)  # (m, 3, 3)
        w = self.wrench_tcp * weight[rows, None]  # (m, 6)
        table[rows, :3] = np.matmul(R, w[:, :3, None])[..., 0]
        table[rows, 3:] = np.matmul(R, w[:, 3:, None])[..., 0]
        return table

    def _check_guards(self, q: list[float], qd: list[float]) -> None:
        """Stop when a guarded joint is beyond its limit by the margin or too fast."""
        lows, highs, vmaxs = self._guard_limits_f
        if not (
            any(map(_lt, q, lows)) or any(map(_gt, q, highs)) or any(map(_gt, map(abs, qd), vmaxs))
        ):
            return
        bad = ""  # the first joint that trips, and what
        for j, x, v, lo, hi, vmax in zip(self._guard_f, q, qd, lows, highs, vmaxs, strict=True):
            if x < lo or x > hi:
                bad = "position"
            elif abs(v) > vmax:
                bad = "velocity"
            if bad:
                names = [info.name for info in self.arm.robot.assembly.joints]
                value = x if bad == "position" else v
                self.fault = (
                    f"{bad} guard on joint {names[j]} ({value:.4f}) in phase {self.phase_name}"
                )
                self._state = ClikState.at_rest(np.array(q)[self.arm.arm])
                self.phase = 4
                return

    def __repr__(self) -> str:
        return f"Controller({self.arm!r}, phase={self.phase_name}, dt={self.dt:g} s)"
