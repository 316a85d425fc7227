"""The MJCF assembler: one MuJoCo model per assembly, built with ``MjSpec``.

Each module becomes a fragment spec (cached), generated from its module data, whose root
body sits at the mating pose of its proximal connector (:mod:`flexauto.assembly.mjcf_module`).
Fragments are attached connector to connector (``site.attach_body`` at the previous module's
``distal`` site) with the prefix ``m<index>_``. The assembler then adds contact exclusions
for bodies that touch by construction and names the end-effector's site ``tcp``.

Conventions of the generated model: radians (``compiler.degree = False`` on every spec, see
mujoco #2480); physics at 2 kHz; collision geoms in group 3, visual meshes in group 2 with
collisions off; a torque (motor) actuator per active joint with ``ctrlrange`` = peak torque.

MuJoCo refuses a moving body whose rigidly attached group has no mass (mjMINVAL, mujoco
#1086), which happens where two timor joint modules with massless output bodies meet (IMPROV
``21,22``). Such a body, and only such a body, gets ``BOUND_MASS`` and ``BOUND_INERTIA``: far
below any module's data, so the dynamics do not change measurably, and models MuJoCo accepts
as they are keep their module data unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from itertools import combinations
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf_module import module_spec, new_spec, set_pose
from flexauto.errors import ModelError
from flexauto.geometry import SE3

__all__ = [
    "BOUND_INERTIA",
    "BOUND_MASS",
    "PHYSICS_TIMESTEP",
    "assembly_spec",
    "build_mjmodel",
    "compile_spec",
    "module_spec",
    "move_frames",
    "place_in_scene",
]

PHYSICS_TIMESTEP = 0.0005  # [s], 2 kHz
BOUND_MASS = 1e-9  # [kg]: mass of a moving body whose rigid group has none (see module doc)
BOUND_INERTIA = 1e-15  # [kg m^2]: its principal moments


def assembly_spec(
    assembly: Assembly,
    base_pose: SE3 | None = None,
    into: mujoco.MjSpec | None = None,
    visual: bool = True,
) -> mujoco.MjSpec:
    """Attach the fragments of ``assembly`` into one spec (not compiled).

    Args:
        assembly: The module sequence.
        base_pose: Pose of the base module's mounting frame in the world (default: origin).
        into: A spec to build the robot into (a scene, in radians); default: a new spec.
        visual: False: the modules without their visual geoms (a collision-only model).
    """
    spec = into if into is not None else new_spec()
    if into is None:
        spec.modelname = assembly.sequence.replace(",", "-")
    spec.option.timestep = PHYSICS_TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    mount = spec.worldbody.add_frame()
    set_pose(mount, base_pose or SE3.identity())
    parent_site = None
    module_bodies: list[list[str]] = []
    for k, module in enumerate(assembly.modules):
        prefix = assembly.prefix(k)
        child = module_spec(module, visual)
        root = child.worldbody.first_body()
        try:
            if parent_site is None:
                mount.attach_body(root, prefix, "")
            else:
                parent_site.attach_body(root, prefix, "")
        except Exception as exc:  # MuJoCo raises plain ValueError / mujoco.FatalError
            raise ModelError(
                f"assembly {assembly.sequence!r}: attaching module {k} '{module.label}' "
                f"failed: {exc}"
            ) from exc
        parent_site = spec.site(prefix + "distal")
        module_bodies.append([prefix + b.name for b in module.bodies])
    tcp = spec.site(assembly.prefix(len(assembly.modules) - 1) + "tcp")
    tcp.name = "tcp"
    # Bodies that touch by construction: all pairs within a module and between neighbours.
    pairs: set[tuple[str, str]] = set()
    for k, names in enumerate(module_bodies):
        pairs.update(combinations(names, 2))
        if k + 1 < len(module_bodies):
            pairs.update((a, b) for a in names for b in module_bodies[k + 1])
    for a, b in sorted(pairs):
        exclude = spec.add_exclude()
        exclude.bodyname1, exclude.bodyname2 = a, b
    _bound_massless_moving(spec.worldbody)
    return spec


def _welded_mass(body: mujoco.MjsBody) -> float:
    """Mass of ``body`` and of the bodies rigidly attached to it (no joint between) [kg]."""
    return body.mass + sum(_welded_mass(c) for c in body.bodies if not c.joints)


def _bound_massless_moving(body: mujoco.MjsBody) -> None:
    for child in body.bodies:
        if child.joints and _welded_mass(child) <= 0.0:
            child.mass = BOUND_MASS
            child.inertia = np.full(3, BOUND_INERTIA)
        _bound_massless_moving(child)


def build_mjmodel(assembly: Assembly, base_pose: SE3 | None = None) -> mujoco.MjModel:
    """Assemble and compile ``assembly``.

    Raises:
        ModelError: MuJoCo rejected the model (the message names the assembly).
    """
    spec = assembly_spec(assembly, base_pose)
    return compile_spec(spec, f"assembly {assembly.sequence!r}")


def compile_spec(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    """Compile ``spec``, turning MuJoCo's errors into :class:`ModelError` naming ``what``."""
    try:
        return spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError with its compiler message
        raise ModelError(f"{what}: MuJoCo rejected the model: {exc}") from exc


def move_frames(
    spec: mujoco.MjSpec,
    frames: Mapping[str, SE3],
    follower: str | None = None,
    where: str = "scene",
) -> None:
    """Move the scene's task frames: each frame's pose (world) replaces the pose of the body
    of that name, or of the body carrying a site of that name (top-level bodies). The body
    ``follower`` (an object lying on the ``pick`` frame) keeps its pose relative to ``pick``.

    Raises:
        ModelError: A frame matches no body or site of the scene.
    """
    obj = spec.body(follower) if follower else None
    for name, pose in frames.items():
        body = spec.body(name)
        if body is None:
            site = spec.site(name)
            if site is None:
                raise ModelError(
                    f"{where}: frame {name!r} matches no body or site; name a body or site "
                    "of the scene MJCF after each task frame"
                )
            body = site.parent
        old = SE3.from_pos_quat(np.array(body.pos), np.array(body.quat))
        set_pose(body, pose)
        if name == "pick" and obj is not None:
            obj_pose = SE3.from_pos_quat(np.array(obj.pos), np.array(obj.quat))
            set_pose(obj, pose @ old.inverse() @ obj_pose)


def place_in_scene(
    assembly: Assembly,
    scene_xml: Path | str,
    base_pose: SE3 | None = None,
    frames: Mapping[str, SE3] | None = None,
    follower: str | None = None,
    visual: bool = True,
) -> mujoco.MjSpec:
    """The scene's spec with the robot built into it at ``base_pose``.

    The scene keeps its names; the robot's are those of :func:`assembly_spec`. The scene
    must declare ``<compiler angle="radian"/>``: attaching radian fragments into a degree
    spec rescales their joint ranges (mujoco #2480).

    Args:
        assembly: The robot.
        scene_xml: The scene MJCF.
        base_pose: Pose of the robot's mounting frame (default: world origin).
        frames: Task frame poses that move the scene's bodies (see :func:`move_frames`).
        follower: Body that follows the ``pick`` frame (the object to pick).
        visual: False: the robot's modules without their visual geoms.

    Raises:
        ModelError: The scene cannot be read, is not in radians, or a frame matches nothing.
    """
    try:
        scene = mujoco.MjSpec.from_file(str(scene_xml))
    except Exception as exc:
        raise ModelError(f"{scene_xml}: MuJoCo cannot read the scene: {exc}") from exc
    if scene.compiler.degree:
        raise ModelError(
            f'{scene_xml}: the scene reads angles in degrees; add <compiler angle="radian"/>'
        )
    if frames:
        move_frames(scene, frames, follower, str(scene_xml))
    return assembly_spec(assembly, base_pose, into=scene, visual=visual)
