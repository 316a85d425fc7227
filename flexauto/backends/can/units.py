"""Unit conversions between SI joint values and CiA 402 drive integers, in one place.

Schunk PowerBall-like drives count positions in 0.001 deg ticks (``INTEGER32``, 0x6064 /
0x607A), velocities per the drive's factor (0.001 deg/s by default, ``INTEGER32``, 0x606C)
and torques in per mille of the rated torque (``INTEGER16``, 0x6071 / 0x6077 / 0x60B2, the
rated torque 0x6076 itself in mN m). Prismatic axes (gripper fingers) use 1 µm and 1 µm/s
ticks and per mille of the rated force. Every conversion to an integer rounds to the
nearest tick and saturates at the range of the object's data type, so no value can wrap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from flexauto.errors import BackendError
from flexauto.modules.data import Identity, Joint

__all__ = ["INT16", "INT32", "AxisUnits"]

INT16 = (-(2**15), 2**15 - 1)
INT32 = (-(2**31), 2**31 - 1)

_DEG = math.pi / 180.0


def _saturate(value: float, bounds: tuple[int, int]) -> int:
    if math.isnan(value):
        return 0
    return round(min(max(value, bounds[0]), bounds[1]))


@dataclass(frozen=True)
class AxisUnits:
    """Scale factors of one drive axis.

    Attributes:
        kind: ``revolute`` (rad) or ``prismatic`` (m).
        position_unit: SI value of one position tick [rad] or [m].
        velocity_unit: SI value of one velocity tick [rad/s] or [m/s].
        rated_torque: Rated torque (0x6076) [N m] or rated force [N]; 1 per mille of it
            is one torque tick.
    """

    kind: Literal["revolute", "prismatic"]
    position_unit: float
    velocity_unit: float
    rated_torque: float

    def __post_init__(self) -> None:
        if min(self.position_unit, self.velocity_unit, self.rated_torque) <= 0:
            raise ValueError(f"{self!r}: every unit must be positive")

    @classmethod
    def schunk_revolute(cls, rated_torque: float) -> AxisUnits:
        """0.001 deg, 0.001 deg/s, per mille of ``rated_torque`` [N m]."""
        return cls("revolute", 0.001 * _DEG, 0.001 * _DEG, rated_torque)

    @classmethod
    def for_joint(cls, joint: Joint, identity: Identity, axis: int) -> AxisUnits:
        """Units of axis ``axis`` of a module, from its identity data.

        ``identity.can`` may set ``position_unit_deg`` and ``velocity_unit_deg_s``
        (revolute) or ``position_unit_m`` and ``velocity_unit_m_s`` (prismatic); the rated
        torque is ``identity.rated_torque[axis]``, else the joint's peak torque.
        """
        can = identity.can
        rated = (
            identity.rated_torque[axis]
            if axis < len(identity.rated_torque)
            else joint.peak_torque or 1.0
        )
        if not 0 < rated < math.inf:  # the drive's torque unit is per mille of it
            raise BackendError(
                f"joint {joint.name!r}: the CAN drive needs a rated torque, and the module data "
                f"give {rated!r} (no peak torque, no identity rated_torque); accepted: a "
                "finite positive peak torque or rated_torque of the module"
            )
        if joint.kind == "revolute":
            return cls(
                "revolute",
                float(can.get("position_unit_deg", 0.001)) * _DEG,
                float(can.get("velocity_unit_deg_s", 0.001)) * _DEG,
                float(rated),
            )
        return cls(
            "prismatic",
            float(can.get("position_unit_m", 1e-6)),
            float(can.get("velocity_unit_m_s", 1e-6)),
            float(rated),
        )

    # positions -----------------------------------------------------------------------
    def position_to_ticks(self, q: float) -> int:
        """Position [rad] / [m] -> ticks (``INTEGER32``, saturating)."""
        return _saturate(q / self.position_unit, INT32)

    def ticks_to_position(self, ticks: int) -> float:
        """Ticks -> position [rad] / [m]."""
        return ticks * self.position_unit

    # velocities ----------------------------------------------------------------------
    def velocity_to_ticks(self, qd: float) -> int:
        """Velocity [rad/s] / [m/s] -> ticks (``INTEGER32``, saturating)."""
        return _saturate(qd / self.velocity_unit, INT32)

    def ticks_to_velocity(self, ticks: int) -> float:
        """Ticks -> velocity [rad/s] / [m/s]."""
        return ticks * self.velocity_unit

    # torques -------------------------------------------------------------------------
    @property
    def torque_unit(self) -> float:
        """SI value of one torque tick (1 per mille of the rated torque) [N m] or [N]."""
        return self.rated_torque / 1000.0

    def torque_to_permille(self, tau: float) -> int:
        """Torque [N m] / [N] -> per mille of rated (``INTEGER16``, saturating)."""
        return _saturate(tau / self.torque_unit, INT16)

    def permille_to_torque(self, permille: int) -> float:
        """Per mille of rated -> torque [N m] / [N]."""
        return permille * self.torque_unit

    @property
    def rated_torque_od(self) -> int:
        """The rated torque as object 0x6076 holds it (``UNSIGNED32``, mN m or mN)."""
        return round(self.rated_torque * 1000.0)

    def __repr__(self) -> str:
        if self.kind == "revolute":
            return (
                f"AxisUnits(revolute, {self.position_unit / _DEG:g} deg, "
                f"{self.velocity_unit / _DEG:g} deg/s, rated {self.rated_torque:g} N m)"
            )
        return (
            f"AxisUnits(prismatic, {self.position_unit:g} m, {self.velocity_unit:g} m/s, "
            f"rated {self.rated_torque:g} N)"
        )
