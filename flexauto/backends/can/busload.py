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
        extra_bytes: Data bytes of further frames per cycle (a tool node's PDOs).
    """

    axes: int
    rpdo_bytes: tuple[int, ...]
    tpdo_bytes: tuple[int, ...]
    rate: float
    bitrate: int
    extra_bytes: tuple[int, ...] = ()

    @classmethod
    def of(
        cls,
        axes: int,
        rpdo_bytes: Sequence[int],
        tpdo_bytes: Sequence[int],
        rate: float,
        bitrate: int,
        extra_bytes: Sequence[int] = (),
    ) -> BusLoad:
        """Build and validate one (positive rate and bitrate)."""
        if rate <= 0 or bitrate <= 0:
            raise BackendError(f"rate {rate} Hz and bitrate {bitrate} bit/s must be positive")
        return cls(
            axes,
            tuple(rpdo_bytes),
            tuple(tpdo_bytes),
            float(rate),
            int(bitrate),
            tuple(extra_bytes),
        )

    @property
    def axis_bits(self) -> int:
        """Worst-case bits of one axis's PDOs per cycle [bit]."""
        return sum(frame_bits(n) for n in (*self.rpdo_bytes, *self.tpdo_bytes))

    @property
    def bits_per_cycle(self) -> int:
        """SYNC + every axis's PDOs + the extra frames, worst-case stuffing [bit]."""
        extra = sum(frame_bits(n) for n in self.extra_bytes)
        return frame_bits(0) + self.axes * self.axis_bits + extra

    @property
    def bits_per_second(self) -> float:
        """Worst-case bit rate of the cyclic traffic [bit/s]."""
        return self.bits_per_cycle * self.rate

    @property
    def load(self) -> float:
        """Fraction of the bitrate used (may exceed 1)."""
        return self.bits_per_second / self.bitrate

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
            "extra_bytes": list(self.extra_bytes),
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
            f"{self.axes} axes"
            + (f" + {len(self.extra_bytes)} tool-node frames" if self.extra_bytes else "")
            + f" at {self.rate:g} Hz, {self.bits_per_cycle} bit/cycle worst case "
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
    if load.load <= limit:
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
    elif max(load.tpdo_bytes, default=0) == 8:
        options.append("fewer mapped objects (torque_actual = false: 6-byte transmit PDOs)")
    raise BackendError(
        f"{load.summary()} exceeds the {100 * limit:.0f} % limit; would fit: "
        + "; or ".join(options)
    )
