"""``flexauto assemblies | assemble | describe``: module sets, assemblies and robot models."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

from flexauto.cli.outputs import StagedOutput
from flexauto.errors import AssemblyError

if TYPE_CHECKING:  # the handlers import what they use: `flexauto --help` stays light
    from flexauto.assembly.assembly import Assembly
    from flexauto.modules.library import ModuleLibrary
    from flexauto.modules.sets import ModuleSet

__all__ = ["register"]


def _library_args(p: argparse.ArgumentParser, *, set_required: bool = False) -> None:
    src = p.add_mutually_exclusive_group(required=set_required)
    src.add_argument(
        "--modules", metavar="SET", help="module set name or TOML file (modules_xml/sets/)"
    )
    src.add_argument(
        "--module-db",
        metavar="PATH",
        type=Path,
        help="timor/CoBRA modules.json, or a folder of MJCF module fragments",
    )
    p.add_argument(
        "--repair-inertia",
        action="store_true",
        help="fix inertias that violate the triangle inequality (and say what changed)",
    )


def _inventory_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--inventory", type=Path, metavar="TOML",
        help="module counts, rules and tools over --module-db (instead of --modules)",
    )  # fmt: skip


def _library(args: argparse.Namespace) -> ModuleLibrary:
    from flexauto.modules.library import ModuleLibrary

    library = ModuleLibrary.load(args.module_db, repair=args.repair_inertia)
    for line in library.repairs:
        print(f"repaired inertia: {line}", file=sys.stderr)
    return library


def _check_against_set(assembly: Assembly, module_set: ModuleSet) -> None:
    need = Counter(assembly.names)
    for name, count in need.items():
        have = module_set.counts.get(name, 0)
        if count > have:
            raise AssemblyError(
                f"sequence {assembly.sequence!r} uses {count} x {name!r} but module set "
                f"{module_set.name!r} has {have}"
            )


def _assemblies(args: argparse.Namespace) -> int:
    from flexauto.assembly.enumerate import count_assemblies, iter_assemblies, raw_orderings

    module_set = _module_set(args, args.ee)
    for line in module_set.library.repairs:
        print(f"repaired inertia: {line}", file=sys.stderr)
    raw = raw_orderings(module_set)
    n = count_assemblies(module_set)  # memoised: the listing below streams (constant memory)
    listing = None if args.count else (",".join(a) for a in iter_assemblies(module_set))
    if args.json:
        head = json.dumps({"raw_orderings": raw, "assemblies": n})
        if listing is None:
            print(head)
            return 0
        sys.stdout.write(head[:-1] + ', "list": [')
        for i, line in enumerate(listing):
            sys.stdout.write(("" if i == 0 else ", ") + json.dumps(line))
        sys.stdout.write("]}\n")
        return 0
    print(
        f"module set {module_set.name} ({module_set.size} physical modules, "
        f"end-effector {module_set.end_effector})"
    )
    print(f"raw orderings: {raw:,}")
    print(f"assemblies:    {n:,}")
    for line in listing or ():
        print(f"  {line}")
    return 0


def _module_set(args: argparse.Namespace, ee: str | None) -> ModuleSet:
    """The set of ``--modules`` (over its own library, if it names one, else over
    ``--module-db`` / ``modules_xml/``) or of ``--module-db PATH --inventory TOML``."""
    from flexauto.cli.synthesis_inputs import DEFAULT_SET, inventory_flags
    from flexauto.modules.sets import ModuleSet

    if (args.modules is None or getattr(args, "inventory", None) is not None) and (
        inventory_flags(args)  # refuses --modules beside it, --module-db without it
    ):
        return ModuleSet.load(args.inventory, ee=ee, module_db=args.module_db)
    return ModuleSet.load(args.modules or DEFAULT_SET, _library(args), ee=ee)


def _build(args: argparse.Namespace) -> tuple[Assembly, ModuleLibrary]:
    from flexauto.assembly.assembly import Assembly

    if not args.modules and getattr(args, "inventory", None) is None:
        library = _library(args)
        return Assembly.from_string(args.sequence, library), library
    library = _module_set(args, None).library
    for line in library.repairs:
        print(f"repaired inertia: {line}", file=sys.stderr)
    assembly = Assembly.from_string(args.sequence, library)
    _check_against_set(assembly, _module_set(args, assembly.names[-1]))
    return assembly, library


def _assemble(args: argparse.Namespace) -> int:
    from flexauto.assembly.export import write_robot_dir

    with StagedOutput.folder(args.out) as out:
        assembly, library = _build(args)
        files = write_robot_dir(assembly, library, out.path)
    print(
        f"{assembly.sequence}: {assembly.dof} DOF, {assembly.mass:.3f} kg, "
        f"reach {assembly.reach:.3f} m"
    )
    for kind, path in files.items():
        print(f"  {kind:9s} {out.final(path)}")
    return 0


def robot_alone(args: argparse.Namespace) -> None:
    """``--robot DIR`` is rebuilt from its own ``assembly.json``: module flags beside it were
    silently ignored (``describe --robot DIR --sequence a,b`` described DIR).

    Raises:
        AssemblyError: ``--sequence``, ``--modules``, ``--module-db`` or ``--inventory`` given
            beside ``--robot``.
    """
    given = [
        f"--{flag.replace('_', '-')}"
        for flag in ("sequence", "modules", "module_db", "inventory")
        if getattr(args, flag, None) is not None
    ]
    if given:
        raise AssemblyError(
            f"--robot {args.robot} is rebuilt from its own assembly.json, so {', '.join(given)} "
            "would be ignored; give --robot DIR alone, or --sequence with --modules / --module-db"
        )


def _describe(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from flexauto.assembly.dh import dh_table
    from flexauto.assembly.pinocchio_model import build_pinocchio
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.cli.tables import print_dh

    if args.robot is not None:
        robot_alone(args)
        assembly, _ = load_robot(args.robot)
    elif args.sequence is not None:
        assembly, _ = _build(args)
    else:
        raise AssemblyError(
            "describe needs --sequence (with --modules or --module-db) or --robot DIR"
        )
    console = Console(width=120)
    console.print(
        f"[bold]{assembly.sequence}[/]  {assembly.dof} DOF, {assembly.mass:.3f} kg, "
        f"reach {assembly.reach:.3f} m"
    )
    joints = Table(
        "joint",
        "kind",
        "lower",
        "upper",
        "peak",
        "velocity",
        "coulomb",
        "viscous",
        "armature",
        title="joints",
    )
    for info in assembly.joints:
        j = info.joint
        joints.add_row(
            info.name,
            j.kind + (" (passive)" if j.passive else ""),
            f"{j.lower:.4f}",
            f"{j.upper:.4f}",
            f"{j.peak_torque:.2f}" if math.isfinite(j.peak_torque) else "none",  # inf: no limit
            f"{j.velocity:.4f}" if math.isfinite(j.velocity) else "none",
            f"{j.friction_coulomb:.2f}",
            f"{j.friction_viscous:.2f}",
            f"{j.armature:.4f}",
        )
    console.print(joints)
    table = dh_table(build_pinocchio(assembly))
    print_dh(console, table)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``assemblies``, ``assemble`` and ``describe``."""
    p = sub.add_parser("assemblies", help="count and list the assemblies of a module set")
    _library_args(p)
    _inventory_arg(p)
    p.add_argument("--ee", help="end-effector that closes the chain (default: the set's first)")
    p.add_argument("--count", action="store_true", help="only count, do not list")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_assemblies)

    p = sub.add_parser("assemble", help="build an assembly's MJCF, URDF, D-H table and summary")
    _library_args(p)
    _inventory_arg(p)
    p.add_argument(
        "--sequence", required=True, help="e.g. base,pb145,link350,pb145,link350,pb115,pen"
    )
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_assemble)

    p = sub.add_parser("describe", help="print an assembly's joints and D-H table")
    _library_args(p)
    _inventory_arg(p)
    p.add_argument("--sequence", help="assembly string")
    p.add_argument("--robot", type=Path, help="robot folder written by `flexauto assemble`")
    p.set_defaults(func=_describe)
