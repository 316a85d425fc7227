"""Joint fields of a timor ``modules.json`` read as timor reads them, and the values timor
would take that describe no drive or no rigid placement refused, naming file, module, joint
and field (``tests/module_dbs.py``'s generated kit)."""

from __future__ import annotations

import dataclasses
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from module_dbs import primitive_modules, write_db

from flexauto.cli import main
from flexauto.errors import FlexautoWarning, ModuleError
from flexauto.geometry import SE3
from flexauto.modules.data import Joint
from flexauto.modules.library import ModuleLibrary


def _fields(joint: Joint) -> list[object]:
    """A joint's fields, poses as matrices (SE3 compares by identity)."""
    values = [getattr(joint, f.name) for f in dataclasses.fields(joint)]
    return [v.as_matrix().tolist() if isinstance(v, SE3) else v for v in values]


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


def test_a_key_timor_ignores_loads_with_one_warning_per_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # timor drops keys it does not know (vendor metadata such as 'description'): the file
    # loads as timor loads it, the same model as without them, and the keys are named once
    plain = ModuleLibrary.from_timor_json(write_db(tmp_path / "plain.json", primitive_modules()))
    mods = primitive_modules()
    for k, extra in enumerate(("description", "manufacturer", "serial", "note")):
        mods[1 + k % 3]["joints"][0][extra] = "PB-70 rev. 2"
    mods[2]["joints"][0]["limits"]["comment"] = "datasheet"
    db = write_db(tmp_path / "extra.json", mods)
    with pytest.warns(FlexautoWarning) as seen:
        lib = ModuleLibrary.from_timor_json(db)
    assert len(seen) == 1, [str(w.message) for w in seen]
    assert re.match(
        rf"{db}: 5 joint fields ignored as timor ignores them: module 'knee' \(Knee joint\), "
        r"joint 'axis': 'description'; .*; and 2 more$",
        str(seen[0].message),
    ), seen[0].message
    for name in ("knee", "swivel", "slide"):
        assert _fields(lib[name].joints[0]) == _fields(plain[name].joints[0])
    with warnings.catch_warnings(record=True) as again:  # a synthesis worker reads it too
        warnings.simplefilter("always")
        ModuleLibrary.from_timor_json(db)
    assert not again, [str(w.message) for w in again]  # (it said so in every worker)
    db = write_db(tmp_path / "cli.json", mods)  # (a file this process has not warned of)
    argv = ["assemble", "--module-db", str(db), "--sequence", "plinth,knee,nib"]
    assert main([*argv, "--out", str(tmp_path / "robot")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"flexauto assemble: warning: {db}: 5 joint"), err


@pytest.mark.parametrize(
    ("field", "scale", "ok"),
    [("poseChild", 1.02, False), ("poseParent", 0.9, False), ("poseChild", 1 + 3e-7, True)],
)
def test_a_joint_pose_that_is_not_rigid_is_refused(
    tmp_path: Path, field: str, scale: float, ok: bool
) -> None:
    # a scaled rotation was re-orthonormalised by the models: the tool pose moved silently;
    # a pose printed with 6 digits (off by ~6e-7) is the rotation it stands for
    mods = primitive_modules()
    joint = mods[1]["joints"][0]
    rotated = [[0.6, -0.8, 0.0, 0.0], [0.8, 0.6, 0.0, 0.0], [0.0, 0.0, 1.0, 0.05], [0, 0, 0, 1]]
    joint[field] = [[v * scale if c < 3 else v for c, v in enumerate(row)] if r < 3 else row
                    for r, row in enumerate(rotated)]  # fmt: skip
    db = write_db(tmp_path / "m.json", mods)
    if ok:
        R = ModuleLibrary.from_timor_json(db)["knee"].joints[0].pose_child.rotation
        np.testing.assert_allclose(R, np.array(rotated)[:3, :3], atol=1e-15)
        return
    needle = rf"joint 'axis': field '{field}' is no rigid transform \(.*off orthonormal by "
    with pytest.raises(ModuleError, match=needle + r".*; accepted: a rotation orthonormal within "
                       "0.001"):  # fmt: skip
        ModuleLibrary.from_timor_json(db)


def test_a_pose_printed_with_four_digits_loads_re_orthonormalised(tmp_path: Path) -> None:
    # cos 45 deg as 0.7071 is off orthonormal by ~2e-5: timor loads it; so do we, as the
    # nearest rotation (MuJoCo and pinocchio then use the same one), with a warning
    mods = primitive_modules()
    c = 0.7071
    mods[1]["joints"][0]["poseChild"] = [[c, -c, 0, 0], [c, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    db = write_db(tmp_path / "m.json", mods)
    with pytest.warns(FlexautoWarning, match=r"1 poses re-orthonormalised .*: module 'knee' "
                      r"\(Knee joint\), joint 'axis': 'poseChild' off by 1.9e-05"):  # fmt: skip
        R = ModuleLibrary.from_timor_json(db)["knee"].joints[0].pose_child.rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(R[0, 0], np.sqrt(0.5), atol=1e-15)


def test_a_connector_pose_whose_last_row_is_not_homogeneous_is_refused(tmp_path: Path) -> None:
    mods = primitive_modules()
    mods[4]["bodies"][0]["connectors"][1]["pose"][3] = [0.0, 0.0, 0.1, 1.0]  # the tube's out
    with pytest.raises(ModuleError, match=r"body 'tube', connector 'out': field 'pose' is no "
                       r"rigid transform \(.*last row \[0.0, 0.0, 0.1, 1.0\]"):  # fmt: skip
        ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))


@pytest.mark.parametrize(
    ("limit", "value", "field"),
    [("positionLower", 3.5, "limits.positionLower/positionUpper"),
     ("velocity", -1.0, "limits.velocity"), ("peakTorque", 0.0, "limits.peakTorque")],
)  # fmt: skip
def test_bad_limits_are_named_by_the_files_own_fields(
    tmp_path: Path, limit: str, value: float, field: str
) -> None:
    # named the fragment sidecar's fields ('range', 'peak_torque'), which a timor file lacks
    mods = primitive_modules()
    mods[1]["joints"][0]["limits"][limit] = value
    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "m.json", mods))
    with pytest.raises(ModuleError, match=rf"joint 'axis': field '{field}' = "):
        lib["knee"]
