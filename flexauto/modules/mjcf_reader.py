"""The body tree of one MJCF module fragment, read element by element.

:class:`FragmentReader` reads the subset of MJCF a module fragment may use (see
:mod:`flexauto.modules.mjcf_fragment`) with ElementTree: it refuses DOCTYPE / ENTITY
declarations, nesting deeper than ``MAX_XML_DEPTH``, ``<default>`` / ``<include>`` /
``<frame>`` / ``<replicate>`` and ``class`` / ``childclass`` / ``fromto``; it reads the
compiler's angle unit and Euler sequence, the meshes (inside the library), and under the one
root body every body's inertial, geoms, joint (with the sidecar's joint data) and sites. A
jointless child body is folded into its parent (mass, inertia about the joint centre of mass,
geoms).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.errors import ModuleError
from flexauto.files import read_text
from flexauto.geometry import SE3
from flexauto.modules.data import Body, Geom, Inertial, Joint
from flexauto.modules.mjcf_values import attr_floats, attr_int, attr_pose, frame_with_z
from flexauto.modules.plausibility import check_inertia, check_mass, check_mesh_path

__all__ = ["MAX_XML_DEPTH", "FragmentReader"]

_GEOM_KINDS = ("box", "cylinder", "sphere", "capsule", "mesh")
_GEOM_SIZES = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2, "mesh": 0}  # numbers used


MAX_XML_DEPTH = 64  # deepest accepted element nesting of a fragment


def _check_depth(root: ET.Element, path: Path) -> None:
    """Refuse element nesting deeper than ``MAX_XML_DEPTH`` (iteratively)."""
    stack = [(root, 1)]
    while stack:
        el, d = stack.pop()
        if d > MAX_XML_DEPTH:
            raise ModuleError(f"{path}: elements nested deeper than {MAX_XML_DEPTH} levels")
        stack.extend((c, d + 1) for c in el)


class FragmentReader:
    """One fragment's XML, checked on reading; :meth:`read` then fills ``bodies``, ``joints``
    and ``sites`` (site name -> (body, pose in that body)).

    Args:
        path: The fragment (``.xml``).
        library_root: The library's folder: every mesh file must lie inside it.
    """

    def __init__(self, path: Path, library_root: Path) -> None:
        self.path = path
        self.root_dir = library_root
        text = read_text(path, ModuleError)
        if "<!DOCTYPE" in text or "<!ENTITY" in text:
            raise ModuleError(f"{path}: DOCTYPE/ENTITY declarations are not accepted in MJCF")
        try:
            self.xml = ET.fromstring(text)
        except ET.ParseError as exc:
            raise ModuleError(f"{path}: not valid XML: {exc}") from None
        _check_depth(self.xml, path)
        self.name = self.xml.get("model") or path.stem
        for tag in ("default", "include", "frame", "replicate"):
            if self.xml.find(f".//{tag}") is not None:
                raise ModuleError(
                    f"{path}: module '{self.name}' uses <{tag}>, which module fragments do not "
                    "support; write the attributes on each body, joint, geom and site"
                )
        for el in self.xml.iter():
            bad = {"class", "childclass", "fromto"} & set(el.attrib)
            if bad:
                raise ModuleError(
                    f"{path}: module '{self.name}', <{el.tag} name={el.get('name')!r}> uses "
                    f"{sorted(bad)}; give pos and an orientation (and explicit sizes) instead"
                )
        compiler = self.xml.find("compiler")
        self.degree = compiler is None or compiler.get("angle", "degree") == "degree"
        self.eulerseq = "xyz" if compiler is None else compiler.get("eulerseq", "xyz")
        if len(self.eulerseq) != 3 or set(self.eulerseq.lower()) - set("xyz"):
            raise ModuleError(f"{path}: compiler eulerseq = {self.eulerseq!r}; e.g. 'xyz', 'XYZ'")
        meshdir = compiler.get("meshdir", "") if compiler is not None else ""
        self.meshes: dict[str, tuple[Path, tuple[float, float, float]]] = {}
        for mesh in self.xml.iter("mesh"):
            mname = mesh.get("name") or Path(mesh.get("file", "")).stem
            where = f"{path}: module '{self.name}', mesh '{mname}'"
            file = mesh.get("file")
            if not file:
                raise ModuleError(f"{where}: field 'file' is missing")
            resolved = check_mesh_path(path.parent / meshdir / file, library_root, where)
            self.meshes[mname] = (resolved, attr_floats(mesh, "scale", 3, where, (1.0, 1.0, 1.0)))
        self.bodies: list[Body] = []
        self.joints: list[Joint] = []
        self.sites: dict[str, tuple[str, SE3]] = {}

    def pose(self, el: ET.Element, where: str) -> SE3:
        """The element's pose under this fragment's angle unit and Euler sequence."""
        return attr_pose(el, where, self.degree, self.eulerseq)

    def where(self, what: str) -> str:
        return f"{self.path}: module '{self.name}', {what}"

    def read(self, sidecar: dict[str, Any]) -> None:
        world = self.xml.find("worldbody")
        roots = [] if world is None else world.findall("body")
        if len(roots) != 1:
            raise ModuleError(
                f"{self.path}: module '{self.name}' needs exactly one body under <worldbody>, "
                f"found {len(roots)}"
            )
        self.joint_data = sidecar.get("joints", {})
        self._body(roots[0], None, SE3.identity(), None)

    def _inertial(self, el: ET.Element, bname: str) -> Inertial:
        inertial = el.find("inertial")
        where = self.where(f"body '{bname}'")
        if inertial is None:
            raise ModuleError(f"{where}: has no <inertial>; give mass and inertia explicitly")
        mass = attr_floats(inertial, "mass", 1, where, (float("nan"),))[0]
        check_mass(mass, where)
        frame = self.pose(inertial, where)
        diag = attr_floats(inertial, "diaginertia", 3, where)
        full = attr_floats(inertial, "fullinertia", 6, where)
        if diag is not None:
            principal = np.diag(diag)
        elif full is not None:
            xx, yy, zz, xy, xz, yz = full
            principal = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        else:
            raise ModuleError(f"{where}: <inertial> needs 'diaginertia' or 'fullinertia'")
        check_inertia(principal, where)
        R = frame.rotation
        return Inertial(mass, frame.translation, R @ principal @ R.T)

    def _geom(self, el: ET.Element, bname: str, offset: SE3) -> Geom:
        gname = el.get("name", "(unnamed)")
        where = self.where(f"body '{bname}', geom '{gname}'")
        mesh_name = el.get("mesh")
        kind = el.get("type", "mesh" if mesh_name else "sphere")
        if kind not in _GEOM_KINDS:
            raise ModuleError(f"{where}: field 'type' = {kind!r}; accepted: {_GEOM_KINDS}")
        mesh, scale = None, (1.0, 1.0, 1.0)
        if kind == "mesh":
            if mesh_name not in self.meshes:
                raise ModuleError(f"{where}: mesh {mesh_name!r} is not declared in <asset>")
            mesh, scale = self.meshes[mesh_name]
        size = attr_floats(el, "size", None, where, ())
        need = _GEOM_SIZES[kind]
        if len(size) > 3 or len(size) < need or not all(0 < v < 1e6 for v in size[:need]):
            raise ModuleError(
                f"{where}: field 'size' = {list(size)}; a {kind} needs {need} positive "
                "length(s) [m] (at most 3 numbers)"
            )
        contype, conaffinity = (attr_int(el, key, where) for key in ("contype", "conaffinity"))
        rgba = attr_floats(el, "rgba", 4, where, (0.7, 0.7, 0.75, 1.0))
        friction = attr_floats(el, "friction", None, where)
        solref = attr_floats(el, "solref", 2, where)
        solimp = attr_floats(el, "solimp", None, where)
        if solimp is not None and not (
            len(solimp) in (3, 5) and 0 < solimp[0] < 1 and 0 < solimp[1] < 1 and solimp[2] > 0
        ):
            raise ModuleError(
                f"{where}: field 'solimp' = {list(solimp)}; accepted: 3 or 5 numbers "
                "'dmin dmax width [midpoint power]' with 0 < dmin, dmax < 1 and width > 0 [m]"
            )
        priority = attr_int(el, "priority", where, "0")
        return Geom(
            kind,  # type: ignore[arg-type]
            size,
            offset @ self.pose(el, where),
            collision=bool(contype or conaffinity),
            mesh=mesh,
            scale=scale,
            rgba=rgba,
            friction=friction,
            solref=solref,
            solimp=solimp,
            priority=priority,
        )

    def _joint(self, el: ET.Element, parent: str, child: str, body_pose: SE3) -> Joint:
        jname = el.get("name")
        where = self.where(f"joint '{jname}'")
        if not jname:
            raise ModuleError(self.where(f"body '{child}': every joint needs a name"))
        jtype = el.get("type", "hinge")
        if jtype not in ("hinge", "slide"):
            raise ModuleError(f"{where}: field 'type' = {jtype!r}; accepted: hinge, slide")
        axis = np.array(attr_floats(el, "axis", 3, where, (0.0, 0.0, 1.0)))
        if np.linalg.norm(axis) < 1e-9:
            raise ModuleError(f"{where}: field 'axis' is zero")
        rng = attr_floats(el, "range", 2, where)
        if rng is None:
            raise ModuleError(f"{where}: field 'range' is missing; every joint needs limits")
        scale = np.pi / 180 if (self.degree and jtype == "hinge") else 1.0
        frc = attr_floats(el, "actuatorfrcrange", 2, where)
        extra = dict(self.joint_data.get(jname, {}))
        passive = bool(extra.pop("passive", False))
        if frc is None and not passive:  # not silently unactuated: the module loses its DOF
            raise ModuleError(
                f"{where}: field 'actuatorfrcrange' is missing; an actuated joint needs its "
                f"torque limit (a passive joint says passive = true in [joints.{jname}] of "
                f"{self.path.with_suffix('.toml').name})"
            )
        for key in ("velocity", "acceleration"):
            if not passive and key not in extra:  # (read as 0: "must be > 0" named no file)
                raise ModuleError(
                    f"{where}: field '{key}' is missing; an actuated joint needs it in "
                    f"[joints.{jname}] of {self.path.with_suffix('.toml').name} "
                    "(a positive number, inf: no limit)"
                )
        gear = float(extra.pop("gear_ratio", 1.0))
        armature = float(el.get("armature", "0"))
        to_joint = SE3(frame_with_z(axis), attr_floats(el, "pos", 3, where, (0.0, 0.0, 0.0)))
        return Joint(
            name=jname,
            kind="revolute" if jtype == "hinge" else "prismatic",
            parent=parent,
            child=child,
            pose_parent=body_pose @ to_joint,
            pose_child=to_joint.inverse(),
            lower=rng[0] * scale,
            upper=rng[1] * scale,
            peak_torque=0.0 if frc is None else float(max(abs(frc[0]), abs(frc[1]))),
            velocity=float(extra.pop("velocity", 0.0)),
            acceleration=float(extra.pop("acceleration", 0.0)),
            gear_ratio=gear,
            motor_inertia=armature / gear**2,
            friction_coulomb=float(el.get("frictionloss", "0")),
            friction_viscous=float(el.get("damping", "0")),
            stiffness=float(el.get("stiffness", "0")),
            spring_ref=float(el.get("springref", "0")),
            passive=passive,
        )

    def _body(self, el: ET.Element, parent: str | None, body_pose: SE3, into: str | None) -> None:
        """Read ``el``; a jointless child body is folded into its parent (``into``)."""
        bname = el.get("name") or f"body{len(self.bodies)}"
        joints = el.findall("joint")
        if len(joints) > 1:
            raise ModuleError(self.where(f"body '{bname}' has {len(joints)} joints; one at most"))
        offset = SE3.identity()
        if into is None or joints:
            inertial = self._inertial(el, bname)
            geoms = tuple(self._geom(g, bname, offset) for g in el.findall("geom"))
            self.bodies.append(Body(bname, inertial, geoms))
            if joints:
                assert parent is not None
                self.joints.append(self._joint(joints[0], parent, bname, body_pose))
            owner = bname
        else:  # rigid child: merge geometry and mass into the owner body
            owner, offset = into, body_pose
            self._merge(owner, el, bname, offset)
        for site in el.findall("site"):
            sname = site.get("name", "")
            if sname and sname in self.sites:  # MuJoCo refuses it; which one was meant?
                raise ModuleError(self.where(f"site '{sname}' is defined twice; names are unique"))
            self.sites[sname] = (owner, offset @ self.pose(site, self.where(f"site '{sname}'")))
        for child in el.findall("body"):
            pose = offset @ self.pose(child, self.where(f"body '{child.get('name')}'"))
            self._body(child, owner, pose, owner)

    def _merge(self, owner: str, el: ET.Element, bname: str, offset: SE3) -> None:
        i = next(k for k, b in enumerate(self.bodies) if b.name == owner)
        base = self.bodies[i]
        add = self._inertial(el, bname)
        m = base.inertial.mass + add.mass
        c1, c2 = base.inertial.com, offset.apply(add.com)
        com = (base.inertial.mass * c1 + add.mass * c2) / m
        I2 = offset.rotation @ add.inertia @ offset.rotation.T

        def shift(mass: float, d: np.ndarray) -> np.ndarray:
            return mass * (d @ d * np.eye(3) - np.outer(d, d))

        inertia = (
            base.inertial.inertia
            + shift(base.inertial.mass, c1 - com)
            + I2
            + shift(add.mass, c2 - com)
        )
        geoms = base.geoms + tuple(self._geom(g, bname, offset) for g in el.findall("geom"))
        self.bodies[i] = Body(owner, Inertial(m, com, inertia), geoms)
