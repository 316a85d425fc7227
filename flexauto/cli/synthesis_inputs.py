"""What a ``synthesize`` or ``check`` command line names: the module set (``--modules SET``,
or ``--module-db PATH --inventory counts.toml``), the task (``--scene``, or ``--task`` with
``--task-config``), the other situations of ``--also``, and the tool the task's ``task.toml``
names."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from flexauto.errors import SynthesisError

if TYPE_CHECKING:
    from flexauto.modules.sets import ModuleSet
    from flexauto.synthesis.task import SynthesisTask

__all__ = [
    "DEFAULT_SET",
    "add_inventory_arguments",
    "check_tool",
    "inventory_flags",
    "load_inventory",
    "load_task",
    "other_situations",
    "task_config",
    "task_tool",
]

DEFAULT_SET = "lwa4p_paper"


def add_inventory_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--modules",
        help="module set name (lwa4p_paper, improv_kit; default lwa4p_paper) or TOML path; a "
        "set may name its own library (a timor modules.json or a fragment folder)",
    )  # fmt: skip
    p.add_argument(
        "--module-db", type=Path, metavar="PATH",
        help="timor modules.json or fragment folder the --inventory counts refer to",
    )  # fmt: skip
    p.add_argument(
        "--inventory", type=Path, metavar="TOML",
        help="module counts, rules and tools over --module-db (replaces --modules)",
    )  # fmt: skip


def load_inventory(args: argparse.Namespace, ee: str | None) -> ModuleSet:
    """The module set of ``--modules`` or of ``--module-db PATH --inventory TOML``.

    Raises:
        ModuleError: ``--module-db`` without ``--inventory``, ``--modules`` beside
            ``--inventory``, or the set is invalid.
    """
    from flexauto.modules.sets import ModuleSet

    if inventory_flags(args):
        return ModuleSet.load(args.inventory, ee=ee, module_db=args.module_db)
    return ModuleSet.load(args.modules or DEFAULT_SET, ee=ee)


def inventory_flags(args: argparse.Namespace) -> bool:
    """Whether ``--inventory`` names the module set (else ``--modules``, default
    ``DEFAULT_SET``).

    Raises:
        ModuleError: ``--modules`` beside ``--inventory``, or ``--module-db`` without it.
    """
    from flexauto.errors import ModuleError

    inventory, modules = getattr(args, "inventory", None), getattr(args, "modules", None)
    if inventory is not None and modules is not None:
        raise ModuleError(
            f"--modules {modules} and --inventory {inventory} both name the module set; "
            "give one (--modules SET, or --module-db PATH --inventory counts.toml)"
        )
    if inventory is None and getattr(args, "module_db", None) is not None:
        raise ModuleError(
            f"--module-db {args.module_db} goes with --inventory counts.toml (the module "
            "counts, rules and tools over that database)"
        )
    return inventory is not None


def load_task(
    args: argparse.Namespace, learning: Callable[[], None] | None = None
) -> SynthesisTask:
    """The task of ``--scene`` or ``--task``; ``learning`` waits for the scene's task being
    learned in the background (``scene_prefetch``) first."""
    from flexauto.synthesis.task import SynthesisTask

    if getattr(args, "scene", None):
        if learning is not None:
            learning()
        return SynthesisTask.from_scene(args.scene)
    return SynthesisTask.from_files(args.task, args.task_config)


def task_config(args: argparse.Namespace) -> Path | None:
    """The task's ``task.toml``: the scene's, or ``--task-config`` (None without one)."""
    from flexauto.synthesis.task import scenes_dir

    scene = getattr(args, "scene", None)
    return scenes_dir() / scene / "task.toml" if scene else args.task_config


def other_situations(args: argparse.Namespace) -> dict[str, SynthesisTask]:
    """``--also`` trajectories by name (the file's stem; a repeated stem is refused), each
    read with the task's ``task.toml``."""
    from flexauto.synthesis.task import SynthesisTask

    config = task_config(args)
    out: dict[str, SynthesisTask] = {}
    for path in args.also:
        name = Path(path).stem
        if name in out:
            raise SynthesisError(
                f"--also {path}: another --also file is also named {name!r}; situations are "
                "named after their file, so give each a file name of its own"
            )
        out[name] = SynthesisTask.from_files(path, config)
    return out


def task_tool(config: Path | None) -> str | None:
    """The tool ``[task] tool`` of the task's ``task.toml`` names (None without either)."""
    from flexauto.synthesis.task import read_task_toml

    if config is None or not Path(config).is_file():
        return None
    return read_task_toml(config).get("task", {}).get("tool")


def check_tool(last: str, resolve: Callable[[str], str], config: Path | None) -> None:
    """The robot ends in the tool its task names (``[task] tool`` of ``task.toml``, if any).

    Raises:
        SynthesisError: It ends in another module.
    """
    tool = task_tool(config)
    if tool and resolve(str(tool)) != last:
        raise SynthesisError(
            f"{config}: [task] tool = {tool!r}, but the robot ends in {last!r}; check a robot "
            f"with that tool, or name its tool ({last!r}) in the task file"
        )
