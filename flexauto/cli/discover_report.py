"""What ``flexauto discover`` prints: the discovered assembly, the nodes in bus order, which
joint modules' drive identities (0x1018) were checked and how to have the others checked,
what a dry run would enable, the cyclic bus load and the D-H table."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from flexauto.assembly.assembly import Assembly

__all__ = ["identity_json", "nodes_table", "print_discovery", "print_dry_run", "print_identities"]


def identity_json(assembly: Assembly, config: Any) -> dict[str, dict[str, Any]]:
    """``{module: {"expected", "checked", "from", "line"}}`` of the joint modules' drives
    (``discover --json``; empty without ``[drives]``)."""
    from flexauto.backends.can.factory import expected_identities

    return {
        name: {"expected": e.text(), "checked": e.known, "from": e.source, "line": e.line}
        for name, e in expected_identities(assembly.modules, config).items()
    }


def print_discovery(
    args: argparse.Namespace,
    config: Any,
    assembly: Assembly,
    idents: Sequence[Any],
    modules: Sequence[tuple[str, Sequence[int]]],
    layout: Sequence[Any],
    load: Any,
    table: Any,
) -> None:
    """The ``discover`` report: assembly, node table, passive modules, what a dry run would
    enable, the cyclic bus load and the D-H table."""
    from rich.console import Console

    from flexauto.backends.can.busload import LOAD_LIMIT
    from flexauto.cli.tables import print_dh

    axis_of = {n.node_id: f"{n.identity.axis + 1}/{n.identity.axes}" for n in layout}
    console = Console(width=120)
    console.print(
        f"[bold]discovered[/] {assembly.sequence}  ({assembly.dof} DOF, "
        f"{len(idents)} nodes on {config.interface}:{config.channel})"
    )
    console.print(nodes_table(idents, modules, axis_of, config.uses_profiles))
    passive = [name for name, ids in modules if not ids]
    if passive:
        console.print(f"modules without a CAN node (from the config): {', '.join(passive)}")
    if config.uses_profiles:
        print_identities(console, assembly, config, idents, modules)
    if args.dry_run:
        print_dry_run(console, layout, config)
    verdict = "fits" if load.load <= LOAD_LIMIT else "over the 80 % limit"
    console.print(f"cyclic {load.summary()} ({verdict})")
    print_dh(console, table)


def print_identities(
    console: Any,
    assembly: Assembly,
    config: Any,
    idents: Sequence[Any],
    modules: Sequence[tuple[str, Sequence[int]]],
) -> None:
    """Which joint modules' drives were checked against the identity expected of them, and
    how to have the others checked."""
    from flexauto.backends.can.factory import expected_identities

    expected = expected_identities(assembly.modules, config)
    by_node = {i.node_id: i for i in idents}
    unchecked = []
    for name, e in expected.items():
        if e.known:
            console.print(
                f"drives of {e.module}: {e.text()} (from {e.source}), as expected",
                soft_wrap=True,
                markup=False,
            )
            continue
        ids = next(ids for m, ids in modules if m == name)
        got = by_node[ids[0]]
        where, _, text = e.line.partition(": ")
        key, _, value = text.partition("=")  # the entry's own key (an ID or a database name)
        profile = value.strip() or '"<profile TOML>"'
        unchecked.append(
            f"{where}: {key.strip() or name} = {{ profile = {profile}, vendor_id = "
            f"0x{got.vendor_id:X}, product_code = 0x{got.product_code:X} }}"
        )
    if unchecked:
        names = ", ".join(e.module for e in expected.values() if not e.known)
        console.print(
            f"identity NOT checked for {names}: neither [drives], the drive profile nor the "
            "module data gives the vendor ID / product code their drives report (0x1018); "
            "modules placed by the declared sequence only. To check them, write what the "
            "drives report into [drives]:",
            soft_wrap=True,
            markup=False,
        )
        for line in unchecked:
            console.print(f"  {line}", soft_wrap=True, markup=False)


def nodes_table(
    idents: Sequence[Any],
    modules: Sequence[tuple[str, Sequence[int]]],
    axis_of: dict[int, str],
    uses_profiles: bool,
) -> Any:
    """The ``discover`` table of the nodes in bus order (a ``rich`` table)."""
    from rich.table import Table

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
        if uses_profiles:  # CiA 301 identity only: no vendor objects were read
            nodes.add_row(
                str(i.node_id),
                by_node[i.node_id],
                "-",
                f"0x{i.vendor_id:X}",
                f"0x{i.product_code:X}",
                str(i.serial),
                axis_of.get(i.node_id, "?"),
            )
            continue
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
    return nodes


def print_dry_run(console: Any, layout: Sequence[Any], config: Any) -> None:
    """Print which drives ``discover --dry-run`` would enable, and in which mode."""
    drives = [n for n in layout if n.is_drive]
    if drives:
        from flexauto.backends.can.layout import chosen_mode
        from flexauto.backends.can.objects import check_objects, skipped_lines
        from flexauto.backends.can.profile import MODE_NAMES

        mode = chosen_mode(drives, config.mode_number, config.source)
        # the master's own refusals (a required object missing from a device file), so the
        # dry run never promises to enable a drive `run` would refuse
        own = [n for n in drives if n.profile is not None and not n.slot and not n.is_tool]
        plans = [check_objects(n.profile.od, n.node_id, n.profile.file.name, mode) for n in own]
        ids = sorted({n.node_id for n in drives})
        console.print(f"would enable drives {ids} in mode {mode} ({MODE_NAMES[mode]})")
        for line in skipped_lines(plans):
            console.print(f"  skipped: {line}")
    console.print("dry run: nothing was configured or enabled")
