"""CAN backend: CiA 402 drives over python-can + canopen, module discovery and a CAN twin.

``make_can_plant(assembly, config, backend="can-twin")`` gives a
:class:`~flexauto.backends.base.Plant` that a controller drives exactly like the MuJoCo
plant; faults during a run raise :class:`CanFault` (exit code 4) once every axis is at rest.
Real drives are described by :class:`DriveProfile` (their EDS/DCF + a small TOML); which
drive sits in which joint module, and the identity it must report, by the config's
``[drives]`` (:class:`DriveEntry`, :class:`DriveIdentity`);
:func:`serve_twin` (``flexauto twin``) serves the twin to any master on any python-can bus.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.backends.can.busload import BusLoad, check_busload, frame_bits
    from flexauto.backends.can.config import CanConfig
    from flexauto.backends.can.discovery import AssemblyMismatch, check_plan, discover
    from flexauto.backends.can.drive_identity import DriveEntry, DriveIdentity, drive_identities
    from flexauto.backends.can.factory import (
        HARDWARE_REFUSAL,
        HARDWARE_SPEED_SCALE,
        can_plant_factory,
        discover_bus,
        make_can_plant,
        make_twin,
    )
    from flexauto.backends.can.faults import EXIT_FAULT, CanFault
    from flexauto.backends.can.inject import Injection, parse_injections
    from flexauto.backends.can.layout import (
        AxisLimits,
        BusNode,
        best_mode,
        bus_layout,
        layout_busload,
    )
    from flexauto.backends.can.objects import DrivePlan, check_objects
    from flexauto.backends.can.plant import CanPlant
    from flexauto.backends.can.profile import DriveProfile, load_profiles
    from flexauto.backends.can.serve import serve_twin
    from flexauto.backends.can.twin import CanTwin
    from flexauto.backends.can.units import AxisUnits

__all__ = [
    "EXIT_FAULT",
    "HARDWARE_REFUSAL",
    "HARDWARE_SPEED_SCALE",
    "AssemblyMismatch",
    "AxisLimits",
    "AxisUnits",
    "BusLoad",
    "BusNode",
    "CanConfig",
    "CanFault",
    "CanPlant",
    "CanTwin",
    "DriveEntry",
    "DriveIdentity",
    "DrivePlan",
    "DriveProfile",
    "Injection",
    "best_mode",
    "bus_layout",
    "can_plant_factory",
    "check_busload",
    "check_objects",
    "check_plan",
    "discover",
    "discover_bus",
    "drive_identities",
    "frame_bits",
    "layout_busload",
    "load_profiles",
    "make_can_plant",
    "make_twin",
    "parse_injections",
    "serve_twin",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
