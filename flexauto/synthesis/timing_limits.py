"""What a time-scaled trajectory asks of the joints, and the limits the run enforces.

The generalised forces along a trajectory (pinocchio's RNEA with rotor inertia, the springs,
viscous and dry friction, the task wrench ``Jᵀ F``: :func:`joint_torques`), the direction of
dry friction with its rest threshold (:func:`moving_sign`, :data:`REST_SPEED`), the velocity,
acceleration and torque limits as the run enforces them (:func:`enforced_limits`) and the
largest ratio to them (:func:`limit_ratio`). :mod:`flexauto.synthesis.timing` re-exports them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from flexauto.assembly.arm import TORQUE_FRACTION, VELOCITY_FRACTION
from flexauto.synthesis.candidate import CandidateArm
from flexauto.synthesis.task import SynthesisTask

__all__ = ["REST_SPEED", "enforced_limits", "joint_torques", "limit_ratio", "moving_sign"]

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


def enforced_limits(
    arm: CandidateArm, velocity: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arm's velocity [rad/s], acceleration [rad/s^2] and torque [N m] limits as the run
    enforces them (:data:`~flexauto.assembly.arm.VELOCITY_FRACTION` of each velocity limit,
    :data:`~flexauto.assembly.arm.TORQUE_FRACTION` of each peak torque): the ranking's limits.
    ``velocity`` replaces the arm's velocity limits (see :func:`task_speeds`).  # each (n,)"""
    v = arm.velocity if velocity is None else velocity
    return (VELOCITY_FRACTION * v, arm.acceleration, TORQUE_FRACTION * arm.peak_torque)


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
