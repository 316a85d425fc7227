"""Timor-format module databases nobody shipped, written through the file format only.

:func:`primitive_modules` builds a small kit in the manner of timor's geometric-primitive
modules and unlike IMPROV in every field a reader could take for granted: named (not numeric)
module IDs, collision geometry as primitives only (box, cylinder, sphere), a prismatic joint
without velocity / acceleration / torque limits (``Infinity``, as timor writes them), a
revolute joint without an acceleration limit, connectors of type ``iso`` with size ``[0.063]``
(IMPROV: ``default`` ``[1]``), a base connector of type ``base`` and a tool flange of type
``eef`` with size ``[]``, a link with a visual box and no collision geometry, a link with no
geometry at all and a tool body that gives no mass. :func:`write_db` writes a list of modules
as ``modules.json`` (``{"modules": [...]}`` or a bare list); :func:`write_kit` a module-set
TOML over it; :func:`reach_task` a ``traj.npz`` + ``task.toml`` that one assembly of the kit
reaches (its own tcp along a smooth joint move from near rest), for ``check`` / ``synthesize`` /
``run``, without a scene or with a post (a collision body) in a ``scene.xml`` beside it.

The modules (all joint axes on the module's z; ``knee`` turns the next module's z by 90 deg):

========  =====  ==============================================================
``plinth`` base   box, connector ``base`` (f) + ``iso`` (m)
``knee``   joint  revolute, next axis turned; 30 N m, 2.5 rad/s, 12 rad/s^2
``swivel`` joint  revolute about the chain; 30 N m, 3 rad/s, acceleration inf
``slide``  joint  prismatic 0..0.08 m; no force, velocity or acceleration limit
``tube``   link   cylinder, 0.2 m
``stub``   link   0.05 m, visual box only (no collision geometry)
``ring``   link   0.01 m, no geometry
``nib``    eef    sphere, eef connector size ``[]``, body without a mass
========  =====  ==============================================================

Used by ``tests/test_module_dbs.py``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["INF", "primitive_modules", "reach_task", "write_db", "write_kit"]

INF = float("inf")  # json.dumps writes it as Infinity, as timor's files do
FLIP = [[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0], [0, 0, 0, 1.0]]  # proximal: z out


def _at(z: float) -> list[list[float]]:
    return [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, z], [0, 0, 0, 1.0]]


def _turned(z: float) -> list[list[float]]:
    """At ``z``, turned 90 deg about x: the next module's z is this one's -y."""
    return [[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, z], [0, 0, 0, 1.0]]


def _conn(cid: str, pose: list[list[float]], gender: str, ctype: str = "iso",
          size: list[float] | None = None) -> dict[str, Any]:  # fmt: skip
    return {"ID": cid, "pose": pose, "gender": gender, "type": ctype,
            "size": [0.063] if size is None else size}  # fmt: skip


def _cylinder(r: float, length: float, z0: float = 0.0) -> dict[str, Any]:
    return {"type": "cylinder", "parameters": {"r": r, "z": length}, "pose": _at(z0 + length / 2)}


def _sphere(r: float, z: float) -> dict[str, Any]:
    return {"type": "sphere", "parameters": {"r": r}, "pose": _at(z)}


def _body(bid: str, mass: float | None, length: float, conns: list[dict[str, Any]],
          collision: list[dict[str, Any]], visual: list[dict[str, Any]] | None = None
          ) -> dict[str, Any]:  # fmt: skip
    """A body whose mass sits on its axis at half ``length`` (a solid cylinder's inertia)."""
    out: dict[str, Any] = {"ID": bid, "connectors": conns, "collision": collision}
    if mass is not None:
        r = 0.04
        ixx = mass * (3 * r**2 + length**2) / 12
        out.update(mass=mass, r_com=[0.0, 0.0, length / 2],
                   inertia=np.diag([ixx, ixx, mass * r**2 / 2]).tolist())  # fmt: skip
    if visual is not None:
        out["visual"] = visual
    return out


def _joint(jid: str, kind: str, parent: str, child: str, limits: dict[str, float] | None,
           at: float) -> dict[str, Any]:  # fmt: skip
    out: dict[str, Any] = {"ID": jid, "parent": parent, "child": child, "type": kind,
                           "passive": False, "poseParent": _at(at), "poseChild": _at(0.0),
                           "gearRatio": 1.0, "motorInertia": 0.0, "frictionCoulomb": 0.0,
                           "frictionViscous": 0.0}  # fmt: skip
    if limits is not None:
        out["limits"] = limits
    return out


def _module(mid: str, name: str, bodies: list[dict[str, Any]],
            joints: list[dict[str, Any]] | None = None) -> dict[str, Any]:  # fmt: skip
    return {"header": {"ID": mid, "name": name, "author": ["flexauto tests"]},
            "bodies": bodies, "joints": joints or []}  # fmt: skip


def _revolute(mid: str, name: str, limits: dict[str, float], turned: bool) -> dict[str, Any]:
    out = _turned(0.06) if turned else _at(0.06)
    prox = _body(f"{mid}_in", 0.6, 0.05, [_conn("in", FLIP, "f")], [_cylinder(0.045, 0.05)])
    dist = _body(f"{mid}_out", 0.5, 0.06, [_conn("out", out, "m")],
                 [_cylinder(0.04, 0.06), _sphere(0.045, 0.0)])  # fmt: skip
    return _module(mid, name, [prox, dist], [_joint("axis", "revolute", prox["ID"],
                                                    dist["ID"], limits, 0.05)])  # fmt: skip


def primitive_modules(*, slide_limits: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """The kit of the module docstring, as timor JSON entries.

    Args:
        slide_limits: The prismatic joint's ``limits`` (default: 0..0.08 m, everything else
            ``Infinity``).
    """
    knee = {"positionLower": -2.6, "positionUpper": 2.6, "peakTorque": 30.0, "velocity": 2.5,
            "acceleration": 12.0}  # fmt: skip
    swivel = {"positionLower": -3.0, "positionUpper": 3.0, "peakTorque": 30.0, "velocity": 3.0,
              "acceleration": INF}  # fmt: skip
    slide = slide_limits if slide_limits is not None else {
        "positionLower": 0.0, "positionUpper": 0.08, "peakTorque": INF, "velocity": INF,
        "acceleration": INF}  # fmt: skip
    box = {"type": "box", "parameters": {"x": 0.14, "y": 0.14, "z": 0.05}, "pose": _at(0.025)}
    slide_in = _body("slide_in", 0.4, 0.1, [_conn("in", FLIP, "f")], [_cylinder(0.04, 0.1)])
    slide_out = _body("slide_out", 0.3, 0.12, [_conn("out", _at(0.12), "m")],
                      [_cylinder(0.03, 0.12)])  # fmt: skip
    return [
        _module("plinth", "Plinth", [_body(
            "plinth", 2.0, 0.05, [_conn("mount", FLIP, "f", "base"), _conn("top", _at(0.05), "m")],
            [box])]),
        _revolute("knee", "Knee joint", knee, turned=True),
        _revolute("swivel", "Swivel joint", swivel, turned=False),
        _module("slide", "Slide", [slide_in, slide_out],
                [_joint("stroke", "prismatic", "slide_in", "slide_out", slide, 0.02)]),
        _module("tube", "Tube 200", [_body(
            "tube", 0.8, 0.2, [_conn("in", FLIP, "f"), _conn("out", _at(0.2), "m")],
            [_cylinder(0.035, 0.2)])]),
        _module("stub", "Stub (visual only)", [_body(
            "stub", 0.2, 0.05, [_conn("in", FLIP, "f"), _conn("out", _at(0.05), "m")], [],
            [{"type": "box", "parameters": {"x": 0.07, "y": 0.07, "z": 0.05},
              "pose": _at(0.025)}])]),
        _module("ring", "Ring (no geometry)", [_body(
            "ring", 0.05, 0.01, [_conn("in", FLIP, "f"), _conn("out", _at(0.01), "m")], [])]),
        _module("nib", "Nib", [_body(
            "nib", None, 0.06, [_conn("in", FLIP, "f"), _conn("tcp", _at(0.06), "m", "eef", [])],
            [_sphere(0.02, 0.04)])]),
    ]  # fmt: skip


def write_db(path: Path, modules: list[dict[str, Any]], *, bare_list: bool = False) -> Path:
    """Write ``modules`` as a timor ``modules.json`` (``Infinity`` for inf, as timor)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(modules if bare_list else {"modules": modules}, indent=1))
    return path


def write_kit(path: Path, db: Path, counts: dict[str, int], *, tools: bool = False,
              rules: str = 'first = ["base"]\nlast = ["eef"]\n') -> Path:  # fmt: skip
    """A module-set TOML over ``db``: ``counts`` per module ID; the ``nib`` as end-effector,
    or with ``tools`` the pen of our library mounted on its ``eef`` connector."""
    head = f'name = "{path.stem}"\nlibrary = "{db}"\n'
    head += ('end_effectors = ["pen"]\n[tools]\nlibrary = "modules_xml"\nmount = "eef"\n'
             if tools else 'end_effectors = ["nib"]\n')  # fmt: skip
    body = "[modules]\n" + "".join(f"{k} = {v}\n" for k, v in counts.items())
    path.write_text(head + body + "[rules]\n" + rules)
    return path


SCENE = """<mujoco model="post_scene">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 -0.3" size="2 2 0.1"/>
    <body name="post" pos="{x} 0 0.1"><geom name="post" type="box" size="0.05 0.05 0.4"/></body>
  </worldbody>
</mujoco>
"""


def reach_task(root: Path, sequence: Iterable[str], library: Any, q0: Iterable[float],
               dq: Iterable[float], *, duration: float = 2.0, samples: int = 6,
               steps: int = 30, post: float | None = None) -> tuple[Path, Path]:  # fmt: skip
    """``traj.npz`` and ``task.toml`` in ``root``: the tcp of ``sequence`` (over ``library``)
    along the smooth joint move ``q0 -> q0 + dq`` (arm joints) in ``duration`` seconds, the
    full pose required (as many DOF as the arm has, at most 6). No scene, or with ``post``
    a ``scene.xml`` with a post at x = ``post`` [m] (a collision body) and a floor 0.3 m below
    the base (not one), for the twin and the closed-loop stage."""
    from flexauto.assembly.arm import ArmModel
    from flexauto.assembly.assembly import Assembly

    arm = ArmModel.from_assembly(Assembly.from_names(list(sequence), library))
    a, b = np.asarray(list(q0), dtype=float), np.asarray(list(dq), dtype=float)
    s = np.linspace(0.0, 1.0, steps)
    poses = [arm.tcp_pose(a + u * b) for u in 3 * s**2 - 2 * s**3]
    root.mkdir(parents=True, exist_ok=True)
    traj = root / "traj.npz"
    np.savez(traj, t=np.linspace(0.0, duration, steps),
             position=np.array([p.translation for p in poses]),
             quaternion=np.array([p.quaternion for p in poses]))  # fmt: skip
    toml = root / "task.toml"
    toml.write_text(f'[task]\nname = "reach"\ntool = "{arm.assembly.names[-1]}"\n'
                    f"required_dof = {min(arm.n, 6)}\nsamples = {samples}\n"
                    f"duration = {duration}\n")  # fmt: skip
    if post is not None:
        (root / "scene.xml").write_text(SCENE.format(x=post))
        with toml.open("a") as f:
            f.write('[scene]\nmjcf = "scene.xml"\ncollision_bodies = ["post"]\n')
    return traj, toml
