"""``flexauto discover``: read the modules on a CAN bus (twin or hardware) and print the robot.

The model is derived from the electronically transmitted module data, as in the paper
(II-C): every node's identity (0x1018 and the module type object 0x2000) is read over SDO
before anything is enabled, matched against the module library in bus order, and the D-H
table is generated from the resulting assembly. With drive profiles (``[drives]``) the
declared sequence places the modules on the drive nodes and each node's 0x1018 is checked
against its module's (:mod:`~flexauto.backends.can.drive_identity`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexauto.cli.can_run import (
    add_can_arguments,
    check_hardware_flag,
    config_period,
    dry_run,
    load_config,
    plant_from_args,
    run_plant_factory,
)
from flexauto.errors import BackendError

if TYPE_CHECKING:
    from flexauto.assembly.assembly import Assembly

__all__ = [
    "add_can_arguments",
    "config_period",
    "dry_run",
    "plant_from_args",
    "register",
    "run_plant_factory",
]


def _discover(args: argparse.Namespace) -> int:
    """``flexauto discover``: scan the bus, print the assembly, nodes, bus load, D-H table."""
    from flexauto.assembly.dh import dh_table
    from flexauto.assembly.pinocchio_model import build_pinocchio
    from flexauto.backends.can.factory import twin_layout
    from flexauto.backends.can.layout import bus_layout, layout_busload
    from flexauto.cli.discover_report import identity_json, print_discovery

    config, assembly, idents, modules = _scan_bus(args)
    table = dh_table(build_pinocchio(assembly))
    layout = (
        twin_layout(assembly, config)
        if config.uses_profiles
        else bus_layout(assembly, config.node_ids, source=config.source)
    )
    load = layout_busload(layout, config)
    if args.json:
        print(
            json.dumps(
                {
                    "assembly": assembly.sequence,
                    "modules": [{"module": m, "nodes": list(ids)} for m, ids in modules],
                    "nodes": [vars(i) for i in idents],
                    "dh": table.to_dict(),
                    "busload": load.to_dict(),
                    "drive_identity": identity_json(assembly, config),
                }
            )
        )
        return 0
    print_discovery(args, config, assembly, idents, modules, layout, load, table)
    return 0


def _scan_bus(args: argparse.Namespace) -> tuple[Any, Assembly, Any, Any]:
    """``(config, discovered assembly, identities, module grouping)`` for ``discover``;
    refuses ``--backend can`` without ``--hardware``, the twin without ``--sequence`` and a
    bus that differs from ``--plan``."""
    from flexauto.assembly.assembly import Assembly
    from flexauto.backends.can.config import CanConfig
    from flexauto.backends.can.discovery import check_plan
    from flexauto.backends.can.factory import discover_bus

    check_hardware_flag(args)  # before any config is read or bus opened
    config = load_config(args, CanConfig)
    assert isinstance(config, CanConfig)
    library = _discover_library(args, config)
    twin = Assembly.from_string(args.sequence, library) if args.sequence else None
    if args.backend == "can-twin" and twin is None:
        raise BackendError(
            "discover --backend can-twin needs --sequence: the modules the twin simulates, "
            "e.g. base,pb145,link350,pb145,link350,pb115,pen"
        )
    assembly, idents, modules = discover_bus(
        config,
        backend=args.backend,
        twin_assembly=twin,
        hardware=args.hardware,
        library=library,
        plan=args.plan or "",
    )
    if args.plan:
        check_plan(Assembly.from_string(args.plan, library), assembly.names)
    return config, assembly, idents, modules


def _discover_library(args: argparse.Namespace, config: Any) -> Any:
    """The module library of ``discover``: ``--modules SET`` (its own library, e.g.
    ``improv_kit``), ``--module-db PATH``, else the config's ``[assembly] modules``, else
    ``modules_xml/``."""
    from flexauto.backends.can.factory import declared_library
    from flexauto.modules.library import ModuleLibrary

    if args.modules and args.module_db:
        raise BackendError(
            f"--modules {args.modules} and --module-db {args.module_db}: give one library"
        )
    if args.modules:
        from flexauto.modules.sets import ModuleSet

        return ModuleSet.load(args.modules).library
    if args.module_db:
        return ModuleLibrary.load(args.module_db)
    return declared_library(config)


def _twin(args: argparse.Namespace) -> int:
    """``flexauto twin``: serve the twin's drives until SIGINT / SIGTERM."""
    import signal
    import threading

    from flexauto.backends.can.config import CanConfig
    from flexauto.backends.can.serve import serve_twin

    config = CanConfig.load(args.config)
    if args.interface:
        config = config.with_(interface=args.interface)
    if args.channel:
        config = config.with_(channel=args.channel)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with serve_twin(config, robot=args.robot, sequence=args.sequence) as twin:
        drives = [d.node.node_id for d in twin.drives if d.node.is_drive]
        print(
            f"twin serving {len(twin.drives)} nodes {[d.node.node_id for d in twin.drives]} "
            f"(drives {drives}) on {config.interface}:{config.channel} at {config.rate:g} Hz; "
            "SIGINT/SIGTERM stops",
            flush=True,
        )
        _say_unserved(config, twin)
        while not stop.wait(0.2):
            pass
    print("twin stopped", flush=True)
    return 0


def _say_unserved(config: Any, twin: Any) -> None:
    """The ids of ``node_ids`` the twin has no node for: a master that reads them all
    (``discover``) waits for them in vain, ``run`` takes only the first ones."""
    from flexauto.backends.can.factory import unserved_ids

    spare = unserved_ids(config, twin.nodes)
    if spare:
        served = len(config.node_ids) - len(spare)
        print(
            f"twin: node_ids {', '.join(map(str, spare))} of {config.source} have no node in "
            f"{twin.plant.assembly.sequence!r} ({served} CAN nodes): flexauto run takes the "
            f"first {served} ids; flexauto discover reads all {len(config.node_ids)} and fails",
            flush=True,
        )


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``discover`` and ``twin``."""
    t = sub.add_parser(
        "twin",
        help="serve the CAN twin's drives on a python-can interface for any master",
        description="Serve the twin of a robot (its drives as their EDS/DCF describe them) "
        "in real time on any python-can interface until SIGINT/SIGTERM, e.g. "
        "--interface udp_multicast --channel 239.74.163.2 between processes, or socketcan on "
        "a vcan device.",
    )
    t.add_argument("--config", type=Path, required=True, help="CAN config (TOML)")
    g = t.add_mutually_exclusive_group(required=True)
    g.add_argument("--robot", type=Path, help="robot folder (robot.json)")
    g.add_argument("--sequence", help="module sequence, e.g. base,pb145,link350,...")
    t.add_argument("--interface", help="python-can interface (default: the config's)")
    t.add_argument("--channel", help="channel of that interface (default: the config's)")
    t.set_defaults(func=_twin)

    p = sub.add_parser(
        "discover", help="read the modules on a CAN bus and print the assembly and D-H table"
    )
    add_can_arguments(p)
    p.add_argument("--sequence", help="can-twin: the modules the twin simulates")
    p.add_argument("--plan", help="planned assembly; refuse (exit 2) if the bus differs")
    p.add_argument(
        "--modules",
        metavar="SET",
        help="module set of the sequences (improv_kit, or a set TOML; its own library); "
        "default: the config's [assembly] modules, else modules_xml/",
    )
    p.add_argument("--module-db", type=Path, help="module library (default modules_xml/)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_discover)
