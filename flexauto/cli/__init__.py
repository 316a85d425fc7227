"""The ``flexauto`` command line.

Each pipeline stage registers its subcommands from a module of this package. Bad input never
prints a traceback: any :class:`~flexauto.errors.FlexautoError` becomes one line on stderr and
exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from flexauto.errors import FlexautoError

__all__ = ["EXIT_BAD_INPUT", "build_parser", "main"]

EXIT_BAD_INPUT = 2


def _command_modules() -> list[str]:
    """Modules of this package named ``*_cmds`` / ``*_cmd``; each defines ``register(sub)``."""
    return sorted(
        f"{__name__}.{info.name}"
        for info in pkgutil.iter_modules(__path__)
        if info.name.endswith(("_cmds", "_cmd"))
    )


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="flexauto",
        description="Flexible automation by demonstration: learn a task, synthesise the best "
        "modular robot for it, generate its controller and prove it in a MuJoCo twin.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _command_modules():
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flexauto`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except FlexautoError as exc:
        print(f"flexauto {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"flexauto {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
