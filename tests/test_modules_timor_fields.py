"""Joint fields of a timor ``modules.json`` read as timor reads them, and the values timor
would take that describe no drive or no rigid placement refused, naming file, module, joint
and field (``tests/module_dbs.py``'s generated kit)."""

from __future__ import annotations

from pathlib import Path

import pytest
from module_dbs import primitive_modules, write_db

from flexauto.errors import ModuleError
from flexauto.modules.library import ModuleLibrary


@pytest.mark.parametrize("value", [0, -2.0, float("nan")])
def test_a_gear_ratio_that_is_no_drive_is_refused(tmp_path: Path, value: float) -> None:
    # gearRatio 0 was read as 1 (the rotor inertia reflected as motorInertia * 1): timor
    # takes the number as it is (w_in / w_out), and 0 describes no drive
    mods = primitive_modules()
    mods[1]["joints"][0].update(gearRatio=value, motorInertia=1e-4)  # the knee
    db = write_db(tmp_path / "m.json", mods)
    lib = ModuleLibrary.from_timor_json(db)
    needle = (
        rf"{tmp_path}/m.json: module 'knee \(Knee joint\)', joint 'axis': field 'gearRatio' = "
        r".*; accepted: a gear ratio > 0"
    )
    with pytest.raises(ModuleError, match=needle):
        lib["knee"]
    assert lib["swivel"].joints[0].gear_ratio == 1.0  # the rest of the kit is usable


def test_timors_other_spellings_of_a_joint_field_are_read(tmp_path: Path) -> None:
    # timor's Joint.from_json_data matches keys in any case, by its parameter names too, and
    # takes a drive field from the joint or its limits: these were silently not read
    mods = primitive_modules()
    joint = mods[1]["joints"][0]  # the knee
    del joint["gearRatio"], joint["motorInertia"]
    joint.update(gear_ratio=100.0, MotorInertia=2e-5)
    joint["limits"]["lower"] = joint["limits"].pop("positionLower")
    joint["velocity_limit"] = joint["limits"].pop("velocity")
    j = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))["knee"].joints[0]
    assert (j.gear_ratio, j.motor_inertia, j.lower, j.velocity) == (100.0, 2e-5, -2.6, 2.5)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ({"gearRatoi": 160.0}, r"unknown field 'gearRatoi' \(did you mean 'gearRatio'\?\); "
                               r"accepted: ID, acceleration, child, .*gearRatio"),
        ({"gear_ratio": 160.0}, r"fields 'gearRatio' and 'gear_ratio' both give 'gearRatio' "
                                r"\(timor would take one of them\); give it once"),
        ({"limits.velocty": 1.0}, r"unknown field 'limits.velocty' \(did you mean 'velocity'"),
        ({"limits.velocity_limit": 1.0}, r"fields 'limits.velocity' and "
                                         r"'limits.velocity_limit' both give 'velocity'"),
        ({"positionUpper": 1.0}, r"unknown field 'positionUpper' \(a position limit: timor "
                                 r"reads it inside 'limits' only\)"),
        ({"limits": [-1, 1]}, r"field 'limits' = \[-1, 1\]; accepted: a JSON object"),
    ],
)  # fmt: skip
def test_a_joint_field_timor_would_not_read_is_named(
    tmp_path: Path, edit: dict[str, object], needle: str
) -> None:
    # unknown keys were silently ignored: a vendor file's 'gearRatoi' left the gear at 1
    mods = primitive_modules()
    joint = mods[1]["joints"][0]
    for key, value in edit.items():
        if key.startswith("limits."):
            joint["limits"][key.removeprefix("limits.")] = value
        else:
            joint[key] = value
    prefix = r"m\.json: module 'knee' \(Knee joint\), joint 'axis': "
    with pytest.raises(ModuleError, match=prefix + needle):
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


@pytest.mark.parametrize(
    ("field", "scale", "ok"),
    [("poseChild", 1.02, False), ("poseParent", 0.9, False), ("poseChild", 1 + 3e-7, True)],
)
def test_a_joint_pose_that_is_not_rigid_is_refused(
    tmp_path: Path, field: str, scale: float, ok: bool
) -> None:
    # a scaled rotation was re-orthonormalised by the models: the tool pose moved silently;
    # a pose printed with 6 digits (off by ~1e-7) stays accepted
    mods = primitive_modules()
    joint = mods[1]["joints"][0]
    rotated = [[0.6, -0.8, 0.0, 0.0], [0.8, 0.6, 0.0, 0.0], [0.0, 0.0, 1.0, 0.05], [0, 0, 0, 1]]
    joint[field] = [[v * scale if c < 3 else v for c, v in enumerate(row)] if r < 3 else row
                    for r, row in enumerate(rotated)]  # fmt: skip
    db = write_db(tmp_path / "m.json", mods)
    if ok:
        assert ModuleLibrary.from_timor_json(db)["knee"].joints[0].pose_child.rotation[0, 0] > 0.6
        return
    needle = rf"joint 'axis': field '{field}' is no rigid transform \(.*off by .*\); accepted"
    with pytest.raises(ModuleError, match=needle):
        ModuleLibrary.from_timor_json(db)


def test_a_connector_pose_whose_last_row_is_not_homogeneous_is_refused(tmp_path: Path) -> None:
    mods = primitive_modules()
    mods[4]["bodies"][0]["connectors"][1]["pose"][3] = [0.0, 0.0, 0.1, 1.0]  # the tube's out
    with pytest.raises(ModuleError, match=r"body 'tube', connector 'out': field 'pose' is no "
                       r"rigid transform \(.*last row \[0.0, 0.0, 0.1, 1.0\]"):  # fmt: skip
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
