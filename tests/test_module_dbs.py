"""The chain over a generated timor database unlike IMPROV (``tests/module_dbs.py``): named
module IDs, primitive collision shapes, a prismatic joint without drive limits (Infinity),
connector types and sizes of its own, a visual-only link, a link without geometry, a tool
without a mass. assemble -> assemblies -> synthesize (pruned = brute force) -> check -> run
through the CLI, and the inputs such a database can hold that the chain refused or broke on."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from module_dbs import INF, primitive_modules, reach_task, write_db, write_kit

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import iter_assemblies
from flexauto.cli import main
from flexauto.errors import AssemblyError, ModuleError
from flexauto.files import parse_json
from flexauto.modules.data import sizes_fit
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Elimination
from flexauto.synthesis.executor import LocalExecutor
from flexauto.synthesis.expensive import EvalContext, evaluate
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask

ARM = "plinth,swivel,knee,tube,knee,slide,nib"
COUNTS = {"plinth": 1, "swivel": 1, "knee": 2, "slide": 1, "tube": 1, "nib": 1}
Q0, DQ = (0.3, 0.4, 0.5, 0.04), (0.4, 0.3, -0.4, 0.03)  # swivel, knee, knee, slide


def _strict(path: Path) -> dict:
    """The JSON document at ``path``, refusing Infinity / NaN (not JSON)."""
    return parse_json(path.read_text(), str(path), ModuleError)


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("primitive")
    db = write_db(root / "modules.json", primitive_modules())
    kit = write_kit(root / "kit.toml", db, COUNTS)
    # a post behind the base (a collision body): rest collision, collision stage, closed loop
    traj, toml = reach_task(root / "task", ARM.split(","), ModuleSet.load(kit).library, Q0, DQ,
                            post=-0.5)  # fmt: skip
    out = root / "out"
    code = main(["synthesize", "--task", str(traj), "--task-config", str(toml), "--modules",
                 str(kit), "--out", str(out), "--workers", "1", "--closed-loop", "1",
                 "--quiet"])  # fmt: skip
    assert code == 0
    return {"root": root, "db": db, "kit": kit, "traj": traj, "toml": toml, "out": out}


def test_synthesis_finds_the_arm_the_task_came_from(world: dict[str, Path]) -> None:
    doc = _strict(world["out"] / "synthesis.json")  # strict JSON: no Infinity from the slide
    assert doc["best"] == ARM and [r["assembly"] for r in doc["ranking"]] == [ARM]
    assert 0.05 < doc["ranking"][0]["duration"] < 2.0  # the swivel/knee limits bound it
    assert not any("no velocity limit" in n for n in doc["notes"])  # bounded: no task speeds
    rows = {r["stage"]: r for r in doc["funnel"]}
    assert rows["time scaling"]["survived"] == rows["dynamics"]["survived"] == 1
    assert rows["closed loop"]["entered"] == rows["closed loop"]["survived"] == 1  # it ran
    assert rows["rest collision"]["eliminated"] > 0  # the post
    for name in ("assembly.json", "dh.json"):
        _strict(world["out"] / "best" / name)
    law = np.load(world["out"] / "best" / "joint_trajectory.npz")
    assert np.isfinite(law["qd"]).all() and np.isfinite(law["tau"]).all()


def test_pruned_equals_brute_force(world: dict[str, Path]) -> None:
    """Every candidate the rules allow and the search cut fails the expensive stages."""
    kit = ModuleSet.load(world["kit"])
    task = SynthesisTask.from_files(world["traj"], world["toml"])
    every = list(iter_assemblies(kit))
    streamed = {tuple(n) for n in PrunedSearch(kit, task, rest=True, wrist=True,
                                               tcp=True).stream()}  # fmt: skip
    cut = [n for n in every if tuple(n) not in streamed]
    assert len(every) == 135 and 0 < len(cut) < len(every)
    ctx = EvalContext(task, str(kit.library.root), False)
    outcomes = list(LocalExecutor(1).map(evaluate, ctx, cut))
    assert all(isinstance(o, Elimination) for o in outcomes), [
        o.sequence for o in outcomes if not isinstance(o, Elimination)
    ]


def test_assemble_assemblies_check_and_run_through_the_cli(
    world: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["assemblies", "--modules", str(world["kit"]), "--count"]) == 0
    assert "assemblies:    135" in capsys.readouterr().out
    robot = tmp_path / "robot"  # visual-only and geometry-free links, a massless tool body
    seq = "plinth,swivel,stub,knee,ring,tube,knee,slide,nib"
    assert main(["assemble", "--module-db", str(world["db"]), "--sequence", seq,
                 "--out", str(robot)]) == 0  # fmt: skip
    xml = (robot / "robot.xml").read_text()
    assert "m2_stub" in xml and "m4_ring" in xml
    capsys.readouterr()
    assert main(["describe", "--robot", str(robot)]) == 0  # the slide: no limit, not "inf"
    row = next(r for r in capsys.readouterr().out.splitlines() if "m7_stroke" in r)
    assert row.split("│")[5:7] == [" none  ", " none     "], row
    task = ["--task", str(world["traj"]), "--task-config", str(world["toml"])]
    assert main(["check", "--sequence", ARM, "--modules", str(world["kit"]), *task]) == 0
    assert f"{ARM}: feasible" in capsys.readouterr().out
    best = world["out"] / "best"
    assert main(["run", "--robot", str(best), "--task", str(world["traj"]), "--scene",
                 str(world["traj"].parent), "--out", str(tmp_path / "run")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "run ok" in out  # and the slide's force is said to be unlimited, not "0 %" of it
    assert "% of limit (1 of 4 joints have no torque limit: not judged)" in out, out
    run = _strict(tmp_path / "run" / "run.json")
    assert run["fault"] == "" and run["failure"] == "" and run["sequence"] == ARM
    assert run["tracking"]["position_error_mm"]["max"] < 1.0
    # the CAN twin needs a rated torque; the slide gives none (inf): refused, named
    assert main(["run", "--robot", str(best), "--task", str(world["traj"]), "--out",
                 str(tmp_path / "can"), "--backend", "can-twin", "--quiet"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "module 5 'slide', joint 'stroke': the CAN drive needs a rated torque" in err


def test_named_modules_are_told_apart_on_the_can_twin(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Every named (non-numeric) module had CAN type 0, so discovery found each node to be the
    # database's first module: 'discovered: plinth,plinth,...' and nothing ran.
    mods = primitive_modules(slide_limits={"positionLower": 0.0, "positionUpper": 0.08,
                                           "peakTorque": 80.0, "velocity": INF,
                                           "acceleration": INF})  # fmt: skip
    mods.append({"header": {"ID": "21", "name": "numbered"}, "bodies": mods[4]["bodies"]})
    mods.append({"header": {"ID": "021", "name": "renumbered"}, "bodies": mods[4]["bodies"]})
    db = write_db(tmp_path / "modules.json", mods)
    lib = ModuleLibrary.from_timor_json(db)
    ids = [m.identity.type_id for m in lib.modules.values()]
    assert len(set(ids)) == len(ids) and 0 not in ids and lib["21"].identity.type_id == 21
    assert lib["021"].identity.type_id > 2**31  # 21 is taken: a digest
    again = ModuleLibrary.from_timor_json(db)["knee"].identity.type_id
    assert again == lib["knee"].identity.type_id  # the same on every read
    robot = tmp_path / "robot"
    assert main(["assemble", "--module-db", str(db), "--sequence", ARM, "--out", str(robot)]) == 0
    traj, _ = reach_task(tmp_path / "task", ARM.split(","), lib, Q0, DQ, duration=1.0, steps=20)
    code = main(["run", "--robot", str(robot), "--task", str(traj), "--out",
                 str(tmp_path / "run"), "--backend", "can-twin", "--quiet"])  # fmt: skip
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "run ok" in out.out


def test_drives_without_any_limit_run_at_the_task_speed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # No joint gives a torque, velocity or acceleration limit (timor's defaults: inf). toppra's
    # scaling then sat at its own cap: the 2 s task ranked at 0.0003 s in two samples, and
    # `run` on that best was an internal error (numpy.gradient of 2 samples).
    mods = primitive_modules()
    for m in mods:
        for j in m["joints"]:
            j["limits"] = {k: j["limits"][k] for k in ("positionLower", "positionUpper")}
    db = write_db(tmp_path / "modules.json", mods)
    kit = write_kit(tmp_path / "kit.toml", db, COUNTS)
    traj, toml = reach_task(tmp_path / "task", ARM.split(","), ModuleSet.load(kit).library,
                            Q0, DQ)  # fmt: skip
    out = tmp_path / "out"
    assert main(["synthesize", "--task", str(traj), "--task-config", str(toml), "--modules",
                 str(kit), "--out", str(out), "--workers", "1", "--closed-loop", "0",
                 "--quiet"]) == 0  # fmt: skip
    doc = _strict(out / "synthesis.json")
    assert doc["best"] == ARM
    duration = doc["ranking"][0]["duration"]
    assert 1.0 < duration <= 2.0  # no joint faster than at its own peak speed of the task
    note = next(n for n in doc["notes"] if "no velocity limit" in n)
    assert "m1_axis, m2_axis, m4_axis, m5_stroke" in note, note
    law = np.load(out / "best" / "joint_trajectory.npz")
    assert len(law["t"]) > 100
    assert main(["run", "--robot", str(out / "best"), "--task", str(traj), "--out",
                 str(tmp_path / "run"), "--quiet"]) == 0  # fmt: skip
    assert "run ok" in capsys.readouterr().out


def test_a_joint_that_moves_no_mass_is_eliminated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Bodies without a mass (allowed: timor uses frame-only bodies) everywhere: synthesis
    # ranked the arm feasible (all torques 0) and `run` on it was an internal error
    # (LinAlgError: the controller inverts a singular mass matrix).
    mods = primitive_modules()
    for m in mods:
        for body in m["bodies"]:
            for key in ("mass", "inertia", "r_com"):
                body.pop(key, None)
    db = write_db(tmp_path / "modules.json", mods)
    kit = write_kit(tmp_path / "kit.toml", db, COUNTS)
    traj, toml = reach_task(tmp_path / "task", ARM.split(","), ModuleSet.load(kit).library,
                            Q0, DQ)  # fmt: skip
    out = tmp_path / "out"
    assert main(["synthesize", "--task", str(traj), "--task-config", str(toml), "--modules",
                 str(kit), "--out", str(out), "--workers", "1", "--closed-loop", "0",
                 "--quiet"]) == 3  # fmt: skip
    assert "the dynamics stage eliminated the last candidates" in capsys.readouterr().out
    doc = _strict(out / "synthesis.json")
    why = doc["eliminated"][ARM]
    assert why["stage"] == "dynamics" and re.match(
        r"joint m\d_\w+ moves no mass: every body beyond it is massless", why["reason"]
    ), why


@pytest.mark.parametrize("case", ["missing", "continuous"])
def test_position_limits_must_be_given_and_finite(tmp_path: Path, case: str) -> None:
    # missing: read as +-pi (a prismatic stroke of 6.3 m); timor refuses such a joint.
    # continuous (+-Infinity): an internal error (OverflowError) in the IK's seed table.
    mods = primitive_modules()
    limits = mods[3]["joints"][0]["limits"]  # the slide
    if case == "missing":
        del limits["positionUpper"]
        with pytest.raises(ModuleError, match=r"module 'slide' \(Slide\), joint 'stroke': field "
                           r"'limits.positionUpper' is missing"):  # fmt: skip
            ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
        return
    mods[2]["joints"][0]["limits"].update(positionLower=-INF, positionUpper=INF)  # swivel
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    needle = (r"'swivel \(Swivel joint\)', joint 'axis': field 'limits.positionLower/"
              r"positionUpper' = \[-inf, inf\]: a joint")  # fmt: skip
    with pytest.raises(ModuleError, match=needle + " without position limits"):
        Assembly.from_string(ARM, lib)
    assert Assembly.from_string("plinth,knee,tube,nib", lib).dof == 1  # the rest is usable


def test_connector_sizes_mate_as_timor_compares_them(tmp_path: Path) -> None:
    # The size was the product of its entries: [0.05, 0.03] mated [0.03, 0.05] (and [0.0015]);
    # a size not given ([]) mated nothing sized, where timor's element-wise test passes.
    assert sizes_fit(0.063, 0.063) and not sizes_fit(0.063, 0.05)
    assert sizes_fit(0.0, 0.063) and sizes_fit(0.0, 0.0)  # [] vs [x], [] vs []
    assert not sizes_fit((0.05, 0.03), (0.03, 0.05)) and not sizes_fit((0.05, 0.03), 0.0015)
    assert sizes_fit((0.05, 0.05), 0.05) and not sizes_fit((0.05, 0.03), 0.05)
    assert not sizes_fit((0.05, 0.03), 0.0) and sizes_fit((0.05, 0.03), (0.05, 0.03))
    mods = primitive_modules()
    tube = mods[4]["bodies"][0]["connectors"]
    tube[1]["size"] = [0.05, 0.03]  # the tube's distal side
    mods[5]["bodies"][0]["connectors"][0]["size"] = [0.03, 0.05]  # the stub's proximal side
    mods[6]["bodies"][0]["connectors"][0]["size"] = []  # the ring's: no size given
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    needle = r"'tube \(Tube 200\)' \(iso/m/\[0.05, 0.03\]\) does not mate with module 3 'stub"
    with pytest.raises(AssemblyError, match=needle + r".*\(iso/f/\[0.03, 0.05\]\)"):
        Assembly.from_string("plinth,knee,tube,stub,nib", lib)
    assert Assembly.from_string("plinth,knee,ring,nib", lib).dof == 1
    tube[1]["size"] = ["wide"]
    with pytest.raises(ModuleError, match=r"body 'tube', connector 'out': field 'size' = "
                       r"\['wide'\]; accepted: a list of finite numbers"):  # fmt: skip
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


def test_tools_mount_on_a_flange_without_a_size(tmp_path: Path) -> None:
    # the nib's eef connector has size [] (as the geometric primitive 'eef'): the pen fits it
    db = write_db(tmp_path / "modules.json", primitive_modules())
    kit = ModuleSet.load(write_kit(tmp_path / "kit.toml", db, {**COUNTS}, tools=True))
    pen = kit.library["pen"].connector("proximal")
    assert pen is not None and (pen.type, pen.size) == ("eef", 0.0)
    assert Assembly.from_string(f"{ARM},pen", kit.library).modules[-1].tcp is not None


def test_connector_fields_read_as_timor_reads_them(tmp_path: Path) -> None:
    # timor's Gender takes 'female' / 'male' (was refused: "gender 'female'; accepted 'f'"),
    # and a connector without a type has type '' (was 'default', so it mated with 'default'
    # connectors and not with those whose type is written as '').
    mods = primitive_modules()
    for m in mods:
        for body in m["bodies"]:
            for c in body["connectors"]:
                c["gender"] = {"f": "female", "m": "male"}[c["gender"]]
                if c["type"] == "iso":
                    c["type"] = ""
    del mods[4]["bodies"][0]["connectors"][1]["type"]  # the tube's distal side: no type
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    tube = lib["tube"]
    assert [(c.name, c.type, c.gender) for c in tube.connectors] == [
        ("proximal", "", "f"), ("distal", "", "m")]  # fmt: skip
    assert Assembly.from_string(ARM, lib).dof == 4
    kit = ModuleSet.load(write_kit(tmp_path / "kit.toml", tmp_path / "m.json", COUNTS))
    assert sum(1 for _ in iter_assemblies(kit)) == 135  # as with 'iso' / 'f' / 'm'


def test_a_module_id_with_a_comma_is_named_where_it_is_used(tmp_path: Path) -> None:
    # 'tube,200' loaded; by its header name the assembly string came out as
    # '...,tube,200,...', which names two modules that do not exist
    mods = primitive_modules()
    mods[4]["header"]["ID"] = "tube,200"
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    with pytest.raises(ModuleError, match=r"module 'tube,200 \(Tube 200\)': module ID 'tube,200' "
                       "is not usable in an assembly string"):  # fmt: skip
        Assembly.from_names(["plinth", "knee", "Tube 200", "nib"], lib)
    assert Assembly.from_string("plinth,knee,nib", lib).dof == 1  # the others are usable


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("velocity", "fast", r"joint 'axis': field 'limits.velocity' = 'fast'; accepted: a "
                             r"number \(Infinity: no limit\)"),
        ("peakTorque", None, r"field 'limits.peakTorque' = None; accepted: a number"),
        ("mass", "heavy", r"body 'knee_out': field 'mass' = 'heavy'; accepted: a number$"),
    ],
)  # fmt: skip
def test_malformed_numbers_name_their_field(
    tmp_path: Path, field: str, value: object, needle: str
) -> None:
    # were "module 'knee' is malformed: ValueError('could not convert string to float')"
    mods = primitive_modules()
    knee = mods[1]
    if field == "mass":
        knee["bodies"][1]["mass"] = value
    else:
        knee["joints"][0]["limits"][field] = value
    with pytest.raises(ModuleError, match=needle):
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


def test_passive_written_as_a_string_is_read_as_timor_reads_it(tmp_path: Path) -> None:
    # bool("false") is True: the knees became passive joints and the arm lost 2 DOF
    mods = primitive_modules()
    mods[1]["joints"][0]["passive"] = "false"
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    assert Assembly.from_string(ARM, lib).dof == 4
    mods[1]["joints"][0]["passive"] = "no"
    with pytest.raises(ModuleError, match=r"field 'passive' = 'no'; accepted: true or false"):
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


def test_geometry_written_as_timor_allows(tmp_path: Path) -> None:
    # timor's Geometry.from_json_data takes one geometry object as well as a list, nested
    # lists (composed), type names in capitals and an 'empty' geometry; a dict was iterated
    # over its keys ("module 'tube' is malformed: AttributeError"), 'BOX' and 'empty' refused
    mods = primitive_modules()
    tube = mods[4]["bodies"][0]
    cyl = tube["collision"][0]
    tube["collision"] = dict(cyl, type="CYLINDER")
    plinth = mods[0]["bodies"][0]
    plinth["collision"] = [[dict(plinth["collision"][0], type="Box")], {"type": "empty"}]
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    assert [g.kind for g in lib["tube"].bodies[0].geoms] == ["cylinder"]
    assert [g.kind for g in lib["plinth"].bodies[0].geoms] == ["box"]
    mods[4]["bodies"][0]["collision"] = "tube.stl"
    with pytest.raises(ModuleError, match=r"body 'tube': collision = 'tube.stl'; accepted: a "
                       "geometry object or a list"):  # fmt: skip
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


def test_single_objects_for_lists_of_one(tmp_path: Path) -> None:
    # timor nests a lone body / joint / connector object as a list of one; here a dict's
    # keys were iterated ("module 'knee' is malformed: AttributeError ...")
    mods = primitive_modules()
    knee = mods[1]
    knee["joints"] = knee["joints"][0]
    for body in knee["bodies"]:
        body["connectors"] = body["connectors"][0]
    mods[4]["bodies"] = mods[4]["bodies"][0]  # the tube: one body with two connectors
    db = write_db(tmp_path / "m.json", mods)
    lib = ModuleLibrary.from_timor_json(db)
    assert len(lib["knee"].joints) == 1 and lib["tube"].connector("distal") is not None
    assert Assembly.from_string(ARM, lib).dof == 4
    kit = ModuleSet.load(write_kit(tmp_path / "kit.toml", db, COUNTS, tools=True))
    assert Assembly.from_string(f"{ARM},pen", kit.library).dof == 4
    knee["joints"] = ["axis"]
    with pytest.raises(ModuleError, match=r"module 'knee' \(Knee joint\): field 'joints' holds "
                       "'axis'; accepted: JSON objects"):  # fmt: skip
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


def test_joint_type_aliases_of_timor(tmp_path: Path) -> None:
    # TimorJointType's aliases were refused ("field 'type' = 'revolute_active'")
    mods = primitive_modules()
    mods[1]["joints"][0]["type"] = "revolute_active"
    mods[3]["joints"][0]["type"] = "JointModelPZ"
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    assert (lib["knee"].joints[0].kind, lib["slide"].joints[0].kind) == ("revolute", "prismatic")
    mods[1]["joints"][0]["type"] = "fixed"
    with pytest.raises(ModuleError, match=r"joint 'axis': field 'type' = 'fixed'; accepted: "
                       r"revolute, prismatic \(and timor's aliases JointModelPZ, "):  # fmt: skip
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


ONE = "plinth,knee,nib"  # one arm joint and a rigid tool: nv = 1


def test_a_one_dof_arm_checks_synthesizes_and_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # pinocchio returns a one-column Jacobian as a (6,) vector: check and synthesize were an
    # internal error in the time scaling ((J.T @ F)[arm], IndexError), run in the CLIK.
    db = write_db(tmp_path / "modules.json", primitive_modules())
    kit = write_kit(tmp_path / "kit.toml", db, {"plinth": 1, "knee": 1, "tube": 1, "nib": 1})
    traj, toml = reach_task(tmp_path / "task", ONE.split(","), ModuleSet.load(kit).library,
                            [0.2], [0.6], post=1.5)  # fmt: skip
    task = ["--task", str(traj), "--task-config", str(toml)]
    assert main(["check", "--sequence", ONE, "--modules", str(kit), *task]) == 0
    out = capsys.readouterr().out
    assert f"{ONE}: feasible" in out and "time scaling and dynamics: ok" in out, out
    syn = tmp_path / "out"
    assert main(["synthesize", *task, "--modules", str(kit), "--out", str(syn), "--workers",
                 "1", "--closed-loop", "1", "--quiet"]) == 0  # fmt: skip
    doc = _strict(syn / "synthesis.json")
    assert doc["best"] == ONE and [r["assembly"] for r in doc["ranking"]] == [ONE]
    rows = {r["stage"]: r for r in doc["funnel"]}
    assert rows["closed loop"]["entered"] == rows["closed loop"]["survived"] == 1
    capsys.readouterr()
    assert main(["run", "--robot", str(syn / "best"), "--task", str(traj), "--scene",
                 str(traj.parent), "--out", str(tmp_path / "run")]) == 0  # fmt: skip
    assert "run ok" in capsys.readouterr().out
    run = _strict(tmp_path / "run" / "run.json")
    assert run["fault"] == "" and run["failure"] == "" and run["sequence"] == ONE
    assert run["tracking"]["position_error_mm"]["max"] < 1.0


def test_the_one_dof_controller_takes_its_jacobian_as_a_matrix(tmp_path: Path) -> None:
    """On the nv = 1 arm with a task wrench and the full pose tracked (so the fused tick
    applies): the fused tick equals the general path bit for bit (contact on every other
    tick: Jᵀ w in both), and the start-up planner's torque and the press blend's leverage
    take the (6, 1) Jacobian."""
    from reference_law import path_reference

    from flexauto.assembly.arm import ArmModel
    from flexauto.control import Controller, Gains
    from flexauto.control.branch_torque import torque_ratio
    from flexauto.control.press_blend import leverage

    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", primitive_modules()))
    arm = ArmModel.from_assembly(Assembly.from_names(ONE.split(","), lib))
    assert (arm.n, arm.nv) == (1, 1)
    t = np.arange(0.0, 1.0, 0.002)
    path = (0.2 + 0.6 * np.sin(0.5 * np.pi * t))[:, None]  # (T, 1)
    ref = path_reference(arm, t, path)
    wrench = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.2])
    fast = Controller(arm, ref, Gains(), wrench, free_tool_axis=False)
    general = Controller(arm, ref, Gains(), wrench, free_tool_axis=False)
    general._fused = general._fused_move = None
    assert fast._fused is not None
    rng, ran = np.random.default_rng(7), 0
    velocity = np.gradient(path, t, axis=0)
    for _ in range(60):
        k = int(rng.integers(0, len(ref) - 1))
        q0, qd0 = path[k] + 1e-5 * rng.normal(size=1), velocity[k] + 1e-4 * rng.normal(size=1)
        q, qd = q0 + 1e-2 * rng.normal(size=1), qd0 + 0.05 * rng.normal(size=1)
        for ctl in (fast, general):
            ctl.phase, ctl._phase_start, ctl._tick, ctl.ik_steps = 2, 0, k, 1
            ctl._track_q, ctl._track_qd = q0.tolist(), qd0.tolist()
        a, b = fast.step(q, qd), general.step(q, qd)
        ran += not fast.limited
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y), (k, a, b)
        assert np.isfinite(a.tau).all() and a.tau.shape == (1,)
    assert ran > 40, ran
    torque = torque_ratio(arm, ref, wrench)(path[10], velocity[10], np.zeros(1), 0)
    assert 0.0 < torque < np.inf
    lev = leverage(arm, path[::100])
    assert lev.shape == (len(path[::100]),) and np.isfinite(lev).all()
