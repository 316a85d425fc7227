"""The ``flexauto`` command line.

Each pipeline stage registers its subcommands from a module of this package. Bad input never
prints a traceback: any :class:`~flexauto.errors.FlexautoError` becomes one line on stderr and
exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, NoReturn

from flexauto.errors import FlexautoError, FlexautoWarning

__all__ = ["EXIT_BAD_INPUT", "EXIT_BUG", "build_parser", "main"]

EXIT_BAD_INPUT = 2
EXIT_BUG = 1


def _command_modules() -> list[str]:
    """Modules of this package named ``*_cmds`` / ``*_cmd``; each defines ``register(sub)``."""
    return sorted(
        f"{__name__}.{info.name}"
        for info in pkgutil.iter_modules(__path__)
        if info.name.endswith(("_cmds", "_cmd"))
    )


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered subcommand."""
    parser = _Parser(
        prog="flexauto",
        description="Flexible automation by demonstration: learn a task, synthesise the best "
        "modular robot for it, generate its controller and prove it in a MuJoCo twin.",
    )
    parser.add_argument(
        "--debug", action="store_true", help="print the traceback of an internal error"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _command_modules():
        importlib.import_module(name).register(sub)
    return parser


def _one_line(text: str) -> str:
    """``text`` with its line breaks folded, so that an error is one stderr line."""
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``flexauto CMD: error: ...`` (exit 2).

    ``add_subparsers`` builds the subcommand parsers with the same class, so every subcommand
    reports its usage errors this way too.
    """

    argv: ClassVar[list[str]] = []  # the command line being parsed (set by main)

    def error(self, message: str) -> NoReturn:
        unknown = self._unknown_options()
        if unknown and "required" in message:  # (the only error argparse puts first)
            # argparse checks required options before it reports unknown ones: '--robto x'
            # said only that --robot is required
            message = f"unrecognized arguments: {' '.join(unknown)}; and {message}"
        self.exit(
            EXIT_BAD_INPUT,
            f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n",
        )

    def _unknown_options(self) -> list[str]:
        """The ``--options`` after this (sub)command's name that none of its options starts
        with (argparse accepts unique prefixes)."""
        words = self.prog.split()[1:]
        argv = _Parser.argv
        start = argv.index(words[-1]) + 1 if words and words[-1] in argv else 0
        known = list(self._option_string_actions)
        return [
            a for a in argv[start:]
            if a.startswith("--") and a != "--"
            and not any(k.startswith(a.split("=")[0]) for k in known)
        ]  # fmt: skip


def _quiet_stdout() -> None:
    """After a closed stdout (``| head``): point it at /dev/null so exit flushes quietly."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a real file (tests capture it)
        pass


def _one_line_warnings(command: str, other: Callable[..., None]) -> Callable[..., None]:
    """``warnings.showwarning`` that prints a :class:`FlexautoWarning` as one stderr line
    ``flexauto CMD: warning: ...`` and leaves other warnings to ``other``."""

    def show(message: Warning | str, category: type[Warning], *args: Any, **kw: Any) -> None:
        if issubclass(category, FlexautoWarning):
            print(f"{command}: warning: {_one_line(str(message))}", file=sys.stderr)
        else:
            other(message, category, *args, **kw)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flexauto`` console script; returns the exit code.

    Bad input (a :class:`~flexauto.errors.FlexautoError` or a usage error) is one stderr line
    and exit 2; a closed stdout ends quietly; anything else is a bug: one line naming the
    command and asking for a report, exit 1, with the traceback only under ``--debug``
    (accepted anywhere on the command line, or ``FLEXAUTO_DEBUG=1``).
    """
    # No command renders with MuJoCo: its import then skips loading glfw (~0.06 s of every
    # start); an MUJOCO_GL the user set is kept.
    os.environ.setdefault("MUJOCO_GL", "disable")
    args_list = list(sys.argv[1:] if argv is None else argv)
    cut = args_list.index("--") if "--" in args_list else len(args_list)
    debug = "--debug" in args_list[:cut] or os.environ.get("FLEXAUTO_DEBUG", "") not in ("", "0")
    args_list = [a for i, a in enumerate(args_list) if i >= cut or a != "--debug"]
    parser = build_parser()
    _Parser.argv = args_list[: args_list.index("--")] if "--" in args_list else args_list
    try:
        args, extra = parser.parse_known_args(args_list)
    except SystemExit as exc:  # usage error (one line, see _Parser) or --help
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    command = f"flexauto {args.command}"
    if extra:
        print(
            f"{command}: error: unrecognized arguments: {' '.join(extra)} (see {command} --help)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warnings(command, warnings.showwarning)
            code = args.func(args)
        sys.stdout.flush()
    except FlexautoError as exc:
        if debug:
            traceback.print_exc()
        print(f"{command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader of stdout went away (``| head``): not an error
        _quiet_stdout()
        return 0
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if debug:
            traceback.print_exc()
        what = _one_line(f"{type(exc).__name__}: {exc}")[:300]
        print(
            f"{command}: internal error ({what}); this is a bug in flexauto, please report it "
            "with the command line"
            + ("" if debug else " and the traceback from rerunning with --debug"),
            file=sys.stderr,
        )
        return EXIT_BUG
    return int(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
