"""The time-scaling problem of one candidate's joint path (toppra).

The path (the arm's IK waypoints, the gripper's fingers as coordinates after them, holds cut
out and unmoving coordinates held), its spline over the path parameter, the velocity,
acceleration and torque constraints toppra solves under, and the sampled trajectory
(:class:`PathProblem`; :class:`~flexauto.synthesis.timing.TimeScalingStage` solves it, the
module docstring of :mod:`flexauto.synthesis.timing` says how).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from flexauto.assembly.arm import VELOCITY_FRACTION
from flexauto.synthesis._toppra import toppra  # toppra, without matplotlib's 0.3 s import
from flexauto.synthesis.candidate import CandidateArm
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing_limits import enforced_limits, joint_torques, moving_sign

__all__ = ["GRID_POINTS", "STILL", "PathProblem", "finger_path", "pad_arm", "still_path"]

# Grid points, uniform in s. PITFALLS suggests about 100 for seidel; the constraints hold at the
# grid points only, and on the door path 400 points leave violations between them that cost 19 %
# of the limits (margin 0.81), 800 points 9 % (margin 0.91, 7 % shorter trajectories) for about
# twice the solve time (0.7 s of CPU for three candidates). Every result is checked afterwards.
GRID_POINTS = 800


# A waypoint step that moves no arm joint or finger more than this [rad, m] is a hold (cut out
# of the path, see still_path); a coordinate that moves no more over the whole path is held fixed.
# Holds and the unmoving joints' IK noise are ~1e-13..1e-8 rad; the shipped scenes' smallest
# waypoint step moves 2e-4 rad (pick-and-place), 1e-3 rad (door).
STILL = 1e-6
_ROUNDING = 1e-12  # a coordinate spanning no more is at rest already (seidel's zero: 1e-10)


class PathProblem:
    """The scaling problem of one candidate (its spline and dynamics callbacks)."""

    def __init__(
        self, arm: CandidateArm, task: SynthesisTask, q_path: np.ndarray, blend: float,
        velocity: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        self.arm, self.task = arm, task
        self.velocity = arm.velocity if velocity is None else velocity  # (n,) [rad/s, m/s]
        dt = np.diff(task.t[task.waypoint_indices])
        # the gripper's fingers ride along as path coordinates after the arm's (see finger_path)
        self.fingers, fingers = finger_path(arm, task)
        qa = q_path[:, arm.arm]
        cols = qa if fingers is None else np.column_stack([qa, fingers[task.waypoint_indices]])
        cols, still = still_path(cols)  # (W, n + g), (W - 1,): see still_path
        qa = cols[:, : arm.n]
        length = np.linalg.norm(np.diff(qa, axis=0), axis=1)
        step = length + blend * dt if blend > 0 else dt
        d = np.concatenate([[0.0], np.cumsum(np.where(still, 0.0, step))])
        keep = np.concatenate([[True], np.diff(d) > 1e-7])
        self.ss = d[keep]
        self.steps = task.waypoint_indices[keep]
        # path position -> task step and time: through every waypoint where a hold was cut
        # out (the task's time jumps over it at its path position), else the spline's knots
        self.knots = (d, task.waypoint_indices) if still.any() else (self.ss, self.steps)
        self.path = toppra.SplineInterpolator(self.ss, cols[keep], bc_type="clamped")
        self.length = float(self.ss[-1])
        # Uniform in s: the constraints hold at the grid points only, so the grid must be
        # fine enough for sharp turns of the joint path near its stops (checked afterwards).
        self.grid = np.linspace(0.0, self.length, GRID_POINTS + 1)
        self.model, self.data = arm.robot.model, arm.robot.model.createData()
        self.viscous = arm.robot.viscous[arm.arm]
        self.coulomb = arm.robot.coulomb[arm.arm]
        self.sd_prev: tuple[np.ndarray, np.ndarray] | None = None
        self._custom_cache: tuple[dict[float, int], np.ndarray, np.ndarray] | None = None
        self._rnea: dict[bytes, np.ndarray] = {}  # see inv_dyn

    def arm_path(self, s: Any, order: int = 0) -> np.ndarray:
        """The arm joints' path (or its ``order``-th derivative) at ``s``.  # (..., n)"""
        return self.path(s, order)[..., : self.arm.n]

    def step_at(self, s: np.ndarray) -> np.ndarray:
        """Task step nearest to path positions ``s``."""
        ss, steps = self.knots  # (K,) non-decreasing: a cut hold's waypoints share one s
        i = np.clip(np.searchsorted(ss, s), 1, len(ss) - 1)
        left = np.abs(s - ss[i - 1]) <= np.abs(ss[i] - s)
        return np.where(left, steps[i - 1], steps[i])

    def inv_dyn(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Arm joint torques of ``(q, q', q'')`` [N m]; toppra asks for the same three at
        every grid point on every solve (two per margin attempt), so each is computed once
        per path (``pin.rnea`` is a pure function of them: the same values).  # (n,)"""
        n = self.arm.n  # toppra passes the fingers' coordinates too: they take no torque here
        q, qd, qdd = q[:n], qd[:n], qdd[:n]
        key = b"".join(np.ascontiguousarray(x, dtype=float).tobytes() for x in (q, qd, qdd))
        tau = self._rnea.get(key)
        if tau is None:
            arm = self.arm
            full = pin.rnea(self.model, self.data, arm.full(q), pad_arm(arm, qd), pad_arm(arm, qdd))
            tau = self._rnea[key] = np.array(full[arm.arm])
        return tau.copy()

    def _custom_table(self) -> tuple[dict[float, int], np.ndarray, np.ndarray]:
        """The ``ṡ``-independent part of :meth:`custom` at every grid point, computed once
        per path (toppra asks for it at the grid points, each solve again).  # (G, n)"""
        if self._custom_cache is None:
            grid = self.grid
            q_all, qs_all = self.arm_path(grid), self.arm_path(grid, 1)  # (G, n) each
            base = np.array([self._custom_base(q_all[i], qs_all[i], float(s))
                             for i, s in enumerate(grid)])  # fmt: skip
            self._custom_cache = ({float(s): i for i, s in enumerate(grid)}, base, qs_all)
        return self._custom_cache

    def _custom_base(self, q_arm: np.ndarray, qs: np.ndarray, s: float) -> np.ndarray:
        """Dry friction and the task wrench at path position ``s`` (``q``, ``q'`` given)."""
        arm = self.arm
        q = arm.full(q_arm)
        J = pin.computeFrameJacobian(self.model, self.data, q, arm.robot.tcp_frame,
                                     pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)  # fmt: skip
        F = self.task.world_wrench(int(self.step_at(np.array([s]))[0]),
                                   self.data.oMf[arm.robot.tcp_frame].rotation)  # fmt: skip
        return self.coulomb * moving_sign(qs) + (J.T @ F)[arm.arm]

    def custom(self, path: Any, s: float) -> np.ndarray:
        index, base, qs_all = self._custom_table()
        i = index.get(float(s))
        if i is None:  # not a grid point (toppra asks at grid points only)
            n = self.arm.n
            qs = path(s, 1)[:n]
            c = self._custom_base(path(s)[:n], qs, s)
        else:
            c, qs = base[i], qs_all[i]
        if self.sd_prev is not None:
            c = c + self.viscous * qs * np.interp(s, *self.sd_prev)
        return c

    def solve(self, margin: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Grid points and ``ṡ`` at them, or None when infeasible."""
        arm = self.arm
        v, a, t = (margin * x for x in enforced_limits(arm, self.velocity))
        if self.fingers is not None:  # the fingers' own speed and acceleration limits
            v = np.concatenate([v, margin * VELOCITY_FRACTION * self.fingers[0]])
            a = np.concatenate([a, margin * self.fingers[1]])
        n = arm.n
        F_lin = np.vstack([np.eye(n), -np.eye(n)])  # constant: built once, not per grid point
        g_lin = np.concatenate([t, t])
        cons = [
            toppra.constraint.JointVelocityConstraint(np.column_stack([-v, v])),
            toppra.constraint.JointAccelerationConstraint(np.column_stack([-a, a])),
            toppra.constraint.SecondOrderConstraint(
                self.inv_dyn, lambda q: F_lin, lambda q: g_lin, v.size, custom_term=self.custom,
                discretization_scheme=toppra.constraint.DiscretizationType.Interpolation,
            ),
        ]  # fmt: skip
        grid = self.grid
        algo = toppra.algorithm.TOPPRA(cons, self.path, gridpoints=grid, solver_wrapper="seidel")
        if algo.compute_trajectory(0.0, 0.0) is None:
            return None
        pd = algo.problem_data
        return np.asarray(pd.gridpoints, dtype=float), np.maximum(np.asarray(pd.sd_vec), 0.0)

    def sample(self, grid: np.ndarray, sd: np.ndarray, dt: float) -> dict[str, np.ndarray]:
        """Sample the constant-path-acceleration parameterisation every ``dt`` [s]."""
        ds = np.diff(grid)
        seg_t = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
        t_grid = np.concatenate([[0.0], np.cumsum(seg_t)])
        sdd_seg = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        t = np.arange(0.0, t_grid[-1], dt)
        t = np.append(t, t_grid[-1]) if t_grid[-1] - t[-1] > 1e-9 else t
        i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(ds) - 1)
        tau = t - t_grid[i]
        s = np.minimum(grid[i] + sd[i] * tau + 0.5 * sdd_seg[i] * tau**2, self.length)
        s_dot = sd[i] + sdd_seg[i] * tau
        s_ddot = sdd_seg[i]
        p, p1, p2 = self.arm_path(s), self.arm_path(s, 1), self.arm_path(s, 2)
        steps = self.step_at(s)
        # the task's own time at each sample: the time law the run executes
        task_time = np.interp(s, self.knots[0], self.task.t[self.knots[1]])
        flags = None if self.task.grip is None else self.task.grip[steps] > 0.5
        arm = self.arm
        q = arm.full_path(p, flags)
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        qd[:, arm.arm] = p1 * s_dot[:, None]
        qdd[:, arm.arm] = p2 * (s_dot**2)[:, None] + p1 * s_ddot[:, None]
        tau_all = joint_torques(arm, self.task, q, qd, qdd, steps)
        return {"t": t, "q": q, "qd": qd, "qdd": qdd, "tau": tau_all, "s": s, "step": steps,
                "task_time": task_time}  # fmt: skip


def finger_path(
    arm: CandidateArm, task: SynthesisTask
) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray | None]:
    """The gripper's fingers as path coordinates: their velocity and acceleration limits
    ``((g,), (g,))`` and their positions along the task ``(T, g)`` (the gripper law's
    reference ``lower + grip (upper - lower)``, :class:`~flexauto.control.gripper.GripperLaw`),
    or ``(None, None)`` for a task without a grip or a tool without fingers.

    A gripper takes time to close and to open. Without its fingers in the problem, a path that
    stands still while the grip changes (the tcp held at the grasp, as a robot program waits for
    its gripper) has ``q'(s) = 0`` there and toppra finds it uncontrollable, and a path that
    barely moves there was passed as fast as its joints allowed: the ranked law's grasp then
    lasted as long as the reproduction's jitter made it. With them, the scaling moves no faster
    through a grip change than the fingers can follow."""
    m = arm.model
    idx = m.grippers[np.isfinite(m.velocity[m.grippers]) & np.isfinite(m.acceleration[m.grippers])]
    if task.grip is None or idx.size == 0:  # (fingers without limits would not bound it)
        return None, None
    g = np.clip(np.asarray(task.grip, dtype=float), 0.0, 1.0)[:, None]
    positions = m.lower[idx][None, :] + g * (m.upper[idx] - m.lower[idx])[None, :]
    return (m.velocity[idx], m.acceleration[idx]), positions


def still_path(cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The path's waypoints ``(W, c)`` (arm joints, then fingers) with every coordinate that
    moves no more than :data:`STILL` over the whole path held at its first value (one that
    moves by rounding only, ``<= 1e-12``, is left: the solver takes its rows as zero), and which
    waypoint steps ``(W - 1,)`` move no coordinate more than :data:`STILL` (a hold).

    Where the robot stands still, ``q'(s) = 0`` for every coordinate and toppra's seidel
    solver finds the path uncontrollable (at the hold's end; so it does from the rows of
    coordinates that move by their IK noise only: a torque row ``2e-10 u + 9e-11 x`` beside
    its negation gave a NaN bound). A hold is cut out of the path (no path length: the
    time-optimal law passes it in no time, as nothing there asks anything of the robot) and
    the task's time jumps over it (:meth:`PathProblem.step_at`, the samples' ``task_time``).
    A path without a hold or an unmoving coordinate is returned as it is."""
    span = cols.max(axis=0) - cols.min(axis=0)
    unmoving = (span <= STILL) & (span > _ROUNDING)  # (the door's resting joint: 2e-16)
    if unmoving.any():
        cols = np.where(unmoving[None, :], cols[:1], cols)
    return cols, np.abs(np.diff(cols, axis=0)).max(axis=1, initial=0.0) <= STILL


def pad_arm(arm: CandidateArm, x: np.ndarray) -> np.ndarray:
    out = np.zeros(arm.nq)
    out[arm.arm] = x
    return out
