"""A robot folder records where its module data came from so that it is found again on
another machine: the shipped library relative to the shipped data, other libraries by path."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from flexauto.assembly.robot_dir import library_path, library_ref, load_robot
from flexauto.cli import main
from flexauto.errors import ModuleError
from flexauto.paths import data_dir

PAPER = "base,pb145,link350,pb145,link350,pb115,pen"


def _library(robot: Path) -> str:
    return str(json.loads((robot / "assembly.json").read_text())["library"])


def test_a_robot_folder_moved_to_another_install_finds_its_modules(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # the folder recorded the absolute path of the library it was made with: on another
    # machine (another checkout or install) load_robot said 'module library folder not found'
    here = tmp_path / "here"
    shutil.copytree(data_dir("modules_xml"), here / "modules_xml")
    monkeypatch.setenv("FLEXAUTO_DATA", str(here))
    monkeypatch.delenv("FLEXAUTO_MODULES", raising=False)
    robot = tmp_path / "robot"
    assert main(["assemble", "--modules", "lwa4p_paper", "--sequence", PAPER, "--out",
                 str(robot)]) == 0  # fmt: skip
    capsys.readouterr()
    assert _library(robot) == "shipped:modules_xml"
    there = tmp_path / "there"  # the other machine: the data elsewhere, the folder moved
    here.rename(there)
    monkeypatch.setenv("FLEXAUTO_DATA", str(there))
    moved = shutil.move(robot, tmp_path / "moved")
    assembly, library = load_robot(moved)
    assert assembly.sequence == PAPER and library.root == there / "modules_xml"


def test_a_shipped_set_over_a_database_is_recorded_relative(tmp_path: Path) -> None:
    robot = tmp_path / "improv"
    assert main(["assemble", "--modules", "improv_kit", "--sequence", "1,21,4,22,5,23,12,pen",
                 "--out", str(robot)]) == 0  # fmt: skip
    assert _library(robot) == "shipped:modules_xml/sets/improv_kit.toml"
    assembly, _ = load_robot(robot)
    assert assembly.dof == 6


def test_the_old_absolute_form_of_another_checkout_is_read_as_the_shipped_data(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = tmp_path / "robot"
    assert main(["assemble", "--modules", "improv_kit", "--sequence", "1,21,4,22,5,23,12,pen",
                 "--out", str(robot)]) == 0  # fmt: skip
    doc = json.loads((robot / "assembly.json").read_text())
    doc["library"] = "/elsewhere/flexauto/modules_xml/sets/improv_kit.toml"  # folders made before
    (robot / "assembly.json").write_text(json.dumps(doc))
    assembly, library = load_robot(robot)
    assert assembly.dof == 6 and library.root == data_dir("modules_xml") / "sets/improv_kit.toml"
    doc["library"] = "/elsewhere/own/kit.json"  # not shipped data: named as it is
    (robot / "assembly.json").write_text(json.dumps(doc))
    with pytest.raises(ModuleError, match=r"assembly.json: /elsewhere/own/kit.json: module "
                       "database not found"):  # fmt: skip
        load_robot(robot)


def test_library_references_round_trip(tmp_path: Path) -> None:
    own = tmp_path / "kit.json"
    sets = data_dir("modules_xml") / "sets" / "improv_kit.toml"
    for root in (data_dir("modules_xml"), sets, own, f"{own}::{sets}"):
        assert library_path(library_ref(root)) == str(root)
    assert library_ref(f"{own}::{sets}") == f"{own}::shipped:modules_xml/sets/improv_kit.toml"
