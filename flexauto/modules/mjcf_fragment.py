"""Read one module from an MJCF fragment and its sidecar TOML.

A fragment (``modules_xml/<name>.xml``) holds one body tree under ``<worldbody>``: explicit
``<inertial>`` on every body, ``hinge`` / ``slide`` joints with ``range`` and, when actuated,
``actuatorfrcrange``; ``damping`` is the viscous friction, ``frictionloss`` the Coulomb
friction, ``armature`` the reflected rotor inertia. Sites named ``proximal``, ``distal`` and
``tcp`` are the connectors and the tool centre point. Poses are ``pos`` plus ``quat`` (w, x, y,
z), ``axisangle``, ``euler`` (the compiler's ``eulerseq``), ``xyaxes`` or ``zaxis``, angles in
the compiler's unit (MJCF's default is degrees).

The sidecar ``<name>.toml`` holds what MJCF cannot: kind, identity, per-joint velocity,
acceleration and gear ratio, connector types. Both files together are one module's single
source of truth; the assembler and the pinocchio builder only read the resulting
:class:`~flexauto.modules.data.ModuleData`.

The subset is read with ElementTree (hand-written: MuJoCo's own parser would reject a bad
inertia before we could name the field); tests check it against MuJoCo's compiled fragment.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from flexauto.errors import ModuleError
from flexauto.files import check_keys, read_text, read_toml, table
from flexauto.geometry import SE3
from flexauto.modules.data import (
    Body,
    Connector,
    Geom,
    Identity,
    Inertial,
    Joint,
    ModuleData,
)
from flexauto.modules.plausibility import check_inertia, check_mass, check_mesh_path

__all__ = ["load_fragment"]

_KINDS = ("base", "joint", "link", "eef")
_GEOM_KINDS = ("box", "cylinder", "sphere", "capsule", "mesh")
_GEOM_SIZES = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2, "mesh": 0}  # numbers used
_ALT_ORIENTATION = ("axisangle", "euler", "xyaxes", "zaxis")


def _floats(el: ET.Element, attr: str, n: int | None, where: str, default: Any = None) -> Any:
    raw = el.get(attr)
    if raw is None:
        return default
    try:
        vals = tuple(float(v) for v in raw.split())
    except ValueError:
        raise ModuleError(f"{where}: field '{attr}' = {raw!r} is not a list of numbers") from None
    if n is not None and len(vals) != n:
        raise ModuleError(f"{where}: field '{attr}' = {raw!r} needs {n} numbers")
    if not all(np.isfinite(vals)):
        raise ModuleError(f"{where}: field '{attr}' = {raw!r}; expected finite numbers")
    return vals


def _int(el: ET.Element, attr: str, where: str, default: str = "1") -> int:
    raw = el.get(attr, default)
    try:
        return int(raw)
    except ValueError:
        raise ModuleError(f"{where}: field '{attr}' = {raw!r} is not an integer") from None


def _pose(el: ET.Element, where: str, degree: bool = False, eulerseq: str = "xyz") -> SE3:
    """``pos`` plus one of MuJoCo's orientations: ``quat``, ``axisangle``, ``euler``,
    ``xyaxes`` or ``zaxis`` (angles in degrees when the fragment's compiler says so)."""
    given = [a for a in ("quat", *_ALT_ORIENTATION) if el.get(a) is not None]
    if len(given) > 1:
        raise ModuleError(f"{where}: orientation given twice ({', '.join(given)}); give one")
    pos = _floats(el, "pos", 3, where, (0.0, 0.0, 0.0))
    unit = np.pi / 180 if degree else 1.0
    if el.get("axisangle") is not None:
        *axis, angle = _floats(el, "axisangle", 4, where)
        if np.linalg.norm(axis) < 1e-9:
            raise ModuleError(f"{where}: field 'axisangle' has a zero axis")
        rotvec = np.asarray(axis) / np.linalg.norm(axis) * angle * unit
        return SE3(Rotation.from_rotvec(rotvec).as_matrix(), np.asarray(pos))
    if el.get("euler") is not None:
        angles = np.asarray(_floats(el, "euler", 3, where)) * unit
        return SE3(_euler(eulerseq, angles), np.asarray(pos))
    if el.get("xyaxes") is not None:
        v = np.asarray(_floats(el, "xyaxes", 6, where))
        x = v[:3] / np.linalg.norm(v[:3])
        y = v[3:] - (v[3:] @ x) * x
        if np.linalg.norm(y) < 1e-9:
            raise ModuleError(f"{where}: field 'xyaxes' has parallel axes")
        y = y / np.linalg.norm(y)
        return SE3(np.column_stack([x, y, np.cross(x, y)]), np.asarray(pos))
    if el.get("zaxis") is not None:
        z = np.asarray(_floats(el, "zaxis", 3, where))
        if np.linalg.norm(z) < 1e-9:
            raise ModuleError(f"{where}: field 'zaxis' is zero")
        return SE3(_frame_with_z(z), np.asarray(pos))
    quat = _floats(el, "quat", 4, where, (1.0, 0.0, 0.0, 0.0))
    if np.linalg.norm(quat) < 1e-9:
        raise ModuleError(f"{where}: field 'quat' = {quat} is zero")
    return SE3.from_pos_quat(pos, quat)


def _euler(seq: str, angles: np.ndarray) -> np.ndarray:
    """MuJoCo's Euler convention, letter by letter: a lowercase axis rotates with the frame
    (post-multiplied), an uppercase one is fixed (pre-multiplied); scipy cannot mix them."""
    R = np.eye(3)
    for letter, angle in zip(seq, angles, strict=True):
        step = Rotation.from_rotvec(np.eye(3)["xyz".index(letter.lower())] * angle).as_matrix()
        R = R @ step if letter.islower() else step @ R
    return R


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is ``axis`` (the shortest rotation from z)."""
    z = axis / np.linalg.norm(axis)
    c = float(z[2])
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross([0.0, 0.0, 1.0], z)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


MAX_XML_DEPTH = 64  # deepest accepted element nesting of a fragment


def _check_depth(root: ET.Element, path: Path) -> None:
    """Refuse element nesting deeper than ``MAX_XML_DEPTH`` (iteratively)."""
    stack = [(root, 1)]
    while stack:
        el, d = stack.pop()
        if d > MAX_XML_DEPTH:
            raise ModuleError(f"{path}: elements nested deeper than {MAX_XML_DEPTH} levels")
        stack.extend((c, d + 1) for c in el)


class _Reader:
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
            self.meshes[mname] = (resolved, _floats(mesh, "scale", 3, where, (1.0, 1.0, 1.0)))
        self.bodies: list[Body] = []
        self.joints: list[Joint] = []
        self.sites: dict[str, tuple[str, SE3]] = {}

    def pose(self, el: ET.Element, where: str) -> SE3:
        """The element's pose under this fragment's angle unit and Euler sequence."""
        return _pose(el, where, self.degree, self.eulerseq)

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
        mass = _floats(inertial, "mass", 1, where, (float("nan"),))[0]
        check_mass(mass, where)
        frame = self.pose(inertial, where)
        diag = _floats(inertial, "diaginertia", 3, where)
        full = _floats(inertial, "fullinertia", 6, where)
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
        size = _floats(el, "size", None, where, ())
        need = _GEOM_SIZES[kind]
        if len(size) > 3 or len(size) < need or not all(0 < v < 1e6 for v in size[:need]):
            raise ModuleError(
                f"{where}: field 'size' = {list(size)}; a {kind} needs {need} positive "
                "length(s) [m] (at most 3 numbers)"
            )
        contype, conaffinity = (_int(el, key, where) for key in ("contype", "conaffinity"))
        rgba = _floats(el, "rgba", 4, where, (0.7, 0.7, 0.75, 1.0))
        friction = _floats(el, "friction", None, where)
        solref = _floats(el, "solref", 2, where)
        solimp = _floats(el, "solimp", None, where)
        if solimp is not None and not (
            len(solimp) in (3, 5) and 0 < solimp[0] < 1 and 0 < solimp[1] < 1 and solimp[2] > 0
        ):
            raise ModuleError(
                f"{where}: field 'solimp' = {list(solimp)}; accepted: 3 or 5 numbers "
                "'dmin dmax width [midpoint power]' with 0 < dmin, dmax < 1 and width > 0 [m]"
            )
        priority = _int(el, "priority", where, "0")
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
        axis = np.array(_floats(el, "axis", 3, where, (0.0, 0.0, 1.0)))
        if np.linalg.norm(axis) < 1e-9:
            raise ModuleError(f"{where}: field 'axis' is zero")
        rng = _floats(el, "range", 2, where)
        if rng is None:
            raise ModuleError(f"{where}: field 'range' is missing; every joint needs limits")
        scale = np.pi / 180 if (self.degree and jtype == "hinge") else 1.0
        frc = _floats(el, "actuatorfrcrange", 2, where)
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
        to_joint = SE3(_frame_with_z(axis), _floats(el, "pos", 3, where, (0.0, 0.0, 0.0)))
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


def _connector(name: str, site: tuple[str, SE3], spec: dict[str, Any]) -> Connector:
    return Connector(
        name,
        site[0],
        site[1],
        type=str(spec.get("type", "default")),
        gender=str(spec.get("gender", {"proximal": "f", "distal": "m"}.get(name, "h"))),
        size=float(spec.get("size", 0.0)),
    )


def load_fragment(path: Path, library_root: Path) -> ModuleData:
    """Read ``path`` (MJCF) and ``path.with_suffix('.toml')`` into module data.

    Raises:
        ModuleError: The files are missing, malformed or hold an invalid value (a value of
            the wrong type that a specific check does not name is reported with both files).
    """
    try:
        return _load_fragment(path, library_root)
    except (ValueError, TypeError, OverflowError, ZeroDivisionError, KeyError, AttributeError,
            IndexError) as exc:  # fmt: skip
        raise ModuleError(
            f"{path} (+ {path.with_suffix('.toml').name}): malformed value "
            f"({type(exc).__name__}: {str(exc)[:120]})"
        ) from None


_SIDECAR_KEYS = ("kind", "description", "identity", "joints", "connectors")
_IDENTITY_KEYS = ("type_id", "vendor_id", "product_code", "rated_torque", "can")
_JOINT_KEYS: tuple[str, ...] = ("velocity", "acceleration", "gear_ratio", "passive")
_CONNECTOR_KEYS: tuple[str, ...] = ("type", "gender", "size")


def _check_sidecar_keys(sidecar: dict[str, Any], where: Path) -> None:
    """The sidecar's keys (the joint names are checked once the fragment is read): a typo
    (``acceleraton``, ``colour``) was silently ignored, or named as a missing field.

    Raises:
        ModuleError: An unknown key or table, naming the file, the table and what is accepted.
    """
    check_keys(sidecar, _SIDECAR_KEYS, str(where), ModuleError)
    for key, accepted in (("identity", _IDENTITY_KEYS), ("connectors", ("proximal", "distal"))):
        check_keys(table(sidecar.get(key, {}), f"{where}: [{key}]", ModuleError), accepted,
                   f"{where}: [{key}]", ModuleError)  # fmt: skip
    table(sidecar.get("joints", {}), f"{where}: [joints]", ModuleError)
    for group, keys in (("joints", _JOINT_KEYS), ("connectors", _CONNECTOR_KEYS)):
        for name, entry in sidecar.get(group, {}).items():
            there = f"{where}: [{group}.{name}]"
            check_keys(table(entry, there, ModuleError), keys, there, ModuleError)


def _load_fragment(path: Path, library_root: Path) -> ModuleData:
    sidecar_path = path.with_suffix(".toml")
    if not sidecar_path.is_file():
        raise ModuleError(f"{path}: sidecar file '{sidecar_path.name}' is missing")
    sidecar = read_toml(sidecar_path, ModuleError)
    _check_sidecar_keys(sidecar, sidecar_path)
    reader = _Reader(path, library_root)
    reader.read(sidecar)
    kind = sidecar.get("kind")
    if kind not in _KINDS:
        raise ModuleError(f"{sidecar_path}: field 'kind' = {kind!r}; accepted: {_KINDS}")
    conn_spec = sidecar.get("connectors", {})
    connectors = tuple(
        _connector(n, reader.sites[n], conn_spec.get(n, {}))
        for n in ("proximal", "distal")
        if n in reader.sites
    )
    ident = sidecar.get("identity", {})
    identity = Identity(
        type_id=int(ident.get("type_id", 0)),
        vendor_id=int(ident.get("vendor_id", 0)),
        product_code=int(ident.get("product_code", 0)),
        rated_torque=tuple(float(t) for t in ident.get("rated_torque", ())),
        can=dict(ident.get("can", {})),
    )
    data = ModuleData(
        name=reader.name,
        kind=kind,
        bodies=tuple(reader.bodies),
        joints=tuple(reader.joints),
        connectors=connectors,
        identity=identity,
        source=path,
        tcp=reader.sites.get("tcp"),
        description=str(sidecar.get("description", "")),
    )
    names = [j.name for j in data.joints]
    if len(set(names)) == len(names):  # (repeated names: plausibility.check_module names them)
        there = f"{sidecar_path}: [joints]"  # (a table: checked above)
        check_keys(sidecar.get("joints", {}), names, there, ModuleError)
    return data
