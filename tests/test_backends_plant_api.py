"""Any :class:`Plant` runs the same controller and task code (the CAN backend's contract)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import JointState, MujocoPlant, Plant, PlantOptions
from flexauto.control import RunOptions, run_task

FIX = Path(__file__).parent / "fixtures" / "control"


class MinimalPlant(Plant):
    """Only the four abstract methods, over a hidden MuJoCo plant (as a CAN plant would be)."""

    def __init__(self, world, assembly, options: PlantOptions, q0) -> None:  # type: ignore[no-untyped-def]
        self._inner = MujocoPlant(world, assembly, options, q0)
        self.joint_names = self._inner.joint_names
        self.control_period = self._inner.control_period
        self.closed = False

    def read(self) -> JointState:
        return self._inner.read()

    def apply(self, tau: npt.ArrayLike) -> None:
        self._inner.apply(tau)

    def advance(self) -> None:
        self._inner.advance()

    def close(self) -> None:
        self.closed = True


@pytest.mark.slow
def test_run_task_on_a_minimal_plant() -> None:
    made: list[MinimalPlant] = []

    def factory(world, assembly, options, q0):  # type: ignore[no-untyped-def]
        made.append(MinimalPlant(world, assembly, options, q0))
        return made[-1]

    result = run_task(
        Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen"),
        FIX / "door_traj.npz",
        scene="door",
        options=RunOptions(plant_factory=factory),
    )
    assert made and made[0].closed
    assert result.metrics["tracking"]["position_error_mm"]["rms"] < 1.0
    assert np.all(result.log["force"] == 0.0)  # a plant without observe() reports no force
