"""Every rejected module input raises ModuleError naming the file, module, field and value."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from flexauto.cli import main
from flexauto.errors import ModuleError
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet


def _library_copy(repo_root: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "lib"
    shutil.copytree(repo_root / "modules_xml", dst)
    return dst


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} not in {path.name}"
    path.write_text(text.replace(old, new, 1))


CASES = [
    # (file, old, new, fragments the message must contain)
    ("pb145.xml", '<site name="distal"/>', "", ["pb145.xml", "pb145", "'distal'"]),
    ("pb145.xml", 'mass="3.4"', 'mass="0"', ["pb145.xml", "body 'ball'", "'mass' = 0.0"]),
    ("pb145.xml", 'mass="3.4"', 'mass="-1.5"', ["body 'ball'", "'mass' = -1.5"]),
    (
        "pb145.xml",
        'diaginertia="0.03731194871794872 0.03295471794871795 0.009587128205128206"',
        'diaginertia="-0.01 0.03 0.009"',
        ["body 'ball'", "'inertia'", "not positive definite"],
    ),
    (
        "pb145.xml",
        'diaginertia="0.03731194871794872 0.03295471794871795 0.009587128205128206"',
        'diaginertia="0.001 0.002 0.01"',
        ["body 'ball'", "'inertia'", "triangle inequality", "0.01"],
    ),
    (
        "pb115.xml",
        'range="-2.9671 2.9671"',
        'range="2.9671 -2.9671"',
        ["pb115", "joint 'j1'", "'range'", "2.9671"],
    ),
    (
        "pb115.xml",
        'actuatorfrcrange="-40.0 40.0"',
        'actuatorfrcrange="0 0"',
        ["joint 'j1'", "'peak_torque' = 0.0"],
    ),
    (
        "pb145.toml",
        "velocity = 1.2566        # [rad/s]",
        "velocity = -1.0",
        ["joint 'j1'", "'velocity' = -1.0"],
    ),
    (
        "link350.xml",
        'file="meshes/link350.stl"',
        'file="meshes/missing.stl"',
        ["link350", "missing.stl", "does not exist"],
    ),
    (
        "link350.xml",
        'file="meshes/link350.stl"',
        'file="../outside.stl"',
        ["link350", "outside.stl", "leaves the library folder"],
    ),
    ("gripper.xml", '<site name="tcp" pos="0 0 0.09"/>', "", ["gripper", "'tcp'"]),
    # geom sizes and numbers MuJoCo cannot take (5 sizes was an internal error)
    ("link350.xml", 'size="0.045 0.175"', 'size="1 2 3 4 5"', ["geom 'link_collision'", "'size'"]),
    ("link350.xml", 'size="0.045 0.175"', 'size="0.045 -0.1"', ["a capsule needs 2 positive"]),
    ("link350.xml", 'pos="0 -0.175 0.03"', 'pos="0 nan 0.03"', ["'pos'", "expected finite"]),
    ("link350.xml", 'group="3"', 'group="3" contype="x"', ["'contype' = 'x' is not an integer"]),
    # a repeated site was silently one of the two; a repeated joint name an internal error
    (
        "link350.xml",
        '<site name="distal"',
        '<site name="distal" pos="0 0 0.01"/><site name="distal"',
        ["link350.xml", "site 'distal' is defined twice"],
    ),
    ("pb115.xml", '<joint name="j2"', '<joint name="j1"', ["pb115", "joint names repeat"]),
    # a joint without a torque range was silently passive: pb115 lost both DOF
    (
        "pb115.xml",
        ' actuatorfrcrange="-40.0 40.0"',
        "",
        [
            "pb115.xml",
            "joint 'j1'",
            "'actuatorfrcrange' is missing",
            "passive = true",
            "pb115.toml",
        ],
    ),
    # a missing speed limit read as 0 (named no file) and a missing acceleration was kept as
    # 0: every time scaling of an assembly with the module was infeasible
    (
        "pb145.toml",
        "acceleration = 2.618     # [rad/s^2]\n",
        "",
        ["pb145.xml", "joint 'j1'", "'acceleration' is missing", "[joints.j1] of pb145.toml"],
    ),
    (
        "pb145.toml",
        "velocity = 1.2566        # [rad/s]\n",
        "",
        ["joint 'j1'", "'velocity' is missing", "[joints.j1] of pb145.toml"],
    ),
    (
        "pb145.toml",
        "acceleration = 2.618     # [rad/s^2]",
        "acceleration = 0.0",
        ["joint 'j1'", "'acceleration' = 0.0 must be > 0"],
    ),
]


@pytest.mark.parametrize(("file", "old", "new", "needles"), CASES, ids=[c[2][:24] for c in CASES])
def test_rejected_fragment(
    repo_root: Path, tmp_path: Path, file: str, old: str, new: str, needles: list[str]
) -> None:
    lib = _library_copy(repo_root, tmp_path)
    (tmp_path / "outside.stl").write_bytes((lib / "meshes" / "link350.stl").read_bytes())
    _edit(lib / file, old, new)
    with pytest.raises(ModuleError) as err:
        ModuleLibrary.from_folder(lib)
    for needle in needles:
        assert needle in str(err.value)


def test_duplicate_module_name(repo_root: Path, tmp_path: Path) -> None:
    lib = _library_copy(repo_root, tmp_path)
    shutil.copy(lib / "pb145.xml", lib / "pb145_copy.xml")
    shutil.copy(lib / "pb145.toml", lib / "pb145_copy.toml")
    with pytest.raises(ModuleError, match="duplicate module name 'pb145'"):
        ModuleLibrary.from_folder(lib)


def test_unknown_module_in_set(repo_root: Path, tmp_path: Path) -> None:
    lib = _library_copy(repo_root, tmp_path)
    _edit(lib / "sets" / "lwa4p_paper.toml", "link350 = 5", "link350 = 5\nlink999 = 2")
    library = ModuleLibrary.from_folder(lib)
    with pytest.raises(ModuleError, match="unknown module 'link999'") as err:
        ModuleSet.load("lwa4p_paper", library)
    assert "lwa4p_paper.toml" in str(err.value)


def test_unknown_set_and_end_effector(library: ModuleLibrary) -> None:
    with pytest.raises(ModuleError, match="'nope' not found"):
        ModuleSet.load("nope", library)
    with pytest.raises(ModuleError, match="end-effector 'welder' is not in this set"):
        ModuleSet.load("lwa4p_paper", library, ee="welder")


def test_bad_rule_kind(repo_root: Path, tmp_path: Path) -> None:
    lib = _library_copy(repo_root, tmp_path)
    _edit(lib / "sets" / "lwa4p_paper.toml", 'after_base = ["joint"]', 'after_base = ["wheel"]')
    with pytest.raises(ModuleError, match=r"rules.after_base = \['wheel'\]"):
        ModuleSet.load("lwa4p_paper", ModuleLibrary.from_folder(lib))


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("<worldbody>", '<default><joint damping="3"/></default><worldbody>', "uses <default>"),
        ('<geom name="tip_collision" type="capsule" size="0.008 0.012" pos="0 0 0.0"',
         '<geom name="tip_collision" type="capsule" size="0.008" fromto="0 0 0 0 0 0.02"',
         "<geom name='tip_collision'> uses ['fromto']"),
    ],
)  # fmt: skip
def test_unsupported_mjcf_features_are_named(
    repo_root: Path, tmp_path: Path, old: str, new: str, needle: str
) -> None:
    lib = _library_copy(repo_root, tmp_path)
    _edit(lib / "pen.xml", old, new)
    with pytest.raises(ModuleError, match=re.escape(needle)):
        ModuleLibrary.from_folder(lib)


def test_orientation_given_twice_is_named(repo_root: Path, tmp_path: Path) -> None:
    lib = _library_copy(repo_root, tmp_path)
    _edit(lib / "pen.xml", '<body name="tip" pos="0 0 0.12">',
          '<body name="tip" pos="0 0 0.12" euler="0 0 90" quat="1 0 0 0">')  # fmt: skip
    with pytest.raises(ModuleError, match=r"orientation given twice \(quat, euler\)"):
        ModuleLibrary.from_folder(lib)


def test_cli_reports_one_line_and_exit_2(
    repo_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lib = _library_copy(repo_root, tmp_path)
    _edit(lib / "pb145.xml", 'mass="3.4"', 'mass="-2"')
    code = main(
        [
            "assemble",
            "--module-db",
            str(lib),
            "--sequence",
            "base,pb145,pen",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "'mass' = -2.0" in err
    assert not (tmp_path / "o").exists()


def test_improv_l5_defect_named_and_repaired(
    improv_db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    library = ModuleLibrary.from_timor_json(improv_db)
    assert "7" in library.defects and "7" not in library
    with pytest.raises(ModuleError, match=r"module '7 \(L5\)'.*triangle inequality"):
        library["7"]
    code = main(
        [
            "assemble",
            "--module-db",
            str(improv_db),
            "--sequence",
            "1,21,7,22,6,23,15,101",
            "--out",
            str(tmp_path / "a"),
        ]
    )
    assert code == 2 and "7 (L5)" in capsys.readouterr().err
    repaired = ModuleLibrary.from_timor_json(improv_db, repair=True)
    assert len(repaired.repairs) == 1 and "7 (L5)" in repaired.repairs[0]
    from flexauto.modules.plausibility import triangle_violation

    assert triangle_violation(repaired["7"].bodies[0].inertial.inertia) is None
    code = main(
        [
            "assemble",
            "--module-db",
            str(improv_db),
            "--sequence",
            "1,21,7,22,6,23,15,101",
            "--out",
            str(tmp_path / "b"),
            "--repair-inertia",
        ]
    )
    assert code == 0
    assert "repaired inertia: module '7 (L5)'" in capsys.readouterr().err
    assert (tmp_path / "b" / "robot.xml").is_file()


def test_renamed_fragment_file_is_named(repo_root: Path, tmp_path: Path) -> None:
    # the module keeps its <mujoco model> name: "unknown module 'pb99'" named no file
    lib = _library_copy(repo_root, tmp_path)
    (lib / "pb115.xml").rename(lib / "pb99.xml")
    (lib / "pb115.toml").rename(lib / "pb99.toml")
    library = ModuleLibrary.from_folder(lib)
    assert library["pb115"].joints[0].peak_torque == 40.0
    with pytest.raises(ModuleError, match=r"unknown module 'pb99'; known: .*; pb99\.xml names "
                       r"its module 'pb115' \(<mujoco model>\)"):  # fmt: skip
        library["pb99"]
