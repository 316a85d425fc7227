"""Factories the CLI and ``flexauto run`` call: a CAN plant on the twin or on hardware.

The bus a config declares and its twin (:func:`make_twin`, :func:`twin_layout` ...) are in
:mod:`flexauto.backends.can.declared_bus`, ``discover``'s scan (:func:`discover_bus`) in
:mod:`flexauto.backends.can.bus_discovery`; both are re-exported here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Literal

import can
import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import Plant
from flexauto.backends.can.bus_discovery import HARDWARE_REFUSAL, discover_bus
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.declared_bus import (
    check_drive_entries,
    check_twin_rate,
    check_twin_serves_all,
    declared_library,
    expected_identities,
    make_twin,
    twin_layout,
    unserved_ids,
)
from flexauto.backends.can.inject import Injection, parse_injections
from flexauto.backends.can.plant import CanPlant
from flexauto.backends.can.twin import CanTwin
from flexauto.errors import BackendError
from flexauto.modules.library import ModuleLibrary

if TYPE_CHECKING:
    from flexauto.backends.mujoco_plant import PlantOptions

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
