"""Every injected fault ends in a safe stop, a message naming node and fault, exit code 4."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_can_twin import config, run_pd, twin_plant

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can import CanFault, Injection, ds402, make_can_plant, parse_injections
from flexauto.errors import BackendError

DOOR = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")
Q = ds402.State.QUICK_STOP_ACTIVE


@pytest.mark.parametrize(
    ("inject", "kind", "node", "words"),
    [
        ("fault:3@0.2s", "drive-fault", 3, "EMCY error code 0x2310"),
        ("emcy:8@0.2s", "emcy", 8, "EMCY error code 0x4310 (the drive reports an error)"),
        ("node-timeout:5@0.2s", "node-timeout", 5, "no transmit PDO for 11 consecutive"),
        ("node-timeout:4@0.2s", "heartbeat", 4, "no heartbeat for"),
        ("heartbeat:6@0.2s", "heartbeat", 6, "limit 3 x 50 ms"),
        ("drop:0.9", "missed-pdo", 0, "consecutive cycles (limit 10)"),
        ("error-burst@0.2s", "bus-error", 0, "error frames within 100 ms"),
        ("overrun@0.2s", "sync-overrun", 0, "after its deadline"),
        ("master-silent@0.2s", "master-silent", 0, "master-loss reaction"),
    ],
)
def test_injected_fault_stops_safely_with_exit_code_4(
    inject: str, kind: str, node: int, words: str, tmp_path: Path
) -> None:
    log = tmp_path / "log.npz"
    with make_can_plant(DOOR, config(), twin_plant=twin_plant(DOOR), inject=inject) as plant:
        with pytest.raises(CanFault) as err:
            run_pd(plant, DOOR, 1.5, log)
        twin = plant.twin
        assert twin is not None
        states = twin.states()
        true_qd = twin.plant.true_state().qd
    fault = err.value
    assert fault.exit_code == 4 and fault.kind == kind
    if node:
        assert fault.node == node and f"node {node}" in str(fault)
    assert words in str(fault)
    if kind != "master-silent":
        assert "quick stop on nodes [2, 3, 5, 6, 8, 9]" in str(fault)
    if kind != "missed-pdo":
        assert 0.2 <= fault.t < 0.5
    # every braked drive that still listens is in QUICK STOP ACTIVE (or FAULT: the faulted
    # one, and with a silent master every drive, by its heartbeat consumer)
    silent = {node} if "timeout" in inject or kind == "heartbeat" else set()
    for nid, state in states.items():
        if nid not in silent and kind != "missed-pdo":
            assert state in (Q, ds402.State.FAULT), (nid, state)
    if kind == "master-silent":
        assert set(states.values()) == {ds402.State.FAULT}  # each drive lost its master
    # the log goes on past the fault until every axis is at rest, within 0.3 s of the fault
    stop = fault.stop
    assert stop is not None and stop["at_rest"] and stop["time_to_rest_s"] <= 0.3
    assert np.max(np.abs(true_qd[:6])) < 0.01
    saved = np.load(log)
    after = saved["t"] >= fault.t
    assert after.sum() >= 5  # logged after the fault
    assert saved["t"][-1] <= fault.t + 0.3 + 0.05


def test_a_single_error_frame_is_counted_not_fatal() -> None:
    with make_can_plant(
        DOOR, config(), twin_plant=twin_plant(DOOR), inject="bus-error@0.1s"
    ) as plant:
        run_pd(plant, DOOR, 0.3)
        assert plant.info()["stats"]["error_frames"] == 1  # type: ignore[index]


def test_injection_texts() -> None:
    got = parse_injections("drop:0.01,fault:3@1.5s,node-timeout:5@2.0s,bus-error@1s")
    assert [str(i) for i in got] == [
        "drop:0.01",
        "fault:3@1.5s",
        "node-timeout:5@2s",
        "bus-error@1s",
    ]
    assert Injection.parse("overrun@0.5s") == Injection("overrun", 0, 0.5)
    for bad in ("drop:2", "fault@1s", "bus-error:3@1s", "melt:1@2s", "fault:3"):
        with pytest.raises(BackendError):
            Injection.parse(bad)


def test_drives_in_fault_at_power_on_are_reset_and_enabled() -> None:
    with make_can_plant(DOOR, config(), twin_plant=twin_plant(DOOR), inject="boot-fault") as p:
        assert p.twin is not None and p.twin.boot_fault
        assert set(p.twin.states().values()) == {ds402.State.OPERATION_ENABLED}
        run_pd(p, DOOR, 0.1)


def test_a_stopped_plant_keeps_reporting_its_fault() -> None:
    with make_can_plant(DOOR, config(), twin_plant=twin_plant(DOOR), inject="fault:2@0.01s") as p:
        with pytest.raises(CanFault) as first:
            run_pd(p, DOOR, 0.5)
        with pytest.raises(CanFault) as again:
            p.advance()
    assert again.value is first.value and first.value.kind == "drive-fault"


POWERBALL = Path(__file__).resolve().parents[1] / "configs" / "lwa4p_powerball.toml"


def _powerball() -> object:
    import uuid

    from flexauto.backends.can import CanConfig

    return CanConfig.load(POWERBALL).with_(channel=f"pbf-{uuid.uuid4().hex[:8]}")


def _hold_and_wave(plant: object, seconds: float) -> list[np.ndarray]:
    """Stream a slow wave as the joint reference (mode 7) and log the exact state."""
    q0 = plant.read().q.copy()  # type: ignore[attr-defined]
    log = []
    for k in range(round(seconds / 0.002)):
        ref = q0.copy()
        ref[:6] += 0.3 * np.sin(2.0 * k * 0.002)
        plant.follow_reference(ref)  # type: ignore[attr-defined]
        plant.apply(np.zeros_like(q0))  # type: ignore[attr-defined]
        plant.advance()  # type: ignore[attr-defined]
        log.append(plant.true_state().qd.copy())  # type: ignore[attr-defined]
    return log


@pytest.mark.parametrize(
    ("inject", "kind"),
    [
        ("node-timeout:5@0.3s", "node-timeout"),
        ("master-silent@0.3s", "master-silent"),
        ("heartbeat:7@0.3s", "heartbeat"),
        ("fault:4@0.3s", "drive-fault"),
    ],
)
def test_powerball_arm_comes_to_rest_after_each_fault(inject: str, kind: str) -> None:
    with make_can_plant(DOOR, _powerball(), twin_plant=twin_plant(DOOR), inject=inject) as plant:  # type: ignore[arg-type]
        with pytest.raises(CanFault) as err:
            _hold_and_wave(plant, 1.5)
        twin = plant.twin
        assert twin is not None
        qd = twin.plant.true_state().qd
        losses = dict(twin.comm_losses)
    fault = err.value
    assert fault.kind == kind and fault.exit_code == 4
    stop = fault.stop
    assert stop is not None and stop["at_rest"] and stop["time_to_rest_s"] <= 0.3
    assert np.max(np.abs(qd[:6])) < 0.01  # no axis moving
    if kind == "node-timeout":
        assert 5 in losses  # the node cut off the bus lost its master and faulted (0x1016)
    if kind == "master-silent":
        assert set(losses) == {3, 4, 5, 6, 7, 8}  # every drive reacted on its own
        assert max(losses.values()) - 0.3 <= 3 * 0.020 + 0.01  # consumer time 60 ms
