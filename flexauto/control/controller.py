"""The generated controller: start-up, CLIK and passivity-based tracking, one tick at a time.

Phases (the paper's start-up, footnote 1): ``ik`` holds the rest pose while eq. (1) runs at
the first reference pose until it converges; ``p2p`` moves in joint space from rest to that
solution (through the planner's waypoints when the direct move would collide); ``track``
runs the online CLIK on the reference and the passivity-based law on its output; after the
reference ends the last pose is held. A tripped position or velocity guard switches to
``stopped``: the arm holds where it was (no further motion commanded).

The controller only sees joint positions and velocities, so the same object drives the
MuJoCo plant or CAN drives (:class:`flexauto.backends.Plant`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.control.clik import Clik, ClikState
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.startup import StartupMove
from flexauto.control.tracker import GripperLaw, PassivityTracker
from flexauto.geometry import SE3, quat_to_matrix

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
        guard_margin: Allowed excursion beyond a position limit [rad] before stopping.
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
        self.tracker = PassivityTracker(arm, self.gains)
        self.gripper = GripperLaw(arm, self.gains)
        self.wrench_tcp = None if wrench_tcp is None else np.asarray(wrench_tcp, dtype=float)
        idx = arm.arm
        self._lo = arm.lower - guard_margin
        self._hi = arm.upper + guard_margin
        self._vmax = guard_velocity * arm.velocity
        self._guarded = np.zeros(arm.nv, dtype=bool)
        self._guarded[idx] = True
        # the guard in one comparison each: |q − mid| > half, |q̇| > vmax (unguarded: never)
        big = 1e300
        self._gmid = np.where(self._guarded, 0.5 * (self._lo + self._hi), 0.0)
        self._ghalf = np.where(self._guarded, 0.5 * (self._hi - self._lo), big)
        self._gvmax = np.where(self._guarded, self._vmax, big)
        contiguous = bool(np.all(np.diff(idx) == 1))
        self._cols: slice | np.ndarray = slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx
        # the reference stacked once for eq. (1): [p̈; ω̇], [ṗ; ω] per tick (zero when held)
        self._acc6 = np.hstack([reference.a, reference.wd])  # (K, 6)
        self._vel6 = np.hstack([reference.v, reference.w])  # (K, 6)
        self._zero6 = np.zeros(6)
        self._world_wrench = self._wrench_table()  # (K, 6) or None
        grip = reference.signals.get("grip")
        self._grip = None if grip is None else np.asarray(grip, dtype=float)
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
        self._state = self._ik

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
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if self._tick == 0 and self.ik_steps == 0 and self.phase == 0:
            self.reset(q)
        if self.phase < 4:
            self._check_guards(q, qd)
        ref_index = -1
        name = PHASES[self.phase]
        if name == "ik":
            self._advance_ik(ik_iterations)
            state = ClikState.at_rest(self._q_rest)
        elif name == "p2p":
            assert self.p2p is not None
            t = (self._tick - self._phase_start + 1) * self.dt
            state = ClikState(*self.p2p(t))
            if t >= self.p2p.duration:
                self._enter(2)
                self._state = ClikState.at_rest(self.p2p.q1)
        elif name in ("track", "hold"):
            ref_index = self._tick - self._phase_start
            state = self._track(ref_index)
        else:  # stopped: hold the configuration where the guard tripped
            state = self._state
        wrench = self._wrench(ref_index) if ref_index >= 0 else None
        tau_arm, tau_raw, _ = self.tracker.torque(q, qd, state.q, state.qd, state.qdd, wrench)
        tau = np.zeros(self.arm.nv)
        tau[self._cols] = tau_arm
        if self.arm.grippers.size:
            grip = self.reference.signal("grip", max(ref_index, 0))
            tau[self.arm.grippers] = self.gripper(q, qd, grip)
        self._tick += 1
        saturated = bool((tau_arm != tau_raw).any())
        return Command(tau, state.q, state.qd, state.qdd, self.phase, ref_index, saturated)

    def _track(self, k: int) -> ClikState:
        """Eq. (1) at reference tick ``k``; the state handed to the tracker (ZOH-shifted)."""
        ref, last = self.reference, len(self.reference) - 1
        if k >= last:
            kk, acc, vel = last, self._zero6, self._zero6
            self.phase = 3
        else:
            kk, acc, vel = k, self._acc6[k], self._vel6[k]
        # the CLIK state is aligned with reference tick k; eq. (1) at k gives q̈_d(t_k)
        # and integrates to the state of tick k + 1. The torque is held for the whole
        # period, so the tracker gets the reference half a period ahead (ZOH delay).
        old = self._state
        new = self.clik.step_stacked(old, self.dt, ref.p[kk], acc, vel, ref.quat[kk])
        h = 0.5 * self.dt
        self._state = new
        return ClikState(
            old.q + h * old.qd + 0.5 * h * h * new.qdd,
            old.qd + h * new.qdd,
            new.qdd,
            new.sigma_min,
            new.limited,
        )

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
        table = np.full((len(self.reference), 6), np.nan)
        for k in np.flatnonzero(np.asarray(weight) != 0.0):
            R = quat_to_matrix(self.reference.quat[k])
            w = self.wrench_tcp * float(weight[k])
            table[k, :3] = R @ w[:3]
            table[k, 3:] = R @ w[3:]
        return table

    def _wrench(self, k: int) -> np.ndarray | None:
        table = self._world_wrench
        if table is None:
            return None
        row = table[min(k, len(table) - 1)]
        return None if row[0] != row[0] else row  # NaN: no contact at this tick

    def _check_guards(self, q: np.ndarray, qd: np.ndarray) -> None:
        # (a > b).any() as one ufunc reduction each: the sign of a − b is exact
        if (
            np.maximum.reduce(np.abs(q - self._gmid) - self._ghalf) <= 0.0
            and np.maximum.reduce(np.abs(qd) - self._gvmax) <= 0.0
        ):
            return
        g = self._guarded
        bad_q = g & ((q < self._lo) | (q > self._hi))
        bad_v = g & (np.abs(qd) > self._vmax)
        if bad_q.any() or bad_v.any():
            names = [info.name for info in self.arm.robot.assembly.joints]
            j = int(np.flatnonzero(bad_q | bad_v)[0])
            what = "position" if bad_q[j] else "velocity"
            value = q[j] if bad_q[j] else qd[j]
            self.fault = (
                f"{what} guard on joint {names[j]} ({value:.4f}) in phase {self.phase_name}"
            )
            self._state = ClikState.at_rest(q[self.arm.arm])
            self.phase = 4

    def __repr__(self) -> str:
        return f"Controller({self.arm!r}, phase={self.phase_name}, dt={self.dt:g} s)"
