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
