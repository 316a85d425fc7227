"""The code's shape holds: no function in ``flexauto/`` is longer than ``MAX_LINES``.

A function's length is ``end_lineno - lineno + 1`` of its ``ast`` node (signature, docstring
and body; nested functions and methods count on their own as well). The aim is 60 lines or
fewer; the test fails above 80. A function that must stay longer goes into ``ALLOWED`` with
the reason, and the entry fails the test once it is no longer needed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import flexauto

ROOT = Path(flexauto.__file__).parent
MAX_LINES = 80

# "path/inside/flexauto.py:qualified.name" -> why it may be longer than MAX_LINES
ALLOWED: dict[str, str] = {}


def _lengths(source: str, path: str) -> dict[str, int]:
    """``"path:Qualified.name" -> lines`` for every function and method in ``source``."""
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                assert child.end_lineno is not None
                out[f"{path}:{name}"] = child.end_lineno - child.lineno + 1
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return out


def _package_lengths() -> dict[str, int]:
    lengths: dict[str, int] = {}
    for file in sorted(ROOT.rglob("*.py")):
        lengths.update(
            _lengths(file.read_text(encoding="utf-8"), file.relative_to(ROOT).as_posix())
        )
    return lengths


def test_the_counter_measures_functions_methods_and_nested_functions() -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(79))
    source = (
        f"def long():\n{body}    return 0\n\n"  # 81 lines
        "class C:\n    def method(self):\n        def inner():\n            return 1\n"
        "        return inner()\n"
    )
    got = _lengths(source, "m.py")
    assert got == {"m.py:long": 81, "m.py:C.method": 4, "m.py:C.method.inner": 2}


def test_no_function_is_longer_than_the_limit() -> None:
    lengths = _package_lengths()
    assert len(lengths) > 500  # the whole package was read
    too_long = {k: n for k, n in lengths.items() if n > MAX_LINES and k not in ALLOWED}
    assert not too_long, (
        f"functions longer than {MAX_LINES} lines (split them into named helpers, or list "
        f"them in ALLOWED with the reason): {too_long}"
    )


def test_every_allowed_function_still_needs_its_entry() -> None:
    lengths = _package_lengths()
    stale = {k: lengths.get(k) for k in ALLOWED if lengths.get(k, 0) <= MAX_LINES}
    assert not stale, f"ALLOWED entries no longer longer than {MAX_LINES} lines: {stale}"
