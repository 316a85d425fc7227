"""Factories the CLI and ``flexauto run`` call: a CAN plant on the twin or on hardware."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import can
import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import Plant
from flexauto.backends.can.bus import FastNetwork, bus_pair, connect_network
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.discovery import (
    discover,
    discover_drives,
    modules_from_drives,
    modules_from_nodes,
)
from flexauto.backends.can.drive_identity import DriveIdentity, check_entries, drive_identities
from flexauto.backends.can.inject import Injection, parse_injections
from flexauto.backends.can.layout import BusNode, bus_layout
from flexauto.backends.can.od import NodeIdentity
from flexauto.backends.can.plant import CanPlant
from flexauto.backends.can.profile import load_profiles
from flexauto.backends.can.twin import CanTwin
from flexauto.errors import BackendError, ModuleError
from flexauto.modules.library import ModuleLibrary

if TYPE_CHECKING:
    from flexauto.backends.mujoco_plant import PlantOptions
    from flexauto.modules.data import ModuleData

__all__ = [
    "HARDWARE_REFUSAL",
    "HARDWARE_SPEED_SCALE",
    "can_plant_factory",
    "check_drive_entries",
    "check_injections",
    "check_twin_rate",
    "check_twin_serves_all",
    "declared_library",
    "discover_bus",
    "expected_identities",
    "make_can_plant",
    "make_twin",
    "probe_interface",
    "twin_layout",
    "unserved_ids",
]

_MASTER_SIDE = ("overrun", "master-silent")  # injected by the master, not the twin
HARDWARE_SPEED_SCALE = 0.25  # hardware starts at a quarter of the velocity limits
HARDWARE_REFUSAL = "--backend can drives real motors; add --hardware to confirm (no bus was opened)"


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


def probe_interface(config: CanConfig) -> None:
    """Open and close the configured interface (no frame is sent).

    Raises:
        BackendError: The interface cannot be opened (no such device, driver missing ...).
    """
    try:
        bus = can.Bus(interface=config.interface, channel=config.channel, bitrate=config.bitrate)
    except Exception as exc:  # python-can raises CanError, OSError, ImportError, ValueError
        raise BackendError(
            f"--hardware: cannot open CAN interface {config.interface}:{config.channel} "
            f"(config {config.source}): {type(exc).__name__}: {exc}; no bus traffic, no drive "
            "enabled"
        ) from None
    bus.shutdown()


def check_injections(
    config: CanConfig,
    inject: Iterable[str | Injection] | str | None,
    assembly: Assembly | None = None,
) -> tuple[Injection, ...]:
    """Parse injections and refuse one naming a node the bus does not have.

    Raises:
        BackendError: A bad text or an unknown node id (the message lists the node ids).
    """
    parsed = parse_injections(inject)
    ids = set(config.node_ids)
    if assembly is not None:
        ids = {n.node_id for n in twin_layout(assembly, config)}
    for i in parsed:
        if i.node and ids and i.node not in ids:
            raise BackendError(
                f"--inject {i}: node {i.node} is not on the bus; node ids are {sorted(ids)} "
                f"(config {config.source})"
            )
    return parsed


def make_can_plant(
    assembly: Assembly,
    config: CanConfig,
    *,
    backend: Literal["can-twin", "can"] = "can-twin",
    twin_plant: Plant | None = None,
    twin_assembly: Assembly | None = None,
    realtime: bool = False,
    inject: Iterable[str | Injection] | str | None = (),
    hardware: bool = False,
    enable: bool = True,
    library: ModuleLibrary | None = None,
    seed: int = 0,
    speed_scale: float | None = None,
    in_process: bool = True,
    twin_config: CanConfig | None = None,
) -> CanPlant:
    """A ready (discovered, configured, enabled) :class:`CanPlant` for ``assembly``.

    Args:
        assembly: The planned assembly; discovery must find exactly it.
        config: Bus configuration (``CanConfig.load("configs/can_twin.toml")``).
        backend: ``can-twin`` (simulated drives on the virtual bus) or ``can`` (real bus).
        twin_plant: Physics behind the twin (default: a ``MujocoPlant`` of ``assembly``;
            pass the scene's plant to run a task). Closed with the CAN plant.
        twin_assembly: What the twin's modules really are (default ``assembly``); a
            different one shows the refusal of a mismatching bus.
        realtime: Wall-clock SYNC pacing (hardware is always real time); else lock-step.
        inject: Faults to inject (``drop:0.01``, ``fault:3@1.5s`` ...; twin only, except
            ``overrun@T``).
        hardware: Required for ``backend="can"``.
        enable: False: discover and stop before enabling (``--dry-run``).
        library: Module library for discovery.
        seed: Frame-loss seed of the twin.
        speed_scale: Factor on the velocity limits (default 0.25 on hardware, 1 on the twin).
        in_process: Twin and master on an in-process bus pair (fast); False: on the
            config's virtual channel, where other python-can clients can listen.
        twin_config: How the twin's drives really are (default ``config``): another
            config's drive profiles and identities show the refusal of drives that are not
            the ones the master's config expects.

    Raises:
        BackendError: Refused (hardware flag, bus load, discovery mismatch, setup failure).
    """
    injections = check_injections(config, inject, assembly)
    check_drive_entries(config, assembly.modules)
    if backend == "can":
        return _hardware_plant(assembly, config, injections, hardware, enable, library, speed_scale)
    if backend != "can-twin":
        raise BackendError(f"CAN backend {backend!r} is not one of 'can-twin', 'can'")
    twin = make_twin(
        twin_assembly or assembly,
        twin_config or config,
        twin_plant,
        [i for i in injections if i.kind not in _MASTER_SIDE],
        seed,
        in_process=in_process,
    )
    scale = 1.0 if speed_scale is None else speed_scale
    return _twin_master(twin, assembly, config, injections, realtime, library, enable, scale)


def _twin_master(
    twin: CanTwin,
    assembly: Assembly,
    config: CanConfig,
    injections: tuple[Injection, ...],
    realtime: bool,
    library: ModuleLibrary | None,
    enable: bool,
    speed_scale: float,
) -> CanPlant:
    """:func:`make_can_plant` on the twin: the master of ``twin`` with the master's own
    injections; the twin is closed when the master cannot be set up."""
    try:
        return CanPlant(
            assembly,
            config,
            twin=twin,
            realtime=realtime,
            inject=tuple(i for i in injections if i.kind in _MASTER_SIDE),
            library=library,
            enable=enable,
            speed_scale=speed_scale,
        )
    except BaseException:
        twin.close()
        raise


def _hardware_plant(
    assembly: Assembly,
    config: CanConfig,
    injections: tuple[Injection, ...],
    hardware: bool,
    enable: bool,
    library: ModuleLibrary | None,
    speed_scale: float | None,
) -> CanPlant:
    """:func:`make_can_plant` on a real bus: always real time, only the master's own
    injections, a quarter of the velocity limits unless ``speed_scale`` says otherwise."""
    if not hardware:
        raise BackendError(HARDWARE_REFUSAL)
    if any(i.kind not in _MASTER_SIDE for i in injections):
        raise BackendError(
            "faults other than overrun@T and master-silent@T can only be injected into the twin"
        )
    scale = HARDWARE_SPEED_SCALE if speed_scale is None else speed_scale
    return CanPlant(
        assembly,
        config,
        realtime=True,
        inject=injections,
        library=library,
        enable=enable,
        speed_scale=scale,
    )


def discover_bus(
    config: CanConfig,
    *,
    backend: Literal["can-twin", "can"] = "can-twin",
    twin_assembly: Assembly | None = None,
    hardware: bool = False,
    library: ModuleLibrary | None = None,
    plan: str = "",
) -> tuple[Assembly, tuple[NodeIdentity, ...], tuple[tuple[str, tuple[int, ...]], ...]]:
    """Connect, read every node's identity and rebuild the assembly; enables nothing.

    Args:
        config: Bus configuration (its ``node_ids`` are scanned; empty: all ids).
        backend: ``can-twin`` (a twin of ``twin_assembly`` answers) or ``can``.
        twin_assembly: The modules the twin simulates (required for ``can-twin``).
        hardware: Required for ``backend="can"``.
        library: Module library of the declared sequence (default: the config's
            ``[assembly] modules``, else ``modules_xml/``).
        plan: The planned sequence (``--plan``): with drive profiles it declares the
            modules where the config has no ``[assembly] sequence``.

    Returns:
        The discovered assembly, the identities in bus order and the module grouping.
    """
    if backend == "can" and not hardware:
        raise BackendError(HARDWARE_REFUSAL)
    twin = None
    if backend == "can-twin":
        if twin_assembly is None:
            raise BackendError("discovery on the twin needs the twin's assembly (--sequence)")
        twin = make_twin(twin_assembly, config)
        try:
            check_twin_serves_all(config, twin.nodes, twin_assembly.sequence)
        except BackendError:
            twin.close()
            raise
        twin.start_thread()
    lib = library or declared_library(config)
    network = FastNetwork()
    try:
        connect_network(network, config)
        if config.uses_profiles:
            twin_seq = twin_assembly.sequence if twin_assembly else ""
            declared = config.sequence or plan or twin_seq
            if not declared:
                raise BackendError(
                    f"CAN config {config.source}: [assembly] sequence (or --plan) is needed to "
                    "place the modules on the drives and the modules without a CAN node"
                )
            placed = _declared_modules(declared, lib, config, plan)
            idents = discover_drives(network, config.node_ids, config.sdo_timeout)
            modules = modules_from_drives(idents, placed, expected_identities(placed, config))
        else:
            idents = discover(network, config.node_ids, config.sdo_timeout)
            modules = modules_from_nodes(idents, lib)
        assembly = Assembly.from_names([name for name, _ in modules], lib)
    finally:
        if network.bus is not None:
            network.disconnect()
        if twin is not None:
            twin.close()
    return assembly, idents, modules


def _declared_modules(
    declared: str, lib: ModuleLibrary, config: CanConfig, plan: str
) -> list[ModuleData]:
    """The modules of the declared sequence, a module the library lacks named with where
    the sequence came from (the config's ``[assembly] sequence``, else ``--plan``, else the
    twin's ``--sequence``, already read).

    Raises:
        ModuleError: Naming the config file and key (or ``--plan``) and the module.
    """
    try:
        return [lib[name] for name in declared.split(",")]
    except ModuleError as exc:
        where = (
            f"CAN config {config.source}: [assembly] sequence = {config.sequence!r}"
            if config.sequence
            else f"--plan {plan!r}"
        )
        raise ModuleError(f"{where}: {exc}") from None


def can_plant_factory(
    config: CanConfig,
    *,
    backend: Literal["can-twin", "can"] = "can-twin",
    realtime: bool = False,
    inject: Iterable[str | Injection] | str | None = (),
    hardware: bool = False,
    speed_scale: float | None = None,
    seed: int = 0,
) -> Callable[[mujoco.MjModel, Assembly, PlantOptions, np.ndarray], Plant]:
    """A ``RunOptions.plant_factory`` for ``run_task``: the CAN plant instead of MuJoCo.

    On the twin the factory's world, plant options and start pose make the simulation
    behind the drives; on hardware only the assembly is used.
    """
    parse_injections(inject)  # refuse bad texts before any run starts
    if backend == "can" and not hardware:
        raise BackendError(HARDWARE_REFUSAL)
    if backend == "can-twin":
        check_twin_rate(config)  # before the run plans anything

    def factory(
        world: mujoco.MjModel, assembly: Assembly, options: PlantOptions, q0: np.ndarray
    ) -> Plant:
        from flexauto.backends.mujoco_plant import MujocoPlant

        twin = MujocoPlant(world, assembly, options, q0) if backend == "can-twin" else None
        return make_can_plant(
            assembly,
            config,
            backend=backend,
            twin_plant=twin,
            realtime=realtime,
            inject=inject,
            hardware=hardware,
            speed_scale=speed_scale,
            seed=seed,
        )

    return factory
