"""Joint trajectory and time-optimal scaling (toppra).

The IK waypoints of the arm joints are parameterised by the task's own time, which is smooth
through the stops where the tool reverses; when toppra reports that parameterisation
uncontrollable (``q'(s) ~ 0`` where the task starts and ends at rest, toppra #183, #226), by
their joint-space length plus a small multiple of the task time (``ds = |dq| + 0.05 rad/s dt``).
The waypoints are splined with zero end slopes and scaled with toppra's reachability
algorithm (``seidel`` solver) under joint velocity, acceleration and torque
limits -- the limits the run enforces (:func:`enforced_limits`: the arm model's velocity and
torque fractions), so the ranked duration is the duration that runs. Torques come from the
pinocchio model (RNEA with rotor inertia), with Coulomb friction
(toppra's dry-friction term ``sign(q'(s)) τ_c``) and the task wrench ``Jᵀ F`` in the custom
term. Viscous friction does not fit the convex form (toppra #32): a first solve gives ``ṡ(s)``,
the viscous torque ``B q'(s) ṡ(s)`` is added to the custom term and the problem is solved
again. The result is sampled at ``dt`` and checked against the exact limits; on a violation
(the constraints hold at the grid points only) the limits given to toppra are tightened by the
ratio of the violation and it is solved again.

A joint whose module data give no velocity limit (``inf``: timor's default, the geometric
primitive modules' prismatic J1) is bounded through the others (the torques its motion asks of
them) where they bound it. Where nothing does -- toppra's ``ṡ`` sits at its own cap
(:data:`SD_CAP`, the path run thousands of times faster than the task) while such a joint
moves -- the time law would be a jump, so that joint is held to its own peak speed at the
task's own timing and the path is scaled again (:func:`task_speeds`; the candidate's metrics
name those joints under ``task_speed_joints``). Arms whose limits are all finite never take this
branch.

Where the path stands still (a hold: no arm joint or finger moves by more than :data:`STILL`
between waypoints, as a person's hand waits before a grasp) it carries no path length, so the
time-optimal law passes it in no time and the task's time jumps over it (``task_time``: the run
follows the same poses); a coordinate that moves by no more over the whole path (IK noise of a
joint the task does not move) is held at its value. toppra found both uncontrollable
(``q'(s) = 0``); paths without either scale as before, bit for bit (:func:`_still`).

A path that presses nearer a singularity of the controller's tcp Jacobian than
:data:`~flexauto.synthesis.singular_margin.SINGULAR_FLOOR` is refused after the scaling
(:mod:`flexauto.synthesis.singular_margin`: the run presses millimetres off the ranked path,
and there that changes the joint motion beyond the limits); the candidate's metrics keep the
smallest value met while pressing (``pressing_sigma_min``).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin

from flexauto.assembly.arm import TORQUE_FRACTION, VELOCITY_FRACTION
from flexauto.assembly.assembly import Assembly
from flexauto.synthesis._toppra import toppra  # toppra, without matplotlib's 0.3 s import
from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination, StageOutcome
from flexauto.synthesis.singular_margin import pressing_sigma, singular_failure
from flexauto.synthesis.task import SynthesisTask

__all__ = [
    "REST_SPEED",
    "TimeScalingStage",
    "enforced_limits",
    "joint_torques",
    "limit_ratio",
    "moving_sign",
]

# An infeasible scaling is a result reported per candidate; toppra's own warnings are noise here.
logging.getLogger("toppra").setLevel(logging.ERROR)

_FIRST_MARGIN = 0.97  # fraction of each limit given to toppra at first
_ATTEMPTS = 4  # solves with tightened limits before giving up
# Path parameters tried in turn: task time (0), then joint length + 0.05 rad/s x task time.
_PARAMETERS = (0.0, 0.05)
# Grid points, uniform in s. PITFALLS suggests about 100 for seidel; the constraints hold at the
# grid points only, and on the door path 400 points leave violations between them that cost 19 %
# of the limits (margin 0.81), 800 points 9 % (margin 0.91, 7 % shorter trajectories) for about
# twice the solve time (0.7 s of CPU for three candidates). Every result is checked afterwards.
GRID_POINTS = 800
# toppra's own ceiling on the path speed ṡ (its seidel solver caps ṡ² at 1e8): where the
# solution sits there, no limit of the data bounded it.
SD_CAP = 1e4


# A waypoint step that moves no arm joint or finger more than this [rad, m] is a hold (cut out
# of the path, see _still); a coordinate that moves no more over the whole path is held fixed.
# Holds and the unmoving joints' IK noise are ~1e-13..1e-8 rad; the shipped scenes' smallest
# waypoint step moves 2e-4 rad (pick-and-place), 1e-3 rad (door).
STILL = 1e-6
_ROUNDING = 1e-12  # a coordinate spanning no more is at rest already (seidel's zero: 1e-10)

# Below this speed [rad/s, m/s] (or path slope q'(s)) a joint is at rest: dry friction then
# takes its sign from nothing. Without it the rest samples at the ends, where the splines give
# q' = +-1e-31 or -0.0 by rounding, flipped the friction term by 2 tau_c between two runs whose
# IK solutions differed by 1e-13 rad (7 N m on the door best's last sample).
REST_SPEED = 1e-9


def moving_sign(v: np.ndarray) -> np.ndarray:
    """``sign(v)``, 0 where ``|v| <= REST_SPEED`` (the direction of dry friction)."""
    return np.where(np.abs(v) > REST_SPEED, np.sign(v), 0.0)


def joint_torques(
    arm: CandidateArm, task: SynthesisTask, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
    steps: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Generalised forces the joints must provide along a trajectory (pinocchio).

    ``τ = RNEA(q, q̇, q̈) − spring(q) + B q̇ + τ_c sign(q̇) + Jᵀ F`` with ``F`` the wrench the tool
    exerts at the task step of each sample (for the passive pen slide this is the spring's
    imbalance, about 0 while pressing).

    Args:
        arm: The arm model.
        task: The task (for the wrench).
        q: Positions, model order.  # (N, nq)
        qd: Velocities.  # (N, nq)
        qdd: Accelerations.  # (N, nq)
        steps: Task step of each sample.  # (N,)

    Returns:
        Torques [N m] / forces [N].  # (N, nq)
    """
    r = arm.robot
    model, data = r.model, r.data()
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        tau = pin.rnea(model, data, q[i], qd[i], qdd[i]).copy()
        J = pin.computeFrameJacobian(model, data, q[i], r.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
        J = J.reshape(6, -1)  # (6, nv): pinocchio gives (6,) when nv = 1
        F = task.world_wrench(int(steps[i]), data.oMf[r.tcp_frame].rotation)
        out[i] = tau - r.spring(q[i]) + r.viscous * qd[i] + r.coulomb * moving_sign(qd[i]) + J.T @ F
    return out


class _Problem:
    """The scaling problem of one candidate (its spline and dynamics callbacks)."""

    def __init__(
        self, arm: CandidateArm, task: SynthesisTask, q_path: np.ndarray, blend: float,
        velocity: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        self.arm, self.task = arm, task
        self.velocity = arm.velocity if velocity is None else velocity  # (n,) [rad/s, m/s]
        dt = np.diff(task.t[task.waypoint_indices])
        # the gripper's fingers ride along as path coordinates after the arm's (see _fingers)
        self.fingers, fingers = _fingers(arm, task)
        qa = q_path[:, arm.arm]
        cols = qa if fingers is None else np.column_stack([qa, fingers[task.waypoint_indices]])
        cols, still = _still(cols)  # (W, n + g), (W - 1,): see _still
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
            full = pin.rnea(self.model, self.data, arm.full(q), _pad(arm, qd), _pad(arm, qdd))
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


def _fingers(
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


def _still(cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The path's waypoints ``(W, c)`` (arm joints, then fingers) with every coordinate that
    moves no more than :data:`STILL` over the whole path held at its first value (one that
    moves by rounding only, ``<= 1e-12``, is left: the solver takes its rows as zero), and which
    waypoint steps ``(W - 1,)`` move no coordinate more than :data:`STILL` (a hold).

    Where the robot stands still, ``q'(s) = 0`` for every coordinate and toppra's seidel
    solver finds the path uncontrollable (at the hold's end; so it does from the rows of
    coordinates that move by their IK noise only: a torque row ``2e-10 u + 9e-11 x`` beside
    its negation gave a NaN bound). A hold is cut out of the path (no path length: the
    time-optimal law passes it in no time, as nothing there asks anything of the robot) and
    the task's time jumps over it (:meth:`_Problem.step_at`, the samples' ``task_time``).
    A path without a hold or an unmoving coordinate is returned as it is."""
    span = cols.max(axis=0) - cols.min(axis=0)
    unmoving = (span <= STILL) & (span > _ROUNDING)  # (the door's resting joint: 2e-16)
    if unmoving.any():
        cols = np.where(unmoving[None, :], cols[:1], cols)
    return cols, np.abs(np.diff(cols, axis=0)).max(axis=1, initial=0.0) <= STILL


def _pad(arm: CandidateArm, x: np.ndarray) -> np.ndarray:
    out = np.zeros(arm.nq)
    out[arm.arm] = x
    return out


def enforced_limits(
    arm: CandidateArm, velocity: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arm's velocity [rad/s], acceleration [rad/s^2] and torque [N m] limits as the run
    enforces them (:data:`~flexauto.assembly.arm.VELOCITY_FRACTION` of each velocity limit,
    :data:`~flexauto.assembly.arm.TORQUE_FRACTION` of each peak torque): the ranking's limits.
    ``velocity`` replaces the arm's velocity limits (see :func:`task_speeds`).  # each (n,)"""
    v = arm.velocity if velocity is None else velocity
    return (VELOCITY_FRACTION * v, arm.acceleration, TORQUE_FRACTION * arm.peak_torque)


def task_speeds(arm: CandidateArm, task: SynthesisTask, q_path: np.ndarray) -> np.ndarray:
    """Each arm joint's peak speed along the joint path at the task's own timing (the clamped
    spline through the waypoints over task time) [rad/s, m/s].  # (n,)"""
    prob = _Problem(arm, task, q_path, 0.0)
    return np.abs(prob.arm_path(prob.grid, 1)).max(axis=0) / VELOCITY_FRACTION


def _unbounded(prob: _Problem, grid: np.ndarray, sd: np.ndarray, peak: np.ndarray) -> np.ndarray:
    """Joints without a velocity limit that the scaling ``(grid, sd)`` moves, at toppra's cap
    ``SD_CAP`` (nothing of the data bounded it), faster than their peak speed ``peak`` at the
    task's own timing.  # (n,) bool"""
    at_cap = sd >= 0.999 * SD_CAP
    if not at_cap.any():
        return np.zeros(prob.arm.n, dtype=bool)
    speed = np.abs(prob.arm_path(grid[at_cap], 1)) * sd[at_cap, None]  # (m, n)
    fast = (speed > VELOCITY_FRACTION * peak[None, :]) & (speed > REST_SPEED)
    return fast.any(axis=0) & ~np.isfinite(prob.velocity)


def limit_ratio(
    arm: CandidateArm, traj: dict[str, np.ndarray], velocity: np.ndarray | None = None
) -> tuple[float, str]:
    """Largest ratio of a velocity, acceleration or arm torque to its enforced limit
    (:func:`enforced_limits`, ``velocity`` as there), and where."""
    worst, why = 0.0, ""
    v, a, t = enforced_limits(arm, velocity)
    checks = (
        ("velocity", traj["qd"][:, arm.arm], v, "rad/s"),
        ("acceleration", traj["qdd"][:, arm.arm], a, "rad/s^2"),
        ("torque", traj["tau"][:, arm.arm], t, "N m"),
    )
    for what, x, lim, unit in checks:
        ratio = np.abs(x) / lim
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if ratio[k, j] > worst:
            worst = float(ratio[k, j])
            why = (
                f"{what} of joint {arm.names[j]} reaches {abs(x[k, j]):.3f} {unit} > enforced "
                f"limit {lim[j]:.3f} {unit} at t={traj['t'][k]:.3f} s"
            )
    return worst, why


class TimeScalingStage:
    """Time-optimal scaling of the joint path; infeasible scaling eliminates the candidate.

    Args:
        dt: Sampling period of the joint trajectory [s].
    """

    name = "time scaling"

    def __init__(self, dt: float = 0.004) -> None:
        self.dt = dt

    def apply(
        self, candidates: list[Candidate], task: SynthesisTask, library: object
    ) -> StageOutcome:
        """Keep the candidates with a feasible scaling; store ``trajectory`` and ``duration``."""
        return StageOutcome.partition(candidates, lambda c: self.scale(c, task, library))

    def scale(
        self, cand: Candidate, task: SynthesisTask, library: object
    ) -> Candidate | Elimination:
        """The time-scaled trajectory of one candidate, or why there is none."""
        assert cand.q_path is not None, "the kinematic stage runs first"
        arm = CandidateArm.for_task(Assembly.from_names(cand.names, library), task)  # type: ignore[arg-type]
        why, velocity, peak = "", arm.velocity.copy(), None
        blends = list(_PARAMETERS)
        while blends:
            prob = _Problem(arm, task, cand.q_path, blends[0], velocity)
            result = self._scale(prob, arm)
            if isinstance(result, str):
                why = why or result
                blends.pop(0)
                continue
            traj, margin, (grid, sd) = result
            if peak is None and not np.isfinite(velocity).all():
                peak = task_speeds(arm, task, cand.q_path)
            free = np.zeros(arm.n, dtype=bool) if peak is None else _unbounded(prob, grid, sd, peak)
            if free.any():  # nothing bounds these joints: hold them to the task's own speed
                velocity = np.where(free, np.maximum(peak, REST_SPEED), velocity)  # type: ignore[arg-type]
                continue
            metrics = dict(cand.metrics, duration=float(traj["t"][-1]), margin=margin)
            sigma = pressing_sigma(arm, task, traj)
            if sigma is not None:
                metrics["pressing_sigma_min"] = sigma[0]
            if singular_failure(sigma):
                return Elimination(cand.sequence, self.name, singular_failure(sigma))
            taken = np.isfinite(velocity) & ~np.isfinite(arm.velocity)
            held = [name for name, t in zip(arm.names, taken, strict=True) if t]
            if held:
                metrics["task_speed_joints"] = held
            return replace(cand, trajectory=traj, metrics=metrics)
        return Elimination(cand.sequence, self.name, why)

    def _scale(
        self, prob: _Problem, arm: CandidateArm
    ) -> tuple[dict[str, np.ndarray], float, tuple[np.ndarray, np.ndarray]] | str:
        """The sampled trajectory, the limit fraction used and toppra's ``(grid, ṡ)``, or
        why there is none."""
        why, margin = "", _FIRST_MARGIN
        for _ in range(_ATTEMPTS):
            prob.sd_prev = None
            first = prob.solve(margin)
            if first is None:
                return "no time scaling meets the velocity, acceleration and torque limits"
            prob.sd_prev = first
            second = prob.solve(margin)
            if second is None:
                return "no time scaling meets the torque limits with viscous friction"
            traj = prob.sample(*second, self.dt)
            ratio, why = limit_ratio(arm, traj, prob.velocity)
            if ratio <= 1.0:
                return traj, margin, second
            margin *= 0.98 / ratio  # between grid points the limits were exceeded: tighten
        return why
