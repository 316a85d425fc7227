"""The pinocchio model of an assembly, built directly from module data.

Not parsed from the MJCF (pinocchio's MJCF parser returns an empty model for ``<frame>``
elements that ``MjSpec.attach`` writes). The walk is the one the MJCF assembler uses, so
joints, bodies and sites come out in the same order and with the same names: a frame per
body (``m<k>_<body>``), per connector (``m<k>_proximal`` ...) and ``tcp``.

Friction is not part of pinocchio's dynamics; the module data holds it and the controller
adds it (``RobotModel.friction``). Rotor inertia goes to ``model.armature``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.assembly.assembly import Assembly, mating, module_tree
from flexauto.geometry import SE3
from flexauto.modules.data import Body, Joint, ModuleData

__all__ = ["RobotModel", "build_pinocchio"]

_fk, _place = pin.forwardKinematics, pin.updateFramePlacement  # (tcp_pose's hot path)
_new = object.__new__
_F64 = np.dtype(np.float64)


def _pin(T: SE3) -> pin.SE3:
    return pin.SE3(np.array(T.rotation), np.array(T.translation))


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A pinocchio model with the module data it came from.

    Attributes:
        assembly: The assembly.
        model: The pinocchio model (nq = nv = number of joints, model order).
        tcp_frame: Frame id of the tcp.
        coulomb: Coulomb friction per joint [N m] or [N].  # (nv,)
        viscous: Viscous friction per joint [N m s/rad].  # (nv,)
        stiffness: Spring stiffness per joint.  # (nv,)
        spring_ref: Spring rest position per joint.  # (nv,)
    """

    assembly: Assembly
    model: pin.Model
    tcp_frame: int
    coulomb: np.ndarray
    viscous: np.ndarray
    stiffness: np.ndarray
    spring_ref: np.ndarray

    def __post_init__(self) -> None:
        # scratch data of tcp_pose when the caller gives none (one per model, not thread-safe)
        object.__setattr__(self, "_scratch", self.model.createData())

    def data(self) -> pin.Data:
        """A fresh pinocchio data."""
        return self.model.createData()

    def tcp_pose(self, q: npt.ArrayLike, data: pin.Data | None = None) -> SE3:
        """Pose of the tcp in the base's world frame at ``q``.

        Only the joints and the tcp frame are placed (not every frame), and the pose is
        built on the fresh rotation and translation arrays pinocchio returns (no further
        copies, no checks; they belong to this pose alone and are not flagged read-only).
        """
        d = self._scratch if data is None else data  # type: ignore[attr-defined]
        m = self.model
        if type(q) is not np.ndarray or q.dtype is not _F64:  # (identity: a cheap test)
            q = np.asarray(q, dtype=float)
        _fk(m, d, q)
        pose = _place(m, d, self.tcp_frame)
        T = _new(SE3)  # SE3.from_owned, inlined: this is the FK hot path
        T.__dict__.update(rotation=pose.rotation, translation=pose.translation)
        return T

    def friction(self, qd: npt.ArrayLike, smoothing: float = 1e-3) -> np.ndarray:
        """Friction torque opposing motion [N m]: viscous + Coulomb (tanh-smoothed).  # (nv,)"""
        v = np.asarray(qd, dtype=float)
        return self.viscous * v + self.coulomb * np.tanh(v / smoothing)

    def spring(self, q: npt.ArrayLike) -> np.ndarray:
        """Spring torque of passive spring joints, ``-k (q - q_ref)``.  # (nv,)"""
        return -self.stiffness * (np.asarray(q, dtype=float) - self.spring_ref)

    def __repr__(self) -> str:
        return f"RobotModel({self.assembly.sequence!r}, nq={self.model.nq})"


def _add_joint(
    model: pin.Model, joint: Joint, parent: tuple[int, int, SE3], prefix: str
) -> tuple[int, int]:
    """Add a module joint (limits included) below ``parent`` = (joint id, frame id, placement).

    Returns:
        (the new joint's id, the id of its joint frame).
    """
    pj, pframe, ppose = parent
    jmodel = pin.JointModelRZ() if joint.kind == "revolute" else pin.JointModelPZ()
    jid = model.addJoint(
        pj,
        jmodel,
        _pin(ppose @ joint.pose_parent),
        prefix + joint.name,
        np.array([joint.peak_torque]),
        np.array([joint.velocity]),
        np.array([joint.lower]),
        np.array([joint.upper]),
    )
    return jid, model.addJointFrame(jid, pframe)


def _add_body(
    model: pin.Model, body: Body, jid: int, placement: SE3, parent_frame: int, prefix: str
) -> int:
    """Attach a module body's inertia (when it has mass) to joint ``jid``; return its frame id."""
    inertial = body.inertial
    if inertial.mass > 0:
        inertia = pin.Inertia(inertial.mass, np.array(inertial.com), np.array(inertial.inertia))
        model.appendBodyToJoint(jid, inertia, _pin(placement))
    return model.addBodyFrame(prefix + body.name, jid, _pin(placement), parent_frame)


def _add_connector_frames(
    model: pin.Model, module: ModuleData, where: dict[str, tuple[int, int, SE3]], prefix: str
) -> None:
    """Add an operational frame for every connector of ``module``."""
    for conn in module.connectors:
        jid, fid, placement = where[conn.body]
        model.addFrame(
            pin.Frame(
                prefix + conn.name,
                jid,
                fid,
                _pin(placement @ conn.pose),
                pin.FrameType.OP_FRAME,
            )
        )


def build_pinocchio(assembly: Assembly, base_pose: SE3 | None = None) -> RobotModel:
    """Build the pinocchio model of ``assembly`` from its module data.

    Args:
        assembly: The module sequence.
        base_pose: Pose of the base module's mounting frame (default: origin).
    """
    model = pin.Model()
    model.name = assembly.sequence
    coulomb, viscous, stiffness, spring_ref, armature = [], [], [], [], []
    # (joint id, frame id of the parent frame, placement in that joint)
    attach_joint, attach_frame, attach_pose = 0, 0, base_pose or SE3.identity()
    tcp_frame = -1
    for k, module in enumerate(assembly.modules):
        prefix = assembly.prefix(k)
        where: dict[str, tuple[int, int, SE3]] = {}
        for body, joint in module_tree(module):
            if joint is None:
                jid, parent_frame, placement = (
                    attach_joint,
                    attach_frame,
                    attach_pose @ mating(module),
                )
            else:
                jid, parent_frame = _add_joint(model, joint, where[joint.parent], prefix)
                placement = joint.pose_child
                coulomb.append(joint.friction_coulomb)
                viscous.append(joint.friction_viscous)
                stiffness.append(joint.stiffness)
                spring_ref.append(joint.spring_ref)
                armature.append(joint.armature)
            fid = _add_body(model, body, jid, placement, parent_frame, prefix)
            where[body.name] = (jid, fid, placement)
        _add_connector_frames(model, module, where, prefix)
        if module.tcp is not None and k == len(assembly.modules) - 1:
            jid, fid, placement = where[module.tcp[0]]
            tcp_frame = model.addFrame(
                pin.Frame("tcp", jid, fid, _pin(placement @ module.tcp[1]), pin.FrameType.OP_FRAME)
            )
        distal = module.connector("distal")
        if distal is not None:
            attach_joint, attach_frame, placement = where[distal.body]
            attach_pose = placement @ distal.pose
    model.armature = np.array(armature)
    return RobotModel(
        assembly,
        model,
        tcp_frame,
        np.array(coulomb),
        np.array(viscous),
        np.array(stiffness),
        np.array(spring_ref),
    )
