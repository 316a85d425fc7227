"""PDO layouts: which objects a PDO carries and how its bytes pack (little endian).

canopen configures the mappings over SDO (and clears sub-index 0 before remapping); the
cyclic exchange then packs and unpacks the 8 bytes with one precompiled ``struct`` per PDO,
on both the master and the twin, so a 500 Hz cycle costs microseconds, not milliseconds.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from flexauto.errors import BackendError

__all__ = [
    "RPDO_POSITION",
    "RPDO_TORQUE",
    "TPDO_STATE",
    "PdoLayout",
    "mapping_entry",
]

# object index -> struct code of its data type
_CODES = {
    0x6040: "H",  # controlword
    0x6041: "H",  # statusword
    0x6064: "i",  # position actual [ticks]
    0x606C: "i",  # velocity actual [ticks]
    0x6071: "h",  # target torque [per mille]
    0x6077: "h",  # torque actual [per mille]
    0x607A: "i",  # target position [ticks]
    0x60B2: "h",  # torque offset [per mille]
}
_BITS = {"H": 16, "h": 16, "i": 32}


def mapping_entry(index: int, subindex: int = 0) -> int:
    """The 32-bit value of a mapping sub-index: index << 16 | subindex << 8 | bit length."""
    return index << 16 | subindex << 8 | _BITS[_CODES[index]]


@dataclass(frozen=True)
class PdoLayout:
    """The objects of one PDO, in order.

    Attributes:
        objects: Object indices (sub-index 0), in mapping order.
    """

    objects: tuple[int, ...]

    def __post_init__(self) -> None:
        unknown = [hex(i) for i in self.objects if i not in _CODES]
        if unknown:
            raise BackendError(f"objects {unknown} cannot be mapped to a PDO here")
        if self.size > 8:
            raise BackendError(f"PDO {self} has {self.size} bytes; a CAN frame holds 8")
        object.__setattr__(self, "_struct", struct.Struct("<" + self.codes))

    @classmethod
    def from_entries(cls, entries: Sequence[int]) -> PdoLayout:
        """From the raw values of mapping sub-indices 1..n (see :func:`mapping_entry`)."""
        return cls(tuple(e >> 16 for e in entries if e >> 16))

    @property
    def codes(self) -> str:
        """struct codes."""
        return "".join(_CODES[i] for i in self.objects)

    @property
    def size(self) -> int:
        """Data bytes."""
        return sum(_BITS[_CODES[i]] for i in self.objects) // 8

    @property
    def entries(self) -> tuple[int, ...]:
        """Mapping sub-index values."""
        return tuple(mapping_entry(i) for i in self.objects)

    def pack(self, *values: int) -> bytes:
        """Values in mapping order -> frame data."""
        packer: struct.Struct = self._struct  # type: ignore[attr-defined]
        return packer.pack(*values)

    def unpack(self, data: bytes | bytearray) -> tuple[int, ...]:
        """Frame data -> values in mapping order (short frames raise BackendError)."""
        packer: struct.Struct = self._struct  # type: ignore[attr-defined]
        if len(data) != packer.size:
            raise BackendError(f"PDO of {len(data)} bytes, expected {packer.size}")
        return packer.unpack(bytes(data))

    def __str__(self) -> str:
        return "+".join(f"0x{i:04X}" for i in self.objects)


TPDO_STATE = PdoLayout((0x6041, 0x6064, 0x6077))  # 8 bytes, drive -> master
RPDO_TORQUE = PdoLayout((0x6040, 0x6071))  # 4 bytes, master -> drive (CST)
RPDO_POSITION = PdoLayout((0x6040, 0x607A, 0x60B2))  # 8 bytes, master -> drive (CSP)
