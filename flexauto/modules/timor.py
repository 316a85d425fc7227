"""Import of timor-python / CoBRA module databases (``modules.json``).

Conventions of the format (see timor-python's ``Module.py``): bodies carry mass, inertia about
the centre of mass and ``r_com``; joints are placed by ``poseParent`` (joint frame in the
parent body) and ``poseChild`` (child body in the joint frame) and move about their z axis;
connectors are 4x4 poses in their body whose z points out of the module; a female connector
is a module's proximal side, a male one its distal side; a ``base`` connector mounts to the
world and an ``eef`` connector is the tool centre point. Bodies with zero mass and inertia are
frame-only bodies and are accepted.

Collision meshes given as VRML ``.wrl`` convex decompositions (MuJoCo cannot read VRML) are
split into their convex pieces, each written once as an STL file into a cache folder
(``$FLEXAUTO_CACHE`` or ``~/.cache/flexauto``, keyed by the file's content hash:
:mod:`flexauto.modules.timor_meshes`); other unreadable formats fall back to the body's
visual mesh, whose convex hull MuJoCo collides.
"""

from __future__ import annotations

import warnings
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.errors import FlexautoWarning, ModuleError
from flexauto.files import float_array, read_json
from flexauto.geometry import SE3
from flexauto.modules.data import Body, Connector, Geom, Identity, Inertial, Joint, ModuleData
from flexauto.modules.plausibility import triangle_violation
from flexauto.modules.timor_fields import (
    IgnoredField,
    Reorthonormalised,
    connector_gender,
    connector_size,
    entries,
    flag,
    geometry_entries,
    joint_fields,
    number,
)
from flexauto.modules.timor_fields import pose as read_pose
from flexauto.modules.timor_meshes import timor_geoms, vrml_convex_pieces

__all__ = [
    "connector_gender",
    "connector_size",
    "read_timor_json",
    "repair_inertia",
    "vrml_convex_pieces",
]

_JOINT_TYPES = {  # timor's TimorJointType names of an actuated joint
    "revolute": "revolute", "continuous": "revolute", "revolute_active": "revolute",
    "JointModelRZ": "revolute", "prismatic": "prismatic", "prismatic_active": "prismatic",
    "JointModelPZ": "prismatic",
}  # fmt: skip


def _body(b: dict[str, Any], db_path: Path, bwhere: str) -> Body:
    """One body of a timor module: inertial, visual and collision geometry.

    A body whose collision meshes cannot be read collides with its visual geometry.
    """
    com = float_array(b.get("r_com", [0, 0, 0]), f"{bwhere}: r_com", ModuleError, shape=(3,))
    inertia = b.get("inertia", np.zeros((3, 3)))
    inertial = Inertial(
        number(b, "mass", 0.0, bwhere),
        com,
        float_array(inertia, f"{bwhere}: inertia", ModuleError, shape=(3, 3)),
    )
    seen, touch = (geometry_entries(b.get(k), f"{bwhere}: {k}") for k in ("visual", "collision"))
    visual = timor_geoms(seen, False, db_path.parent, bwhere)
    collision = timor_geoms(touch, True, db_path.parent, bwhere)
    if not collision and any(c.get("type") == "mesh" for c in touch):
        collision = [Geom(g.kind, g.size, g.pose, True, g.mesh, g.scale) for g in visual]
    return Body(str(b["ID"]), inertial, tuple(visual + collision))


def _connectors(
    b: dict[str, Any], bwhere: str
) -> tuple[list[Connector], str | None, tuple[str, SE3] | None]:
    """The connectors of one body, the module kind they imply and the tcp they define.

    Returns:
        (connectors, ``"base"`` or ``"eef"`` from the last such connector or None,
        (body, pose) of the last ``eef`` connector or None).
    """
    connectors: list[Connector] = []
    kind: str | None = None
    tcp: tuple[str, SE3] | None = None
    for c in entries(b, "connectors", bwhere):
        pose = read_pose(c["pose"], f"{bwhere}, connector '{c.get('ID')}'")
        # timor's defaults: type '' and gender hermaphroditic; genders may be spelled out
        ctype, gender = str(c.get("type", "")), connector_gender(c.get("gender"))
        size = connector_size(c.get("size"), f"{bwhere}, connector '{c.get('ID')}'")
        if ctype == "base":
            kind = "base"
            connectors.append(Connector("base", str(b["ID"]), pose, ctype, gender, size))
        elif ctype == "eef":
            kind = "eef"
            tcp = (str(b["ID"]), pose)
        else:
            if gender not in ("f", "m"):  # which end is proximal would be a guess
                raise ModuleError(
                    f"{bwhere}, connector '{c.get('ID')}': gender {gender!r}; accepted 'f' "
                    "(the proximal side) and 'm' (the distal side) -- hermaphroditic "
                    "connectors are not supported"
                )
            name = "proximal" if gender == "f" else "distal"
            connectors.append(Connector(name, str(b["ID"]), pose, ctype, gender, size))
    return connectors, kind, tcp


def _joint(j: dict[str, Any], where: str) -> Joint:
    """One joint of a timor module (drive limits default to none, ``inf``, as in timor).

    Raises:
        ModuleError: The joint type is not revolute or prismatic, a position limit is
            missing, a field is unknown or given twice (``joint_fields``), or a pose is not
            rigid.
    """
    jwhere = f"{where}, joint '{j.get('ID')}'"
    jtype = _JOINT_TYPES.get(j.get("type", "revolute"), j.get("type"))
    if jtype not in ("revolute", "prismatic"):
        raise ModuleError(
            f"{jwhere}: field 'type' = {j.get('type')!r}; accepted: revolute, prismatic (and "
            f"timor's aliases {', '.join(sorted(_JOINT_TYPES))}); fixed and passive joint "
            "types are not supported"
        )
    drive, lim = joint_fields(j, jwhere)
    for key in ("positionLower", "positionUpper"):  # timor itself refuses a joint without
        if key not in lim:
            raise ModuleError(
                f"{jwhere}: field 'limits.{key}' is missing; a joint needs positionLower and "
                "positionUpper (finite, rad or m); the drive limits peakTorque, velocity and "
                "acceleration default to Infinity (no limit)"
            )
    inf = float("inf")
    return Joint(
        name=str(j["ID"]),
        kind="revolute" if jtype == "revolute" else "prismatic",  # (one of the two, checked)
        parent=str(j["parent"]),
        child=str(j["child"]),
        pose_parent=read_pose(drive.get("poseParent", np.eye(4)), jwhere, "poseParent"),
        pose_child=read_pose(drive.get("poseChild", np.eye(4)), jwhere, "poseChild"),
        lower=number(lim, "positionLower", 0.0, jwhere, "limits."),
        upper=number(lim, "positionUpper", 0.0, jwhere, "limits."),
        peak_torque=number(drive, "peakTorque", inf, jwhere, "limits."),
        velocity=number(drive, "velocity", inf, jwhere, "limits."),
        acceleration=number(drive, "acceleration", inf, jwhere, "limits."),
        gear_ratio=number(drive, "gearRatio", 1.0, jwhere),  # 0 refused by check_module
        motor_inertia=number(drive, "motorInertia", 0.0, jwhere),
        friction_coulomb=number(drive, "frictionCoulomb", 0.0, jwhere),
        friction_viscous=number(drive, "frictionViscous", 0.0, jwhere),
        passive=flag(j, "passive", jwhere),
    )


def _module(raw: dict[str, Any], db_path: Path) -> ModuleData:
    header = raw.get("header", {})
    mid = str(header.get("ID", ""))
    where = f"{db_path}: module '{mid}' ({header.get('name', '?')})"
    if not mid:
        raise ModuleError(f"{db_path}: a module has no header.ID")
    bodies, connectors, tcp = [], [], None
    kind = "link"
    for b in entries(raw, "bodies", where):
        bwhere = f"{where}, body '{b.get('ID')}'"
        bodies.append(_body(b, db_path, bwhere))
        body_connectors, body_kind, body_tcp = _connectors(b, bwhere)
        connectors += body_connectors
        kind = body_kind or kind
        tcp = body_tcp or tcp
    for side, gender in (("proximal", "f"), ("distal", "m")):
        ends = [c.body for c in connectors if c.name == side]
        if len(ends) > 1:  # a branching module: the assembler builds serial chains
            raise ModuleError(
                f"{where}: {len(ends)} {side} ({gender}) connectors (bodies {ends}); a module "
                "of a serial chain has one 'f' and one 'm' connector besides base / eef"
            )
    joints = [_joint(j, where) for j in entries(raw, "joints", where)]
    if joints:
        kind = "joint" if kind == "link" else kind
    # Order bodies so that the root (the one no joint moves) comes first.
    moved = {j.child for j in joints}
    bodies.sort(key=lambda b: b.name in moved)
    return ModuleData(
        name=mid,
        kind=kind,  # type: ignore[arg-type]
        bodies=tuple(bodies),
        joints=tuple(joints),
        connectors=tuple(connectors),
        identity=Identity(type_id=_numeric_id(mid) or 0),
        source=db_path,
        tcp=tcp,
        description=f"timor module {header.get('name', mid)}",
        alias=str(header.get("name", "")),
    )


def _numeric_id(mid: str) -> int | None:
    """A module ID that is a CAN module type ID (0x2000, u32): IMPROV's ``"21"``, else None."""
    try:
        value = int(mid)
    except ValueError:
        return None
    return value if 0 < value < 2**32 else None


def _type_ids(modules: list[ModuleData]) -> list[ModuleData]:
    """Give every module a type ID of its own (the CAN twin's drives report it in 0x2000 and
    discovery names the module by it): numeric IDs are their own; a named ID (``J2``,
    ``base``) gets a digest of its name, the next free number on a clash (so does a second
    numeric ID of the same value, ``007`` after ``7``). Before, every named module had type 0,
    so discovery found each node to be the database's first module."""
    own: dict[int, str] = {}  # numeric type -> the first module that has it ('7' before '007')
    for m in modules:
        if (n := _numeric_id(m.name)) is not None:
            own.setdefault(n, m.name)
    taken = set(own)
    out = []
    for m in modules:
        n = _numeric_id(m.name)
        if n is None or own[n] != m.name:
            type_id = zlib.crc32(m.name.encode()) | 0x8000_0000  # above any catalogue number
            while type_id in taken:
                type_id = 0x8000_0000 | (type_id + 1) & 0xFFFF_FFFF
            taken.add(type_id)
            m = replace(m, identity=replace(m.identity, type_id=type_id))
        out.append(m)
    return out


def read_timor_json(path: Path) -> list[ModuleData]:
    """Read every module of a timor ``modules.json`` (unvalidated).

    Raises:
        ModuleError: The file is missing, not JSON, or a module is malformed.
    """
    if not Path(path).exists():
        raise ModuleError(f"{path}: module database not found")
    raw = read_json(path, ModuleError, max_depth=64, allow_nan=True)  # Infinity: unlimited
    entries = raw.get("modules") if isinstance(raw, dict) else raw
    if not isinstance(entries, list):
        raise ModuleError(f"{path}: expected {{'modules': [...]}}")
    out = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for entry in entries:
            try:
                out.append(_module(entry, path))
            except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
                header = entry.get("header") if isinstance(entry, dict) else None
                mid = header.get("ID", "?") if isinstance(header, dict) else "?"
                raise ModuleError(f"{path}: module '{mid}' is malformed: {exc!r}") from None
    _warn_per_file(path, caught)
    return _type_ids(out)


_WARNED: set[str] = set()  # messages given in this process (and its forked workers)


def _warn_per_file(path: Path, caught: list[warnings.WarningMessage]) -> None:
    """One :class:`FlexautoWarning` per kind for the file's ignored fields and re-
    orthonormalised poses (the first few named), once per process: a synthesis worker
    reading the database again says nothing new; other warnings are passed on as they were."""
    kinds = {
        IgnoredField: "joint fields ignored as timor ignores them",
        Reorthonormalised: "poses re-orthonormalised (printed with few digits?)",
    }
    for kind, what in kinds.items():
        items = [str(w.message).removeprefix(f"{path}: ") for w in caught if w.category is kind]
        more = f"; and {len(items) - 3} more" if len(items) > 3 else ""
        text = f"{path}: {len(items)} {what}: {'; '.join(items[:3])}{more}"
        if items and text not in _WARNED:
            _WARNED.add(text)
            warnings.warn(FlexautoWarning(text), stacklevel=3)
    for w in caught:
        if w.category not in kinds:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)


def repair_inertia(module: ModuleData) -> tuple[ModuleData, list[str]]:
    """Raise the smaller principal moments of bodies that violate the triangle inequality
    just enough to satisfy it (same principal axes); returns the module and what changed."""
    changes, bodies = [], []
    for body in module.bodies:
        I = body.inertial.inertia  # noqa: E741 (the inertia tensor)
        if body.inertial.mass > 0 and triangle_violation(I) is not None:
            w, V = np.linalg.eigh(I)
            big = int(np.argmax(w))
            small = [i for i in range(3) if i != big]
            factor = w[big] / w[small].sum() * (1 + 1e-6)  # strictly inside the bound
            w2 = w.copy()
            w2[small] *= factor
            fixed = V @ np.diag(w2) @ V.T
            changes.append(
                f"module '{module.label}', body '{body.name}': principal "
                f"moments {np.round(w, 8).tolist()} -> {np.round(w2, 8).tolist()} kg m^2"
            )
            body = Body(
                body.name, Inertial(body.inertial.mass, body.inertial.com, fixed), body.geoms
            )
        bodies.append(body)
    if not changes:
        return module, []
    return ModuleData(
        module.name,
        module.kind,
        tuple(bodies),
        module.joints,
        module.connectors,
        module.identity,
        module.source,
        module.tcp,
        module.description,
        module.alias,
    ), changes
