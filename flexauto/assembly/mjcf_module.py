"""One module's MJCF fragment, built with ``MjSpec`` from its module data.

The root body sits at the mating pose of the module's proximal connector; each body carries
its inertial as principal moments and axes, its geoms (collision geoms in group 3, visual ones
in group 2 with collisions off; ``visual=False`` leaves the visual ones out) and each joint
below it with, unless passive, a torque (motor) actuator whose ``ctrlrange`` is the peak
torque (none for an unlimited drive); the connectors and the tcp are sites. Specs are in
radians (``compiler.degree = False``, mujoco #2480) and cached per module object.
"""

from __future__ import annotations

import mujoco
import numpy as np

from flexauto.assembly.assembly import mating, module_tree
from flexauto.geometry import SE3
from flexauto.modules.data import Geom, Inertial, Joint, ModuleData

__all__ = ["module_spec", "new_spec", "set_pose"]

_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}
_fragment_cache: dict[tuple[int, bool], tuple[ModuleData, mujoco.MjSpec]] = {}


def new_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    return spec


def set_pose(element: object, pose: SE3) -> None:
    element.pos = pose.translation  # type: ignore[attr-defined]
    element.quat = pose.quaternion  # type: ignore[attr-defined]


def _add_geom(spec: mujoco.MjSpec, body: mujoco.MjsBody, geom: Geom, name: str) -> None:
    g = body.add_geom()
    g.name = name
    g.type = _GEOM_TYPES[geom.kind]
    set_pose(g, geom.pose)
    g.rgba = geom.rgba
    if geom.friction is not None:
        friction = np.array([1.0, 0.005, 0.0001])  # MuJoCo's defaults fill missing entries
        friction[: len(geom.friction)] = geom.friction
        g.friction = friction
    if geom.solref is not None:
        g.solref = geom.solref
    if geom.solimp is not None:
        solimp = np.array([0.9, 0.95, 0.001, 0.5, 2.0])  # MuJoCo's defaults fill the rest
        solimp[: len(geom.solimp)] = geom.solimp
        g.solimp = solimp
    g.priority = geom.priority
    if geom.kind == "mesh":
        assert geom.mesh is not None
        mesh_name = f"{name}_mesh"
        mesh = spec.add_mesh()
        mesh.name = mesh_name
        mesh.file = str(geom.mesh)
        mesh.scale = geom.scale
        g.meshname = mesh_name
    else:
        size = np.zeros(3)
        size[: len(geom.size)] = geom.size
        g.size = size
    if geom.collision:
        g.group = 3
    else:
        g.contype, g.conaffinity, g.group = 0, 0, 2
        g.mass = 0.0
        g.density = 0.0


def _on(flag: bool) -> mujoco.mjtLimited:
    return mujoco.mjtLimited.mjLIMITED_TRUE if flag else mujoco.mjtLimited.mjLIMITED_FALSE


def _add_joint(spec: mujoco.MjSpec, mj_body: mujoco.MjsBody, joint: Joint) -> None:
    """The joint into ``mj_body`` (child frame) and, unless passive, its torque actuator."""
    to_joint = joint.pose_child.inverse()
    j = mj_body.add_joint()
    j.name = joint.name
    revolute = joint.kind == "revolute"
    j.type = mujoco.mjtJoint.mjJNT_HINGE if revolute else mujoco.mjtJoint.mjJNT_SLIDE
    j.pos = to_joint.translation
    j.axis = to_joint.rotation[:, 2]
    bounded = bool(np.isfinite(joint.lower) and np.isfinite(joint.upper))
    j.range = (joint.lower, joint.upper) if bounded else (0.0, 0.0)
    j.limited = _on(bounded)
    j.damping = (joint.friction_viscous, 0.0, 0.0)  # mujoco 4: polynomial coefficients
    j.frictionloss = joint.friction_coulomb
    j.armature = joint.armature
    j.stiffness = (joint.stiffness, 0.0, 0.0)
    j.springref = joint.spring_ref
    if joint.passive:
        return
    capped = bool(np.isfinite(joint.peak_torque))  # inf: an unlimited drive
    if capped:
        j.actfrcrange = (-joint.peak_torque, joint.peak_torque)
    j.actfrclimited = _on(capped)
    act = spec.add_actuator()
    act.name = joint.name
    act.target = joint.name
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    if capped:
        act.ctrlrange = (-joint.peak_torque, joint.peak_torque)
    act.ctrllimited = _on(capped)


def _set_inertial(mj_body: mujoco.MjsBody, inertial: Inertial) -> None:
    """Mass, centre of mass and the inertia tensor as principal moments and axes."""
    mj_body.explicitinertial = True
    mj_body.mass = inertial.mass
    mj_body.ipos = inertial.com
    if inertial.mass > 0:
        moments, axes = np.linalg.eigh(inertial.inertia)
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        mj_body.iquat = SE3.from_rotation(axes).quaternion
        mj_body.inertia = moments
    else:
        mj_body.inertia = np.zeros(3)


def _build_fragment(module: ModuleData, visual: bool = True) -> mujoco.MjSpec:
    spec = new_spec()
    bodies: dict[str, mujoco.MjsBody] = {}
    for body, joint in module_tree(module):
        if joint is None:
            mj_body = spec.worldbody.add_body()
            set_pose(mj_body, mating(module))
        else:
            mj_body = bodies[joint.parent].add_body()
            set_pose(mj_body, joint.pose_parent @ joint.pose_child)
            _add_joint(spec, mj_body, joint)
        mj_body.name = body.name
        _set_inertial(mj_body, body.inertial)
        for i, geom in enumerate(body.geoms):
            if visual or geom.collision:  # (names keep the module data's geom index)
                _add_geom(spec, mj_body, geom, f"{body.name}_g{i}")
        bodies[body.name] = mj_body
    sites = [(conn.body, conn.name, conn.pose) for conn in module.connectors]
    if module.tcp is not None:
        sites.append((module.tcp[0], "tcp", module.tcp[1]))
    for body_name, name, pose in sites:
        site = bodies[body_name].add_site()
        site.name = name
        set_pose(site, pose)
    return spec


def module_spec(module: ModuleData, visual: bool = True) -> mujoco.MjSpec:
    """The fragment spec of one module (cached per module object; returns a copy).

    ``visual=False``: without the visual geoms (and their meshes), for a collision-only model
    (``CollisionRules.compile``).
    """
    cached = _fragment_cache.get((id(module), visual))
    if cached is None or cached[0] is not module:
        cached = (module, _build_fragment(module, visual))
        _fragment_cache[id(module), visual] = cached
    return cached[1].copy()
