"""The collision stage: MuJoCo contacts along the joint path.

The candidate's MJCF is built into the scene at the task's base pose; the joint path (the IK
solutions at the waypoints and the straight joint-space segments between them, subdivided so
that no joint moves more than ``resolution`` between checks) is set configuration by
configuration and MuJoCo's collision detection runs. A contact is a collision when the bodies
penetrate deeper than ``tolerance`` and either both belong to the robot (the assembler already
excludes pairs within a module and between neighbouring modules, so these are non-adjacent
modules) or one is a scene collision body (or a body below it). Bodies welded to the world
(the base, mounted on the scene) are not checked against the scene. The tool's tip touching the
workpiece is the task itself: it may penetrate as deep as the tool's remaining spring travel.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import build_mjmodel, compile_spec, place_in_scene
from flexauto.errors import SynthesisError
from flexauto.geometry import SE3
from flexauto.synthesis.candidate import Candidate, StageOutcome
from flexauto.synthesis.task import SynthesisTask

__all__ = ["CollisionStage", "SceneModel", "dense_path", "find_collision"]

TOUCH_TOLERANCE = 1e-3  # [m]: contacts shallower than this are touching, not colliding


@dataclass(frozen=True, eq=False)
class SceneModel:
    """A candidate built into the task's scene, with the index maps the stages need.

    Attributes:
        model: The compiled MuJoCo model.
        qpos: qpos address of each robot joint, model order.  # (nq_robot,)
        dof: dof address of each robot joint.  # (nq_robot,)
        module_of_body: Module index of each body, -1 for scene bodies.  # (nbody,)
        scene_body: Whether each body is a scene collision body.  # (nbody,)
        tip_body: Body id carrying the tcp site.
        tip_tolerance: Allowed penetration of the tip into the scene [m].
    """

    model: mujoco.MjModel
    qpos: np.ndarray
    dof: np.ndarray
    module_of_body: np.ndarray
    scene_body: np.ndarray
    tip_body: int
    tip_tolerance: float

    @classmethod
    def build(
        cls, assembly: Assembly, scene_xml: Path | None, base_pose: SE3,
        collision_bodies: tuple[str, ...] = (), frames: dict[str, SE3] | None = None,
    ) -> SceneModel:  # fmt: skip
        """Compile ``assembly`` into ``scene_xml`` (or an empty world) at ``base_pose``, the
        scene's bodies moved to the task ``frames``.

        Raises:
            SynthesisError: A collision body is not in the scene.
        """
        if scene_xml is None:
            model = build_mjmodel(assembly, base_pose)
        else:
            spec = place_in_scene(assembly, scene_xml, base_pose, frames)
            model = compile_spec(spec, f"assembly {assembly.sequence!r} in {scene_xml}")
        names = [info.name for info in assembly.joints]
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        module_of = np.full(model.nbody, -1)
        for b in range(model.nbody):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
            head = name.split("_", 1)[0]
            if head[:1] == "m" and head[1:].isdigit():
                module_of[b] = int(head[1:])
        scene = np.zeros(model.nbody, dtype=bool)
        for body in collision_bodies:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
            if b < 0:
                raise SynthesisError(
                    f"scene.collision_bodies names {body!r}, not a body of {scene_xml}"
                )
            scene[b] = True
        for b in range(1, model.nbody):  # bodies below a collision body count as it
            scene[b] |= scene[model.body_parentid[b]] and module_of[b] < 0
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        tip = int(model.site_bodyid[site])
        travel = 0.0
        for info in assembly.joints:
            j = info.joint
            if j.passive and j.kind == "prismatic" and info.on_tcp_chain:
                travel = max(travel, 0.5 * (j.upper - j.lower))  # held at mid travel
        return cls(
            model, np.array([model.jnt_qposadr[j] for j in jid]),
            np.array([model.jnt_dofadr[j] for j in jid]), module_of, scene, tip,
            max(travel, TOUCH_TOLERANCE),
        )  # fmt: skip


def dense_path(q_path: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The waypoints and interpolated configurations between them.

    Returns:
        Configurations ``(M, nq)`` and, for each, the index of the waypoint it ends at.
    """
    out, seg = [q_path[:1]], [np.zeros(1, dtype=int)]
    for k, (a, b) in enumerate(pairwise(q_path)):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + s * (b - a))
        seg.append(np.full(n, k + 1))
    return np.concatenate(out), np.concatenate(seg)


def find_collision(sm: SceneModel, q: np.ndarray, data: mujoco.MjData) -> str:
    """Empty if configuration ``q`` (robot joints, model order) is free, else the contact."""
    m = sm.model
    data.qpos[sm.qpos] = q
    mujoco.mj_kinematics(m, data)
    mujoco.mj_collision(m, data)
    for c in data.contact[: data.ncon]:
        b1, b2 = int(m.geom_bodyid[c.geom[0]]), int(m.geom_bodyid[c.geom[1]])
        r1, r2 = sm.module_of_body[b1] >= 0, sm.module_of_body[b2] >= 0
        depth = -float(c.dist)
        if r1 and r2:
            if depth > TOUCH_TOLERANCE:
                pair = f"{_body(m, b1)} and {_body(m, b2)}"
                return f"self-collision between {pair} ({depth * 1e3:.1f} mm)"
            continue
        robot, other = (b1, b2) if r1 else (b2, b1)
        if not (r1 or r2) or not sm.scene_body[other] or m.body_weldid[robot] == 0:
            continue
        tol = sm.tip_tolerance if robot == sm.tip_body else TOUCH_TOLERANCE
        if depth > tol:
            return f"{_body(m, robot)} hits scene body {_body(m, other)} ({depth * 1e3:.1f} mm)"
    return ""


def _body(m: mujoco.MjModel, b: int) -> str:
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body {b}"


class CollisionStage:
    """Self-collision and collision with the scene along the joint path.

    Args:
        resolution: Largest joint step between two checks [rad].
    """

    name = "collision"

    def __init__(self, resolution: float = 0.02) -> None:
        self.resolution = resolution

    def apply(
        self, candidates: list[Candidate], task: SynthesisTask, library: object
    ) -> StageOutcome:
        """Keep the collision-free candidates."""
        return StageOutcome.by_reason(candidates, self.name, lambda c: self.check(c, task, library))

    def check(self, cand: Candidate, task: SynthesisTask, library: object) -> str:
        """Empty if ``cand``'s joint path is collision free, else the first collision."""
        assert cand.q_path is not None, "the kinematic stage runs first"
        assembly = Assembly.from_names(cand.names, library)  # type: ignore[arg-type]
        sm = SceneModel.build(
            assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames
        )
        data = mujoco.MjData(sm.model)
        configs, segment = dense_path(cand.q_path, self.resolution)
        for q, w in zip(configs, segment, strict=True):
            why = find_collision(sm, q, data)
            if why:
                step = int(task.waypoint_indices[w])
                return f"{why} on the joint path near t={task.t[step]:.3f} s (step {step})"
        return ""
