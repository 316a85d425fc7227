"""The CAN configuration (TOML): bus, rate, node ids, drive mode, supervision limits.

Example (``configs/can_twin.toml``)::

    [can]
    interface = "virtual"     # python-can interface name: socketcan, pcan, kvaser, virtual ...
    channel = "flexauto-twin"
    bitrate = 1000000         # [bit/s]
    rate = 500.0              # control / SYNC rate [Hz]
    mode = "torque"           # auto | ip (7) | csp (8) | cst (10); torque = cst, position = csp
    node_ids = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]   # bus order; empty: scan 1..127
    heartbeat_ms = 50         # producer heartbeat time written to 0x1017 [ms]
    heartbeat_misses = 3      # heartbeat lost after this many periods without one
    missed_pdo_limit = 10     # this many consecutive cycles without a node's TPDO: fault
    overrun_periods = 5.0     # a cycle starting this many periods late is a SYNC overrun
    torque_actual = true      # map torque actual 0x6077 into the drives' transmit PDO
    sdo_timeout = 0.3         # [s]
    master_id = 127           # the master's node id in the drives' heartbeat consumer 0x1016
    consumer_heartbeat_ms = 0 # drives lose the master after this [ms]; 0: misses x period
    error_burst = 10          # this many error frames within error_window_ms are fatal
    error_window_ms = 100

    [drives]                  # optional: module -> drive profile TOML (EDS/DCF + units)
    pb145 = "profiles/powerball.toml"
    pb115 = { profile = "profiles/powerball.toml", vendor_id = 0xF1E0, product_code = 23 }

    [assembly]                # optional: the modules without a CAN node come from here
    sequence = "base,pb145,link350,pb145,link350,pb115,pen"
    modules = "lwa4p_paper"   # optional: the module set (or library) the names are from

A ``[drives]`` entry may say the identity (0x1018 vendor ID, product code) the module's
drives report, where its profile's device file and the module data do not (a timor
database has none); see :mod:`~flexauto.backends.can.drive_identity`.

Without ``[drives]`` every module carries a node with the dictionary built in code
(:mod:`~flexauto.backends.can.od`, identity-only nodes for passive modules); with it the
drive modules' nodes are what their device files describe and passive modules have none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal

from flexauto.backends.can.drive_identity import DriveEntry, parse_drives
from flexauto.errors import BackendError
from flexauto.files import read_toml

__all__ = ["CanConfig"]

_MODES = ("auto", "ip", "csp", "cst", "torque", "position")
MODE_NUMBERS = {"ip": 7, "csp": 8, "cst": 10, "torque": 10, "position": 8}
ModeName = Literal["auto", "ip", "csp", "cst", "torque", "position"]

_VALUE_TYPES: dict[str, tuple[type, ...]] = {"int": (int,), "float": (int, float),
                                            "bool": (bool,), "str": (str,)}  # fmt: skip


@dataclass(frozen=True)
class CanConfig:
    """Everything the CAN backend needs to know about the bus and its supervision.

    Attributes:
        interface: python-can interface name (``virtual`` for the twin and tests).
        channel: Channel name of that interface (``can0``, ``PCAN_USBBUS1``, any name).
        bitrate: Bitrate [bit/s].
        rate: Control and SYNC rate [Hz].
        mode: ``auto`` (the best mode every drive supports: cst > csp > ip), ``ip``
            (interpolated position, 7), ``csp`` (8) or ``cst`` (10); ``torque`` and
            ``position`` are the older names of ``cst`` and ``csp``.
        node_ids: Node ids in bus order (every module answers; passive ones identity only);
            empty: discovery scans all ids 1..127.
        heartbeat_ms: Producer heartbeat time of every node [ms].
        heartbeat_misses: Heartbeat periods without one after which a node counts as lost.
        missed_pdo_limit: Consecutive cycles without a node's transmit PDO that are a fault.
        overrun_periods: A cycle that starts this many periods after its deadline is a SYNC
            overrun (real time only; lock-step has no deadline).
        torque_actual: Map torque actual (0x6077) into each drive's transmit PDO (8 bytes);
            false: statusword and position only (6 bytes), which lets a gripper's tool node
            fit beside six arm axes at 500 Hz on 1 Mbit/s.
        sdo_timeout: SDO response timeout [s].
        master_id: The master's node id (its heartbeat, consumed by the drives via 0x1016).
        consumer_heartbeat_ms: Master heartbeat timeout written to the drives' 0x1016 [ms]
            (0: ``heartbeat_misses * heartbeat_ms``).
        error_burst: Error frames within ``error_window_ms`` that stop the run (fewer are
            counted only).
        error_window_ms: Window of the error-frame burst rule [ms].
        profiles: ``(module name, profile TOML)`` pairs of ``[drives]`` (paths resolved).
        sequence: ``[assembly] sequence``: the declared modules (passive ones have no node).
        drives: The ``[drives]`` entries (profile, identity where given, config line).
        modules: ``[assembly] modules``: the module set or library of ``sequence`` (a set
            name, or a path resolved against the config's folder; empty: ``modules_xml/``).
        source: File the configuration came from (for messages).
    """

    interface: str = "virtual"
    channel: str = "flexauto-twin"
    bitrate: int = 1_000_000
    rate: float = 500.0
    mode: ModeName = "torque"
    node_ids: tuple[int, ...] = ()
    heartbeat_ms: int = 50
    heartbeat_misses: int = 3
    missed_pdo_limit: int = 10
    overrun_periods: float = 5.0
    torque_actual: bool = True
    sdo_timeout: float = 0.3
    master_id: int = 127
    consumer_heartbeat_ms: int = 0
    error_burst: int = 10
    error_window_ms: int = 100
    profiles: tuple[tuple[str, str], ...] = ()
    sequence: str = ""
    drives: tuple[DriveEntry, ...] = ()
    modules: str = ""
    source: str = "<defaults>"

    def __post_init__(self) -> None:
        where = f"CAN config {self.source}"
        for f in fields(self):  # the value types first: a list or text where a number goes
            kinds = _VALUE_TYPES.get(str(f.type))
            v = getattr(self, f.name)
            wrong = kinds is not None and (
                not isinstance(v, kinds)
                or (f.type != "bool" and isinstance(v, bool))
                or (isinstance(v, float) and not math.isfinite(v))
            )
            if wrong:
                raise BackendError(f"{where}: {f.name} = {v!r} must be a finite {f.type}")
        if not 0.0 < self.sdo_timeout <= 60.0:
            raise BackendError(f"{where}: sdo_timeout {self.sdo_timeout} s is outside (0, 60] s")
        if self.mode not in _MODES:
            raise BackendError(f"{where}: mode {self.mode!r} is not one of {_MODES}")
        if not 10_000 <= self.bitrate <= 1_000_000:
            raise BackendError(f"{where}: bitrate {self.bitrate} is outside 10k..1M bit/s")
        if not 1.0 <= self.rate <= 4000.0:
            raise BackendError(f"{where}: rate {self.rate} Hz is outside 1..4000 Hz")
        bad = [n for n in self.node_ids if not 1 <= n <= 127]
        if bad or len(set(self.node_ids)) != len(self.node_ids):
            raise BackendError(
                f"{where}: node_ids {list(self.node_ids)} must be distinct ids in 1..127"
            )
        if self.overrun_periods <= 1.0:
            raise BackendError(f"{where}: overrun_periods {self.overrun_periods} must exceed 1")
        if self.heartbeat_ms < 0 or self.heartbeat_misses < 1 or self.missed_pdo_limit < 1:
            raise BackendError(
                f"{where}: heartbeat_ms >= 0, heartbeat_misses >= 1 and missed_pdo_limit >= 1"
            )

        if not 1 <= self.master_id <= 127 or self.master_id in self.node_ids:
            raise BackendError(
                f"{where}: master_id {self.master_id} must be in 1..127 and no drive's node id"
            )
        if self.error_burst < 1 or self.error_window_ms < 1 or self.consumer_heartbeat_ms < 0:
            raise BackendError(
                f"{where}: error_burst >= 1, error_window_ms >= 1, consumer_heartbeat_ms >= 0"
            )

    @property
    def mode_number(self) -> int | None:
        """The CiA 402 mode of operation asked for (None: ``auto``)."""
        return MODE_NUMBERS.get(self.mode)

    @property
    def consumer_ms(self) -> int:
        """Master heartbeat timeout the drives are given (0x1016) [ms]."""
        return self.consumer_heartbeat_ms or self.heartbeat_misses * self.heartbeat_ms

    @property
    def uses_profiles(self) -> bool:
        """Whether drives are described by EDS/DCF profiles (``[drives]``)."""
        return bool(self.profiles)

    @property
    def period(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str = "<mapping>") -> CanConfig:
        """From the ``[can]`` table of a TOML file (unknown keys are refused)."""
        names = {f.name for f in fields(cls)} - {"source", "profiles", "sequence", "drives",
                                                 "modules"}  # fmt: skip
        unknown = sorted(set(values) - names)
        if unknown:
            raise BackendError(
                f"CAN config {source}: unknown key(s) {unknown}; known: {sorted(names)}"
            )
        kw: dict[str, Any] = dict(values)
        try:
            if "node_ids" in kw:
                ids = kw["node_ids"]
                if not isinstance(ids, list) or not all(
                    isinstance(n, int) and not isinstance(n, bool) for n in ids
                ):
                    raise BackendError(
                        f"CAN config {source}: node_ids = {ids!r} must be a list of node ids"
                    )
                kw["node_ids"] = tuple(ids)
            return cls(**kw, source=source)
        except (TypeError, ValueError, OverflowError) as exc:
            raise BackendError(f"CAN config {source}: {exc}") from None

    @classmethod
    def load(cls, path: Path | str) -> CanConfig:
        """Read a TOML file with a ``[can]`` table."""
        path = Path(path)
        if not path.exists():
            raise BackendError(f"CAN config {path} does not exist")
        data = read_toml(path, BackendError)
        if "can" not in data:
            raise BackendError(f"CAN config {path} has no [can] table")
        extra = sorted(set(data) - {"can", "drives", "assembly"})
        if extra:
            raise BackendError(
                f"CAN config {path}: unknown table(s) {extra}; known: can, drives, assembly"
            )
        cfg = cls.from_mapping(data["can"], str(path))
        drives = parse_drives(data.get("drives", {}), path, path.read_text(encoding="utf-8"))
        profiles = tuple((d.module, d.profile) for d in drives)
        assembly = data.get("assembly", {})
        if set(assembly) - {"sequence", "modules"}:
            raise BackendError(
                f"CAN config {path}: [assembly] has {sorted(assembly)}; known: sequence, modules"
            )
        modules = str(assembly.get("modules", ""))
        if modules and (modules.endswith(".toml") or "/" in modules):
            modules = str((path.parent / modules).resolve())
        return cfg.with_(
            profiles=profiles,
            sequence=str(assembly.get("sequence", "")),
            drives=drives,
            modules=modules,
        )

    def with_(self, **changes: Any) -> CanConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Machine-readable form (for ``run.json``)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["node_ids"] = list(self.node_ids)
        for key in ("profiles", "sequence", "drives", "modules"):
            del out[key]  # [drives] and [assembly], not [can] keys
        return out

    def __repr__(self) -> str:
        return (
            f"CanConfig({self.interface}:{self.channel}, {self.bitrate // 1000} kbit/s, "
            f"{self.rate:g} Hz, {self.mode}, nodes={list(self.node_ids) or 'scan'})"
        )
