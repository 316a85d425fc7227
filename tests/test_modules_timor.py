"""Import of the timor-python IMPROV database."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.errors import ModuleError
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.timor import vrml_convex_pieces


def test_kinds_connectors_and_data(improv: ModuleLibrary) -> None:
    assert improv["1"].kind == "base" and improv["1"].connector("base") is not None
    assert improv["21"].kind == "joint" and len(improv["21"].joints) == 2
    assert improv["4"].kind == "link" and improv["101"].kind == "eef"
    j = improv["21"].joints[0]
    assert (j.peak_torque, j.velocity, j.gear_ratio, j.friction_coulomb) == (
        75.504,
        1.2566,
        160.0,
        7.14,
    )
    assert improv["23"].mass == pytest.approx(1.9)
    assert improv["4"].alias == "L1"


def test_vrml_pieces_are_hulls_of_their_points(
    shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    wrl = shared_data / "timor_improv" / "STLfiles" / "convexDecompose" / "L3.stl.wrl"
    pieces = vrml_convex_pieces(wrl)
    assert len(pieces) == wrl.read_text().count("point [") == 4
    for piece in pieces:
        hull = trimesh.load(piece)
        assert hull.is_convex and hull.volume > 0
    assert vrml_convex_pieces(wrl) == pieces  # cached, same files


def test_collision_uses_convex_pieces(improv: ModuleLibrary) -> None:
    link = improv["4"]  # L1, two convex pieces instead of the hull of the whole arch
    collision = [g for g in link.bodies[0].geoms if g.collision]
    assert len(collision) == 2 and all(
        g.mesh is not None and g.mesh.suffix == ".stl" for g in collision
    )
    model = build_mjmodel(Assembly.from_string("1,21,4,22,4,23,15,101", improv))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0  # the folded-out arm touches nothing but by construction


def test_malformed_database(tmp_path: Path) -> None:
    bad = tmp_path / "modules.json"
    bad.write_text("{not json")
    with pytest.raises(ModuleError, match="invalid JSON at line 1"):
        ModuleLibrary.from_timor_json(bad)
    bad.write_text('{"modules": [{"header": {"ID": "9"}, "bodies": [{"ID": "b", "mass": "x"}]}]}')
    # the field is named (was: "module '9' is malformed: ValueError(...)")
    with pytest.raises(ModuleError, match=r"'9' \(\?\), body 'b': field 'mass' = 'x'; accepted"):
        ModuleLibrary.from_timor_json(bad)
    with pytest.raises(ModuleError, match="not found"):
        ModuleLibrary.from_timor_json(tmp_path / "missing.json")


def test_mesh_outside_database_folder(improv_db: Path, tmp_path: Path) -> None:
    text = improv_db.read_text().replace('"STLfiles/L1.stl"', '"../../etc/L1.stl"', 1)
    db = tmp_path / "modules.json"
    db.write_text(text)
    shutil.copytree(improv_db.parent / "STLfiles", tmp_path / "STLfiles")
    with pytest.raises(ModuleError, match="leaves the library folder"):
        ModuleLibrary.from_timor_json(db)


def test_negative_mass_is_named(improv_db: Path, tmp_path: Path) -> None:
    text = improv_db.read_text().replace('"mass": 1.62', '"mass": -1.62', 1)
    db = tmp_path / "modules.json"
    db.write_text(text)
    shutil.copytree(improv_db.parent / "STLfiles", tmp_path / "STLfiles")
    library = ModuleLibrary.from_timor_json(db)
    bad = [k for k, e in library.defects.items() if "'mass' = -1.62" in str(e)]
    assert bad, library.defects
    with pytest.raises(ModuleError, match=r"'mass' = -1\.62"):
        library[bad[0]]
    assert np.isclose(library["21"].mass, 3.9)


def test_vrml_pieces_with_the_cache_off(
    shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    wrl = shared_data / "timor_improv" / "STLfiles" / "convexDecompose" / "L3.stl.wrl"
    pieces = vrml_convex_pieces(wrl)
    assert len(pieces) == 4 and all(p.is_file() for p in pieces)
    assert not (tmp_path / "off").exists()  # not a folder named after the switch


def test_values_in_degrees_or_millimetres_are_named(improv_db: Path, tmp_path: Path) -> None:
    """A database written in degrees and millimetres loaded as radians and metres: PB21's
    joint range +-170 'rad' (27 turns), L11's flange 68 m from its body; every stage then
    ran on it (describe printed a 68 m tool). Each such module is now a defect naming the
    field, the value and the unit expected."""
    raw = json.loads(improv_db.read_text())
    mods = {m["header"]["ID"]: m for m in raw["modules"]}
    limits = mods["21"]["joints"][0]["limits"]
    limits["positionLower"], limits["positionUpper"] = -170.0, 170.0
    flange = mods["101"]["bodies"][0]["connectors"][0]
    flange["pose"][2][3] = 68.0
    db = tmp_path / "modules.json"
    db.write_text(json.dumps(raw))
    shutil.copytree(improv_db.parent / "STLfiles", tmp_path / "STLfiles")
    library = ModuleLibrary.from_timor_json(db)
    with pytest.raises(ModuleError, match=r"joint '21_joint_1'.*\[-170.0, 170.0\] rad.*degrees\?"):
        library["21"]
    with pytest.raises(ModuleError, match=r"module '101 \(L11\)', tcp: .* 68 m .*millimetres\?"):
        library["101"]
    assert np.isclose(library["22"].mass, 3.9)  # the others load as before
