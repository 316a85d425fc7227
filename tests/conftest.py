"""Shared fixtures: the shipped module library and the published data in ``../shared/data``."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from flexauto.modules.library import ModuleLibrary

REPO = Path(__file__).resolve().parents[1]


def _shared_data() -> Path:
    env = os.environ.get("FLEXAUTO_SHARED_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


SHARED_DATA = _shared_data()


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (published data sets: timor IMPROV, Calinon TP-GMM)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"published data folder {SHARED_DATA} is not present")
    return SHARED_DATA


@pytest.fixture(scope="session")
def library() -> ModuleLibrary:
    """The shipped module library (``modules_xml/``)."""
    return ModuleLibrary.from_folder(REPO / "modules_xml")


@pytest.fixture(scope="session")
def improv_db(shared_data: Path) -> Path:
    """The IMPROV ``modules.json`` of timor-python."""
    return shared_data / "timor_improv" / "modules.json"


# A reduced IMPROV kit: 3 joint modules, 3 links, 1 flange, the paper's rules (390 candidates).
IMPROV_REDUCED = ["PB21", "PB22", "PB23", "L1", "L4", "L2", "L3"]


@pytest.fixture(scope="session")
def improv_inventory(improv_db: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A module-set TOML over the IMPROV database: base, ``IMPROV_REDUCED`` one of each, the
    pen and the gripper on its flange, the paper's rules (no two joints in a row)."""
    path = tmp_path_factory.mktemp("inv") / "improv_reduced.toml"
    path.write_text(
        f'name = "improv_reduced"\nlibrary = "{improv_db}"\nrepair_inertia = true\n'
        'end_effectors = ["pen", "gripper"]\n[tools]\nmount = "eef"\nsize = 1\n'
        "[modules]\nbase = 1\n" + "".join(f"{m} = 1\n" for m in IMPROV_REDUCED)
        + '[rules]\nfirst = ["base"]\nlast = ["eef"]\nafter_base = ["joint"]\n'
        'before_eef = ["link"]\nno_adjacent = [["joint", "joint"]]\n'
    )  # fmt: skip
    return path


@pytest.fixture(scope="session")
def improv(improv_db: Path) -> ModuleLibrary:
    """The IMPROV database as a module library (L5 stays defective)."""
    return ModuleLibrary.from_timor_json(improv_db)


@pytest.fixture
def door_with(tmp_path: Path) -> Callable[[str, str], Path]:
    """``door_with(old, new)``: a copy of the shipped door scene in ``tmp_path`` whose
    ``task.toml`` has ``old`` (which must be there) replaced by ``new``; returns the folder."""
    from flexauto.backends.scene import find_scene

    def copy(old: str, new: str) -> Path:
        folder = tmp_path / "door"
        shutil.copytree(find_scene("door"), folder)
        toml = folder / "task.toml"
        text = toml.read_text()
        assert old in text
        toml.write_text(text.replace(old, new))
        return folder

    return copy


@pytest.fixture(scope="session")
def portable_mjcf():
    """``portable_mjcf(path)``: dm_control's ``mjcf.from_path`` and MuJoCo both read ``path``
    (no ``<frame>``); returns the compiled ``MjModel`` (see ``tests/model_files.py``)."""
    from model_files import assert_portable_mjcf

    return assert_portable_mjcf


@pytest.fixture(scope="session", autouse=True)
def _every_written_robot_xml_is_portable(tmp_path_factory: pytest.TempPathFactory):
    """At the end of the session: every ``robot.xml`` a test wrote under its temporary
    folders that MuJoCo reads also parses with dm_control (issue 9: portable model files).
    Files MuJoCo rejects are deliberately broken inputs of error tests and are left out."""
    yield
    paths = sorted(tmp_path_factory.getbasetemp().rglob("robot.xml"))
    if paths:
        import mujoco
        from model_files import assert_portable_mjcf

        for path in paths:
            try:
                mujoco.MjModel.from_xml_path(str(path))
            except ValueError:
                continue
            assert_portable_mjcf(path)
