"""Lazy package exports (PEP 562): a package names its public API without importing it.

A package ``__init__`` lists its exports once, as ordinary imports inside an
``if TYPE_CHECKING:`` block (so type checkers and editors see them), and hands its module
``__getattr__`` / ``__dir__`` to :func:`lazy_exports`, which reads that block from the
package's source and imports a name's module only when the name is first used::

    if TYPE_CHECKING:
        from flexauto.assembly.assembly import Assembly

    __all__ = ["Assembly"]
    __getattr__, __dir__ = lazy_exports(__name__, __file__)

``import flexauto`` then loads no simulator, dynamics, plotting or logging library; the first
``flexauto.MujocoPlant`` imports :mod:`flexauto.backends.mujoco_plant` (and MuJoCo).
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["export_table", "lazy_exports"]


def export_table(source: str, package: str) -> dict[str, str]:
    """Exported name -> defining module, from the ``if TYPE_CHECKING:`` imports of ``source``.

    Args:
        source: The text of a package's ``__init__.py``.
        package: The package's dotted name (resolves relative imports).

    Returns:
        ``{name: module}`` for every ``from module import name [as name]`` in the block.
    """
    table: dict[str, str] = {}
    for node in ast.parse(source).body:
        if not (isinstance(node, ast.If) and _is_type_checking(node.test)):
            continue
        for stmt in node.body:
            if isinstance(stmt, ast.ImportFrom):
                module = stmt.module or ""
                if stmt.level:
                    base = package.split(".")[: len(package.split(".")) - stmt.level + 1]
                    module = ".".join([*base, module] if module else base)
                for alias in stmt.names:
                    table[alias.asname or alias.name] = module
    return table


def lazy_exports(
    package: str, init_file: str
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package`` whose ``__init__`` is ``init_file``."""
    table = export_table(Path(init_file).read_text(encoding="utf-8"), package)
    # A name equal to its own submodule's name (``pbd.gmr``, ``synthesis.rank``) is bound now:
    # importing that submodule later would otherwise leave the module object in its place.
    for name, module in table.items():
        if module == f"{package}.{name}":
            setattr(sys.modules[package], name, getattr(importlib.import_module(module), name))

    def __getattr__(name: str) -> Any:  # noqa: N807 (the PEP 562 hook)
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)  # later look-ups skip __getattr__
        return value

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(set(vars(sys.modules[package])) | set(table))

    return __getattr__, __dir__


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )
