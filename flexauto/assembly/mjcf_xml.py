"""Portable, exact MJCF text of a spec: no ``<frame>`` elements, every number at full precision.

``MjSpec.to_xml`` writes the ``<frame>`` elements that ``attach_body`` creates (dm_control's
``mjcf.from_path`` rejects them) and prints numbers with about 6 significant digits (a mass of
0.39584067 kg becomes 0.395841). :func:`portable_xml` starts from that text and

* flattens every frame into the poses of the elements it holds (bodies, geoms, sites, joints,
  cameras, lights; nested frames too), composed in double precision from the spec's values;
* rewrites every numeric attribute of a named element (body, inertial, joint, geom, site,
  actuator, mesh) from the spec's own doubles with the shortest text that reads back to the
  same double (``repr``), so the file compiles to the in-memory model to rounding (1e-15).

Only named elements are rewritten (every element of an assembly is named); unnamed ones keep
MuJoCo's text.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from typing import Any

import mujoco
import numpy as np

from flexauto.errors import ModelError
from flexauto.geometry import qmul, quat_to_matrix

__all__ = ["format_numbers", "portable_xml"]

# XML attribute -> spec attribute, per element kind; only attributes MuJoCo wrote are replaced
_ATTRS: dict[str, dict[str, str]] = {
    "body": {"pos": "pos", "quat": "quat"},
    "inertial": {
        "pos": "ipos",
        "quat": "iquat",
        "mass": "mass",
        "diaginertia": "inertia",
        "fullinertia": "fullinertia",
    },
    "joint": {
        "pos": "pos",
        "axis": "axis",
        "range": "range",
        "ref": "ref",
        "armature": "armature",
        "damping": "damping",
        "frictionloss": "frictionloss",
        "stiffness": "stiffness",
        "springref": "springref",
        "actuatorfrcrange": "actfrcrange",
    },
    "geom": {
        "pos": "pos",
        "quat": "quat",
        "size": "size",
        "friction": "friction",
        "solref": "solref",
        "solimp": "solimp",
        "mass": "mass",
        "density": "density",
        "rgba": "rgba",
        "margin": "margin",
        "gap": "gap",
    },
    "site": {"pos": "pos", "quat": "quat", "size": "size", "rgba": "rgba"},
    "camera": {"pos": "pos", "quat": "quat"},
    "light": {"pos": "pos", "dir": "dir"},
    "mesh": {"scale": "scale"},
    "actuator": {"ctrlrange": "ctrlrange", "forcerange": "forcerange", "gear": "gear"},
}
_ACTUATOR_TAGS = ("general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder")
_POSED = ("body", "geom", "site", "camera", "light", "joint", "frame")


def format_numbers(values: Iterable[float], single: bool = False) -> str:
    """Numbers as MJCF text that reads back to the same values (``-0`` is written ``0``).

    Args:
        values: The numbers.
        single: They are float32 (MuJoCo's ``rgba``): the shortest text of the float32.
    """
    out = []
    for v in values:
        f = float(v) + 0.0  # -0.0 -> 0.0
        if f.is_integer() and abs(f) < 1e15:
            out.append(str(int(f)))
        else:
            out.append(str(np.float32(f)) if single else repr(f))
    return " ".join(out)


def _lookup(spec: mujoco.MjSpec, tag: str, name: str) -> Any:
    if tag in _ACTUATOR_TAGS:
        return spec.actuator(name)
    return {
        "body": spec.body,
        "geom": spec.geom,
        "site": spec.site,
        "joint": spec.joint,
        "camera": spec.camera,
        "light": spec.light,
        "mesh": spec.mesh,
    }[tag](name)


def _frame_chain(element: Any) -> tuple[np.ndarray, np.ndarray]:
    """Quaternion and translation of ``element``'s frames in its body (identity: none)."""
    q, p = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
    frame = element.frame
    while frame is not None:  # innermost first: outer ∘ inner
        qf = np.asarray(frame.quat, dtype=float)
        qf = qf / np.linalg.norm(qf)
        q, p = qmul(qf, q), quat_to_matrix(qf) @ p + np.asarray(frame.pos, dtype=float)
        frame = frame.frame
    return q, p


def _pose_attrs(tag: str, element: Any) -> dict[str, str]:
    """Exact ``pos``/``quat`` (``axis`` for joints, ``dir`` for lights) in the body frame."""
    qc, pc = _frame_chain(element)
    R = quat_to_matrix(qc)
    pos = R @ np.asarray(element.pos, dtype=float) + pc
    if tag == "joint":
        return {"pos": format_numbers(pos), "axis": format_numbers(R @ element.axis)}
    if tag == "light":
        return {"pos": format_numbers(pos), "dir": format_numbers(R @ element.dir)}
    q = np.asarray(element.quat, dtype=float)
    q = qmul(qc, q / np.linalg.norm(q)) if element.frame is not None else q / np.linalg.norm(q)
    return {"pos": format_numbers(pos), "quat": format_numbers(q)}


def _rewrite(node: ET.Element, spec: mujoco.MjSpec, owner: Any) -> None:
    tag = "actuator" if node.tag in _ACTUATOR_TAGS else node.tag
    name = node.get("name")
    element = owner if tag == "inertial" else None
    if element is None and name is not None and tag in _ATTRS:
        element = _lookup(spec, node.tag, name)
    if element is not None:
        if tag in _POSED and tag != "frame":
            framed = element.frame is not None
            for attr, text in _pose_attrs(tag, element).items():
                if framed or attr in node.attrib:
                    node.set(attr, text)
        for attr, field in _ATTRS[tag].items():
            if attr in node.attrib and not (tag in _POSED and attr in ("pos", "quat", "axis")):
                values = np.atleast_1d(np.asarray(getattr(element, field)))
                n = len(node.attrib[attr].split())
                node.set(attr, format_numbers(values.ravel()[:n], values.dtype == np.float32))
    for child in list(node):
        _rewrite(child, spec, element if tag == "body" else None)


def _flatten_frames(parent: ET.Element) -> None:
    """Replace each ``<frame>`` child by its children (whose poses already include it)."""
    for child in list(parent):
        _flatten_frames(child)
    while True:
        frames = [c for c in parent if c.tag == "frame"]
        if not frames:
            return
        for frame in frames:
            i = list(parent).index(frame)
            parent.remove(frame)
            for k, grandchild in enumerate(list(frame)):
                parent.insert(i + k, grandchild)


def portable_xml(spec: mujoco.MjSpec, what: str) -> str:
    """The MJCF text of ``spec`` without frames and with exact numbers (see module doc).

    Args:
        spec: A spec that compiles (``to_xml`` compiles it).
        what: What it is, for the error message (e.g. ``"assembly 'base,...'"``).

    Raises:
        ModelError: MuJoCo cannot write the spec, or a framed element has no name (its exact
            pose could not be written).
    """
    try:
        text = spec.to_xml()
    except Exception as exc:  # MuJoCo raises ValueError with its compiler message
        raise ModelError(f"{what}: MuJoCo cannot write the model: {exc}") from exc
    root = ET.fromstring(text)
    for frame in root.iter("frame"):
        for child in frame:
            if child.tag in _POSED and child.tag != "frame" and child.get("name") is None:
                raise ModelError(
                    f"{what}: an unnamed <{child.tag}> sits in a <frame>; name it so that "
                    "its pose can be written exactly"
                )
    _rewrite(root, spec, None)
    for body in [root.find("worldbody"), *root.iter("body")]:
        if body is not None:
            _flatten_frames(body)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="unicode") + "\n"
