"""Field readers of timor-python / CoBRA ``modules.json`` entries, as timor reads them.

Each returns the value in flexauto's terms or raises :class:`~flexauto.errors.ModuleError`
naming ``where`` (file, module, body / joint / connector), the field, the bad value and what is
accepted: 4x4 poses, positive primitive lengths, JSON numbers (``Infinity`` included), flags
(timor's ``'True'`` / ``'false'`` strings too), connector genders (``female`` / ``male`` /
``hermaphroditic`` spelled out) and sizes (``[]`` none, ``[x]`` one number, several as a tuple;
compared by :func:`flexauto.modules.data.sizes_fit`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from flexauto.errors import ModuleError
from flexauto.files import float_array
from flexauto.geometry import SE3

__all__ = [
    "connector_gender", "connector_size", "entries", "flag", "geometry_entries", "length",
    "number", "pose",
]  # fmt: skip

_GENDERS = {"female": "f", "male": "m", "hermaphroditic": "h"}  # timor's Gender names


def pose(raw: Any, where: str) -> SE3:
    """A 4x4 homogeneous pose, finite."""
    T = np.asarray(raw, dtype=float)
    if T.shape != (4, 4):
        raise ModuleError(f"{where}: pose must be a 4x4 matrix, got shape {T.shape}")
    return SE3.from_matrix(float_array(T, f"{where}: pose", ModuleError, shape=(4, 4)))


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
