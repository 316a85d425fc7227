"""What the rest-collision scene (:mod:`flexauto.synthesis.rest`) is built from: the task's
scene with every module copy of a set added on a free joint of its own, parked ``PARK`` apart
(built from the same fragments as the assembler's models, so the geoms are identical), and
each module's rest data (:class:`RestModule`: its exit frame at rest, the rigid groups it
adds, its joints' rest values, the tool's tip and how deep it may press)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco

from flexauto.assembly.assembly import mating, module_tree
from flexauto.assembly.mjcf import module_spec, move_frames
from flexauto.geometry import SE3
from flexauto.modules.data import Joint, ModuleData
from flexauto.synthesis.centre_chain import chain_to, joint_motion
from flexauto.synthesis.task import SynthesisTask

__all__ = ["PARK", "RestModule", "add_copies", "give_mass", "scene_spec"]

PARK = 50.0  # [m]: spacing of the parked (unused) module copies, far from everything


def _rest_value(module: ModuleData, joint: Joint) -> float:
    """A joint's value at rest: arm joints 0, passive slides at their upper limit, tool
    joints (fingers) at the lower limit (open) -- ``ArmModel``'s unloaded tool."""
    if joint.passive:
        return joint.upper
    if module.kind == "eef":
        return joint.lower
    return 0.0


def give_mass(body: mujoco.MjsBody) -> None:
    """Mass for moving bodies MuJoCo would refuse as massless (masses play no part here)."""
    for child in body.bodies:
        if child.joints and child.mass <= 0.0:
            child.mass, child.inertia = 1e-3, [1e-6, 1e-6, 1e-6]
        give_mass(child)


def scene_spec(task: SynthesisTask) -> mujoco.MjSpec:
    """The task's scene (its frames moved to the task's poses), or an empty world."""
    if task.scene_xml is not None:
        spec = mujoco.MjSpec.from_file(str(task.scene_xml))
        if task.frames:
            move_frames(spec, task.frames, None, str(task.scene_xml))
    else:
        spec = mujoco.MjSpec()
        spec.compiler.degree = False
    return spec


def add_copies(
    spec: mujoco.MjSpec, modules: Sequence[ModuleData], counts: Sequence[int]
) -> list[list[str]]:
    """Add ``counts[i]`` copies of every module, each on a free joint of its own holder
    body, parked apart; per type, the body prefix of each copy."""
    copies: list[list[str]] = []
    k = 0
    for i, (module, count) in enumerate(zip(modules, counts, strict=True)):
        prefixes = []
        for c in range(count):
            prefix = f"rest{i}_{c}_"
            holder = spec.worldbody.add_body()
            holder.name = prefix + "holder"
            holder.pos = [PARK * (k + 1), PARK, PARK]
            holder.add_freejoint()
            holder.mass, holder.inertia = 1.0, [1.0, 1.0, 1.0]  # (no effect on contacts)
            root = module_spec(module).worldbody.first_body()
            holder.add_frame().attach_body(root, prefix, "")
            prefixes.append(prefix)
            k += 1
        copies.append(prefixes)
    return copies


@dataclass(frozen=True, eq=False)
class RestModule:
    """One module at rest.

    Attributes:
        through: Its exit frame (distal connector) in its entry frame, at rest.
        joints: Joints on the chain to the exit (or tcp): the rigid groups it adds.
        group: Per body name, the joints between the module's root and that body on the way
            to the exit; None for bodies off that chain (fingers).
        rest_q: Per joint name, its value at rest.
        tip: The body carrying the tcp (tools), else "".
        tip_travel: How deep the tip may press at rest: the passive slide's travel [m].
    """

    through: SE3
    joints: int
    group: dict[str, int | None]
    rest_q: dict[str, float]
    tip: str
    tip_travel: float

    @classmethod
    def of(cls, module: ModuleData) -> RestModule:
        """The rest data of ``module``."""
        frame = {module.root.name: mating(module)}
        rest_q = {j.name: _rest_value(module, j) for j in module.joints}
        for body, joint in module_tree(module):
            if joint is not None:
                move = joint_motion(joint, rest_q[joint.name])
                frame[body.name] = frame[joint.parent] @ joint.pose_parent @ move @ joint.pose_child
        conn = module.connector("distal")
        end = (conn.body, conn.pose) if conn is not None else module.tcp
        through = frame[end[0]] @ end[1] if end is not None else SE3.identity()
        end_body = end[0] if end is not None else module.root.name
        chain = chain_to(module, end_body)  # the joints from the root to the exit
        group: dict[str, int | None] = {b.name: None for b in module.bodies}
        group[chain[0].parent if chain else end_body] = 0
        for k, joint in enumerate(chain, 1):
            group[joint.child] = k  # joints between the root and this body (serial chain)
        tip = module.tcp[0] if module.tcp is not None else ""
        travel = sum(
            j.upper - j.lower for j in module.joints if j.passive and j.kind == "prismatic"
        )
        return cls(through, len(chain), group, rest_q, tip, float(travel))
