"""Lazy loading: ``import flexauto`` and ``flexauto --help`` load no heavy library.

Every package ``__init__`` resolves its ``__all__`` through :mod:`flexauto._lazy`; these tests
run fresh interpreters with ``-X importtime`` and read which modules were imported.
"""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import flexauto
from flexauto._lazy import export_table

# simulator, dynamics, time scaling, plotting, logging, CAN, meshes, scipy's heavy parts
HEAVY = (
    "mujoco",
    "pinocchio",
    "matplotlib",
    "toppra",
    "rerun",
    "canopen",
    "can",
    "dm_control",
    "trimesh",
    "ray",
    "scipy",
)


def _imported(*args: str) -> tuple[set[str], subprocess.CompletedProcess[str]]:
    """Top-level names of every module a fresh ``python -X importtime ARGS`` imported."""
    run = subprocess.run(
        [sys.executable, "-X", "importtime", *args], capture_output=True, text=True, timeout=120
    )
    mods = {
        line.rsplit("|", 1)[1].strip().split(".")[0]
        for line in run.stderr.splitlines()
        if line.startswith("import time:") and "|" in line
    }
    return mods, run


def _packages() -> list[str]:
    names = ["flexauto"]
    for info in pkgutil.walk_packages(flexauto.__path__, "flexauto."):
        if info.ispkg and not info.name.startswith("flexauto.cli"):
            names.append(info.name)
    return names


def test_import_flexauto_loads_no_heavy_library() -> None:
    mods, run = _imported("-c", "import flexauto")
    assert run.returncode == 0, run.stderr[-2000:]
    assert "numpy" in _imported("-c", "import numpy")[0]  # the reading of -X importtime works
    assert sorted(mods & set(HEAVY)) == []


def test_cli_help_loads_no_heavy_library() -> None:
    mods, run = _imported("-m", "flexauto.cli", "--help")
    assert run.returncode == 0, run.stderr[-2000:]
    assert "COMMAND" in run.stdout and "synthesize" in run.stdout  # subcommands registered
    assert sorted(mods & set(HEAVY)) == []


def test_subcommand_help_loads_no_heavy_library() -> None:
    mods, run = _imported("-m", "flexauto.cli", "run", "--help")
    assert run.returncode == 0, run.stderr[-2000:]
    assert sorted(mods & set(HEAVY)) == []


def test_first_use_of_a_name_imports_its_module() -> None:
    code = (
        "import sys, flexauto; assert 'mujoco' not in sys.modules; "
        "p = flexauto.MujocoPlant; assert 'mujoco' in sys.modules; print(p.__module__)"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "flexauto.backends.mujoco_plant"


@pytest.mark.parametrize("name", _packages())
def test_all_matches_the_lazy_table_and_resolves(name: str) -> None:
    package = importlib.import_module(name)
    table = export_table(Path(str(package.__file__)).read_text(encoding="utf-8"), name)
    public = set(getattr(package, "__all__", ())) - {"__version__"}
    assert public == set(table), f"{name}: __all__ and the TYPE_CHECKING imports differ"
    for attr in sorted(public):
        value = getattr(package, attr)
        assert value is getattr(importlib.import_module(table[attr]), attr)
    assert public <= set(dir(package))


def test_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = flexauto.no_such_name  # type: ignore[attr-defined]


def test_name_equal_to_its_submodule_is_the_object_not_the_module() -> None:
    # a fresh interpreter: importing the submodule first must not leave the module in its place
    code = (
        "import types, flexauto.pbd.gmr, flexauto.synthesis.rank, flexauto.pbd, "
        "flexauto.synthesis; "
        "print(isinstance(flexauto.pbd.gmr, types.FunctionType), "
        "isinstance(flexauto.synthesis.rank, types.FunctionType))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["True", "True"]
