"""PDO layouts: which objects a PDO carries and how its bytes pack (little endian).

A drive axis maps statusword, position and (optionally) torque actual; the gripper's tool
node carries both fingers in one PDO each way with 16-bit manufacturer objects (0x2100
finger forces in per mille, 0x2110 finger positions in µm), so two fingers cost the bus no
more than one arm axis.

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
    "RPDO_CSP",
    "RPDO_IP",
    "RPDO_POSITION",
    "RPDO_TORQUE",
    "TOOL_RPDO",
    "TOOL_TPDO",
    "TPDO_COMPACT",
    "TPDO_STATE",
    "Key",
    "PdoLayout",
    "mapping_entry",
]

Key = tuple[int, int]  # (index, sub-index)

# object index -> struct code of its data type
_CODES = {
    0x6040: "H",  # controlword
    0x6041: "H",  # statusword
    0x6064: "i",  # position actual [ticks]
    0x606C: "i",  # velocity actual [ticks]
    0x6071: "h",  # target torque [per mille]
    0x6077: "h",  # torque actual [per mille]
    0x607A: "i",  # target position [ticks]
    0x60C1: "i",  # interpolation data record, sub 1: the setpoint [position ticks]
    0x6060: "b",  # modes of operation
    0x6061: "b",  # modes of operation display
    0x60B2: "h",  # torque offset [per mille]
    0x2100: "h",  # tool node: finger force targets, sub 1..n [per mille of rated force]
    0x2110: "h",  # tool node: finger positions, sub 1..n [position ticks]
}
_BITS = {"H": 16, "h": 16, "i": 32, "b": 8, "B": 8, "I": 32}
_RANGE = {
    "H": (0, 2**16 - 1),
    "h": (-(2**15), 2**15 - 1),
    "i": (-(2**31), 2**31 - 1),
    "b": (-128, 127),
    "B": (0, 255),
    "I": (0, 2**32 - 1),
}
_GENERIC = {8: "B", 16: "H", 32: "I"}  # objects of a device's own default mappings


def _key(obj: int | Key) -> Key:
    return obj if isinstance(obj, tuple) else (obj, 0)


def mapping_entry(index: int, subindex: int = 0) -> int:
    """The 32-bit value of a mapping sub-index: index << 16 | subindex << 8 | bit length."""
    return index << 16 | subindex << 8 | _BITS[_CODES[index]]


@dataclass(frozen=True)
class PdoLayout:
    """The objects of one PDO, in order.

    Attributes:
        objects: ``(index, sub-index)`` of each object in mapping order (a bare index
            means sub-index 0).
    """

    objects: tuple[Key, ...]
    codes: str = ""

    def __init__(self, objects: tuple[int | Key, ...], codes: str = "") -> None:
        object.__setattr__(self, "objects", tuple(_key(o) for o in objects))
        if not codes:
            unknown = [hex(i) for i, _ in self.objects if i not in _CODES]
            if unknown:
                raise BackendError(f"objects {unknown} cannot be mapped to a PDO here")
            codes = "".join(_CODES[i] for i, _ in self.objects)
        object.__setattr__(self, "codes", codes)
        self.__post_init__()

    def __post_init__(self) -> None:
        object.__setattr__(self, "_size", sum(_BITS[c] for c in self.codes) // 8)
        if self.size > 8:
            raise BackendError(f"PDO {self} has {self.size} bytes; a CAN frame holds 8")
        object.__setattr__(self, "_struct", struct.Struct("<" + self.codes))
        object.__setattr__(self, "_ranges", tuple(_RANGE[c] for c in self.codes))

    @classmethod
    def from_entries(cls, entries: Sequence[int]) -> PdoLayout:
        """From the raw values of mapping sub-indices 1..n (see :func:`mapping_entry`);
        objects this module does not know (a device's own default mappings) pack by their
        bit length as unsigned integers.

        Raises:
            BackendError: A bit length other than 8, 16 or 32.
        """
        objects, codes = [], ""
        for e in entries:
            if not e >> 16:
                continue
            index, bits = e >> 16, e & 0xFF
            if index not in _CODES and bits not in _GENERIC:
                raise BackendError(f"mapping entry 0x{e:08X}: {bits}-bit objects not supported")
            objects.append((index, (e >> 8) & 0xFF))
            codes += _CODES.get(index) or _GENERIC[bits]
        return cls(tuple(objects), codes)

    @property
    def size(self) -> int:
        """Data bytes."""
        return self._size  # type: ignore[attr-defined]

    @property
    def entries(self) -> tuple[int, ...]:
        """Mapping sub-index values."""
        return tuple(
            i << 16 | s << 8 | _BITS[c] for (i, s), c in zip(self.objects, self.codes, strict=True)
        )

    def pack(self, *values: int) -> bytes:
        """Values in mapping order -> frame data (each saturated to its data type)."""
        packer: struct.Struct = self._struct  # type: ignore[attr-defined]
        ranges: tuple[tuple[int, int], ...] = self._ranges  # type: ignore[attr-defined]
        try:
            return packer.pack(*values)  # in range (the usual case)
        except struct.error:
            pass
        return packer.pack(
            *(min(max(v, lo), hi) for v, (lo, hi) in zip(values, ranges, strict=True))
        )

    def unpack(self, data: bytes | bytearray) -> tuple[int, ...]:
        """Frame data -> values in mapping order (short frames raise BackendError)."""
        packer: struct.Struct = self._struct  # type: ignore[attr-defined]
        if len(data) != packer.size:
            raise BackendError(f"PDO of {len(data)} bytes, expected {packer.size}")
        return packer.unpack(bytes(data))

    def __str__(self) -> str:
        return "+".join(f"0x{i:04X}" + (f":{s}" if s else "") for i, s in self.objects)


TPDO_STATE = PdoLayout((0x6041, 0x6064, 0x6077))  # 8 bytes, drive -> master
TPDO_COMPACT = PdoLayout((0x6041, 0x6064))  # 6 bytes: without torque actual
TOOL_RPDO = PdoLayout((0x6040, (0x2100, 1), (0x2100, 2)))  # 6 bytes: both finger forces
TOOL_TPDO = PdoLayout((0x6041, (0x2110, 1), (0x2110, 2)))  # 6 bytes: both finger positions
RPDO_TORQUE = PdoLayout((0x6040, 0x6071))  # 4 bytes, master -> drive (CST)
RPDO_POSITION = PdoLayout((0x6040, 0x607A, 0x60B2))  # 8 bytes, master -> drive (CSP)
RPDO_IP = PdoLayout((0x6040, (0x60C1, 1)))  # 6 bytes: interpolated position setpoint (mode 7)
RPDO_CSP = PdoLayout((0x6040, 0x607A))  # 6 bytes: target position (mode 8, no offset)
