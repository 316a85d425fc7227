"""Module set files (flexauto/modules/sets.py): what a set file may say, and what it may not."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexauto.errors import ModuleError
from flexauto.modules.sets import ModuleSet
from flexauto.paths import data_dir

PAPER = (data_dir("modules_xml") / "sets" / "lwa4p_paper.toml").read_text()


def _set(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "myset.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("old", "new", "said"),
    [
        # typos were silently ignored: '[moduls]' gave a set of only the tool (0 assemblies)
        ("[modules]", "[moduls]", "unknown key 'moduls'; accepted keys: name, description"),
        ("end_effectors =", "end_effector =", "unknown key 'end_effector'"),
        ('description = "', 'description = 5 # "', "description = 5 must be a string"),
        # an end-effector the library lacks, or a module that is no tool, was ignored
        ('["pen", "gripper"]', '["pen", "griper"]',
         "end_effectors: 'griper' is unknown module of the library"),
        ('["pen", "gripper"]', '["pen", "pb145"]', "end_effectors: 'pb145' is no end-effector"),
    ],
)  # fmt: skip
def test_set_file_mistakes_are_named(tmp_path: Path, old: str, new: str, said: str) -> None:
    assert old in PAPER
    path = _set(tmp_path, PAPER.replace(old, new))
    with pytest.raises(ModuleError) as err:
        ModuleSet.load(path)
    assert str(err.value).startswith(f"{path}: "), err.value
    assert said in str(err.value), err.value


def test_a_set_without_modules_is_refused(tmp_path: Path) -> None:
    """An empty file was a set of 0 modules and 0 assemblies (exit 0)."""
    path = _set(tmp_path, "")
    with pytest.raises(ModuleError, match="no modules to count; accepted: a \\[modules\\] table"):
        ModuleSet.load(path)


@pytest.mark.parametrize(("ee", "kind"), [("base", "base"), ("pb145", "joint")])
def test_ee_must_be_a_tool(ee: str, kind: str) -> None:
    """--ee base closed the chain with a second base (exit 0, 0 assemblies)."""
    with pytest.raises(ModuleError, match=f"end-effector '{ee}' is a {kind} module, not a tool; "
                       r"choose from \['pen', 'gripper'\]"):  # fmt: skip
        ModuleSet.load("lwa4p_paper", ee=ee)
    with pytest.raises(ModuleError, match="end-effector '' is not in this set"):
        ModuleSet.load("lwa4p_paper", ee="")
    assert ModuleSet.load("lwa4p_paper", ee="gripper").end_effector == "gripper"


def test_database_names_without_a_library_say_how_to_name_one(tmp_path: Path) -> None:
    """'--inventory inv.toml' without --module-db said only 'unknown module 'PB21'; the
    library .../modules_xml has base, ...'."""
    path = _set(tmp_path, "[modules]\nbase = 1\nPB21 = 1\n")
    with pytest.raises(ModuleError, match=r"unknown module 'PB21'; the library .*modules_xml "
                       r"\(the file names no library; a set over a module database names it: "
                       r"library = PATH, or --module-db PATH\) has base, "):  # fmt: skip
        ModuleSet.load(path)
