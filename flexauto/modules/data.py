"""Module data: the values every later stage reads (the paper's ``ModRob`` entries).

A module is a small tree of rigid bodies joined by joints, with a ``proximal`` connector on its
root body (none for a base), a ``distal`` connector (none for an end-effector) and, for an
end-effector, a ``tcp`` frame. Body frames, joint frames and connector frames follow the
timor / CoBRA convention, so imported databases and our own MJCF fragments share one model:

* a joint's frame is ``pose_parent`` in its parent body; it moves about (revolute) or along
  (prismatic) its own z axis; the child body frame is ``pose_child`` in the moved joint frame;
* two connectors mate when their frames coincide up to a rotation of pi about x.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from flexauto.geometry import SE3

__all__ = [
    "Body",
    "Connector",
    "Geom",
    "Identity",
    "Inertial",
    "Joint",
    "ModuleData",
    "ModuleKind",
    "size_text",
    "sizes_fit",
]

ModuleKind = Literal["base", "joint", "link", "eef"]
JointKind = Literal["revolute", "prismatic"]
GeomKind = Literal["box", "cylinder", "sphere", "capsule", "mesh"]


@dataclass(frozen=True, eq=False)
class Inertial:
    """Mass properties of one body.

    Attributes:
        mass: Mass [kg].
        com: Centre of mass in the body frame [m].  # (3,)
        inertia: Inertia tensor about the centre of mass, body axes [kg m^2].  # (3, 3)
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @classmethod
    def massless(cls) -> Inertial:
        """A frame-only body (timor uses these for connector bodies)."""
        return cls(0.0, np.zeros(3), np.zeros((3, 3)))

    def __repr__(self) -> str:
        return f"Inertial(mass={self.mass:.4g} kg, com={np.round(self.com, 4).tolist()})"


@dataclass(frozen=True, eq=False)
class Geom:
    """One visual or collision shape.

    Attributes:
        kind: ``box`` (half sizes), ``cylinder`` / ``capsule`` (radius, half length),
            ``sphere`` (radius) or ``mesh``.
        size: Shape parameters as MuJoCo reads them [m].
        pose: Shape frame in the body frame.
        collision: Whether the shape takes part in collision checks (else visual only).
        mesh: Absolute path of the mesh file (STL) for ``mesh`` shapes.
        scale: Mesh scale per axis (0.001 for a mesh drawn in millimetres).
        rgba: Colour.
        friction: Contact friction (sliding, torsional, rolling), MuJoCo's default if None.
        solref: Contact stiffness and damping (MuJoCo ``solref``), default if None.
        solimp: Contact impedance (MuJoCo ``solimp``, 3 or 5 numbers), default if None.
        priority: MuJoCo contact ``priority``: in a contact with a geom of lower priority this
            geom's friction, solref and solimp are used unmixed (a gripper's finger pads).
    """

    kind: GeomKind
    size: tuple[float, ...]
    pose: SE3
    collision: bool
    mesh: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.75, 1.0)
    friction: tuple[float, ...] | None = None
    solref: tuple[float, ...] | None = None
    solimp: tuple[float, ...] | None = None
    priority: int = 0

    def __repr__(self) -> str:
        what = self.mesh.name if self.mesh else self.size
        return f"Geom({self.kind}, {what}, {'collision' if self.collision else 'visual'})"


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body of a module."""

    name: str
    inertial: Inertial
    geoms: tuple[Geom, ...] = ()

    def __repr__(self) -> str:
        return f"Body({self.name!r}, {self.inertial.mass:.4g} kg, {len(self.geoms)} geoms)"


@dataclass(frozen=True, eq=False)
class Joint:
    """A joint between two bodies of a module, with its drive data.

    Attributes:
        name: Joint name, unique in the module.
        kind: ``revolute`` [rad] or ``prismatic`` [m].
        parent: Name of the parent body.
        child: Name of the child body.
        pose_parent: Joint frame in the parent body frame.
        pose_child: Child body frame in the (moved) joint frame.
        lower: Lower position limit [rad] or [m].
        upper: Upper position limit [rad] or [m].
        peak_torque: Peak actuator torque [N m] (force [N] for prismatic); 0 for passive joints.
        velocity: Velocity limit [rad/s] or [m/s].
        acceleration: Acceleration limit [rad/s^2] or [m/s^2].
        gear_ratio: Gear ratio of the drive (1 when direct or passive).
        motor_inertia: Rotor inertia on the motor side [kg m^2].
        friction_coulomb: Coulomb friction [N m].
        friction_viscous: Viscous friction [N m s/rad].
        stiffness: Spring stiffness [N m/rad] or [N/m] (passive spring joints).
        spring_ref: Position where the spring is relaxed [rad] or [m].
        passive: Whether the joint has no actuator (e.g. the pen's spring slide).
    """

    name: str
    kind: JointKind
    parent: str
    child: str
    pose_parent: SE3
    pose_child: SE3
    lower: float
    upper: float
    peak_torque: float
    velocity: float
    acceleration: float
    gear_ratio: float = 1.0
    motor_inertia: float = 0.0
    friction_coulomb: float = 0.0
    friction_viscous: float = 0.0
    stiffness: float = 0.0
    spring_ref: float = 0.0
    passive: bool = False

    @property
    def armature(self) -> float:
        """Reflected rotor inertia, ``motor_inertia * gear_ratio**2`` [kg m^2]."""
        return self.motor_inertia * self.gear_ratio**2

    def __repr__(self) -> str:
        unit = "rad" if self.kind == "revolute" else "m"
        return (
            f"Joint({self.name!r}, {self.kind}, [{self.lower:.4g}, {self.upper:.4g}] {unit}, "
            f"peak={self.peak_torque:.4g}{', passive' if self.passive else ''})"
        )


@dataclass(frozen=True, eq=False)
class Connector:
    """A mechanical interface of a module.

    Attributes:
        name: ``proximal`` (towards the base), ``distal`` (away from it) or ``base`` (world).
        body: Body the connector is fixed to.
        pose: Connector frame in the body frame; its z axis points out of the module.
        type: Interface type; only equal types mate (e.g. ``schunk``).
        gender: ``m``, ``f`` or ``h`` (hermaphroditic).
        size: Interface size: one number (a timor size ``[x]``), 0 where none is given (timor
            ``[]``) or a tuple of several; :func:`sizes_fit` says which sizes mate.
    """

    name: str
    body: str
    pose: SE3
    type: str = "default"
    gender: str = "h"
    size: float | tuple[float, ...] = 0.0

    def mates_with(self, other: Connector) -> bool:
        """Whether this (distal) connector can take ``other`` (a proximal one)."""
        genders_ok = "h" in (self.gender, other.gender) or self.gender != other.gender
        return self.type == other.type and sizes_fit(self.size, other.size) and genders_ok


def _size_vector(size: float | tuple[float, ...]) -> tuple[float, ...]:
    if isinstance(size, tuple):
        return size
    return () if size == 0 else (float(size),)


def size_text(size: float | tuple[float, ...]) -> str:
    """``0.08``, or ``[0.05, 0.03]`` for a size of several numbers."""
    if isinstance(size, tuple):
        return f"[{', '.join(f'{v:g}' for v in size)}]"
    return f"{size:g}"


def sizes_fit(a: float | tuple[float, ...], b: float | tuple[float, ...]) -> bool:
    """Whether connector sizes ``a`` and ``b`` mate, by timor's rule (``Connector.connects``
    compares the size arrays element-wise, numpy broadcasting them): sizes of one length fit
    when equal; a one-number size fits a longer one whose entries all equal it; a size not
    given (``[]``, 0) fits a one-number size or none; other lengths do not fit."""
    A, B = _size_vector(a), _size_vector(b)
    if len(A) != len(B) and 1 not in (len(A), len(B)):
        return False
    if len(A) == 1:
        A = A * len(B)
    if len(B) == 1:
        B = B * len(A)
    return all(x == y for x, y in zip(A, B, strict=True))


@dataclass(frozen=True, eq=False)
class Identity:
    """Electronic identity and drive parameters of a module (CiA 301 object 0x1018 etc.).

    Attributes:
        type_id: Module type ID, unique in a library (stored in the drive).
        vendor_id: Vendor ID.
        product_code: Product code.
        rated_torque: Rated torque of each drive axis [N m] (CiA 402 object 0x6076).
        can: Further drive parameters (free-form, e.g. ``{"position_unit": 0.001}``).
    """

    type_id: int
    vendor_id: int = 0
    product_code: int = 0
    rated_torque: tuple[float, ...] = ()
    can: dict[str, float | int | str] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ModuleData:
    """All data of one module.

    Attributes:
        name: Module name, unique in a library (``pb145``, ``link350``, ``21`` ...).
        kind: ``base``, ``joint``, ``link`` or ``eef``.
        bodies: Bodies; the first is the root that carries the proximal connector.
        joints: Joints in tree order (parents before children).
        connectors: ``proximal`` / ``distal`` / ``base`` connectors.
        tcp: ``(body name, pose in that body)`` of the tool centre point of an end-effector.
        identity: Identity and drive data.
        source: File the module was read from.
        description: One line for people.
        alias: A second name (a timor module's header name, e.g. ``L5`` for ID ``7``).
    """

    name: str
    kind: ModuleKind
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    connectors: tuple[Connector, ...]
    identity: Identity
    source: Path
    tcp: tuple[str, SE3] | None = None
    description: str = ""
    alias: str = ""

    @property
    def label(self) -> str:
        """The name, with the database's own name in brackets when it has one."""
        return f"{self.name} ({self.alias})" if self.alias else self.name

    def connector(self, name: str) -> Connector | None:
        """The connector called ``name``, or None."""
        return next((c for c in self.connectors if c.name == name), None)

    @property
    def root(self) -> Body:
        """The root body."""
        return self.bodies[0]

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return float(sum(b.inertial.mass for b in self.bodies))

    @property
    def active_joints(self) -> tuple[Joint, ...]:
        """Joints with an actuator."""
        return tuple(j for j in self.joints if not j.passive)

    def body(self, name: str) -> Body:
        """The body called ``name``."""
        return next(b for b in self.bodies if b.name == name)

    def __repr__(self) -> str:
        return (
            f"ModuleData({self.name!r}, {self.kind}, {len(self.bodies)} bodies, "
            f"{len(self.joints)} joints, {self.mass:.4g} kg)"
        )
