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

from flexauto.errors import BackendError
from flexauto.paths import data_dir

if TYPE_CHECKING:
    from flexauto.assembly.assembly import Assembly
    from flexauto.backends.base import Plant
    from flexauto.backends.can.plant import CanPlant

__all__ = [
    "add_can_arguments",
    "config_period",
    "dry_run",
    "plant_from_args",
    "register",
    "run_plant_factory",
]

DEFAULT_CONFIG = data_dir("configs") / "can_twin.toml"


def add_can_arguments(p: argparse.ArgumentParser, *, run: bool = False) -> None:
    """The CAN options of ``discover``; with ``run=True`` those ``flexauto run`` adds.

    ``run=True`` leaves ``--backend`` (mujoco|can-twin|can) to the run command and adds
    ``--realtime``, ``--inject`` (repeatable) and ``--speed-scale``.
    """
    p.add_argument("--config", type=Path, help="CAN config (TOML; default: configs/can_twin.toml)")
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
        help="connect, discover, check the plan and the bus budget, print what would be "
        "enabled, and enable nothing",
    )
    p.add_argument(
        "--mode",
        choices=("auto", "ip", "csp", "cst"),
        default=None,
        help="drive mode (default: the config's): auto = the best every drive supports "
        "(cst > csp > ip); ip/csp stream the joint reference, cst the controller's torques",
    )
    if run:
        p.add_argument("--realtime", action="store_true", help="twin: wall-clock SYNC pacing")
        p.add_argument(
            "--inject",
            action="append",
            default=[],
            metavar="FAULT",
            help="twin fault: drop:0.01, fault:3@1.5s, node-timeout:5@2.0s, heartbeat:5@2s, "
            "bus-error@1s, error-burst@1s, master-silent@1s, overrun@1s, boot-fault "
            "(repeatable)",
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
    from flexauto.backends.can.factory import make_can_plant

    _check_hardware_flag(args)
    return make_can_plant(
        assembly,
        _config(args, CanConfig),
        backend=args.backend,
        twin_plant=twin_plant,
        realtime=getattr(args, "realtime", False),
        inject=getattr(args, "inject", ()),
        hardware=args.hardware,
        enable=not args.dry_run,
        speed_scale=getattr(args, "speed_scale", None),
    )


def _check_hardware_flag(args: argparse.Namespace) -> None:
    """``--hardware`` goes with ``--backend can`` and only with it.

    Raises:
        BackendError: ``--backend can`` without it, or it with the simulated drives.
    """
    from flexauto.backends.can.factory import HARDWARE_REFUSAL

    if args.backend == "can" and not args.hardware:
        raise BackendError(HARDWARE_REFUSAL)
    if args.backend == "can-twin" and args.hardware:
        raise BackendError(
            "--hardware confirms real drives, but --backend is can-twin (the simulated "
            "drives); use --backend can --hardware for a real bus, or drop --hardware"
        )


def _config(args: argparse.Namespace, cls: Any) -> Any:
    """The CAN config of ``--config`` with ``--mode`` applied (``cls``: CanConfig); its
    source then names the flag too, as messages about the mode come from it."""
    cfg = cls.load(args.config or DEFAULT_CONFIG)
    mode = getattr(args, "mode", None)
    return cfg.with_(mode=mode, source=f"{cfg.source} with --mode {mode}") if mode else cfg


def config_period(args: argparse.Namespace) -> float:
    """The control period of ``flexauto run`` on a CAN backend: the config's ``rate`` (the
    control and SYNC rate; 500 Hz unless a bus needs less, e.g. eight axes) [s]."""
    from flexauto.backends.can.config import CanConfig

    return float(_config(args, CanConfig).period)


_CAN_ONLY = ("config", "inject", "hardware", "dry_run", "realtime", "speed_scale", "mode")


def run_plant_factory(args: argparse.Namespace) -> object:
    """``RunOptions.plant_factory`` of ``flexauto run`` (None: the MuJoCo plant).

    Everything that can be refused is refused here, in one line (exit 2) before any bus
    traffic: CAN options with a non-CAN backend, ``--backend can`` without ``--hardware``,
    a bad config or injection, an ``--inject`` naming a node the bus does not have, and
    ``--hardware`` without a usable CAN interface.
    """
    from flexauto.backends.can.config import CanConfig
    from flexauto.backends.can.factory import (
        can_plant_factory,
        check_injections,
        probe_interface,
    )

    if args.backend in ("sim", "mujoco"):
        used = [
            "--" + name.replace("_", "-")
            for name in _CAN_ONLY
            if getattr(args, name, None) not in (None, False, [], ())
        ]
        if used:
            raise BackendError(
                f"{', '.join(used)}: CAN options, but --backend is {args.backend}; use "
                "--backend can-twin or can"
            )
        return None
    _check_hardware_flag(args)
    config = _config(args, CanConfig)
    assert isinstance(config, CanConfig)
    check_injections(config, getattr(args, "inject", ()))
    if args.backend == "can":
        probe_interface(config)
    inner = can_plant_factory(
        config,
        backend=args.backend,
        realtime=getattr(args, "realtime", False),
        inject=getattr(args, "inject", ()),
        hardware=getattr(args, "hardware", False),
        speed_scale=getattr(args, "speed_scale", None),
    )

    def factory(*a: Any) -> Any:
        plant = inner(*a)
        _print_mode(plant)  # type: ignore[arg-type]  # a CanPlant
        return plant

    return factory


def _print_mode(plant: CanPlant) -> None:
    """What the run does with the drives (and which optional objects they lack), once."""
    how = (
        "the controller's joint reference is streamed, the drives close the position loop"
        if plant.position_mode
        else "the passivity-based controller's joint torques are sent"
    )
    nodes = [d.node_id for d in plant.drives]
    print(f"CAN: drives {nodes} in mode {plant.mode} ({plant.mode_name}): {how}")
    if plant.position_mode:
        unjudged = plant.torque_unjudged
        print(
            f"CAN: torque rules NOT applied: {unjudged}"
            if unjudged
            else "CAN: the torque rules judge the torque the drives apply, not the "
            f"controller's unsent torques: {plant.applied_source}"
        )
    for line in plant.skipped:
        print(f"CAN: skipped: {line}")


def dry_run(args: argparse.Namespace, assembly: Assembly) -> int:
    """``flexauto run --dry-run`` on a CAN backend: discover, check the plan, the objects
    and the bus budget, print what would be enabled; enable nothing (every drive stays
    SWITCH ON DISABLED)."""
    run_plant_factory(args)  # the same refusals as a real run
    plant = plant_from_args(args, assembly)
    try:
        _print_plan(plant)
    finally:
        plant.close()
    return 0


def _print_plan(plant: CanPlant) -> None:
    drives = [d.node_id for d in plant.drives]
    print(
        f"dry run: discovered {','.join(name for name, _ in plant.discovered)} on "
        f"{plant.config.interface}:{plant.config.channel}"
    )
    for d in plant.drives:
        where = d.profile.where() if d.profile else "built-in dictionary"
        print(f"  node {d.node_id}: {d.module} axis {d.slot + 1}, joint {d.joint_index}, {where}")
    print(f"would enable nodes {drives} in mode {plant.mode} ({plant.mode_name})")
    for line in plant.skipped:
        print(f"  skipped: {line}")
    print(f"cyclic {plant.busload.summary()}; nothing was enabled")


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

    _check_hardware_flag(args)  # before any config is read or bus opened
    config = _config(args, CanConfig)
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
        while not stop.wait(0.2):
            pass
    print("twin stopped", flush=True)
    return 0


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
