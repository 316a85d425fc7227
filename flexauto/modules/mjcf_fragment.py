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
The body tree is read by :class:`~flexauto.modules.mjcf_reader.FragmentReader` (attribute
values and poses: :mod:`flexauto.modules.mjcf_values`); this module reads the sidecar and
puts both together.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from flexauto.errors import ModuleError
from flexauto.files import check_keys, read_toml, table
from flexauto.geometry import SE3
from flexauto.modules.data import Connector, Identity, ModuleData
from flexauto.modules.mjcf_reader import FragmentReader

__all__ = ["load_fragment"]

_KINDS = ("base", "joint", "link", "eef")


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
    reader = FragmentReader(path, library_root)
    world = reader.xml.find("worldbody")
    names = [str(j.get("name")) for j in (world.iter("joint") if world is not None else ())]
    if len(set(names)) == len(names):  # (repeated names: plausibility.check_module names them)
        there = f"{sidecar_path}: [joints]"  # before reading: a [joints.X] for no joint of
        check_keys(sidecar.get("joints", {}), names, there, ModuleError)  # the XML is named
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
    return data
