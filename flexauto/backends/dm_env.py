"""The twin as a dm_control ``control.Environment`` (dm_env API) for RL and validation users.

``make_environment(assembly, scene=...)`` compiles the same world as :class:`MujocoPlant`,
wraps it in ``dm_control.mujoco.Physics`` and returns an environment whose action is the
torque of every actuated joint (bounded by the peak torques) and whose observation holds the
joint state, the tool pose and the contact force. Control runs at 500 Hz over 2 kHz physics
(``n_sub_steps = 4``), as in :class:`MujocoPlant`. With a reference (tcp positions, one per
control tick, e.g. ``TaskReference.p``) the reward is ``exp(−|p_tcp − p_r| / 1 mm)``.
The plants know nothing of the controller: the reference is plain arrays.
"""

from __future__ import annotations

import collections
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_env import specs

from flexauto.assembly.assembly import Assembly
from flexauto.backends.scene import SceneSetup, build_world
from flexauto.errors import BackendError
from flexauto.geometry import SE3

__all__ = ["TwinTask", "make_environment"]


class TwinTask(control.Task):
    """Torque control of the assembly in its scene.

    Args:
        assembly: The assembly (joint names and order).
        q0: Initial robot joint positions, model order.  # (nv,)
        reference: Optional reference tcp positions for the reward, one per control tick
            (step) [m].  # (T, 3)
        random: Seed or ``RandomState`` (dm_control convention).
    """

    def __init__(
        self,
        assembly: Assembly,
        q0: np.ndarray | None = None,
        reference: npt.ArrayLike | None = None,
        random: Any = None,
    ) -> None:
        super().__init__()
        self.random = np.random.RandomState(random) if not hasattr(random, "rand") else random
        self.joint_names = [info.name for info in assembly.joints]
        self.q0 = q0
        self.reference = None if reference is None else np.asarray(reference, dtype=float)
        if self.reference is not None and (
            self.reference.ndim != 2 or self.reference.shape[1] != 3
        ):
            raise BackendError(
                f"dm_env reference: shape {self.reference.shape}, expected (T, 3) tcp positions [m]"
            )
        self._step = 0
        self._last = len(assembly.modules) - 1
        self._tool_geoms: np.ndarray | None = None
        self._robot_geoms: np.ndarray | None = None

    def initialize_episode(self, physics: dm_mujoco.Physics) -> None:
        """Put the robot at ``q0`` at rest."""
        self._step = 0
        if self.q0 is not None:
            physics.named.data.qpos[self.joint_names] = self.q0
        physics.named.data.qvel[self.joint_names] = 0.0

    def action_spec(self, physics: dm_mujoco.Physics) -> specs.BoundedArray:
        """Torques of the actuated joints [N m] / [N], bounded by their peak torques."""
        lo, hi = physics.model.actuator_ctrlrange.T
        return specs.BoundedArray((physics.model.nu,), float, lo, hi, name="torque")

    def before_step(self, action: np.ndarray, physics: dm_mujoco.Physics) -> None:
        """Apply the torques (zero-order hold over the physics sub-steps)."""
        physics.set_control(action)

    def after_step(self, physics: dm_mujoco.Physics) -> None:
        """Advance the reference tick."""
        self._step += 1

    def get_observation(self, physics: dm_mujoco.Physics) -> collections.OrderedDict:
        """``q (nv,), qd (nv,), tcp_position (3,), tcp_quaternion (4,), force ()``."""
        obs: collections.OrderedDict[str, np.ndarray] = collections.OrderedDict()
        obs["q"] = physics.named.data.qpos[self.joint_names].copy()
        obs["qd"] = physics.named.data.qvel[self.joint_names].copy()
        obs["tcp_position"] = physics.named.data.site_xpos["tcp"].copy()
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, physics.named.data.site_xmat["tcp"])
        obs["tcp_quaternion"] = quat
        obs["force"] = np.array(self._tool_force(physics))
        return obs

    def _tool_force(self, physics: dm_mujoco.Physics) -> float:
        """Normal contact force between the tool and the scene [N]."""
        model, data = physics.model.ptr, physics.data.ptr
        if self._tool_geoms is None:
            prefixes = {f"m{k}" for k in range(self._last + 1)}
            names = [model.body(b).name for b in range(model.nbody)]
            tool = [b for b, n in enumerate(names) if n.startswith(f"m{self._last}_")]
            robot = [b for b, n in enumerate(names) if n.split("_")[0] in prefixes]
            self._tool_geoms = np.isin(model.geom_bodyid, tool)
            self._robot_geoms = np.isin(model.geom_bodyid, robot)
        assert self._robot_geoms is not None
        total, f6 = 0.0, np.zeros(6)
        for i in range(data.ncon):
            g1, g2 = data.contact[i].geom1, data.contact[i].geom2
            if (self._tool_geoms[g1] and not self._robot_geoms[g2]) or (
                self._tool_geoms[g2] and not self._robot_geoms[g1]
            ):
                mujoco.mj_contactForce(model, data, i, f6)
                total += float(f6[0])
        return total

    def get_reward(self, physics: dm_mujoco.Physics) -> float:
        """``exp(−e / 1 mm)`` of the tcp position error to the reference (0 without one)."""
        if self.reference is None:
            return 0.0
        p_r = self.reference[min(self._step, len(self.reference) - 1)]
        e = float(np.linalg.norm(physics.named.data.site_xpos["tcp"] - p_r))
        return float(np.exp(-e / 1e-3))

    def get_termination(self, physics: dm_mujoco.Physics) -> float | None:
        """Ends (discount 1) when the reference has run out."""
        if self.reference is not None and self._step >= len(self.reference):
            return 1.0
        return None


def make_environment(
    assembly: Assembly,
    scene: str | SceneSetup | None = None,
    frames: dict[str, SE3] | None = None,
    q0: np.ndarray | None = None,
    reference: npt.ArrayLike | None = None,
    time_limit: float = float("inf"),
) -> control.Environment:
    """A dm_env environment of ``assembly`` in ``scene`` (control period 2 ms)."""
    setup = scene if isinstance(scene, SceneSetup) else SceneSetup.load(scene)
    model = build_world(assembly, setup, frames)
    physics = dm_mujoco.Physics.from_model(dm_mujoco.wrapper.MjModel(model))
    task = TwinTask(assembly, q0, reference)
    return control.Environment(
        physics, task, time_limit=time_limit, control_timestep=0.002, n_sub_steps=None
    )
