"""The CAN backend of ``flexauto run`` (and the options ``discover`` shares): the CAN
options, the config with ``--mode`` applied, the refusals made before any bus traffic, the
plant factory, and ``--dry-run`` (discover, check the plan and the bus budget, enable nothing).
python-can and canopen are imported only inside the functions."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexauto.errors import BackendError
from flexauto.paths import data_dir

if TYPE_CHECKING:
    from flexauto.assembly.assembly import Assembly
    from flexauto.backends.base import Plant
    from flexauto.backends.can.plant import CanPlant

__all__ = [
    "DEFAULT_CONFIG",
    "add_can_arguments",
    "check_hardware_flag",
    "config_period",
    "dry_run",
    "load_config",
    "plant_from_args",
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

    check_hardware_flag(args)
    return make_can_plant(
        assembly,
        load_config(args, CanConfig),
        backend=args.backend,
        twin_plant=twin_plant,
        realtime=getattr(args, "realtime", False),
        inject=getattr(args, "inject", ()),
        hardware=args.hardware,
        enable=not args.dry_run,
        speed_scale=getattr(args, "speed_scale", None),
    )


def check_hardware_flag(args: argparse.Namespace) -> None:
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


def load_config(args: argparse.Namespace, cls: Any) -> Any:
    """The CAN config of ``--config`` with ``--mode`` applied (``cls``: CanConfig); its
    source then names the flag too, as messages about the mode come from it."""
    cfg = cls.load(args.config or DEFAULT_CONFIG)
    mode = getattr(args, "mode", None)
    return cfg.with_(mode=mode, source=f"{cfg.source} with --mode {mode}") if mode else cfg


def config_period(args: argparse.Namespace) -> float:
    """The control period of ``flexauto run`` on a CAN backend: the config's ``rate`` (the
    control and SYNC rate; 500 Hz unless a bus needs less, e.g. eight axes) [s]."""
    from flexauto.backends.can.config import CanConfig

    return float(load_config(args, CanConfig).period)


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
    check_hardware_flag(args)
    config = load_config(args, CanConfig)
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
