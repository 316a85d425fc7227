"""The test files that the package's docstrings and comments name as their evidence exist.

A comment such as ``(tests/test_x.py: bit for bit)`` is a claim; one that names a file which
is not there sends a reader nowhere (controller.py named tests/test_control_controller_tables.py
for the wrench table, whose test is tests/test_control_wrench_table.py).
"""

from __future__ import annotations

import re
from pathlib import Path

import flexauto

ROOT = Path(flexauto.__file__).parent
TESTS = Path(__file__).resolve().parent
NAMED = re.compile(r"tests/(test_[A-Za-z0-9_]+\.py)")


def test_every_test_file_the_package_names_exists() -> None:
    named: dict[str, list[str]] = {}
    for file in sorted(ROOT.rglob("*.py")):
        for name in NAMED.findall(file.read_text(encoding="utf-8")):
            named.setdefault(name, []).append(file.relative_to(ROOT).as_posix())
    assert len(named) >= 3  # the package does name its tests
    missing = {n: where for n, where in named.items() if not (TESTS / n).is_file()}
    assert not missing, missing
