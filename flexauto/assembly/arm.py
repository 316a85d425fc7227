"""The one arm model of an assembly: joints, limits, tool convention, arm/tool joint split.

Built once from module data (the paper's ``ModRob``) and shared by synthesis, ``check``, the
controller and the plants. The joints of an assembly split into

- the **arm**: the actuated joints outside the end-effector module (the IK and the controller's
  variables),
- **grippers**: actuated tool joints (the gripper's fingers), held open, or closed while the
  task grips,
- **passive** joints (the pen's spring slide).

The tool convention is decided in :mod:`flexauto.assembly.tool_joints` and nowhere else: the
tool's joints sit at their *unloaded* value, and a spring tool that presses with force ``F``
is compressed by :meth:`ArmModel.press_depth` (``(F - preload) / k``; the pen at 20 N: 10 mm,
mid travel). Synthesis holds the tool at that compression where the task presses; the
controller keeps the unloaded tcp and offsets its reference into the surface by the same
depth, so both put the arm in the same configuration while pressing.

Limits: the module data give velocity, acceleration and peak torque; the run tracks within
``VELOCITY_FRACTION`` of each velocity limit and ``TORQUE_FRACTION`` of each peak torque
(headroom for the feedback), and synthesis ranks its time scaling under the same fractions.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.pinocchio_model import RobotModel, build_pinocchio
from flexauto.assembly.tool_joints import arm_joint_mask, press_depth, spring_slide, unloaded_tool
from flexauto.errors import ControlError
from flexauto.geometry import SE3

__all__ = [
    "TORQUE_FRACTION", "VELOCITY_FRACTION", "ArmModel", "arm_joint_mask", "press_depth",
    "spring_slide", "unloaded_tool",
]  # fmt: skip

VELOCITY_FRACTION = 0.85  # of each joint's velocity limit the task may use (run and ranking)
TORQUE_FRACTION = 0.9  # of each peak torque the task may use (run and ranking)


@dataclass(frozen=True, eq=False)
class ArmModel:
    """Pinocchio model of an assembly plus its joint split, limits and tool values.

    Attributes:
        assembly: The assembly.
        robot: Its pinocchio model with module friction (placed at the base pose; possibly
            with the controller's model mismatch, :meth:`with_model_error`).
        arm: Model indices of the arm joints.  # (n,)
        grippers: Model indices of actuated tool joints (gripper fingers).  # (g,)
        passive: Model indices of passive joints (the pen's slide).  # (p,)
        q_open: Tool joints unloaded: passive slides at their upper limit, fingers open
            (arm entries 0).  # (nq,)
        q_closed: Same with the fingers closed (upper limit).  # (nq,)
        lower, upper: Position limits [rad] or [m].  # (nq,)
        velocity: Velocity limits [rad/s].  # (nq,)
        acceleration: Acceleration limits [rad/s²].  # (nq,)
        peak_torque: Torque limits [N m] (0 for passive joints).  # (nq,)
        names: Arm joint names (``m<k>_<joint>``).
        base_pose: Pose of the base in the world.
        payload_error: Relative error of the end-effector's mass in this model.
        friction_error: Relative error of the friction coefficients in this model.
    """

    assembly: Assembly
    robot: RobotModel
    arm: np.ndarray
    grippers: np.ndarray
    passive: np.ndarray
    q_open: np.ndarray
    q_closed: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    peak_torque: np.ndarray
    names: tuple[str, ...]
    base_pose: SE3 = field(default_factory=SE3.identity)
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
    ) -> ArmModel:
        """Build the model of ``assembly`` from module data (no user step).

        Args:
            assembly: The module sequence.
            base_pose: Pose of the base in the world (the scene's ``[robot]`` pose).
            payload_error, friction_error, payload_mass: The controller's model mismatch,
                see :meth:`with_model_error`.

        Raises:
            ControlError: No actuated arm joint, or bad model errors.
        """
        infos = assembly.joints
        mask = arm_joint_mask(assembly)
        if not mask.any():
            raise ControlError(f"assembly {assembly.sequence!r} has no actuated arm joint")
        passive = np.array([i for i, j in enumerate(infos) if j.joint.passive], dtype=int)
        grippers = np.array(
            [i for i, j in enumerate(infos) if not j.joint.passive and not mask[i]], dtype=int
        )

        def joint_field(name: str) -> np.ndarray:
            return np.array([getattr(j.joint, name) for j in infos], dtype=float)

        lower, upper = joint_field("lower"), joint_field("upper")
        q_open, q_closed = unloaded_tool(assembly), unloaded_tool(assembly, closed=True)
        model = cls(
            assembly=assembly,
            robot=build_pinocchio(assembly, base_pose),
            arm=np.flatnonzero(mask),
            grippers=grippers,
            passive=passive,
            q_open=q_open,
            q_closed=q_closed,
            lower=lower,
            upper=upper,
            velocity=joint_field("velocity"),
            acceleration=joint_field("acceleration"),
            peak_torque=np.where([j.joint.passive for j in infos], 0.0, joint_field("peak_torque")),
            names=tuple(infos[i].name for i in np.flatnonzero(mask)),
            base_pose=base_pose if base_pose is not None else SE3.identity(),
        )
        if payload_error == 0.0 and friction_error == 0.0 and payload_mass == 0.0:
            return model
        return model.with_model_error(payload_error, friction_error, payload_mass)

    def with_model_error(
        self, payload_error: float = 0.0, friction_error: float = 0.0, payload_mass: float = 0.0
    ) -> ArmModel:
        """A copy whose dynamics are wrong the way a controller's may be.

        Args:
            payload_error: The end-effector and its payload are believed ``1 + payload_error``
                times as heavy as they are (``0.3``: 30 % too heavy).
            friction_error: Friction is ``1 + friction_error`` times the module data.
            payload_mass: A payload carried by the tool [kg], a point mass at the centre of
                mass of the tool's root body (where the MuJoCo plant puts it).

        Raises:
            ControlError: An error ``<= -1`` or a negative payload mass.
        """
        if payload_error <= -1.0 or friction_error <= -1.0:
            raise ControlError(
                f"model errors must be > -1 (payload_error={payload_error}, "
                f"friction_error={friction_error})"
            )
        if payload_mass < 0.0:
            raise ControlError(f"payload_mass={payload_mass} kg must not be negative")
        assembly = self.assembly
        robot = build_pinocchio(assembly, self.base_pose)
        last = len(assembly.modules) - 1
        if payload_error != 0.0:
            _scale_module_inertia(robot, assembly, last, payload_error)
        if payload_mass > 0.0:
            root = assembly.modules[last].root
            frame = robot.model.frames[robot.model.getFrameId(assembly.prefix(last) + root.name)]
            point = pin.Inertia(
                (1.0 + payload_error) * payload_mass, np.array(root.inertial.com), np.zeros((3, 3))
            )
            robot.model.inertias[frame.parentJoint] += frame.placement.act(point)
        if friction_error != 0.0:
            robot = replace(
                robot,
                coulomb=robot.coulomb * (1.0 + friction_error),
                viscous=robot.viscous * (1.0 + friction_error),
            )
        return replace(
            self, robot=robot, payload_error=payload_error, friction_error=friction_error
        )

    # -- sizes and views ---------------------------------------------------------------------

    @property
    def model(self) -> pin.Model:
        """The pinocchio model."""
        return self.robot.model

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return int(self.arm.size)

    @property
    def nq(self) -> int:
        """Number of model joints (arm and tool)."""
        return int(self.robot.model.nq)

    @property
    def nv(self) -> int:
        """Number of model velocities (= ``nq``: every joint is 1-DOF)."""
        return int(self.robot.model.nv)

    @property
    def q_tool_nominal(self) -> np.ndarray:
        """The unloaded tool (``q_open``), the controller's kinematics.  # (nq,)"""
        return self.q_open

    @property
    def arm_lower(self) -> np.ndarray:
        """Arm position limits [rad].  # (n,)"""
        return self.lower[self.arm]

    @property
    def arm_upper(self) -> np.ndarray:
        """Arm position limits [rad].  # (n,)"""
        return self.upper[self.arm]

    @property
    def arm_velocity(self) -> np.ndarray:
        """Arm velocity limits [rad/s].  # (n,)"""
        return self.velocity[self.arm]

    @property
    def arm_acceleration(self) -> np.ndarray:
        """Arm acceleration limits [rad/s²].  # (n,)"""
        return self.acceleration[self.arm]

    @property
    def arm_peak_torque(self) -> np.ndarray:
        """Arm peak torques [N m].  # (n,)"""
        return self.peak_torque[self.arm]

    def press_depth(self, force: float) -> float:
        """Spring compression [m] of the tool pressing with ``force`` [N] (0: rigid tool)."""
        return press_depth(self.assembly, force)

    def tool_q(self, closed: bool = False, press: float = 0.0) -> np.ndarray:
        """Full ``q`` with the tool at its value (arm entries 0): fingers closed or open,
        a spring slide compressed by the press force ``press`` [N].  # (nq,)"""
        q = (self.q_closed if closed else self.q_open).copy()
        if press > 0:
            joints = self.assembly.joints
            springs = [i for i in self.passive if joints[i].joint.stiffness > 0]
            q[springs] -= press_depth(self.assembly, press, clamp=True)
        return q

    def full(self, q_arm: npt.ArrayLike, closed: bool = False, press: float = 0.0) -> np.ndarray:
        """Full ``q`` from arm values, the tool as :meth:`tool_q`.  # (nq,)"""
        q = self.tool_q(closed, press)
        q[self.arm] = np.asarray(q_arm, dtype=float)
        return q

    def full_path(
        self, q_arm: npt.ArrayLike, closed: npt.ArrayLike | None = None, press: float = 0.0
    ) -> np.ndarray:
        """Full ``q`` for a path of arm values ``(N, n)``; ``closed`` per step.  # (N, nq)"""
        qa = np.asarray(q_arm, dtype=float)
        c = np.zeros(len(qa), dtype=bool) if closed is None else np.asarray(closed, dtype=bool)
        out = np.where(c[:, None], self.tool_q(True, press)[None, :], self.tool_q(False, press))
        out[:, self.arm] = qa
        return out

    def full_q(self, q_arm: npt.ArrayLike, q_tool: npt.ArrayLike | None = None) -> np.ndarray:
        """Model configuration from arm joints and tool joints (default unloaded).  # (nq,)"""
        q = np.array(self.q_open if q_tool is None else q_tool, dtype=float, copy=True)
        q[self.arm] = np.asarray(q_arm, dtype=float)
        return q

    def tcp_pose(self, q_arm: npt.ArrayLike, closed: bool = False) -> SE3:
        """The tcp with the tool unloaded at arm configuration ``q_arm`` [rad]."""
        return self.robot.tcp_pose(self.full(q_arm, closed))

    def __repr__(self) -> str:
        return (
            f"ArmModel({self.assembly.sequence!r}, arm={list(self.names)}, "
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
