"""What the IK measures: its residuals, their errors, the tolerances and a solve's result.

The full-pose residual is ``W log6(M_d⁻¹ M(q))`` in tcp axes (``W = diag(1, 1, 1, w, w, w)``,
``w`` = :data:`ROT_WEIGHT` m/rad). Its loop runs on a copy of the model with every length
divided by ``w`` (:func:`kinematic_model`), whose plain residual ``log6(M_d⁻¹ M)`` is the
weighted one divided by ``w`` (log6's linear part scales with the lengths, its angular part
does not) and whose Jacobian is ``W J / w``: the LM step is the weighted one (the damping's
constant and the thresholds on ``½|e|²`` divided by ``w²``) without weighting each
linearisation (:func:`scaled_errors` reads the errors back in metres and radians). A
prismatic arm joint would change the step's metric: such an arm, and the tool-axis residual,
keep the model itself and the weights.

The tool-axis residual (an axially symmetric tool, :func:`axis_residual`) constrains the tcp
position and the direction of the tcp z axis only: ``[Rᵀ(p − p_d); −w θ (e_z × z_d')/|e_z ×
z_d'|; 0]`` with ``z_d' = Rᵀ z_d`` and ``θ`` the angle between the tcp z axis and ``z_d``; its
Jacobian drops the angular z row (rotation about the tool axis, :func:`axis_linearise`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from flexauto.assembly.ik_step import Linearisation

__all__ = [
    "POSITION_TOL",
    "ROTATION_TOL",
    "ROT_WEIGHT",
    "IKResult",
    "KinematicModel",
    "axis_linearise",
    "axis_residual",
    "kinematic_model",
    "scaled_errors",
]

POSITION_TOL = 1e-4  # [m], 0.1 mm
ROTATION_TOL = float(np.deg2rad(0.1))  # [rad], 0.1 deg
ROT_WEIGHT = 0.3  # [m/rad]: orientation error counts like this length in the residual
_LOCAL = pin.LOCAL
_fk, _joint_jacobians, _place, _frame_jacobian = (
    pin.forwardKinematics,
    pin.computeJointJacobians,
    pin.updateFramePlacement,
    pin.getFrameJacobian,
)


class IKResult(NamedTuple):
    """One IK solve.

    Attributes:
        q: Arm joint positions [rad] (best found, also on failure).  # (n,)
        success: Whether both tolerances were met.
        position_error: Remaining tcp position error [m].
        rotation_error: Remaining orientation (or tool-axis) error [rad].
        iterations: LM iterations used.
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


class KinematicModel(NamedTuple):
    """The model a loop runs on: the arm's own, or its copy with the lengths divided by ``w``.

    Attributes:
        model: The pinocchio model.
        data: Its data.
        len_scale: Model lengths per metre (``1 / w``, or 1).
        q_scale: Model units per joint unit (``1 / w`` for a prismatic tool joint).  # (nq,)
    """

    model: pin.Model
    data: pin.Data
    len_scale: float
    q_scale: np.ndarray


def kinematic_model(
    model: pin.Model, data: pin.Data, arm_joints: np.ndarray, scale: bool
) -> KinematicModel:
    """The full-pose loop's model: ``model`` with every length divided by ``w``, unless
    ``scale`` is off or an arm joint (indices ``arm_joints`` (n,)) is prismatic (then
    ``model`` and ``data`` themselves)."""
    kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]  # model order
    prismatic = np.array([k == "JointModelPZ" for k in kinds])  # (nq,) one DOF each
    if not scale or prismatic[arm_joints].any():
        return KinematicModel(model, data, 1.0, np.ones(model.nq))
    s = 1.0 / ROT_WEIGHT
    scaled = pin.Model(model)
    for i in range(scaled.njoints):
        P = scaled.jointPlacements[i]
        scaled.jointPlacements[i] = pin.SE3(P.rotation, P.translation * s)
    for i in range(len(scaled.frames)):
        f = scaled.frames[i]
        f.placement = pin.SE3(f.placement.rotation, f.placement.translation * s)
        scaled.frames[i] = f
    return KinematicModel(scaled, scaled.createData(), s, np.where(prismatic, s, 1.0))


def scaled_errors(e: np.ndarray, aux: pin.SE3) -> tuple[float, float]:
    """Position [m] and rotation [rad] errors on the length-scaled model: the residual ``e``
    (its rotation as it is) and the pose error ``aux`` (its lengths divided by ``w``)."""
    _, _, _, w0, w1, w2 = e.tolist()
    t0, t1, t2 = aux.translation.tolist()
    return math.sqrt(t0 * t0 + t1 * t1 + t2 * t2) * ROT_WEIGHT, math.sqrt(
        w0 * w0 + w1 * w1 + w2 * w2
    )


def axis_residual(
    m: pin.Model, d: pin.Data, fid: int, q: np.ndarray, p_d: list[float], z_d: list[float]
) -> tuple[float, np.ndarray, float]:
    """Place the tcp (frame ``fid``) at ``q`` (nq,): ``(½ eᵀW²e, W e, θ)``, the tool-axis
    residual in tcp axes for the target position ``p_d`` [m] and tool axis ``z_d``.  # (6,)"""
    _fk(m, d, q)
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2), _ = _place(
        m, d, fid
    ).homogeneous.tolist()
    d0, d1, d2 = p0 - p_d[0], p1 - p_d[1], p2 - p_d[2]
    z0, z1, z2 = z_d
    y0 = r00 * z0 + r10 * z1 + r20 * z2  # z_d in tcp axes
    y1 = r01 * z0 + r11 * z1 + r21 * z2
    y2 = r02 * z0 + r12 * z1 + r22 * z2
    s = math.sqrt(y0 * y0 + y1 * y1)  # |e_z × z_d'|
    ang = math.atan2(s, y2)
    if s > 1e-12:
        k = -ROT_WEIGHT * ang / s
        e3, e4 = -y1 * k, y0 * k
    else:  # aligned (0) or opposite (π: any axis normal to z will do)
        e3, e4 = (0.0, 0.0) if y2 > 0 else (-ROT_WEIGHT * np.pi, 0.0)
    e0 = r00 * d0 + r10 * d1 + r20 * d2
    e1 = r01 * d0 + r11 * d1 + r21 * d2
    e2 = r02 * d0 + r12 * d1 + r22 * d2
    cost = 0.5 * (e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4)
    return cost, np.array((e0, e1, e2, e3, e4, 0.0)), ang


def axis_linearise(
    m: pin.Model, d: pin.Data, fid: int, cols: slice | np.ndarray, L: Linearisation, e: np.ndarray
) -> None:
    """The normal equations into ``L`` at the configuration just placed (by
    :func:`axis_residual`, whose residual is ``e``): the LOCAL Jacobian of the arm columns
    ``cols`` whose angular z row (rotation about the tool axis) is dropped."""
    _joint_jacobians(m, d)  # (the placement of the residual: no second kinematics pass)
    GJ = L.GJ
    GJ[:] = _frame_jacobian(m, d, fid, _LOCAL).reshape(6, -1)[:, cols]  # ((6,) if nv = 1)
    GJ[5] = 0.0
    GJ[3:5] *= ROT_WEIGHT
    L.Ge[:] = e
    np.dot(L.Gt, L.G, out=L.H)
