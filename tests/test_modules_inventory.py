"""Inventories over a module database: set files that name their own library and tools."""

from __future__ import annotations

import itertools
import shutil
from pathlib import Path

import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import count_assemblies, iter_assemblies
from flexauto.cli import main
from flexauto.errors import AssemblyError, ModuleError
from flexauto.modules.inventory import inventory_library
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet


def _inventory(tmp_path: Path, db: Path, modules: dict[str, int], extra: str = "") -> Path:
    lines = [
        'name = "test_kit"',
        f'library = "{db}"',
        "repair_inertia = true",
        'end_effectors = ["pen", "gripper"]',
        extra,
        "[tools]",
        'mount = "eef"',
        "size = 1",
        "[modules]",
        *[f"{k} = {v}" for k, v in modules.items()],
        "[rules]",
        'first = ["base"]',
        'last = ["eef"]',
        'after_base = ["joint"]',
        'before_eef = ["link"]',
    ]
    path = tmp_path / "kit.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_improv_kit_ships_the_whole_kit(improv_db: Path) -> None:
    kit = ModuleSet.load("improv_kit", ee="pen")
    assert kit.library.root.name == "improv_kit.toml"
    kinds = [kit.library[n].kind for n in kit.counts]
    # 1 base, 4 joints, 7 links + 4 flanges (links now: the pen sits on L3, L10, L11; L7's
    # size-3 flange takes no tool and ends nothing) and the pen
    assert kinds.count("base") == 1 and kinds.count("joint") == 4
    assert kinds.count("link") == 11 and kinds.count("eef") == 1
    assert kit.end_effector == "pen" and kit.size == 17
    assert kit.library.repairs and "L5" in kit.library.repairs[0]  # repaired on purpose
    # The counts in the set file are by header name; assemblies use the database's IDs.
    assert {"21", "22", "23", "29"} <= set(kit.counts)
    assert count_assemblies(kit) == 40_442_820


def test_tools_mount_only_on_flanges_of_their_size(improv_db: Path) -> None:
    lib = ModuleSet.load("improv_kit", ee="pen").library
    pen = lib["pen"].connector("proximal")
    assert pen is not None and (pen.type, pen.gender, pen.size) == ("eef", "f", 1.0)
    for flange in ("12", "16", "101"):  # L3, L10, L11: eef connector of size 1
        out = lib[flange].connector("distal")
        assert out is not None and out.mates_with(pen) and lib[flange].tcp is None
    l7 = lib["13"].connector("distal")  # L7's flange has size 3: takes no tool
    assert lib["13"].kind == "link" and l7 is None and lib["13"].tcp is None
    kit = ModuleSet.load("improv_kit", ee="pen")
    assert all(a[-1] == "pen" for a in itertools.islice(iter_assemblies(kit), 5000))
    with pytest.raises(AssemblyError, match=r"no distal connector|does not mate|tcp"):
        Assembly.from_string("1,21,4,22,6,23,13,pen", lib)
    a = Assembly.from_string("1,21,4,22,6,23,12,pen", lib)
    assert a.dof == 6 and a.modules[-1].tcp is not None


def test_library_rebuilds_from_the_set_file(improv_db: Path, tmp_path: Path) -> None:
    kit = ModuleSet.load("improv_kit", ee="gripper")
    again = ModuleLibrary.load(kit.library.root)
    assert sorted(again) == sorted(kit.library) and again.repairs == kit.library.repairs
    # --module-db PATH --inventory counts.toml: the root names both.
    counts = tmp_path / "counts.toml"
    counts.write_text(
        'end_effectors = ["pen"]\n[tools]\nsize = 1\n[modules]\nbase = 1\nPB21 = 1\nL1 = 2\n'
        "L3 = 1\n"
    )
    s = ModuleSet.load(counts, ee="pen", module_db=improv_db)
    assert "::" in str(s.library.root) and s.counts["4"] == 2
    rebuilt = ModuleLibrary.load(s.library.root)
    assert sorted(rebuilt) == sorted(s.library)


def test_counts_by_name_or_id_and_without_tools(improv_db: Path, tmp_path: Path) -> None:
    # Without [tools] the database's own flanges close the chain.
    path = tmp_path / "flanges.toml"
    path.write_text(
        f'library = "{improv_db}"\n[modules]\n1 = 1\nPB21 = 1\n4 = 1\nL3 = 1\n'
        '[rules]\nbefore_eef = ["joint", "link"]\n'
    )
    s = ModuleSet.load(path)
    assert s.end_effector is None and s.library.root == improv_db.resolve()
    assert set(iter_assemblies(s)) == {("1", "21", "12"), ("1", "21", "4", "12")}


def test_inventory_errors(improv_db: Path, tmp_path: Path) -> None:
    (tmp_path / "none.toml").write_text("[modules]\nbase = 1\n")
    with pytest.raises(ModuleError, match="names no module library"):
        inventory_library(tmp_path / "none.toml")
    (tmp_path / "gone.toml").write_text('library = "nowhere.json"\n')
    with pytest.raises(ModuleError, match="not found"):
        ModuleSet.load(tmp_path / "gone.toml")
    (tmp_path / "num.toml").write_text("library = 3\n")
    with pytest.raises(ModuleError, match="must be a path"):
        ModuleSet.load(tmp_path / "num.toml")
    path = _inventory(tmp_path, improv_db, {"base": 1, "PB21": 1, "21": 1})
    with pytest.raises(ModuleError, match="a second time"):
        ModuleSet.load(path)
    path = _inventory(tmp_path, improv_db, {"base": 1}, "repair_inertia = 1")
    with pytest.raises(ModuleError, match="not valid TOML"):  # the key is given twice
        ModuleSet.load(path)
    bad = tmp_path / "bad.toml"
    bad.write_text(f'library = "{improv_db}"\nrepair_inertia = "yes"\n')
    with pytest.raises(ModuleError, match="repair_inertia"):
        ModuleSet.load(bad)
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["pen"]\n[tools]\nscrew = 1\n')
    with pytest.raises(ModuleError, match=r"\[tools\] has \['screw'\]"):
        ModuleSet.load(bad)
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["pb145"]\n[tools]\nsize = 1\n')
    with pytest.raises(ModuleError, match="tools must be end-effectors"):
        ModuleSet.load(bad)
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["base"]\n[tools]\nsize = 1\n')
    with pytest.raises(ModuleError, match="tools must be end-effectors"):
        ModuleSet.load(bad)
    bad.write_text(f'library = "{improv_db}"\nend_effectors = "pen"\n[tools]\nsize = 1\n')
    with pytest.raises(ModuleError, match="list of tool names"):
        ModuleSet.load(bad)
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["pen"]\n[tools]\nsize = "1"\n')
    with pytest.raises(ModuleError, match=r"tools\.size"):
        ModuleSet.load(bad)
    # IMPROV's flanges have sizes 1 (L3, L10, L11) and 3 (L7): the tools' size must be said ...
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["pen"]\n[tools]\n')
    sizes = r"differ \(size 1: 101 \(L11\), 12 \(L3\), 16 \(L10\); size 3: 13 \(L7\)\)"
    with pytest.raises(ModuleError, match=sizes + "; say which"):
        ModuleSet.load(bad)
    # ... and be one of them.
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["pen"]\n[tools]\nsize = 2\n')
    with pytest.raises(ModuleError, match=r"tools\.size = 2 fits no flange of the database \("):
        ModuleSet.load(bad)
    # A mount type no flange has: refused like a size (it was ignored: every IMPROV flange
    # took the tools as if it said "eef", 40,442,820 assemblies over mount = "bayonet").
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["pen"]\n[tools]\nsize = 1\n'
                   'mount = "bayonet"\n')  # fmt: skip
    with pytest.raises(ModuleError, match=r"tools\.mount = 'bayonet' is no flange connector "
                       r"type of the database \(eef: 101 \(L11\), 12 \(L3\)"):  # fmt: skip
        ModuleSet.load(bad)
    # An unknown module: the accepted names are the database's, by ID and by name (the
    # message called the set file itself 'the library' and listed IDs only, where the user
    # typed a name).
    path = _inventory(tmp_path, improv_db, {"base": 1, "PB99": 1})
    with pytest.raises(ModuleError) as err:
        ModuleSet.load(path)
    msg = str(err.value)
    assert f"{path}: unknown module 'PB99'; its library ({improv_db} with the tools) has " in msg
    assert "21 (PB21)" in msg and "101 (L11)" in msg and ", pen" in msg, msg
    # A defective module in use is an error naming it (L5 without the repair).
    bad.write_text(f'library = "{improv_db}"\n[modules]\n7 = 1\n')
    with pytest.raises(ModuleError, match=r"module '7 \(L5\)'.*triangle"):
        ModuleSet.load(bad)
    # An unknown tool names the set file's key and the tools there are (it said only
    # "<modules_xml>: unknown module 'drill'; known: base, gripper, link350, ...").
    bad.write_text(f'library = "{improv_db}"\nend_effectors = ["drill"]\n[tools]\nsize = 1\n')
    with pytest.raises(ModuleError, match=rf"{bad}: end_effectors: unknown tool 'drill' in .*"
                       r"modules_xml; its end-effectors: gripper, pen"):  # fmt: skip
        ModuleSet.load(bad)
    # ... also when the set names it by its database name (was: "unknown module 'L5'")
    bad.write_text(f'library = "{improv_db}"\n[modules]\nL5 = 1\n')
    with pytest.raises(ModuleError, match=r"module '7 \(L5\)'.*triangle"):
        ModuleSet.load(bad)
    bad.write_text(f'library = "{improv_db}"\n[modules]\n7 = 0\nL1 = 1\n')
    assert ModuleSet.load(bad).counts["7"] == 0  # not in use: fine


def test_tool_name_clash(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    src = Path(__file__).resolve().parents[1] / "modules_xml"
    for name in ("base", "pen"):
        for ext in ("xml", "toml"):
            (lib / f"{name}.{ext}").write_text((src / f"{name}.{ext}").read_text())
    shutil.copytree(src / "meshes", lib / "meshes")
    path = tmp_path / "clash.toml"
    path.write_text(f'library = "{lib}"\nend_effectors = ["pen"]\n[tools]\n')
    with pytest.raises(ModuleError, match="has the name of a module"):
        ModuleSet.load(path)


def test_cli_assemblies_over_an_inventory(improv_db: Path, tmp_path: Path, capsys) -> None:
    path = _inventory(tmp_path, improv_db, {"base": 1, "PB21": 1, "PB22": 1, "L1": 1, "L3": 1})
    assert main(["assemblies", "--modules", str(path), "--ee", "pen", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"assemblies": 10' in out and "1,21,4,22,12,pen" in out
    counts = tmp_path / "counts.toml"
    counts.write_text(path.read_text().replace(f'library = "{improv_db}"\n', ""))
    args = ["assemblies", "--module-db", str(improv_db), "--inventory", str(counts), "--count"]
    assert main(args) == 0
    assert "assemblies:    10" in capsys.readouterr().out
    assert main(["assemblies", "--modules", "improv_kit", "--count"]) == 0
    assert "40,442,820" in capsys.readouterr().out
    robot = tmp_path / "robot"
    seq = "1,21,4,22,12,pen"
    assert main(["assemble", "--modules", str(path), "--sequence", seq, "--out", str(robot)]) == 0
    assert main(["describe", "--robot", str(robot)]) == 0
    assert "1,21,4,22,12,pen" in capsys.readouterr().out
    # more modules than the inventory has
    too_many = "1,21,4,21,12,pen"
    code = main(["assemble", "--modules", str(path), "--sequence", too_many, "--out", str(robot)])
    assert code == 2


def test_tools_fit_the_size_of_the_flanges_the_set_counts(improv_db: Path, tmp_path: Path) -> None:
    """An inventory whose only flange is L3 (size 1) needs no [tools] size: IMPROV's L7 (size
    3), which it does not count, made every command refuse it ('the database's flanges
    differ'); counting L3 and L7 still needs the size said."""
    path = tmp_path / "small.toml"
    text = (f'library = "{improv_db}"\nend_effectors = ["pen"]\n[tools]\n'
            "[modules]\nbase = 1\nPB21 = 1\nPB22 = 1\nL1 = 1\nL3 = 1\n"
            '[rules]\nfirst = ["base"]\nlast = ["eef"]\n')  # fmt: skip
    path.write_text(text)
    s = ModuleSet.load(path, ee="pen")
    assert count_assemblies(s) > 0
    assert Assembly.from_string("1,21,4,22,12,pen", s.library).sequence == "1,21,4,22,12,pen"
    path.write_text(text.replace("L3 = 1\n", "L3 = 1\nL7 = 1\n"))
    with pytest.raises(ModuleError, match=r"flanges \(eef connectors\) differ"):
        ModuleSet.load(path, ee="pen")
