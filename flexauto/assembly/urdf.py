"""URDF export of an assembly (pinocchio has no URDF writer, pinocchio #2048).

One URDF link per pinocchio joint, carrying that joint's combined inertia and its modules'
visual and collision shapes; link frames are joint frames (axis z); the tcp is a link on a
fixed joint, so ``pinocchio.buildModelFromUrdf`` gives the same joints, in the same order,
and a frame ``tcp``. Damping and friction are written as ``<dynamics>`` for other tools;
rotor inertia has no URDF element and is listed in ``assembly.json`` instead.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from flexauto.assembly.pinocchio_model import RobotModel
from flexauto.geometry import SE3
from flexauto.modules.data import Geom

__all__ = ["urdf_string"]


_UNLIMITED = 1e300  # URDF parsers reject 'inf'; an unlimited drive or joint is written so


def _limit(value: float) -> str:
    return f"{float(np.clip(value, -_UNLIMITED, _UNLIMITED)):.17g}"


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.17g}" for v in np.asarray(values, dtype=float).ravel())


def _origin(parent: ET.Element, T: SE3 | pin.SE3) -> None:
    R, p = np.asarray(T.rotation), np.asarray(T.translation)
    with warnings.catch_warnings():  # at gimbal lock scipy picks yaw = 0: still exact
        warnings.simplefilter("ignore", UserWarning)
        rpy = Rotation.from_matrix(R).as_euler("xyz")  # URDF: fixed-axis roll, pitch, yaw
    ET.SubElement(parent, "origin", xyz=_fmt(p), rpy=_fmt(rpy))


def _shape(
    parent: ET.Element, tag: str, geom: Geom, placement: SE3, meshes: dict[Path, str]
) -> None:
    el = ET.SubElement(parent, tag)
    _origin(el, placement @ geom.pose)
    g = ET.SubElement(el, "geometry")
    if geom.kind == "box":
        ET.SubElement(g, "box", size=_fmt(2 * np.array(geom.size[:3])))
    elif geom.kind == "sphere":
        ET.SubElement(g, "sphere", radius=f"{geom.size[0]:.17g}")
    elif geom.kind in ("cylinder", "capsule"):  # URDF has no capsule: cylinder of the same core
        ET.SubElement(
            g, "cylinder", radius=f"{geom.size[0]:.17g}", length=f"{2 * geom.size[1]:.17g}"
        )
    elif geom.mesh is not None:
        ET.SubElement(
            g,
            "mesh",
            filename=meshes.get(geom.mesh, str(geom.mesh)),
            scale=_fmt(np.array(geom.scale)),
        )


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # ixx ixy ixz iyy iyz izz


def _inertial(link: ET.Element, inertia: pin.Inertia) -> None:
    if inertia.mass <= 0:
        return
    el = ET.SubElement(link, "inertial")
    ET.SubElement(el, "origin", xyz=_fmt(inertia.lever), rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{inertia.mass:.17g}")
    I = inertia.inertia  # noqa: E741 (the inertia tensor)
    entries = {f"i{'xyz'[a]}{'xyz'[b]}": f"{I[a, b]:.17g}" for a, b in _UPPER}
    ET.SubElement(el, "inertia", entries)


def _joint(root: ET.Element, robot: RobotModel, j: int, link_of: dict[int, str]) -> None:
    model = robot.model
    info = {i.name: i for i in robot.assembly.joints}[model.names[j]]
    kind = "revolute" if info.joint.kind == "revolute" else "prismatic"
    el = ET.SubElement(root, "joint", name=model.names[j], type=kind)
    _origin(el, model.jointPlacements[j])
    ET.SubElement(el, "parent", link=link_of[model.parents[j]])
    ET.SubElement(el, "child", link=link_of[j])
    ET.SubElement(el, "axis", xyz="0 0 1")
    limits = {"lower": info.joint.lower, "upper": info.joint.upper,
              "effort": info.joint.peak_torque, "velocity": info.joint.velocity}  # fmt: skip
    ET.SubElement(el, "limit", {k: _limit(v) for k, v in limits.items()})
    ET.SubElement(el, "dynamics", damping=f"{info.joint.friction_viscous:.17g}",
                  friction=f"{info.joint.friction_coulomb:.17g}")  # fmt: skip


def urdf_string(robot: RobotModel, meshes: dict[Path, str] | None = None) -> str:
    """The URDF of ``robot`` (every number with 17 significant digits: exact doubles).

    Args:
        robot: The pinocchio model with its module data.
        meshes: Mesh file -> path to write in the URDF (default: absolute paths).
    """
    meshes = meshes or {}
    model, assembly = robot.model, robot.assembly
    root = ET.Element("robot", name=assembly.sequence.replace(",", "-"))
    link_of = {0: "base_link"} | {j: f"{model.names[j]}_link" for j in range(1, model.njoints)}
    links = {j: ET.SubElement(root, "link", name=name) for j, name in link_of.items()}
    for j, link in links.items():
        _inertial(link, model.inertias[j])
    # Shapes of each module body, placed by the body frames of the pinocchio model.
    for k, module in enumerate(assembly.modules):
        for body in module.bodies:
            frame = model.frames[
                model.getFrameId(assembly.prefix(k) + body.name, pin.FrameType.BODY)
            ]
            placement = SE3(frame.placement.rotation, frame.placement.translation)
            for geom in body.geoms:
                tag = "collision" if geom.collision else "visual"
                _shape(links[frame.parentJoint], tag, geom, placement, meshes)
    for j in range(1, model.njoints):
        _joint(root, robot, j, link_of)
    tcp = model.frames[robot.tcp_frame]
    ET.SubElement(root, "link", name="tcp")
    el = ET.SubElement(root, "joint", name="tcp_joint", type="fixed")
    _origin(el, tcp.placement)
    ET.SubElement(el, "parent", link=link_of[tcp.parentJoint])
    ET.SubElement(el, "child", link="tcp")
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
