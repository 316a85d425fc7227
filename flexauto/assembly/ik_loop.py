"""The IK's common case in a loop of its own: the full pose, 6 or more arm joints, the scaled model.

:func:`solve_pose` takes the same steps as the general loop of
:meth:`flexauto.assembly.ik.PoseIK.solve`, bit for bit, without the branches of its other
cases (the tool axis, ``Jlog6`` below 6 joints, per-iteration weights): 1.06-1.10x. Everything
it reads is set up once per solver in a :class:`PoseLoop` (one tuple to unpack per solve).

A trial point costs two pinocchio calls (the kinematics with the joint Jacobians in one
pass, the tcp placement), the pose error and ``log6``; only an accepted point that has not
yet converged also takes its LOCAL Jacobian and forms ``H = GᵀG`` of ``G = [J | e]`` (the
normal equations and their right-hand side at once); a rejected point re-solves the accepted
point's equations with more damping (:mod:`flexauto.assembly.ik_step`). The trial's kinematics
with the Jacobians cost less than the kinematics alone plus the Jacobians at the accepted
points (fewer calls: measured, the split was 0.1-0.2 us slower per accepted trial).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from flexauto.assembly.ik_residual import ROT_WEIGHT, IKResult, scaled_errors
from flexauto.assembly.ik_step import Linearisation

__all__ = ["PoseLoop", "solve_pose"]

_LOCAL = pin.LOCAL
_joint_jacobians, _place, _frame_jacobian = (
    pin.computeJointJacobians,
    pin.updateFramePlacement,
    pin.getFrameJacobian,
)
_log6, _dot = pin.log6, np.dot


class PoseLoop(NamedTuple):
    """What :func:`solve_pose` reads, set up once per solver.

    Attributes:
        model: The length-scaled kinematic model.
        data: Its data.
        fid: Frame id of the tcp.
        next_trial: The damped step held at the limits (``JointRange.next_trial``).
        qt: The full joint vector buffer, model units (tool joints set per solve).  # (nq,)
        cols: The arm joints' columns of ``qt``.
        direct: No tool joints: the arm vector goes to pinocchio as it is.
        jcols: The arm columns of the Jacobian (None: all of them).
        lin: The accepted point's normal equations.
        cost_scale: ``½|e|²`` in the model's units per weighted one (``1 / w²``).
        stall_cost: A start still above this cost after ``stall_iter`` steps is given up.
        lam0: The damping's constant, model units.
        stall_iter: See ``stall_cost``.
    """

    model: pin.Model
    data: pin.Data
    fid: int
    next_trial: Callable[[Linearisation, np.ndarray], np.ndarray]
    qt: np.ndarray
    cols: slice | np.ndarray
    direct: bool
    jcols: slice | np.ndarray | None
    lin: Linearisation
    cost_scale: float
    stall_cost: float
    lam0: float
    stall_iter: int


def solve_pose(
    s: PoseLoop, Md: pin.SE3, q: np.ndarray, limit: int, position_tol: float, rotation_tol: float
) -> IKResult:
    """Solve for the target ``Md`` (model units) from the clipped start ``q`` (n,) in at most
    ``limit`` steps; tolerances in [m] and [rad]."""
    m, d, fid, next_trial, qt, cols, direct, jcols, L, cs, stall_cost, lam0, stall_iter = s
    GJ, Ge, Gt, G, H, diag = L.GJ, L.Ge, L.Gt, L.G, L.H, L.diag
    # below this cost both tolerances may hold: only then are the errors computed
    near = 0.5 * (position_tol * position_tol + (ROT_WEIGHT * rotation_tol) ** 2) * 4.0 * cs
    mu, cost = 1.0, math.inf
    it, lam = 0, 0.0  # lam: the damping now on A's diagonal
    qa, e, aux = q, q, None  # the accepted point, its residual and pose error
    while True:
        if direct:
            _joint_jacobians(m, d, q)
        else:
            qt[cols] = q
            _joint_jacobians(m, d, qt)
        aux2 = Md.actInv(_place(m, d, fid))  # M_d⁻¹ M
        e2 = _log6(aux2).vector
        cost2 = 0.5 * float(e2.dot(e2))  # (a Python float: cheaper arithmetic below)
        if cost2 < cost:  # accepted: converged, given up, or its normal equations formed
            cost, qa, e, aux = cost2, q, e2, aux2
            if it:
                mu *= 0.3
                if mu < 1e-3:
                    mu = 1e-3
            if it >= limit:
                break
            if cost < near:
                pos, ang = scaled_errors(e, aux)
                if pos <= position_tol and ang <= rotation_tol:
                    return IKResult(qa, True, pos, ang, it)
            if it >= stall_iter and cost > stall_cost:
                break  # still far away after many steps: a poor start, let the next one try
            it += 1
            lam = mu * cost + lam0
            J = _frame_jacobian(m, d, fid, _LOCAL)
            GJ[:] = J if jcols is None else J[:, jcols]
            Ge[:] = e
            _dot(Gt, G, out=H)  # H = GᵀG, G = [J | e]: A, b and eᵀe at once
            diag += lam
        else:  # rejected: the accepted point's normal equations with more damping
            mu *= 6.0
            if mu > 1e6 or it >= limit:
                break
            if it >= stall_iter and cost > stall_cost:
                break
            it += 1
            lam2 = mu * cost + lam0
            diag += lam2 - lam
            lam = lam2
        q = next_trial(L, qa)
    pos, ang = scaled_errors(e, aux)
    return IKResult(qa, pos <= position_tol and ang <= rotation_tol, pos, ang, it)
