"""Drive profiles: what a CiA 402 drive is, from its EDS/DCF plus a small TOML.

The device file is read with canopen's own importer (``canopen.import_od``): its object
dictionary, PDO counts (``NrOfRXPDO`` / ``NrOfTXPDO``), default mappings and supported drive
modes (``0x6502``). The profile TOML says what the file cannot::

    [profile]
    name = "SCHUNK PowerBall"
    file = "../devices/Schunk_0_63.dcf"   # relative to this TOML
    position_unit_deg = 0.001             # one 0x6064 / 0x607A / 0x60C1:1 tick, drive side [deg]
    velocity_unit_deg_s = 0.001           # one 0x606C tick, drive side [deg/s]
    gear = 1.0                            # drive side / joint side (units above are divided by it)
    supported_modes = [2, 6, 7]           # only where the file leaves 0x6502 without a value
    comm_loss = "fault"                   # the device's own reaction to a lost master where the
                                          # file has no 0x6007: fault | quick-stop | none
    # vendor_id = 0x...                   # 0x1018:1 / :2 the device reports, only where the
    # product_code = 0x...                # file leaves them blank (as this DCF does)

The identity a drive of this kind reports (``vendor_id``, ``product_code``) comes from the
profile's keys, else the file's ``[DeviceInfo]`` ``VendorNumber`` / ``ProductNumber``, else
its 0x1018 default values; None where none of them says (SCHUNK's PRL120 DCF gives none).

Torques are per mille of the rated torque (0x6076 where present); the joint's rated torque
comes from the module data, so the gear cancels for torques. The fields are read from the TOML
and the file by :mod:`flexauto.backends.can.profile_fields`.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import canopen
from canopen import objectdictionary as odm

from flexauto.backends.can.profile_fields import MODE_BITS
from flexauto.backends.can.profile_fields import device_file as _device_file
from flexauto.backends.can.profile_fields import profile_identity as _identity
from flexauto.backends.can.profile_fields import profile_units as _units
from flexauto.backends.can.profile_fields import supported_bits as _supported_bits
from flexauto.errors import BackendError
from flexauto.files import read_toml

__all__ = [
    "MODE_BITS",
    "MODE_NAMES",
    "DriveProfile",
    "has_object",
    "load_profiles",
    "modes_from_bits",
]

MODE_NAMES = {
    1: "profile position",
    2: "velocity",
    3: "profile velocity",
    4: "profile torque",
    6: "homing",
    7: "interpolated position",
    8: "cyclic synchronous position",
    9: "cyclic synchronous velocity",
    10: "cyclic synchronous torque",
}
CommLoss = Literal["fault", "quick-stop", "none"]
_KEYS = {
    "name",
    "file",
    "position_unit_deg",
    "velocity_unit_deg_s",
    "position_unit_m",
    "velocity_unit_m_s",
    "gear",
    "supported_modes",
    "comm_loss",
    "vendor_id",
    "product_code",
}


def modes_from_bits(bits: int) -> tuple[int, ...]:
    """Modes of operation whose bit is set in a 0x6502 value."""
    return tuple(m for m, b in MODE_BITS.items() if bits >> b & 1)


def has_object(od: odm.ObjectDictionary, index: int, sub: int = 0) -> bool:
    """Whether ``od`` has object ``index`` (and, for records and arrays, sub-index ``sub``)."""
    if index not in od:
        return False
    obj = od[index]
    if isinstance(obj, odm.ODVariable):
        return sub == 0
    return sub in obj


@dataclass(frozen=True, eq=False)
class DriveProfile:
    """One kind of drive: its device file and the units and behaviour the file cannot say.

    Attributes:
        name: For messages.
        file: The EDS/DCF.
        position_unit: One position tick at the joint [rad] or [m] (drive unit / gear).
        velocity_unit: One velocity tick at the joint [rad/s] or [m/s].
        gear: Drive side over joint side.
        supported_bits: The 0x6502 value the device reports.
        n_rpdo: Receive PDOs the device has.
        n_tpdo: Transmit PDOs the device has.
        comm_loss: The device's reaction to a lost master where it has no 0x6007.
        source: The profile TOML (or ``<builtin>``).
        vendor_id: 0x1018:1 the device reports (None: neither profile nor file says).
        product_code: 0x1018:2 the device reports (None: neither profile nor file says).
        identity_from: Where ``vendor_id`` / ``product_code`` came from (for messages).
    """

    name: str
    file: Path
    position_unit: float
    velocity_unit: float
    gear: float
    supported_bits: int
    n_rpdo: int
    n_tpdo: int
    comm_loss: CommLoss = "fault"
    source: str = "<mapping>"
    vendor_id: int | None = None
    product_code: int | None = None
    identity_from: str = ""
    _od: odm.ObjectDictionary = field(default=None, repr=False)  # type: ignore[assignment]

    @classmethod
    def from_mapping(
        cls, values: dict[str, Any], source: str, base: Path, kind: str = "revolute"
    ) -> DriveProfile:
        """From the ``[profile]`` table of a TOML file; ``file`` is relative to ``base``.

        Raises:
            BackendError: Unknown keys, missing file, a file canopen cannot read, bad units.
        """
        where = f"drive profile {source}"
        unknown = sorted(set(values) - _KEYS)
        if unknown:
            raise BackendError(f"{where}: unknown key(s) {unknown}; known: {sorted(_KEYS)}")
        path, od = _device_file(values, where, base)
        gear, pos, vel = _units(values, where, kind)
        bits = _supported_bits(values, where, od, path)
        comm = str(values.get("comm_loss", "fault"))
        if comm not in ("fault", "quick-stop", "none"):
            raise BackendError(f"{where}: comm_loss {comm!r} is not one of fault, quick-stop, none")
        info = od.device_information
        n_rpdo = info.nr_of_RXPDO or sum(1 for k in range(512) if 0x1400 + k in od)
        n_tpdo = info.nr_of_TXPDO or sum(1 for k in range(512) if 0x1800 + k in od)
        vendor, product, said = _identity(values, where, od, path)
        return cls(
            str(values.get("name", path.stem)),
            path,
            pos / gear,
            vel / gear,
            gear,
            bits,
            int(n_rpdo),
            int(n_tpdo),
            comm,  # type: ignore[arg-type]
            source,
            vendor,
            product,
            said,
            od,
        )

    @classmethod
    def load(cls, path: Path | str, kind: str = "revolute") -> DriveProfile:
        """Read a profile TOML (a ``[profile]`` table)."""
        path = Path(path)
        if not path.exists():
            raise BackendError(f"drive profile {path} does not exist")
        data = read_toml(path, BackendError)
        if "profile" not in data:
            raise BackendError(f"drive profile {path} has no [profile] table")
        return cls.from_mapping(data["profile"], str(path), path.parent, kind)

    @property
    def od(self) -> odm.ObjectDictionary:
        """The dictionary as the file describes it (node id 1; do not modify)."""
        return self._od

    def od_for(self, node_id: int) -> odm.ObjectDictionary:
        """A fresh dictionary of the file for node ``node_id`` ($NODEID resolved)."""
        return canopen.import_od(str(self.file), node_id)

    @property
    def modes(self) -> tuple[int, ...]:
        """Supported modes of operation (from 0x6502)."""
        return modes_from_bits(self.supported_bits)

    def has(self, index: int, sub: int = 0) -> bool:
        """Whether the device file has the object."""
        return has_object(self._od, index, sub)

    def where(self) -> str:
        """``name (file)`` for messages."""
        return f"{self.name} ({self.file.name})"

    def __repr__(self) -> str:
        return (
            f"DriveProfile({self.name!r}, {self.file.name}, modes {list(self.modes)}, "
            f"{self.n_rpdo} RPDO / {self.n_tpdo} TPDO, gear {self.gear:g})"
        )


@functools.lru_cache(maxsize=32)
def _load_cached(path: str, kind: str) -> DriveProfile:
    return DriveProfile.load(path, kind)


def load_profiles(
    pairs: Iterable[tuple[str, str]], kind: str = "revolute"
) -> dict[str, DriveProfile]:
    """``{module name: profile}`` from ``(module, profile TOML)`` pairs (each file read once)."""
    return {module: _load_cached(path, kind) for module, path in pairs}
