"""The bus a CAN config declares, and the twin of it.

The bus nodes of an assembly under a config (:func:`twin_layout`), the identity the config's
``[drives]`` expects of each joint module's drives and their check against the robot and the
config's declared module library, the ids of ``node_ids`` a layout does not serve, and the
CAN twin of an assembly at the config's rate (:func:`make_twin`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import Plant
from flexauto.backends.can.bus import bus_pair
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.drive_identity import DriveIdentity, check_entries, drive_identities
from flexauto.backends.can.inject import Injection, parse_injections
from flexauto.backends.can.layout import BusNode, bus_layout
from flexauto.backends.can.profile import load_profiles
from flexauto.backends.can.twin import CanTwin
from flexauto.errors import BackendError
from flexauto.modules.library import ModuleLibrary

if TYPE_CHECKING:
    from flexauto.modules.data import ModuleData

__all__ = [
    "check_drive_entries",
    "check_twin_rate",
    "check_twin_serves_all",
    "declared_library",
    "expected_identities",
    "make_twin",
    "twin_layout",
    "unserved_ids",
]


def make_twin(
    assembly: Assembly,
    config: CanConfig,
    plant: Plant | None = None,
    inject: Iterable[str | Injection] | str | None = (),
    seed: int = 0,
    *,
    in_process: bool = False,
) -> CanTwin:
    """The CAN twin of ``assembly`` (``plant`` default: a fresh ``MujocoPlant`` of it).

    ``in_process``: on an in-process bus pair instead of the virtual channel; its master
    (a :class:`CanPlant` given this twin) takes the other end, ``twin.peer_bus``.
    """
    check_twin_rate(config)
    if plant is None:
        from flexauto.assembly.mjcf import build_mjmodel
        from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions

        options = PlantOptions(control_period=config.period)
        plant = MujocoPlant(build_mjmodel(assembly), assembly, options)
    if abs(plant.control_period - config.period) > 1e-12:
        raise BackendError(
            f"twin plant period {plant.control_period} s differs from the CAN rate "
            f"{config.rate:g} Hz (config {config.source}); the control loop runs at the bus "
            f"rate: PlantOptions(control_period={config.period:g}) (flexauto run does this)"
        )
    nodes = twin_layout(assembly, config)
    if not in_process:
        return CanTwin(nodes, plant, config, parse_injections(inject), seed)
    ends = bus_pair(config.channel)
    twin = CanTwin(nodes, plant, config, parse_injections(inject), seed, bus=ends[0])
    twin.peer_bus = ends[1]
    return twin


def check_twin_rate(config: CanConfig) -> None:
    """The twin's physics steps whole periods: the config's rate must be 1 / (k x the
    physics step), i.e. 2000 / k Hz (500, 400, 333.33, 250 ...).

    Raises:
        BackendError: Naming the rate, the config and the nearest accepted rates.
    """
    from flexauto.assembly.mjcf import PHYSICS_TIMESTEP

    steps = config.period / PHYSICS_TIMESTEP
    if abs(steps - round(steps)) < 1e-9 and round(steps) >= 1:
        return
    lo, hi = max(1, math.ceil(steps)), max(1, math.floor(steps))
    near = sorted({1.0 / (k * PHYSICS_TIMESTEP) for k in (lo, hi)})
    raise BackendError(
        f"CAN config {config.source}: rate {config.rate:g} Hz is a period of "
        f"{1e3 * config.period:.4g} ms, not a whole number of the twin's "
        f"{1e3 * PHYSICS_TIMESTEP:g} ms physics steps; accepted: {1 / PHYSICS_TIMESTEP:g} / k "
        f"Hz, e.g. {' or '.join(f'{r:.6g}' for r in near)} Hz"
    )


def twin_layout(assembly: Assembly, config: CanConfig) -> tuple[BusNode, ...]:
    """The bus nodes of ``assembly`` under ``config`` (drive profiles where it names them,
    their drives reporting the identity the config expects of them)."""
    if not config.uses_profiles:
        return bus_layout(assembly, config.node_ids, source=config.source)
    check_drive_entries(config, assembly.modules)
    profiles = load_profiles(config.profiles)
    identities = drive_identities(assembly.modules, profiles, config.drives)
    return bus_layout(assembly, config.node_ids, profiles, config.source, identities)


def unserved_ids(config: CanConfig, nodes: Iterable[BusNode]) -> list[int]:
    """The ids of ``config.node_ids`` no node of ``nodes`` has: a layout takes the first
    ids in bus order (``flexauto run`` reads only those), while ``discover``, which knows
    no assembly, reads every listed id."""
    served = {n.node_id for n in nodes}
    return [n for n in config.node_ids if n not in served]


def check_twin_serves_all(config: CanConfig, nodes: Iterable[BusNode], sequence: str) -> None:
    """``discover`` on the twin (of ``sequence``, laid out as ``nodes``) reads every id of
    ``node_ids``.

    Raises:
        BackendError: ``node_ids`` lists ids the twin's sequence has no node for (they
            would not answer), naming the config, both counts and the spare ids.
    """
    spare = unserved_ids(config, nodes)
    if spare:
        served = len(config.node_ids) - len(spare)
        raise BackendError(
            f"CAN config {config.source}: node_ids lists {len(config.node_ids)} ids "
            f"{list(config.node_ids)}, but the twin's {sequence!r} has "
            f"{served} CAN nodes (nodes {spare} would not answer discovery, which reads every "
            f"listed id); accepted: node_ids with exactly {served} ids for this sequence, or "
            "none (scan)"
        )


def expected_identities(
    modules: Iterable[ModuleData], config: CanConfig
) -> dict[str, DriveIdentity]:
    """The identity ``config`` expects of each joint module's drives (empty: no ``[drives]``)."""
    if not config.uses_profiles:
        return {}
    modules = list(modules)
    check_drive_entries(config, modules)
    return drive_identities(modules, load_profiles(config.profiles), config.drives)


def check_drive_entries(config: CanConfig, modules: Iterable[ModuleData]) -> None:
    """Every ``[drives]`` entry of ``config`` names a module of ``modules`` (the robot) or of
    the config's declared library (:func:`declared_library`).

    Raises:
        BackendError: A misspelt or foreign module, named with its config line.
    """
    if config.drives:
        check_entries(
            config.drives, modules, lambda: declared_library(config), f"CAN config {config.source}"
        )


def declared_library(config: CanConfig) -> ModuleLibrary:
    """The library of the config's declared sequence: ``[assembly] modules`` (a module set
    name or file, or a library path), else the shipped ``modules_xml/``."""
    if not config.modules:
        return ModuleLibrary.from_folder()
    if config.modules.endswith(".json") or Path(config.modules).is_dir():
        return ModuleLibrary.load(config.modules)
    from flexauto.modules.sets import ModuleSet

    return ModuleSet.load(config.modules).library
