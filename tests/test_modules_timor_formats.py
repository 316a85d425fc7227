"""A timor-format database unlike IMPROV: a top-level list, unlimited (Infinity) drives, a
prismatic joint, frame-only (massless) base and tool, 'default' connectors with a size."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from test_models_agree import _check_agreement  # tests/ is on sys.path (rootdir)

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import iter_assemblies
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet

FLIP = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]


def _at(z: float) -> list[list[float]]:
    return [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, z], [0, 0, 0, 1]]


def _conn(cid: str, pose: list[list[float]], gender: str, ctype: str = "default") -> dict:
    return {"ID": cid, "pose": pose, "gender": gender, "type": ctype, "size": [0.08]}


def _body(bid: str, mass: float, conns: list[dict], half: float) -> dict:
    inertia = np.diag([mass * 0.01, mass * 0.01, mass * 0.005]).tolist()
    cyl = {"type": "cylinder", "parameters": {"r": 0.04, "z": 2 * half}, "pose": _at(half)}
    return {"ID": bid, "mass": mass, "inertia": inertia, "r_com": [0, 0, half],
            "connectors": conns, "collision": [cyl] if mass else []}  # fmt: skip


def _joint(jid: str, kind: str, parent: str, child: str, limits: dict) -> dict:
    return {"ID": jid, "parent": parent, "child": child, "type": kind, "passive": False,
            "poseParent": _at(0.05), "poseChild": _at(0.0), "limits": limits,
            "gearRatio": 1.0, "motorInertia": 0.0, "frictionCoulomb": 0.0,
            "frictionViscous": 0.0}  # fmt: skip


def _module(mid: str, bodies: list[dict], joints: list[dict] | None = None) -> dict:
    return {"header": {"ID": mid, "name": mid.upper()}, "bodies": bodies, "joints": joints or []}


@pytest.fixture
def db(tmp_path: Path) -> Path:
    rev_lim = {"positionLower": -2.5, "positionUpper": 2.5, "peakTorque": 60.0,
               "velocity": 2.0, "acceleration": 5.0}  # fmt: skip
    pri_lim = {"positionLower": 0.0, "positionUpper": 0.1, "peakTorque": float("inf"),
               "velocity": float("inf"), "acceleration": float("inf")}  # fmt: skip
    modules = [
        _module("base", [_body("base", 0.0, [_conn("b", FLIP, "f", "base"),
                                            _conn("out", _at(0.05), "m")], 0.025)]),
        _module("rev", [_body("rev_p", 0.5, [_conn("in", FLIP, "f")], 0.025),
                        _body("rev_d", 0.5, [_conn("out", _at(0.1), "m")], 0.05)],
                [_joint("rz", "revolute", "rev_p", "rev_d", rev_lim)]),
        _module("pri", [_body("pri_p", 0.4, [_conn("in", FLIP, "f")], 0.025),
                        _body("pri_d", 0.3, [_conn("out", _at(0.08), "m")], 0.04)],
                [_joint("pz", "prismatic", "pri_p", "pri_d", pri_lim)]),
        _module("tube", [_body("tube", 1.0, [_conn("in", FLIP, "f"),
                                            _conn("out", _at(0.3), "m")], 0.15)]),
        _module("tip", [_body("tip", 0.0, [_conn("in", FLIP, "f"),
                                          _conn("tcp", _at(0.04), "m", "eef")], 0.02)]),
    ]  # fmt: skip
    path = tmp_path / "modules.json"
    path.write_text(json.dumps(modules))  # json writes inf as Infinity, as timor's files do
    return path


def test_imports_builds_and_agrees(db: Path) -> None:
    library = ModuleLibrary.from_timor_json(db)
    assert not library.defects, library.defects
    assert library["tip"].kind == "eef" and library["base"].kind == "base"
    assembly = Assembly.from_string("base,rev,tube,rev,pri,tip", library)
    assert assembly.dof == 3 and assembly.mass == pytest.approx(3.7)
    model = build_mjmodel(assembly)
    pri = model.actuator("m4_pz").id
    assert not model.actuator_ctrllimited[pri] and model.actuator_ctrllimited[0]
    assert model.jnt_type[2] == mujoco.mjtJoint.mjJNT_SLIDE
    _check_agreement(assembly, build_pinocchio(assembly), configs=5, seed=3)


def test_tools_fit_the_flanges_one_size_by_default(db: Path, tmp_path: Path) -> None:
    # Every flange of this database has size 0.08 (geometric primitive modules: []), not
    # IMPROV's 1: without [tools] size the tools take the flanges' own size.
    kit = tmp_path / "kit.toml"
    kit.write_text(
        f'library = "{db}"\nend_effectors = ["pen"]\n[tools]\n'
        "[modules]\nbase = 1\nrev = 2\ntube = 1\ntip = 1\n"
    )
    s = ModuleSet.load(kit)
    pen = s.library["pen"].connector("proximal")
    assert pen is not None and (pen.type, pen.size) == ("eef", 0.08)
    a = Assembly.from_string("base,rev,tube,rev,tip,pen", s.library)
    assert a.dof == 2 and a.modules[-1].tcp is not None
    assert ("base", "rev", "tube", "rev", "tip", "pen") in set(iter_assemblies(s))


def test_robot_folder_of_unlimited_drives_is_strict_json(db: Path, tmp_path: Path) -> None:
    # The prismatic drive has no velocity, acceleration or torque limit (inf): assembly.json
    # says null there (json.dumps wrote the Infinity literal, which `describe --robot`,
    # `check --robot` and `run` then refused as invalid JSON).
    from flexauto.assembly.export import write_robot_dir
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.errors import AssemblyError
    from flexauto.files import parse_json

    library = ModuleLibrary.from_timor_json(db)
    files = write_robot_dir(Assembly.from_string("base,rev,tube,pri,tip", library), library,
                            tmp_path / "robot")  # fmt: skip
    for kind in ("assembly", "dh"):
        parse_json(files[kind].read_text(), str(files[kind]), AssemblyError)  # strict
    joints = {j["name"]: j for j in json.loads(files["assembly"].read_text())["joints"]}
    pri, rev = joints["m3_pz"], joints["m1_rz"]
    assert (pri["velocity"], pri["acceleration"], pri["peak_torque"]) == (None, None, None)
    assert (pri["lower"], pri["upper"]) == (0.0, 0.1) and rev["peak_torque"] == 60.0
    again, _ = load_robot(tmp_path / "robot")
    assert again.sequence == "base,rev,tube,pri,tip"


def test_dynamics_stage_has_no_limit_for_an_unlimited_drive(db: Path) -> None:
    # An actuator without ctrlrange (peak torque inf) is never "above its limit": the stage
    # compared its torque with a range of 0 and eliminated every robot holding one
    # ("actuator m3_pz needs 193.21 > 0.00").
    from types import SimpleNamespace

    from flexauto.synthesis.dynamics import actuator_violation

    library = ModuleLibrary.from_timor_json(db)
    model = build_mjmodel(Assembly.from_string("base,rev,tube,pri,tip", library))
    sm = SimpleNamespace(model=model, dof=np.arange(model.nv))
    traj = {"t": np.array([0.0, 0.1])}
    tau = np.array([[10.0, 500.0], [-20.0, -900.0]])  # rev within 60 N m, pri unlimited
    assert actuator_violation(sm, tau, traj) == ""  # type: ignore[arg-type]
    tau[1, 0] = -61.0
    why = actuator_violation(sm, tau, traj)  # type: ignore[arg-type]
    assert why.startswith("actuator m1_rz needs 61.00 > 60.00") and "t=0.100 s" in why


def test_missing_drive_limits_are_unlimited_as_in_timor(db: Path, tmp_path: Path) -> None:
    # timor's Joint defaults a missing peakTorque / velocity / acceleration to inf (no limit);
    # our reader took 0: 'velocity = 0.0 must be > 0', and an acceleration of 0 made every
    # time scaling infeasible
    modules = json.loads(db.read_text())
    lim = modules[1]["joints"][0]["limits"]
    for key in ("peakTorque", "velocity", "acceleration"):
        del lim[key]
    path = tmp_path / "nolimits.json"
    path.write_text(json.dumps(modules))
    j = ModuleLibrary.from_timor_json(path)["rev"].joints[0]
    assert (j.peak_torque, j.velocity, j.acceleration) == (np.inf, np.inf, np.inf)
    assert (j.lower, j.upper) == (-2.5, 2.5) and not j.passive


@pytest.mark.parametrize("case", ["branch", "hermaphroditic"])
def test_connectors_outside_a_serial_chain_are_named(db: Path, tmp_path: Path, case: str) -> None:
    # a second distal connector was an internal error (MuJoCo: "repeated name 'distal' in
    # site"); an 'h' connector became a distal one ("connector site 'proximal' is missing")
    from flexauto.errors import ModuleError

    modules = json.loads(db.read_text())
    tube = modules[3]["bodies"][0]
    if case == "branch":
        tube["connectors"].append(_conn("out2", _at(0.2), "m"))
        needle = r"module 'tube' \(TUBE\): 2 distal \(m\) connectors .* one 'f' and one 'm'"
    else:
        tube["connectors"][0]["gender"] = "h"
        needle = r"body 'tube', connector 'in': gender 'h'; accepted 'f' .* hermaphroditic"
    path = tmp_path / "modules.json"
    path.write_text(json.dumps(modules))
    with pytest.raises(ModuleError, match=needle):
        ModuleLibrary.from_timor_json(path)


@pytest.mark.parametrize("case", ["r_com", "inertia", "no_joint"])
def test_malformed_body_data_is_named(db: Path, tmp_path: Path, case: str) -> None:
    # each loaded and then failed inside pinocchio (TypeError) or the assembler (KeyError:
    # a body no joint holds): internal errors, exit 1
    from flexauto.errors import ModuleError

    modules = json.loads(db.read_text())
    rev = modules[1]
    if case == "r_com":
        rev["bodies"][0]["r_com"] = -1
        needle = r"module 'rev' \(REV\), body 'rev_p': r_com: .*shape"
    elif case == "inertia":
        rev["bodies"][1]["inertia"] = [1.0, 2.0, 3.0]
        needle = r"body 'rev_d': inertia: .*shape"
    else:
        rev["joints"] = []
        needle = r"module 'rev \(REV\)': 2 bodies and 0 joints; every body but the root"
    path = tmp_path / "modules.json"
    path.write_text(json.dumps(modules))
    with pytest.raises(ModuleError, match=needle):
        lib = ModuleLibrary.from_timor_json(path)
        build_pinocchio(Assembly.from_string("base,rev,tube,tip", lib))


@pytest.mark.parametrize("value", [{}, -0.04, 0, "0.04", None, float("nan")])
def test_primitive_geometry_sizes_are_checked(db: Path, tmp_path: Path, value: object) -> None:
    # a dict radius loaded and failed inside the assembler (TypeError: internal error); a
    # negative or zero one went on to MuJoCo
    from flexauto.errors import ModuleError

    modules = json.loads(db.read_text())
    modules[3]["bodies"][0]["collision"][0]["parameters"]["r"] = value
    path = tmp_path / "modules.json"
    path.write_text(json.dumps(modules))
    with pytest.raises(ModuleError, match=r"body 'tube': geometry parameter 'r' = .*; expected a "
                       "positive length"):  # fmt: skip
        ModuleLibrary.from_timor_json(path)
