"""A drive profile's fields, read from its TOML values and its device file (EDS/DCF).

The device file and its dictionary (canopen's importer, node 1), the drive-side units and gear,
the supported modes (0x6502: the profile's ``supported_modes``, else the file's), the identity
the drive reports (the profile's keys, else ``[DeviceInfo]``, else the 0x1018 defaults).
:class:`~flexauto.backends.can.profile.DriveProfile` is built from them.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import canopen
from canopen import objectdictionary as odm

from flexauto.errors import BackendError
from flexauto.values import float_in_range

__all__ = [
    "MODE_BITS",
    "default_int",
    "device_file",
    "profile_identity",
    "profile_units",
    "supported_bits",
]

# CiA 402 modes of operation (0x6060) -> bit of 0x6502
MODE_BITS = {1: 0, 2: 1, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}
_DEG = math.pi / 180.0
_MOST = 1e9  # largest gear or unit a profile may give (a drive-side tick or a gear ratio)


def device_file(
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


def profile_units(values: dict[str, Any], where: str, kind: str) -> tuple[float, float, float]:
    """``(gear, position tick, velocity tick)``, drive side, [rad] and [rad/s] for a
    revolute joint, [m] and [m/s] otherwise."""
    gear = _positive(values, "gear", 1.0, where)
    if kind == "revolute":
        pos = _positive(values, "position_unit_deg", 0.001, where) * _DEG
        vel = _positive(values, "velocity_unit_deg_s", 0.001, where) * _DEG
    else:
        pos = _positive(values, "position_unit_m", 1e-6, where)
        vel = _positive(values, "velocity_unit_m_s", 1e-6, where)
    return gear, pos, vel


def _positive(values: dict[str, Any], key: str, default: float, where: str) -> float:
    """``values[key]`` (or ``default``): a positive finite number (at most :data:`_MOST`)."""
    return float_in_range(values.get(key, default), f"{where}: {key}", 0.0, _MOST, BackendError,
                          open_low=True)  # fmt: skip


def supported_bits(values: dict[str, Any], where: str, od: odm.ObjectDictionary, path: Path) -> int:
    """The 0x6502 value: ``supported_modes`` where given, else the file's."""
    bits = default_int(od, 0x6502)
    if "supported_modes" in values:
        modes = values["supported_modes"]
        if not isinstance(modes, list) or not all(
            isinstance(m, int) and not isinstance(m, bool) for m in modes
        ):
            raise BackendError(
                f"{where}: supported_modes = {modes!r}; expected a list of CiA 402 modes "
                f"(integers of {sorted(MODE_BITS)})"
            )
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


def profile_identity(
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
            value = default_int(od, 0x1018, sub)
            out.append(value)
            if value is not None:
                said.append(f"0x1018:{sub} default of {path.name}")
    return out[0], out[1], ", ".join(dict.fromkeys(said))


def default_int(od: odm.ObjectDictionary, index: int, sub: int = 0) -> int | None:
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
