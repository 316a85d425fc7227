"""``flexauto discover``: read the modules on a CAN bus (twin or hardware) and print the robot.

The model is derived from the electronically transmitted module data, as in the paper
(II-C): every node's identity (0x1018 and the module type object 0x2000) is read over SDO
before anything is enabled, matched against the module library in bus order, and the D-H
table is generated from the resulting assembly.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from flexauto.errors import BackendError
from flexauto.paths import data_dir

if TYPE_CHECKING:
    from flexauto.assembly.assembly import Assembly
    from flexauto.backends.base import Plant
    from flexauto.backends.can.plant import CanPlant

__all__ = ["add_can_arguments", "plant_from_args", "register"]

DEFAULT_CONFIG = data_dir("configs") / "can_twin.toml"


def add_can_arguments(p: argparse.ArgumentParser, *, run: bool = False) -> None:
    """The CAN options of ``discover``; with ``run=True`` those ``flexauto run`` adds.

    ``run=True`` leaves ``--backend`` (mujoco|can-twin|can) to the run command and adds
    ``--realtime``, ``--inject`` (repeatable) and ``--speed-scale``.
    """
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="CAN config (TOML)")
    if not run:
        p.add_argument(
            "--backend",
            choices=("can-twin", "can"),
            default="can-twin",
            help="can-twin: simulated drives on the virtual bus; can: a real bus (--hardware)",
        )
    p.add_argument("--hardware", action="store_true", help="confirm that real drives are used")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="connect, discover and print the assembly without enabling drives",
    )
    if run:
        p.add_argument("--realtime", action="store_true", help="twin: wall-clock SYNC pacing")
        p.add_argument(
            "--inject",
            action="append",
            default=[],
            metavar="FAULT",
            help="twin fault: drop:0.01, fault:3@1.5s, node-timeout:5@2.0s, heartbeat:5@2s, "
            "bus-error@1s, overrun@1s, boot-fault (repeatable)",
        )
        p.add_argument(
            "--speed-scale",
            type=float,
            default=None,
            help="factor on the velocity limits (default 0.25 on hardware, 1 on the twin)",
        )


def plant_from_args(
    args: argparse.Namespace, assembly: Assembly, twin_plant: Plant | None = None
) -> CanPlant:
    """The CAN plant ``flexauto run --backend can-twin|can`` asks for (see add_can_arguments).

    Raises:
        BackendError: ``--backend can`` without ``--hardware`` (before any bus is opened),
            a bad config, the bus-load budget, or a discovered assembly that differs.
    """
    from flexauto.backends.can.config import CanConfig
    from flexauto.backends.can.factory import HARDWARE_REFUSAL, make_can_plant

    if args.backend == "can" and not args.hardware:
        raise BackendError(HARDWARE_REFUSAL)
    return make_can_plant(
        assembly,
        CanConfig.load(args.config),
        backend=args.backend,
        twin_plant=twin_plant,
        realtime=getattr(args, "realtime", False),
        inject=getattr(args, "inject", ()),
        hardware=args.hardware,
        enable=not args.dry_run,
        speed_scale=getattr(args, "speed_scale", None),
    )


def _discover(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from flexauto.assembly.assembly import Assembly
    from flexauto.assembly.dh import dh_table
    from flexauto.assembly.pinocchio_model import build_pinocchio
    from flexauto.backends.can.busload import LOAD_LIMIT
    from flexauto.backends.can.config import CanConfig
    from flexauto.backends.can.discovery import check_plan
    from flexauto.backends.can.factory import HARDWARE_REFUSAL, discover_bus
    from flexauto.backends.can.layout import bus_layout, layout_busload
    from flexauto.cli.tables import print_dh
    from flexauto.modules.library import ModuleLibrary

    if args.backend == "can" and not args.hardware:
        raise BackendError(HARDWARE_REFUSAL)  # before any config is read or bus opened
    config = CanConfig.load(args.config)
    library = ModuleLibrary.load(args.module_db)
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
    )
    if args.plan:
        check_plan(Assembly.from_string(args.plan, library), assembly.names)
    table = dh_table(build_pinocchio(assembly))
    load = layout_busload(bus_layout(assembly, config.node_ids), config)
    if args.json:
        print(
            json.dumps(
                {
                    "assembly": assembly.sequence,
                    "modules": [{"module": m, "nodes": list(ids)} for m, ids in modules],
                    "nodes": [vars(i) for i in idents],
                    "dh": table.to_dict(),
                    "busload": load.to_dict(),
                }
            )
        )
        return 0
    console = Console(width=120)
    console.print(
        f"[bold]discovered[/] {assembly.sequence}  ({assembly.dof} DOF, "
        f"{len(idents)} nodes on {config.interface}:{config.channel})"
    )
    nodes = Table(
        "node",
        "module",
        "type ID",
        "vendor",
        "product",
        "serial",
        "axis",
        title="nodes in bus order",
    )
    by_node = {nid: name for name, ids in modules for nid in ids}
    for i in idents:
        nodes.add_row(
            str(i.node_id),
            by_node[i.node_id],
            str(i.type_id),
            f"0x{i.vendor_id:X}",
            str(i.product_code),
            str(i.serial),
            (
                f"{i.axis + 1}-{i.axis + i.node_axes}/{i.axes}"
                if i.node_axes > 1
                else f"{i.axis + 1}/{i.axes}"
            )
            if i.is_drive
            else "-",
        )
    console.print(nodes)
    verdict = "fits" if load.load <= LOAD_LIMIT else "over the 80 % limit"
    console.print(f"cyclic {load.summary()} ({verdict})")
    print_dh(console, table)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``discover``."""
    p = sub.add_parser(
        "discover", help="read the modules on a CAN bus and print the assembly and D-H table"
    )
    add_can_arguments(p)
    p.add_argument("--sequence", help="can-twin: the modules the twin simulates")
    p.add_argument("--plan", help="planned assembly; refuse (exit 2) if the bus differs")
    p.add_argument("--module-db", type=Path, help="module library (default modules_xml/)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_discover)
