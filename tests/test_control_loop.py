"""The run loop's log and timing (issue 13): ``TickLog`` writes each tick's command, true
state and observation into preallocated columns; they must equal the columns appended one by
one and stacked, as the loop once did (the reference kept here). ``run.json``'s
timing splits the whole call into set-up, loop and checks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.backends.base import JointState, Plant
from flexauto.control.controller import Command
from flexauto.control.loop import COMMANDED, LoopTime, TickLog, run_loop, tick_timing

_NAN3, _NAN4, _ZERO3 = np.full(3, np.nan), np.full(4, np.nan), np.zeros(3)


def _plain_columns(rows: list[tuple[Command, JointState, dict]]) -> dict[str, np.ndarray]:
    """The loop's columns appended key by key, tick by tick (the straightforward code)."""
    cols: dict[str, list] = {k: [] for k in ("t", "q", "qd", *COMMANDED, "force", "collisions",
                                             "tip_position", "tip_quaternion", "pulse",
                                             "object_pose")}  # fmt: skip
    for cmd, true, obs in rows:
        cols["t"].append(true.t)
        cols["q"].append(true.q)
        cols["qd"].append(true.qd)
        cols["tau"].append(cmd.tau)
        cols["q_d"].append(cmd.q_d)
        cols["qd_d"].append(cmd.qd_d)
        cols["phase"].append(cmd.phase)
        cols["ref_index"].append(cmd.ref_index)
        cols["force"].append(obs.get("force", 0.0))
        cols["collisions"].append(obs.get("collisions", 0))
        cols["tip_position"].append(obs.get("tcp_position", _NAN3))
        cols["tip_quaternion"].append(obs.get("tcp_quaternion", _NAN4))
        cols["pulse"].append(obs.get("pulse", _ZERO3))
        if "object_pose" in obs:
            cols["object_pose"].append(obs["object_pose"])
    return {k: np.array(v) for k, v in cols.items() if v}


def _rows(seed: int, n: int, observed: str) -> list[tuple[Command, JointState, dict]]:
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        cmd = Command(rng.normal(size=7), rng.normal(size=6), rng.normal(size=6),
                      rng.normal(size=6), int(rng.integers(0, 5)), k - 3, bool(k % 2))  # fmt: skip
        true = JointState(0.002 * k, rng.normal(size=7), rng.normal(size=7))
        obs: dict = {}
        if observed != "none":  # a CAN plant on hardware observes nothing
            obs = {"tcp_position": rng.normal(size=3), "tcp_quaternion": rng.normal(size=4),
                   "force": np.array(rng.normal()), "collisions": np.array(k % 3),
                   "pulse": rng.normal(size=3)}  # fmt: skip
        if observed == "object":
            obs["object_pose"] = rng.normal(size=7)
        rows.append((cmd, true, obs))
    return rows


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.sampled_from(["none", "sim", "object"]))
def test_log_columns_equal_the_plain_appends(seed: int, n: int, observed: str) -> None:
    rows = _rows(seed, n, observed)
    log = TickLog(n)
    for cmd, true, obs in rows:
        log.add(cmd, true, obs)
    got, want = log.arrays(), _plain_columns(rows)
    assert set(got) == set(want)
    for key, value in want.items():
        assert got[key].dtype == value.dtype, key
        assert got[key].shape == value.shape, key
        assert got[key].tobytes() == value.tobytes(), key  # bit for bit, NaN and -0.0 too


def test_empty_log_has_no_columns() -> None:
    assert TickLog(10).arrays() == {}
    assert repr(TickLog(10)) == "TickLog(0 rows, capacity 10)"


def test_timing_splits_the_whole_call() -> None:
    loop = LoopTime(wall=0.5, cpu=0.25, controller=np.full(100, 50e-6),
                     plant=np.full(99, 40e-6), periods=1000)  # fmt: skip
    t = tick_timing(loop, dt=0.002, setup_s=1.0, run_s=2.0)
    assert t["real_time_factor"] == pytest.approx(2.0 / 0.5)
    assert t["real_time_factor_cpu"] == pytest.approx(2.0 / 0.25)
    assert t["run_real_time_factor"] == pytest.approx(2.0 / 2.0)
    assert t["checks_s"] == pytest.approx(0.5)
    assert t["tick_us_median"] == pytest.approx(50.0)
    assert t["plant_us_median"] == pytest.approx(40.0)


def test_timing_without_a_completed_advance_has_no_plant_time() -> None:
    loop = LoopTime(0.01, 0.01, np.full(1, 50e-6), np.empty(0), 0)
    assert np.isnan(tick_timing(loop, 0.002, 0.1, 0.2)["plant_us_median"])


class _FaultyPlant(Plant):
    """Three good periods, then the drive faults in ``advance``."""

    def __init__(self) -> None:
        self.periods = 0

    def read(self) -> JointState:
        return JointState(0.002 * self.periods, np.zeros(2), np.zeros(2))

    def apply(self, tau: npt.ArrayLike) -> None:
        pass

    def advance(self) -> None:
        if self.periods == 3:
            raise RuntimeError("drive fault at period 3")
        self.periods += 1


def _controller() -> SimpleNamespace:
    def step(q: np.ndarray, qd: np.ndarray) -> Command:
        return Command(np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2), 2, 5, False)

    return SimpleNamespace(step=step, arm=SimpleNamespace(full_q=lambda q: q))


def test_loop_keeps_the_rows_before_a_fault() -> None:
    reference = type("Reference", (), {"dt": 0.002, "__len__": lambda self: 100})()
    columns, timed, error = run_loop(_FaultyPlant(), _controller(), reference,  # type: ignore[arg-type]
                                     settle=0.0, max_time=120.0)  # fmt: skip
    assert isinstance(error, RuntimeError)
    assert len(columns["t"]) == 4  # the fourth row was logged before its advance faulted
    assert timed.periods == 3 and timed.plant.size == 3 and timed.controller.size == 4
    assert np.array_equal(columns["force"], np.zeros(4))  # a plant that observes nothing
    assert columns["collisions"].dtype == np.int64 and "object_pose" not in columns
