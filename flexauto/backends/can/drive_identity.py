"""Which CAN drive sits in which joint module: the config's ``[drives]`` and the identity
(CiA 301 0x1018 vendor ID and product code) each module's drives report.

A vendor's module database (a timor ``modules.json``) carries no CAN identity, and drives of
one kind report the same identity whatever module they sit in. So discovery places the
modules by the declared sequence (``[assembly] sequence``, or the robot being run): the
drive nodes in bus order are the joint modules' axes in assembly order, and each node must
report the identity expected for its module. That identity comes, field by field, from

1. the module's ``[drives]`` entry when it is a table (``vendor_id``, ``product_code``)::

       [drives]
       21 = { profile = "profiles/powerball.toml", vendor_id = 0x0000009A, product_code = 7 }
       22 = "profiles/powerball.toml"     # the profile alone

2. the drive profile (its ``vendor_id`` / ``product_code``, else the device file's
   ``[DeviceInfo]`` or 0x1018 defaults: Elmo's EDS gives 0x9A / 0x30923, SCHUNK's DCF none),
3. the module data (``[identity]`` of a fragment's sidecar; a timor database has none).

A field nothing gives is not checked (the CLI says so). The twin's drives report the same
identity (0 where unknown), so the twin of a config is the bus the config describes.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexauto.errors import BackendError

if TYPE_CHECKING:
    from flexauto.backends.can.od import NodeIdentity
    from flexauto.backends.can.profile import DriveProfile
    from flexauto.modules.data import ModuleData
    from flexauto.modules.library import ModuleLibrary

__all__ = [
    "DriveEntry",
    "DriveIdentity",
    "check_entries",
    "drive_identities",
    "parse_drives",
    "profile_for",
]

_ENTRY_KEYS = ("profile", "vendor_id", "product_code")
_U32 = 0xFFFF_FFFF


@dataclass(frozen=True)
class DriveEntry:
    """One line of a config's ``[drives]``: a joint module's drive profile and identity.

    Attributes:
        module: Module name (or a timor module's header name) the line is for.
        profile: The profile TOML, resolved.
        vendor_id: 0x1018:1 its drives report (None: from the profile / module data).
        product_code: 0x1018:2 its drives report (None: from the profile / module data).
        line: ``file line N: text`` of the entry (for messages).
    """

    module: str
    profile: str
    vendor_id: int | None = None
    product_code: int | None = None
    line: str = ""

    def __repr__(self) -> str:
        ident = ""
        if self.vendor_id is not None or self.product_code is not None:
            ident = f", {_ident_text(self.vendor_id, self.product_code)}"
        return f"DriveEntry({self.module!r}, {Path(self.profile).name}{ident})"


@dataclass(frozen=True)
class DriveIdentity:
    """The 0x1018 identity the drives of one joint module are expected to report.

    Attributes:
        module: The module's label (``21 (PB21)``).
        vendor_id: Expected 0x1018:1 (None: not known, not checked).
        product_code: Expected 0x1018:2 (None: not known, not checked).
        source: Where each known field came from.
        line: The config line that gives the module its drives (``file line N: text``).
    """

    module: str
    vendor_id: int | None
    product_code: int | None
    source: str
    line: str

    @property
    def known(self) -> bool:
        """Whether anything of it is checked."""
        return self.vendor_id is not None or self.product_code is not None

    def matches(self, ident: NodeIdentity) -> bool:
        """Whether a node's identity agrees on every known field."""
        return (self.vendor_id is None or ident.vendor_id == self.vendor_id) and (
            self.product_code is None or ident.product_code == self.product_code
        )

    def reported(self) -> tuple[int, int]:
        """``(vendor ID, product code)`` the twin's drives report (0 where unknown)."""
        return self.vendor_id or 0, self.product_code or 0

    def text(self) -> str:
        """``vendor 0x9A, product 0x30923`` (``any`` where unknown)."""
        return _ident_text(self.vendor_id, self.product_code)

    def __repr__(self) -> str:
        return f"DriveIdentity({self.module}: {self.text()})"


def _ident_text(vendor: int | None, product: int | None) -> str:
    v = "any" if vendor is None else f"0x{vendor:X}"
    p = "any" if product is None else f"0x{product:X}"
    return f"vendor {v}, product {p}"


def parse_drives(raw: object, path: Path, text: str) -> tuple[DriveEntry, ...]:
    """The ``[drives]`` table of config ``path`` (its ``text`` gives the line numbers).

    Raises:
        BackendError: Not a table, an entry neither a profile path nor a table with
            ``profile`` (and optionally ``vendor_id`` / ``product_code``), a bad number.
    """
    where = f"CAN config {path}"
    if not isinstance(raw, dict):
        raise BackendError(f"{where}: [drives] maps module names to profile TOML paths")
    out = []
    for module, value in raw.items():
        line = _line_of(text, str(module), path)
        if isinstance(value, str):
            value = {"profile": value}
        if not isinstance(value, dict) or not isinstance(value.get("profile"), str):
            raise BackendError(
                f"{where}: [drives] {module} = {value!r} ({line}); accepted: a profile TOML "
                'path, or { profile = "...", vendor_id = 0x..., product_code = 0x... }'
            )
        unknown = sorted(set(value) - set(_ENTRY_KEYS))
        if unknown:
            raise BackendError(
                f"{where}: [drives] {module}: unknown key(s) {unknown} ({line}); known: "
                f"{', '.join(_ENTRY_KEYS)}"
            )
        ids = [_u32(value, key, where, module, line) for key in _ENTRY_KEYS[1:]]
        profile = str((path.parent / value["profile"]).resolve())
        if not Path(profile).is_file():
            raise BackendError(
                f"{where}: [drives] {module} ({line}): drive profile {profile} does not exist "
                "(a path relative to the config file)"
            )
        try:  # read in full later (load_profiles); here only whether it is a TOML file
            tomllib.loads(Path(profile).read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
            raise BackendError(
                f"{where}: [drives] {module} ({line}): drive profile {profile} is no TOML "
                f"file ({exc}); accepted: a drive profile TOML (configs/profiles/*.toml)"
            ) from None
        out.append(DriveEntry(str(module), profile, ids[0], ids[1], line))
    return tuple(out)


def _u32(value: Mapping[str, Any], key: str, where: str, module: str, line: str) -> int | None:
    v = value.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= _U32:
        raise BackendError(
            f"{where}: [drives] {module}: {key} = {v!r} ({line}); accepted: an integer in "
            "0..0xFFFFFFFF (0x1018 is UNSIGNED32)"
        )
    return v


def _line_of(text: str, key: str, path: Path) -> str:
    """``path line N: the line`` of ``key`` in the ``[drives]`` table of ``text``."""
    pattern = re.compile(rf"""^\s*(?:"{re.escape(key)}"|'{re.escape(key)}'|{re.escape(key)})\s*=""")
    table = ""
    for n, line in enumerate(text.splitlines(), 1):
        head = re.match(r"^\s*\[([^\]]+)\]", line)
        if head:
            table = head.group(1).strip()
        elif table == "drives" and pattern.match(line):
            return f"{path} line {n}: {line.split('#')[0].strip()}"
    return f"{path} [drives] {key}"


def check_entries(
    entries: Sequence[DriveEntry],
    modules: Iterable[ModuleData],
    library: Callable[[], ModuleLibrary],
    where: str,
) -> None:
    """Every ``[drives]`` entry names a module of the robot (``modules``) or of the config's
    module library (its ID or database name): a misspelt module is named, not ignored.
    ``library`` is called only for an entry the robot's modules do not name (loading a kit
    takes ~60 ms, and every entry of a config for this robot names one of its modules).

    Raises:
        BackendError: The entry, its config line and the library's joint modules.
    """
    known: set[str] = set()
    for m in modules:
        known.update(n for n in (m.name, m.alias) if n)
    others = [e for e in entries if e.module not in known]
    if not others:
        return
    lib = library()
    for e in others:
        if e.module in lib:
            continue
        joints = [lib[n].label for n in lib if lib[n].kind == "joint"]
        shown = ", ".join(joints[:12]) + (", ..." if len(joints) > 12 else "")
        raise BackendError(
            f"{where}: [drives] {e.module} ({e.line}) names no module of the robot or of the "
            f"config's module library {lib.root.name} ([assembly] modules); joint modules "
            f"there: {shown or 'none'}"
        )


def profile_for(module: ModuleData, profiles: Mapping[str, DriveProfile]) -> DriveProfile | None:
    """The drive profile ``[drives]`` gives ``module`` (by its name or its database name)."""
    return profiles.get(module.name) or (profiles.get(module.alias) if module.alias else None)


def _entry_for(module: ModuleData, entries: Iterable[DriveEntry]) -> DriveEntry | None:
    by_name = {e.module: e for e in entries}
    return by_name.get(module.name) or (by_name.get(module.alias) if module.alias else None)


def drive_identities(
    modules: Iterable[ModuleData],
    profiles: Mapping[str, DriveProfile],
    entries: Sequence[DriveEntry],
) -> dict[str, DriveIdentity]:
    """The identity expected of each joint module's drives (by module name), field by field
    from its ``[drives]`` entry, its profile, its module data (see the module docstring).

    Modules without active joints or without a profile are left out.
    """
    out: dict[str, DriveIdentity] = {}
    for m in modules:
        profile = profile_for(m, profiles)
        if not m.active_joints or profile is None or m.name in out:
            continue
        entry = _entry_for(m, entries)
        own = m.identity if (m.identity.vendor_id, m.identity.product_code) != (0, 0) else None
        fields: list[int | None] = []
        said: list[str] = []
        for key in ("vendor_id", "product_code"):
            candidates = (
                (getattr(entry, key, None), "[drives]"),
                (getattr(profile, key), f"{Path(profile.source).name}: {profile.identity_from}"),
                (getattr(own, key, None), f"module data of {m.label}"),
            )
            value, where = next(((v, w) for v, w in candidates if v is not None), (None, ""))
            fields.append(value)
            said.append(where)
        line = entry.line if entry is not None else f"[drives] {m.name}"
        source = ", ".join(dict.fromkeys(s for s in said if s)) or "nothing gives it"
        out[m.name] = DriveIdentity(m.label, fields[0], fields[1], source, line)
    return out
