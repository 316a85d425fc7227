"""Collision checks of robot configurations in the twin's world (for start-up planning)."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly

__all__ = ["CollisionCheck"]


class CollisionCheck:
    """Whether a robot configuration touches the scene or itself (tool contacts allowed).

    A private copy of the model with every geom's margin set to ``clearance`` reports
    contacts closer than that; contacts of the end-effector's geoms with the scene are
    allowed (the task presses or grasps with them).

    Args:
        model: Compiled world (robot in scene).
        assembly: The assembly in it.
        clearance: Required distance [m].
    """

    def __init__(self, model: mujoco.MjModel, assembly: Assembly, clearance: float = 0.01) -> None:
        self.model = copy.deepcopy(model)
        self.model.geom_margin[:] = clearance
        self.data = mujoco.MjData(self.model)
        jids = [self.model.joint(info.name).id for info in assembly.joints]
        self._qadr = np.array([self.model.jnt_qposadr[j] for j in jids])
        last = len(assembly.modules) - 1
        tool = {
            self.model.body(assembly.prefix(last) + b.name).id
            for b in assembly.modules[last].bodies
        }
        robot = {
            self.model.body(assembly.prefix(k) + b.name).id
            for k, m in enumerate(assembly.modules)
            for b in m.bodies
        }
        self._tool = np.isin(self.model.geom_bodyid, list(tool))
        self._robot = np.isin(self.model.geom_bodyid, list(robot))
        self.last_pair: tuple[str, str] | None = None

    def __call__(self, q: npt.ArrayLike) -> bool:
        """Whether full-model configuration ``q`` collides.  # (nv,)"""
        m, d = self.model, self.data
        d.qpos[self._qadr] = np.asarray(q, dtype=float)
        mujoco.mj_fwdPosition(m, d)
        for i in range(d.ncon):
            g1, g2 = d.contact[i].geom1, d.contact[i].geom2
            r1, r2 = self._robot[g1], self._robot[g2]
            if not (r1 or r2):
                continue
            if (self._tool[g1] and not r2) or (self._tool[g2] and not r1):
                continue
            self.last_pair = (m.geom(g1).name, m.geom(g2).name)
            return True
        return False
