"""The collision stage: the one collision rule set along the joint path.

The candidate's MJCF is built into the scene at the task's base pose, the scene's bodies moved
to the task frames; the joint path (the IK solutions at the waypoints and the straight
joint-space segments between them, subdivided so that no joint moves more than ``resolution``
between checks) is checked configuration by configuration with
:class:`~flexauto.backends.collision.CollisionRules` -- the same rules ``check``, the
start-up planner and the run's collision metric apply (pairs, scene bodies, tolerances: see
there).

The run also has to get there: its start-up move from the rest configuration (every arm joint
at 0, where ``flexauto run`` starts) to the path's first configuration must be routed free of
collisions by :func:`~flexauto.control.startup.collision_free_via`, the function the run's
start-up planner routes it with (direct, or via an approach pose or staged joints).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import assembly_spec, compile_spec, place_in_scene
from flexauto.backends.collision import TOUCH_TOLERANCE, CollisionRules
from flexauto.control.startup import collision_free_via, dense_path
from flexauto.errors import BackendError, SynthesisError
from flexauto.geometry import SE3
from flexauto.synthesis.candidate import Candidate, StageOutcome
from flexauto.synthesis.task import SynthesisTask

__all__ = [
    "TOUCH_TOLERANCE",
    "CollisionStage",
    "SceneModel",
    "collision_bodies_error",
    "dense_path",
    "find_collision",
]


def collision_bodies_error(source: str, scene_xml: Path | None, exc: Exception) -> str:
    """The message for a ``[scene] collision_bodies`` entry that is no body of the scene:
    it names the task (``source``: its task.toml) where the entry is, and the scene."""
    where = f"{source}: " if source else ""
    return f"{where}[scene] collision_bodies (scene {scene_xml}): {exc}"


@dataclass(frozen=True, eq=False)
class SceneModel:
    """A candidate built into the task's scene, with the index maps the stages need.

    Attributes:
        model: The compiled MuJoCo model.
        qpos: qpos address of each robot joint, model order.  # (nq_robot,)
        dof: dof address of each robot joint.  # (nq_robot,)
        rules: The collision rules in this world.
    """

    model: mujoco.MjModel
    qpos: np.ndarray
    dof: np.ndarray
    rules: CollisionRules

    @classmethod
    def build(
        cls, assembly: Assembly, scene_xml: Path | None, base_pose: SE3,
        collision_bodies: tuple[str, ...] = (), frames: dict[str, SE3] | None = None,
        collision_only: bool = False, source: str = "",
    ) -> SceneModel:  # fmt: skip
        """Compile ``assembly`` into ``scene_xml`` (or an empty world) at ``base_pose``, the
        scene's bodies moved to the task ``frames``.

        ``collision_only``: the collision-only model instead (no visual geoms, only the
        pairs the rules count: :meth:`CollisionRules.compile`): the same verdicts, cheaper
        checks; not for dynamics. ``source``: where ``collision_bodies`` came from (the
        task's ``SynthesisTask.source``, naming its task.toml), for the message.

        Raises:
            SynthesisError: A collision body is not in the scene.
        """
        visual = not collision_only
        if scene_xml is None:
            spec = assembly_spec(assembly, base_pose, visual=visual)
            what = f"assembly {assembly.sequence!r}"
        else:
            spec = place_in_scene(assembly, scene_xml, base_pose, frames, visual=visual)
            what = f"assembly {assembly.sequence!r} in {scene_xml}"
        try:
            if collision_only:
                rules = CollisionRules.compile(spec, assembly, collision_bodies, what=what)
                model = rules.model
            else:
                model = compile_spec(spec, what)
                rules = CollisionRules.build(model, assembly, collision_bodies)
        except BackendError as exc:
            raise SynthesisError(collision_bodies_error(source, scene_xml, exc)) from None
        names = [info.name for info in assembly.joints]
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        return cls(
            model, np.array([model.jnt_qposadr[j] for j in jid]),
            np.array([model.jnt_dofadr[j] for j in jid]), rules,
        )  # fmt: skip


def find_collision(sm: SceneModel, q: np.ndarray, data: mujoco.MjData) -> str:
    """Empty if configuration ``q`` (robot joints, model order) is free, else the contact."""
    return sm.rules.verdict(q, data)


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
        """Empty if ``cand``'s joint path and a start-up move from rest to it are collision
        free, else the first collision."""
        assert cand.q_path is not None, "the kinematic stage runs first"
        built = _scene(cand, task, library)
        sm, data = built.sm, built.data
        configs, segment = dense_path(cand.q_path, self.resolution)
        for q, w in zip(configs, segment, strict=True):
            why = find_collision(sm, q, data)
            if why:
                step = int(task.waypoint_indices[w])
                return f"{why} on the joint path near t={task.t[step]:.3f} s (step {step})"
        arm = ArmModel.from_assembly(built.assembly, task.base_pose)
        via, why = collision_free_via(
            arm, np.zeros(arm.n), cand.q_path[0][arm.arm], lambda q: find_collision(sm, q, data)
        )
        if via is None:
            return f"{why} on the start-up move from rest (no route around it found)"
        return ""

    def waypoints_collide(self, cand: Candidate, task: SynthesisTask, library: object) -> bool:
        """Whether a configuration of ``cand``'s joint path at a waypoint collides: a yes/no
        answer that :meth:`check` would give too (the dense path holds every waypoint's
        configuration), for ruling out another branch cheaply."""
        assert cand.q_path is not None, "the kinematic stage runs first"
        built = _scene(cand, task, library)
        return any(built.sm.rules.collides(q, built.data) for q in cand.q_path)


@dataclass(frozen=True, eq=False)
class _Built:
    """The candidate's scene model, kept while its branches are judged (one candidate)."""

    key: tuple[str, SynthesisTask, object]
    assembly: Assembly
    sm: SceneModel
    data: mujoco.MjData


_last: list[_Built] = []


def _scene(cand: Candidate, task: SynthesisTask, library: object) -> _Built:
    """``cand``'s assembly compiled into the task's scene; the last one is kept, so the
    branches of one candidate (and the collision stage after the kinematic stage) compile it
    once. The same assembly, task and library give the same model."""
    held = _last[0] if _last else None
    same = held is not None and held.key[1] is task and held.key[2] is library
    if held is not None and same and held.key[0] == cand.sequence:
        return held
    assembly = Assembly.from_names(cand.names, library)  # type: ignore[arg-type]
    sm = SceneModel.build(
        assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames,
        collision_only=True,  # the same verdicts, cheaper to compile and to check
        source=task.source,
    )  # fmt: skip
    _last[:] = [_Built((cand.sequence, task, library), assembly, sm, mujoco.MjData(sm.model))]
    return _last[0]
