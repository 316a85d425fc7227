"""Worst-case CAN bus load of the cyclic traffic (SYNC + PDOs) at a control rate.

A classic CAN frame with an 11-bit identifier and ``n`` data bytes takes ``47 + 8 n`` bits
(start, arbitration, control, data, CRC, ACK, end of frame and the 3-bit interframe space)
plus up to ``floor((33 + 8 n) / 4)`` stuff bits in the worst case (one stuff bit after every
four equal bits over the ``34 + 8 n`` stuffed bits, counted as CiA and Bosch do). Per cycle
the bus carries one SYNC (0 bytes) and, per drive axis, its receive PDOs (master -> drive)
and transmit PDOs (drive -> master).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from flexauto.errors import BackendError

__all__ = ["LOAD_LIMIT", "BusLoad", "check_busload", "frame_bits"]

LOAD_LIMIT = 0.80  # refuse above this fraction of the bitrate


def frame_bits(n_bytes: int) -> int:
    """Worst-case length of a standard data frame with ``n_bytes`` (0..8) data bytes [bit]."""
    if not 0 <= n_bytes <= 8:
        raise BackendError(f"a classic CAN frame carries 0..8 data bytes, not {n_bytes}")
    return 47 + 8 * n_bytes + (33 + 8 * n_bytes) // 4


@dataclass(frozen=True)
class BusLoad:
    """The worst-case cyclic load of one bus.

    Attributes:
        axes: Drive axes with cyclic PDOs.
        rpdo_bytes: Data bytes of each receive PDO of one axis.
        tpdo_bytes: Data bytes of each transmit PDO of one axis.
        rate: Control (SYNC) rate [Hz].
        bitrate: Bus bitrate [bit/s].
        tool_axes: Further axes (tool, e.g. gripper fingers) whose PDOs go every
            ``tool_divider``-th SYNC only (transmission type ``tool_divider``).
        tool_divider: SYNC divider of the tool axes.
    """

    axes: int
    rpdo_bytes: tuple[int, ...]
    tpdo_bytes: tuple[int, ...]
    rate: float
    bitrate: int
    tool_axes: int = 0
    tool_divider: int = 1

    @classmethod
    def of(
        cls,
        axes: int,
        rpdo_bytes: Sequence[int],
        tpdo_bytes: Sequence[int],
        rate: float,
        bitrate: int,
        tool_axes: int = 0,
        tool_divider: int = 1,
    ) -> BusLoad:
        """Build and validate one (positive rate, bitrate and divider)."""
        if rate <= 0 or bitrate <= 0 or tool_divider < 1:
            raise BackendError(
                f"rate {rate} Hz, bitrate {bitrate} bit/s and divider {tool_divider} must be "
                "positive"
            )
        return cls(
            axes,
            tuple(rpdo_bytes),
            tuple(tpdo_bytes),
            float(rate),
            int(bitrate),
            tool_axes,
            tool_divider,
        )

    @property
    def axis_bits(self) -> int:
        """Worst-case bits of one axis's PDOs per cycle [bit]."""
        return sum(frame_bits(n) for n in (*self.rpdo_bytes, *self.tpdo_bytes))

    @property
    def bits_per_cycle(self) -> float:
        """SYNC + every axis's PDOs, worst-case stuffing, averaged over the tool divider [bit]."""
        tool = self.tool_axes * self.axis_bits / self.tool_divider
        return frame_bits(0) + self.axes * self.axis_bits + tool

    @property
    def busiest_cycle_bits(self) -> int:
        """Bits of the cycle in which the tool axes send too [bit]."""
        return frame_bits(0) + (self.axes + self.tool_axes) * self.axis_bits

    @property
    def bits_per_second(self) -> float:
        """Worst-case bit rate of the cyclic traffic [bit/s]."""
        return self.bits_per_cycle * self.rate

    @property
    def load(self) -> float:
        """Fraction of the bitrate used (may exceed 1)."""
        return self.bits_per_second / self.bitrate

    @property
    def cycle_time(self) -> float:
        """Time the busiest cycle's frames occupy the bus [s]."""
        return self.busiest_cycle_bits / self.bitrate

    def max_rate(self, limit: float = LOAD_LIMIT) -> float:
        """Highest control rate within ``limit`` at this bitrate [Hz]."""
        return limit * self.bitrate / self.bits_per_cycle

    def max_axes(self, limit: float = LOAD_LIMIT) -> int:
        """Most axes with this PDO set within ``limit`` at this rate and bitrate."""
        budget = limit * self.bitrate / self.rate - (
            self.bits_per_cycle - self.axes * self.axis_bits
        )
        return max(0, math.floor(budget / self.axis_bits)) if self.axis_bits else 0

    def to_dict(self) -> dict[str, float | int | list[int]]:
        """Machine-readable summary (for ``run.json``)."""
        return {
            "axes": self.axes,
            "tool_axes": self.tool_axes,
            "tool_divider": self.tool_divider,
            "rpdo_bytes": list(self.rpdo_bytes),
            "tpdo_bytes": list(self.tpdo_bytes),
            "rate_hz": self.rate,
            "bitrate": self.bitrate,
            "bits_per_cycle": self.bits_per_cycle,
            "bits_per_second": self.bits_per_second,
            "load": self.load,
        }

    def summary(self) -> str:
        """One line for people."""
        return (
            f"bus load {100 * self.load:.1f} % of {self.bitrate / 1000:g} kbit/s: "
            f"{self.axes} axes at {self.rate:g} Hz"
            + (f" + {self.tool_axes} tool axes at 1/{self.tool_divider}" if self.tool_axes else "")
            + f", {self.bits_per_cycle:.0f} bit/cycle worst case "
            f"= {self.bits_per_second / 1000:.1f} kbit/s"
        )

    def __repr__(self) -> str:
        return f"BusLoad({self.summary()})"


def check_busload(load: BusLoad, limit: float = LOAD_LIMIT) -> BusLoad:
    """Return ``load`` if within ``limit``; otherwise refuse, saying what would fit.

    Raises:
        BackendError: The worst-case load exceeds ``limit``; the message names the figures
            and the alternatives (higher bitrate, lower rate, second bus, fewer objects).
    """
    if load.load <= limit and load.cycle_time <= 1.0 / load.rate:
        return load
    options = []
    for bitrate in (500_000, 800_000, 1_000_000):
        if bitrate > load.bitrate and load.bits_per_second <= limit * bitrate:
            options.append(f"a bitrate of {bitrate // 1000} kbit/s")
            break
    options.append(f"a rate of at most {math.floor(load.max_rate(limit))} Hz")
    per_bus = load.max_axes(limit)
    if 0 < per_bus < load.axes:
        buses = math.ceil(load.axes / per_bus)
        options.append(f"{buses} buses with at most {per_bus} axes each")
    if len(load.tpdo_bytes) + len(load.rpdo_bytes) > 2:
        options.append("fewer mapped objects (one receive and one transmit PDO per axis)")
    raise BackendError(
        f"{load.summary()} exceeds the {100 * limit:.0f} % limit; would fit: "
        + "; or ".join(options)
    )
