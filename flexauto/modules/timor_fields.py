"""Field readers of timor-python / CoBRA ``modules.json`` entries, as timor reads them.

Each returns the value in flexauto's terms or raises :class:`~flexauto.errors.ModuleError`
naming ``where`` (file, module, body / joint / connector), the field, the bad value and what is
accepted: 4x4 poses, positive primitive lengths, JSON numbers (``Infinity`` included), flags
(timor's ``'True'`` / ``'false'`` strings too), connector genders (``female`` / ``male`` /
``hermaphroditic`` spelled out) and sizes (``[]`` none, ``[x]`` one number, several as a tuple;
compared by :func:`flexauto.modules.data.sizes_fit`).
"""

from __future__ import annotations

import difflib
import warnings
from typing import Any

import numpy as np

from flexauto.errors import FlexautoWarning, ModuleError
from flexauto.files import float_array
from flexauto.geometry import SE3

__all__ = [
    "IgnoredField", "Reorthonormalised", "connector_gender", "connector_size", "entries",
    "flag", "geometry_entries", "joint_fields", "length", "number", "pose",
]  # fmt: skip

_GENDERS = {"female": "f", "male": "m", "hermaphroditic": "h"}  # timor's Gender names
RIGID_TOL = 1e-3  # |R R^T - I|, |det R - 1| a pose may be off (re-orthonormalised) at most
EXACT_TOL = 1e-6  # ... without a warning (a rotation printed with 6 digits is off by ~1e-7)
TYPO_MATCH = 0.8  # difflib ratio from which an unknown key is taken for a misspelt field
_JOINT_OWN = ("ID", "parent", "child", "type", "passive", "limits")  # read by these names only
_POSITION = {"positionlower": "positionLower", "lower": "positionLower",
             "positionupper": "positionUpper", "upper": "positionUpper"}  # fmt: skip
_DRIVE = {  # timor's spellings (any case) of a drive field -> its JSON name
    "peaktorque": "peakTorque", "torque_limit": "peakTorque", "velocity": "velocity",
    "velocity_limit": "velocity", "acceleration": "acceleration",
    "acceleration_limit": "acceleration", "poseparent": "poseParent",
    "parent2joint": "poseParent", "posechild": "poseChild", "joint2child": "poseChild",
    "gearratio": "gearRatio", "gear_ratio": "gearRatio", "motorinertia": "motorInertia",
    "motor_inertia": "motorInertia", "frictioncoulomb": "frictionCoulomb",
    "friction_coulomb": "frictionCoulomb", "frictionviscous": "frictionViscous",
    "friction_viscous": "frictionViscous",
}  # fmt: skip


class IgnoredField(FlexautoWarning):
    """A joint field ignored as timor ignores it (``where: 'key'``; gathered per file)."""


class Reorthonormalised(FlexautoWarning):
    """A pose re-orthonormalised (``where: 'key' off by x``; gathered per file)."""


def pose(raw: Any, where: str, key: str = "pose") -> SE3:
    """A 4x4 homogeneous pose, finite and rigid; a rotation off orthonormal by up to
    ``RIGID_TOL`` (printed with few digits: 0.7071 for cos 45 deg is off by ~2e-5) is
    re-orthonormalised (the nearest rotation, which both models then use; a
    :class:`FlexautoWarning` above ``EXACT_TOL``).

    Raises:
        ModuleError: Not 4x4, not finite, a rotation off by more than ``RIGID_TOL`` or with
            det <= 0, or a last row other than ``[0, 0, 0, 1]``, naming ``where``, ``key``
            and how far off it is.
    """
    T = np.asarray(raw, dtype=float)
    if T.shape != (4, 4):
        raise ModuleError(f"{where}: {key} must be a 4x4 matrix, got shape {T.shape}")
    T = float_array(T, f"{where}: {key}", ModuleError, shape=(4, 4))
    R = T[:3, :3]
    det = float(np.linalg.det(R))
    off = max(float(np.abs(R @ R.T - np.eye(3)).max()), abs(det - 1.0))
    row = float(np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max())
    if off > RIGID_TOL or det <= 0 or row > EXACT_TOL:
        raise ModuleError(
            f"{where}: field '{key}' is no rigid transform (its rotation rows "
            f"{np.round(R, 6).tolist()} off orthonormal by {off:.3g}, last row "
            f"{np.round(T[3], 6).tolist()}); accepted: a rotation orthonormal within "
            f"{RIGID_TOL:g} with det +1 and the last row [0, 0, 0, 1]"
        )
    if off > 1e-12:  # the nearest rotation (polar factor), so MuJoCo and pinocchio agree
        U, _, Vt = np.linalg.svd(R)
        R = U @ Vt
        if off > EXACT_TOL:
            warnings.warn(Reorthonormalised(f"{where}: '{key}' off by {off:.2g}"), stacklevel=2)
    return SE3(R, T[:3, 3])


def joint_fields(j: dict[str, Any], where: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """A timor joint's drive fields and position limits by their JSON names.

    As timor's ``Joint.from_json_data`` reads them: a drive field (``gearRatio``,
    ``peakTorque``, ``poseChild``, ...) in the joint or in its ``limits``, in any case or by
    timor's parameter name (``gear_ratio``, ``velocity_limit``, ``joint2child``); a position
    limit in ``limits`` as ``positionLower`` / ``lower``. Refused: a key that is probably a
    misspelt field (``gearRatoi``, whose value would silently not count, as in timor) or a
    position limit outside ``limits``, and a field given twice (``gearRatio`` beside
    ``gear_ratio``: timor takes one of them). Any other key (``description``) is ignored as
    timor ignores it, with a :class:`FlexautoWarning` naming it.

    Returns:
        (drive fields, position limits), each by JSON name.

    Raises:
        ModuleError: ``limits`` is no JSON object, a key is misspelt or misplaced, or a
            field repeats.
    """
    lim = j.get("limits", {})
    if not isinstance(lim, dict):
        raise ModuleError(f"{where}: field 'limits' = {lim!r}; accepted: a JSON object")
    drive: dict[str, Any] = {}
    position: dict[str, Any] = {}
    spelt: dict[str, str] = {}
    items = [(k, v, "") for k, v in j.items() if k not in _JOINT_OWN]
    for key, value, prefix in items + [(k, v, "limits.") for k, v in lim.items()]:
        name = _DRIVE.get(str(key).lower()) or (prefix and _POSITION.get(str(key).lower()))
        if not name:
            hint = _hint(key, prefix)
            if hint:  # a misspelt field, or one in the wrong place: its value would not count
                raise ModuleError(f"{where}: unknown field '{prefix}{key}'{hint}")
            warnings.warn(IgnoredField(f"{where}: '{prefix}{key}'"), stacklevel=2)
            continue
        if name in spelt:
            raise ModuleError(
                f"{where}: fields '{spelt[name]}' and '{prefix}{key}' both give '{name}' "
                "(timor would take one of them); give it once"
            )
        spelt[name] = f"{prefix}{key}"
        (position if name in _POSITION.values() else drive)[name] = value
    return drive, position


def _hint(key: Any, prefix: str) -> str:
    """``' (did you mean ...?); accepted: ...'`` for an unknown joint field ``key`` that is
    probably a misspelt field (``TYPO_MATCH``) or a position limit outside ``limits``, else
    ``''`` (a key timor ignores, such as ``description``)."""
    if not prefix and str(key).lower() in _POSITION:
        return " (a position limit: timor reads it inside 'limits' only)"
    known = sorted(set(_DRIVE.values()) | set(_POSITION.values() if prefix else _JOINT_OWN))
    spellings = {**_DRIVE, **(_POSITION if prefix else {k.lower(): k for k in _JOINT_OWN})}
    near = difflib.get_close_matches(str(key).lower(), list(spellings), 1, TYPO_MATCH)
    if not near:
        return ""
    return f" (did you mean '{spellings[near[0]]}'?); accepted: {', '.join(known)}"


def length(p: Any, key: str, where: str) -> float:
    """Geometry parameter ``key`` of ``p``: a positive finite length [m]."""
    value = p.get(key) if isinstance(p, dict) else None
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < 1e6:
        raise ModuleError(
            f"{where}: geometry parameter {key!r} = {value!r}; expected a positive length [m]"
        )
    return float(value)


def connector_gender(raw: Any) -> str:
    """A timor connector ``gender``: ``f`` / ``female``, ``m`` / ``male``, ``h`` /
    ``hermaphroditic`` (timor's default when none is given) as one letter; other values as
    they are (refused where the gender decides the side)."""
    text = "h" if raw is None else str(raw)
    return _GENDERS.get(text, text)


def connector_size(raw: Any, where: str) -> float | tuple[float, ...]:
    """A timor connector ``size``: ``[x]`` or ``x`` -> x, ``[]`` or none -> 0 (not given),
    ``[x, y, ...]`` -> the tuple (compared as timor compares them, see ``sizes_fit``).

    Raises:
        ModuleError: An entry is not a finite number >= 0.
    """
    values = [] if raw is None else raw if isinstance(raw, list) else [raw]
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v < 1e9:
            raise ModuleError(
                f"{where}: field 'size' = {raw!r}; accepted: a list of finite numbers >= 0 "
                "([] when the connector has no size)"
            )
    if len(values) > 1:
        return tuple(float(v) for v in values)
    return float(values[0]) if values else 0.0


def number(d: dict[str, Any], key: str, default: float, where: str, prefix: str = "") -> float:
    """``d[key]`` as a float (``default`` when absent); JSON numbers only, Infinity included.

    Raises:
        ModuleError: The value is a string, null, a list, ... naming the field.
    """
    value = d.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        hint = " (Infinity: no limit)" if key in ("peakTorque", "velocity", "acceleration") else ""
        raise ModuleError(f"{where}: field '{prefix}{key}' = {value!r}; accepted: a number{hint}")
    return float(value)


def flag(d: dict[str, Any], key: str, where: str) -> bool:
    """``d[key]`` as a bool: true / false, or timor's strings 'True' / 'true' / 'False' /
    'false' (a string "false" is not True, as Python's bool() would make it)."""
    value = d.get(key, False)
    if isinstance(value, bool):
        return value
    if value in ("True", "true", "False", "false"):
        return value in ("True", "true")
    raise ModuleError(f"{where}: field '{key}' = {value!r}; accepted: true or false")


def geometry_entries(raw: Any, where: str) -> list[dict[str, Any]]:
    """A body's ``visual`` / ``collision`` as a flat list of geometry entries: timor takes one
    entry (a dict), a list, or nested lists (a composed geometry), or none.

    Raises:
        ModuleError: An entry is not a JSON object.
    """
    if raw is None:
        return []
    if isinstance(raw, dict):
        return [raw]
    if not isinstance(raw, list):
        raise ModuleError(f"{where} = {raw!r}; accepted: a geometry object or a list of them")
    return [g for item in raw for g in geometry_entries(item, where)]


def entries(raw: dict[str, Any], key: str, where: str) -> list[dict[str, Any]]:
    """``raw[key]`` (bodies, joints, connectors) as a list of JSON objects: timor's
    ``possibly_nest_as_list`` takes a single object for a list of one; absent: none.

    Raises:
        ModuleError: The field or one of its items is not a JSON object.
    """
    value = raw.get(key)
    items = [] if value is None else value if isinstance(value, list) else [value]
    for item in items:
        if not isinstance(item, dict):
            raise ModuleError(f"{where}: field '{key}' holds {item!r}; accepted: JSON objects")
    return items
