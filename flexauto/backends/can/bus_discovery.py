"""``flexauto discover``'s bus scan: every node's identity read, the assembly rebuilt.

On the twin (a twin of the given sequence answers) or on a real bus (only with
``--hardware``: :data:`HARDWARE_REFUSAL` otherwise); nothing is enabled.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.bus import FastNetwork, connect_network
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.declared_bus import (
    check_twin_serves_all,
    declared_library,
    expected_identities,
    make_twin,
)
from flexauto.backends.can.discovery import (
    discover,
    discover_drives,
    modules_from_drives,
    modules_from_nodes,
)
from flexauto.backends.can.od import NodeIdentity
from flexauto.errors import BackendError, ModuleError
from flexauto.modules.library import ModuleLibrary

if TYPE_CHECKING:
    from flexauto.modules.data import ModuleData

__all__ = ["HARDWARE_REFUSAL", "discover_bus"]

HARDWARE_REFUSAL = "--backend can drives real motors; add --hardware to confirm (no bus was opened)"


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
