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
comes from the module data, so the gear cancels for torques.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import canopen
from canopen import objectdictionary as odm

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

# CiA 402 modes of operation (0x6060) -> bit of 0x6502
MODE_BITS = {1: 0, 2: 1, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}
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
_DEG = math.pi / 180.0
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


def _device_file(
    values: dict[str, Any], where: str, base: Path
) -> tuple[Path, odm.ObjectDictionary]:
    """The profile's EDS/DCF (``file``, relative to ``base``) and its dictionary (node 1)."""
    if "file" not in values:
        raise BackendError(f"{where}: no 'file' (the drive's EDS/DCF)")
    path = (base / str(values["file"])).resolve()
    if not path.is_file():
        raise BackendError(f"{where}: device file {path} does not exist")
    eds_log = logging.getLogger("canopen.objectdictionary.eds")
    level = eds_log.level
    eds_log.setLevel(logging.ERROR)  # its warnings went to stderr as extra lines
    try:
        od = canopen.import_od(str(path), 1)
    except Exception as exc:  # canopen raises plain exceptions on bad files
        raise BackendError(f"{where}: canopen cannot read {path}: {exc}") from None
    finally:
        eds_log.setLevel(level)
    if not len(od):
        raise BackendError(
            f"{where}: device file {path} holds no objects (empty, or not an EDS/DCF: "
            "expected [DeviceInfo] and object sections such as [1000])"
        )
    return path, od


def _units(values: dict[str, Any], where: str, kind: str) -> tuple[float, float, float]:
    """``(gear, position tick, velocity tick)``, drive side, [rad] and [rad/s] for a
    revolute joint, [m] and [m/s] otherwise."""
    gear = float(values.get("gear", 1.0))
    if kind == "revolute":
        pos = float(values.get("position_unit_deg", 0.001)) * _DEG
        vel = float(values.get("velocity_unit_deg_s", 0.001)) * _DEG
    else:
        pos = float(values.get("position_unit_m", 1e-6))
        vel = float(values.get("velocity_unit_m_s", 1e-6))
    if min(gear, pos, vel) <= 0:
        raise BackendError(f"{where}: gear and units must be positive (gear {gear})")
    return gear, pos, vel


def _supported_bits(
    values: dict[str, Any], where: str, od: odm.ObjectDictionary, path: Path
) -> int:
    """The 0x6502 value: ``supported_modes`` where given, else the file's."""
    bits = _default_int(od, 0x6502)
    if "supported_modes" in values:
        modes = [int(m) for m in values["supported_modes"]]
        bad = [m for m in modes if m not in MODE_BITS]
        if bad:
            raise BackendError(
                f"{where}: supported_modes {bad} are not CiA 402 modes {sorted(MODE_BITS)}"
            )
        bits = sum(1 << MODE_BITS[m] for m in modes)
    if bits is None:
        raise BackendError(
            f"{where}: {path.name} leaves 0x6502 (supported drive modes) without a value; "
            "say supported_modes = [...] in the profile"
        )
    return bits


def _identity(
    values: dict[str, Any], where: str, od: odm.ObjectDictionary, path: Path
) -> tuple[int | None, int | None, str]:
    """``(vendor ID, product code, where they came from)``: the profile's ``vendor_id`` /
    ``product_code``, else the file's ``[DeviceInfo]``, else its 0x1018:1 / :2 defaults."""
    info = od.device_information
    out: list[int | None] = []
    said: list[str] = []
    for key, sub, number in (
        ("vendor_id", 1, info.vendor_number),
        ("product_code", 2, info.product_number),
    ):
        if key in values:
            v = values[key]
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFFFF_FFFF:
                raise BackendError(f"{where}: {key} = {v!r} must be an integer in 0..0xFFFFFFFF")
            out.append(v)
            said.append(f"{key} of {Path(where.removeprefix('drive profile ')).name}")
        elif number is not None:
            out.append(int(number))
            said.append(f"{'VendorNumber' if sub == 1 else 'ProductNumber'} of {path.name}")
        else:
            value = _default_int(od, 0x1018, sub)
            out.append(value)
            if value is not None:
                said.append(f"0x1018:{sub} default of {path.name}")
    return out[0], out[1], ", ".join(dict.fromkeys(said))


def _default_int(od: odm.ObjectDictionary, index: int, sub: int = 0) -> int | None:
    if index not in od:
        return None
    obj = od[index]
    if not isinstance(obj, odm.ODVariable):
        if sub not in obj:
            return None
        obj = obj[sub]
    elif sub:
        return None
    value = obj.value if obj.value is not None else obj.default
    return None if value is None else int(value)


@functools.lru_cache(maxsize=32)
def _load_cached(path: str, kind: str) -> DriveProfile:
    return DriveProfile.load(path, kind)


def load_profiles(
    pairs: Iterable[tuple[str, str]], kind: str = "revolute"
) -> dict[str, DriveProfile]:
    """``{module name: profile}`` from ``(module, profile TOML)`` pairs (each file read once)."""
    return {module: _load_cached(path, kind) for module, path in pairs}
