"""MJCF attributes as values: lists of numbers, integers and poses.

A pose is ``pos`` plus one of MuJoCo's orientations: ``quat`` (w, x, y, z), ``axisangle``,
``euler`` (the compiler's ``eulerseq``: a lowercase axis rotates with the frame, an uppercase
one is fixed), ``xyaxes`` or ``zaxis``, angles in the compiler's unit. Every bad value is a
:class:`~flexauto.errors.ModuleError` naming the field, its text and where it was read
(``where``: the file, module and element).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from flexauto.errors import ModuleError
from flexauto.geometry import SE3

__all__ = ["attr_floats", "attr_int", "attr_pose", "euler_rotation", "frame_with_z"]

_ALT_ORIENTATION = ("axisangle", "euler", "xyaxes", "zaxis")


def attr_floats(el: ET.Element, attr: str, n: int | None, where: str, default: Any = None) -> Any:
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


def attr_int(el: ET.Element, attr: str, where: str, default: str = "1") -> int:
    raw = el.get(attr, default)
    try:
        return int(raw)
    except ValueError:
        raise ModuleError(f"{where}: field '{attr}' = {raw!r} is not an integer") from None


def attr_pose(el: ET.Element, where: str, degree: bool = False, eulerseq: str = "xyz") -> SE3:
    """``pos`` plus one of MuJoCo's orientations: ``quat``, ``axisangle``, ``euler``,
    ``xyaxes`` or ``zaxis`` (angles in degrees when the fragment's compiler says so)."""
    given = [a for a in ("quat", *_ALT_ORIENTATION) if el.get(a) is not None]
    if len(given) > 1:
        raise ModuleError(f"{where}: orientation given twice ({', '.join(given)}); give one")
    pos = attr_floats(el, "pos", 3, where, (0.0, 0.0, 0.0))
    unit = np.pi / 180 if degree else 1.0
    if el.get("axisangle") is not None:
        *axis, angle = attr_floats(el, "axisangle", 4, where)
        if np.linalg.norm(axis) < 1e-9:
            raise ModuleError(f"{where}: field 'axisangle' has a zero axis")
        rotvec = np.asarray(axis) / np.linalg.norm(axis) * angle * unit
        return SE3(Rotation.from_rotvec(rotvec).as_matrix(), np.asarray(pos))
    if el.get("euler") is not None:
        angles = np.asarray(attr_floats(el, "euler", 3, where)) * unit
        return SE3(euler_rotation(eulerseq, angles), np.asarray(pos))
    if el.get("xyaxes") is not None:
        v = np.asarray(attr_floats(el, "xyaxes", 6, where))
        x = v[:3] / np.linalg.norm(v[:3])
        y = v[3:] - (v[3:] @ x) * x
        if np.linalg.norm(y) < 1e-9:
            raise ModuleError(f"{where}: field 'xyaxes' has parallel axes")
        y = y / np.linalg.norm(y)
        return SE3(np.column_stack([x, y, np.cross(x, y)]), np.asarray(pos))
    if el.get("zaxis") is not None:
        z = np.asarray(attr_floats(el, "zaxis", 3, where))
        if np.linalg.norm(z) < 1e-9:
            raise ModuleError(f"{where}: field 'zaxis' is zero")
        return SE3(frame_with_z(z), np.asarray(pos))
    quat = attr_floats(el, "quat", 4, where, (1.0, 0.0, 0.0, 0.0))
    if np.linalg.norm(quat) < 1e-9:
        raise ModuleError(f"{where}: field 'quat' = {quat} is zero")
    return SE3.from_pos_quat(pos, quat)


def euler_rotation(seq: str, angles: np.ndarray) -> np.ndarray:
    """MuJoCo's Euler convention, letter by letter: a lowercase axis rotates with the frame
    (post-multiplied), an uppercase one is fixed (pre-multiplied); scipy cannot mix them."""
    R = np.eye(3)
    for letter, angle in zip(seq, angles, strict=True):
        step = Rotation.from_rotvec(np.eye(3)["xyz".index(letter.lower())] * angle).as_matrix()
        R = R @ step if letter.islower() else step @ R
    return R


def frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is ``axis`` (the shortest rotation from z)."""
    z = axis / np.linalg.norm(axis)
    c = float(z[2])
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross([0.0, 0.0, 1.0], z)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)
