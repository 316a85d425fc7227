"""The controller's view of an assembly: which joints are the arm's, and its model.

Generated from module data only (the paper's ``ModRob``): the pinocchio model comes from
:func:`~flexauto.assembly.pinocchio_model.build_pinocchio`; the arm joints are the active
joints outside the end-effector module; tool joints (the pen's passive slide, the gripper's
fingers) keep their own small controllers. Model mismatch for robustness tests (payload,
friction) is applied here, on the controller's side only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.pinocchio_model import RobotModel, build_pinocchio
from flexauto.errors import ControlError
from flexauto.geometry import SE3

__all__ = ["ControlModel", "arm_joint_mask"]


def arm_joint_mask(assembly: Assembly) -> np.ndarray:
    """Which model joints belong to the arm (active, not in the end-effector).  # (nv,) bool"""
    return np.array(
        [
            not info.joint.passive and assembly.modules[info.module_index].kind != "eef"
            for info in assembly.joints
        ],
        dtype=bool,
    )


@dataclass(frozen=True, eq=False)
class ControlModel:
    """Pinocchio model of an assembly plus the index sets the controller needs.

    Attributes:
        robot: The pinocchio model with module friction (possibly with model mismatch).
        arm: Model indices of the arm joints.  # (n,)
        grippers: Model indices of actuated tool joints (gripper fingers).  # (g,)
        passive: Model indices of passive joints (the pen's slide).  # (p,)
        q_tool_nominal: Tool joint positions used for the controller's kinematics: passive
            joints at their upper limit (an unloaded pen is fully extended), fingers open.
            # (nv,) (arm entries unused)
        lower, upper: Position limits [rad] or [m].  # (nv,)
        velocity: Velocity limits [rad/s].  # (nv,)
        acceleration: Acceleration limits [rad/s²].  # (nv,)
        peak_torque: Torque limits [N m] (0 for passive joints).  # (nv,)
        payload_error: Relative error of the end-effector's mass in the controller's model.
        friction_error: Relative error of the friction coefficients in the controller's model.
    """

    robot: RobotModel
    arm: np.ndarray
    grippers: np.ndarray
    passive: np.ndarray
    q_tool_nominal: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    peak_torque: np.ndarray
    payload_error: float = 0.0
    friction_error: float = 0.0

    @classmethod
    def from_assembly(
        cls,
        assembly: Assembly,
        base_pose: SE3 | None = None,
        payload_error: float = 0.0,
        friction_error: float = 0.0,
        payload_mass: float = 0.0,
    ) -> ControlModel:
        """Generate the controller's model from module data, no user step.

        Args:
            assembly: The module sequence.
            base_pose: Pose of the base in the world (the scene's ``[robot]`` pose).
            payload_error: The controller believes the end-effector and its payload are
                ``1 + payload_error`` times as heavy as they are (``0.3``: 30 % too heavy).
            friction_error: The controller's friction is ``1 + friction_error`` times the
                module data.
            payload_mass: A payload carried by the tool [kg], a point mass at the centre of
                mass of the tool's root body (where :class:`~flexauto.backends.MujocoPlant`
                puts it).
        """
        if payload_error <= -1.0 or friction_error <= -1.0:
            raise ControlError(
                f"model errors must be > -1 (payload_error={payload_error}, "
                f"friction_error={friction_error})"
            )
        robot = build_pinocchio(assembly, base_pose)
        infos = assembly.joints
        mask = arm_joint_mask(assembly)
        if not mask.any():
            raise ControlError(f"assembly {assembly.sequence!r} has no actuated arm joint")
        passive = np.array([i for i, j in enumerate(infos) if j.joint.passive], dtype=int)
        grippers = np.array(
            [i for i, j in enumerate(infos) if not j.joint.passive and not mask[i]], dtype=int
        )
        nominal = np.zeros(len(infos))
        for i in passive:
            nominal[i] = infos[i].joint.upper
        for i in grippers:
            nominal[i] = infos[i].joint.lower
        last = len(assembly.modules) - 1
        if payload_error != 0.0:
            _scale_module_inertia(robot, assembly, last, payload_error)
        if payload_mass < 0.0:
            raise ControlError(f"payload_mass={payload_mass} kg must not be negative")
        if payload_mass > 0.0:
            root = assembly.modules[last].root
            frame = robot.model.frames[robot.model.getFrameId(assembly.prefix(last) + root.name)]
            point = pin.Inertia(
                (1.0 + payload_error) * payload_mass, np.array(root.inertial.com), np.zeros((3, 3))
            )
            robot.model.inertias[frame.parentJoint] += frame.placement.act(point)
        if friction_error != 0.0:
            robot = RobotModel(
                robot.assembly,
                robot.model,
                robot.tcp_frame,
                robot.coulomb * (1.0 + friction_error),
                robot.viscous * (1.0 + friction_error),
                robot.stiffness,
                robot.spring_ref,
            )

        def field(name: str) -> np.ndarray:
            return np.array([getattr(j.joint, name) for j in infos], dtype=float)

        return cls(
            robot=robot,
            arm=np.flatnonzero(mask),
            grippers=grippers,
            passive=passive,
            q_tool_nominal=nominal,
            lower=field("lower"),
            upper=field("upper"),
            velocity=field("velocity"),
            acceleration=field("acceleration"),
            peak_torque=np.where([j.joint.passive for j in infos], 0.0, field("peak_torque")),
            payload_error=payload_error,
            friction_error=friction_error,
        )

    @property
    def model(self) -> pin.Model:
        """The pinocchio model."""
        return self.robot.model

    @property
    def nv(self) -> int:
        """Number of model joints (arm + tool)."""
        return int(self.robot.model.nv)

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return int(self.arm.size)

    def full_q(self, q_arm: npt.ArrayLike, q_tool: npt.ArrayLike | None = None) -> np.ndarray:
        """Model configuration from arm joints and tool joints (default nominal).  # (nv,)"""
        q = np.array(self.q_tool_nominal if q_tool is None else q_tool, dtype=float, copy=True)
        q[self.arm] = np.asarray(q_arm, dtype=float)
        return q

    def tcp_pose(self, q_arm: npt.ArrayLike) -> SE3:
        """The controller's tcp (tool joints nominal) at arm configuration ``q_arm``."""
        return self.robot.tcp_pose(self.full_q(q_arm))

    def __repr__(self) -> str:
        return (
            f"ControlModel({self.robot.assembly.sequence!r}, arm={self.n}, "
            f"grippers={self.grippers.size}, passive={self.passive.size}, "
            f"payload_error={self.payload_error:g}, friction_error={self.friction_error:g})"
        )


def _scale_module_inertia(robot: RobotModel, assembly: Assembly, index: int, error: float) -> None:
    """Add ``error`` times the inertia of module ``index``'s bodies to the model (in place)."""
    model = robot.model
    prefix = assembly.prefix(index)
    for body in assembly.modules[index].bodies:
        inertial = body.inertial
        if inertial.mass <= 0:
            continue
        frame = model.frames[model.getFrameId(prefix + body.name)]
        extra = pin.Inertia(
            error * inertial.mass, np.array(inertial.com), error * np.array(inertial.inertia)
        )
        model.inertias[frame.parentJoint] += frame.placement.act(extra)
