"""run_task's set-up refusals: a pressing force the tool's spring cannot give names where the
force came from (``--press-force`` or the scene's ``task.wrench[2]``): a BackendError, as
backends.contact.press_depth raises it."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.control.reference import load_traj
from flexauto.control.run import RunOptions, run_task
from flexauto.errors import BackendError

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"  # the pen's spring gives 10..30 N
SPRING = r"tool 'pen': 5 N needs -5\.0 mm of compression; its spring gives 10\.\.30 N"


def test_a_press_force_the_spring_cannot_give_names_the_option() -> None:
    traj = load_traj(FIX / "door_traj.npz")
    with pytest.raises(BackendError, match=rf"^--press-force = 5 N: {SPRING}$"):
        run_task(Assembly.from_string(SEQ), traj, "door", RunOptions(press_force=5.0))


def test_a_task_wrench_the_spring_cannot_give_names_the_task_file(door_with) -> None:
    """(test_world_chain checks only the exit code of this case.)"""
    folder = door_with("wrench = [0.0, 0.0, 20.0,", "wrench = [0.0, 0.0, 5.0,")
    traj = load_traj(FIX / "door_traj.npz")
    with pytest.raises(BackendError, match=rf"task\.toml: task\.wrench\[2\] = 5 N: {SPRING}$"):
        run_task(Assembly.from_string(SEQ), traj, folder)
