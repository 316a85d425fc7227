"""The package's layers: a lower layer never imports a higher one.

The order, bottom to top (each layer may import only layers below it, and itself)::

    errors, geometry, paths, values,        plain values and file readers; they import only
    files, task_toml, _lazy                 each other
    modules                                 module data and libraries
    assembly                                assemblies, MJCF / pinocchio / URDF models, arm model
    demos                                   demonstration files
    pbd                                     the task model learned from demonstrations
    backends                                plants (MuJoCo twin, CAN): torques in, state out
    control                                 the generated controller and one run on a plant
    synthesis                               the robot generator (runs the controller in the loop)
    viz                                     figures and recordings of any stage's values
    pipeline                                campaigns: the demo chain, validation
    cli                                     the command line
    flexauto/__init__.py                    the public facade (may name anything)

Why this order: the plants are the robot's hardware interface (a MuJoCo model or CAN drives
speaking CiA 402) and know nothing of the controller that drives them, so ``backends`` sits
below ``control``, whose :func:`run_task` puts a controller on a plant. Synthesis ranks
assemblies by simulating them with that controller, so it sits above ``control``. ``viz`` draws
values of every stage, so it sits above them all; campaigns write figures, so ``pipeline``
sits above ``viz``; the CLI wires everything.

The graph is read with ``ast`` over every ``flexauto/**.py``, including imports inside
functions and ``if TYPE_CHECKING:`` blocks. ``importlib`` is allowed only where a package
resolves its own lazy exports (:mod:`flexauto._lazy`) and where the CLI discovers its own
command modules.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

import flexauto

ROOT = Path(flexauto.__file__).parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "geometry", "paths", "values", "files", "task_toml", "_lazy"),
    ("modules",),
    ("assembly",),
    ("demos",),
    ("pbd",),
    ("backends",),
    ("control",),
    ("synthesis",),
    ("viz",),
    ("pipeline",),
    ("cli",),
)
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}
FACADE = "__init__"  # flexauto/__init__.py: above everything
IMPORTLIB_ALLOWED = {"flexauto._lazy", "flexauto.cli"}


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(tree: ast.AST, module: str, is_package: bool) -> Iterator[tuple[str, int]]:
    """Every flexauto module ``module`` imports (absolute and relative), with its line."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                if not is_package:
                    base = base[:-1]
                base = base[: len(base) - node.level + 1]
                yield ".".join([*base, node.module] if node.module else base), node.lineno
            elif node.module:
                yield node.module, node.lineno


def _layer(module: str) -> str:
    """The layer name of ``flexauto.X...``: ``X`` (``__init__`` for the package itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else FACADE


def import_graph(root: Path = ROOT) -> list[tuple[str, str, int]]:
    """``(importer, imported, line)`` for every flexauto-internal import under ``root``."""
    edges = []
    for path in sorted(root.rglob("*.py")):
        module = _module_name(path, root)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for target, line in _imports(tree, module, path.name == "__init__.py"):
            if target == root.name or target.startswith(root.name + "."):
                edges.append((module, target, line))
    return edges


def upward_imports(edges: list[tuple[str, str, int]]) -> list[str]:
    """Each import of a higher layer (or of an unplaced one), as ``importer:line -> imported``."""
    bad = []
    for importer, target, line in edges:
        a, b = _layer(importer), _layer(target)
        if a in (FACADE, b):
            continue
        if a not in RANK or b not in RANK:
            unplaced = a if a not in RANK else b
            bad.append(f"{importer}:{line} -> {target} ({unplaced!r} is in no layer)")
        elif b == FACADE or RANK[b] > RANK[a]:
            bad.append(f"{importer}:{line} -> {target} ({a} may not import {b})")
    return bad


def test_every_top_level_module_has_a_layer() -> None:
    names = {p.stem for p in ROOT.glob("*.py")} | {
        p.parent.name for p in ROOT.glob("*/__init__.py")
    }
    assert sorted(names - set(RANK) - {FACADE}) == []


def test_no_upward_import() -> None:
    edges = import_graph()
    assert len(edges) > 200  # the graph was read (function-level imports included)
    assert upward_imports(edges) == []


def test_function_level_and_type_checking_imports_count(tmp_path: Path) -> None:
    pkg = tmp_path / "flexauto"
    (pkg / "modules").mkdir(parents=True)
    (pkg / "control").mkdir()
    (pkg / "__init__.py").write_text("from flexauto.control import x\n")
    (pkg / "modules" / "__init__.py").write_text("")
    (pkg / "control" / "__init__.py").write_text("from flexauto.modules import y\n")
    (pkg / "modules" / "a.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from flexauto.control import Z\n"
        "def f():\n    from ..control import w\n    import flexauto.control.run\n"
    )
    bad = upward_imports(import_graph(pkg))
    assert bad == [
        "flexauto.modules.a:3 -> flexauto.control (modules may not import control)",
        "flexauto.modules.a:5 -> flexauto.control (modules may not import control)",
        "flexauto.modules.a:6 -> flexauto.control.run (modules may not import control)",
    ]


def _importlib_uses(tree: ast.AST) -> list[int]:
    lines = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [node.module or ""]
        elif isinstance(node, ast.Call):
            names = [getattr(node.func, "id", "")]
        if any(n.split(".")[0] in ("importlib", "__import__") for n in names):
            lines.append(node.lineno)
    return lines


def _swallowed_imports(tree: ast.AST) -> list[int]:
    """``try: <flexauto import> except ImportError/Exception`` or any bare ``except:``."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ExceptHandler) and node.type is None:
            lines.append(node.lineno)
        if not isinstance(node, ast.Try):
            continue
        imports_flexauto = any(
            isinstance(n, ast.ImportFrom) and (n.module or "").startswith("flexauto")
            for stmt in node.body
            for n in ast.walk(stmt)
        )
        for h in node.handlers:
            names = [getattr(t, "id", "") for t in ast.walk(h.type)] if h.type else []
            swallowing = {"ImportError", "ModuleNotFoundError", "Exception"} & set(names)
            if imports_flexauto and swallowing:
                lines.append(h.lineno)
    return lines


@pytest.mark.parametrize("check", [_importlib_uses, _swallowed_imports])
def test_no_import_indirection(check: object) -> None:
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        module = _module_name(path, ROOT)
        if check is _importlib_uses and module in IMPORTLIB_ALLOWED:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        found += [f"{module}:{line}" for line in check(tree)]  # type: ignore[operator]
    assert found == []


def test_the_indirection_checks_can_fail() -> None:
    src = (
        "import importlib\n"
        "try:\n    from flexauto.control import run_task\nexcept ImportError:\n    pass\n"
        "try:\n    x = 1\nexcept:\n    pass\n"
    )
    tree = ast.parse(src)
    assert _importlib_uses(tree) == [1]
    assert _swallowed_imports(tree) == [4, 8]
