"""An independent master, written only with canopen's own classes (``BaseNode402`` with the
vendor's DCF), against ``flexauto twin`` served in its own process on python-can's
``udp_multicast`` interface: NMT, heartbeat before any SYNC, SDO identity, PDO set-up, the
mode via 0x6502 / 0x6060 / 0x6061, enabling, a followed move, quick stop, fault and
``reset_from_fault``."""

from __future__ import annotations

import contextlib
import random
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import canopen
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
DOOR = "base,pb145,link350,pb145,link350,pb115,pen"
DEVICES = REPO / "configs" / "devices"

pytestmark = pytest.mark.slow


def _serve(config: str, channel: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-c", "from flexauto.cli import main; raise SystemExit(main())",
           "twin", "--config", str(REPO / "configs" / config), "--sequence", DOOR,
           "--interface", "udp_multicast", "--channel", channel]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()  # printed once it is serving
    assert "twin serving" in line and channel in line, line
    return proc


@pytest.fixture
def served(request: pytest.FixtureRequest) -> Iterator[tuple[canopen.Network, str]]:
    config = request.param
    channel = f"239.74.{random.randint(1, 250)}.{random.randint(1, 250)}"
    proc = _serve(config, channel)
    net = canopen.Network()
    net.connect(interface="udp_multicast", channel=channel, receive_own_messages=False)
    try:
        yield net, config
    finally:
        net.sync.stop()
        net.disconnect()
        proc.terminate()
        proc.wait(10)
        assert proc.returncode == 0  # SIGTERM ends it cleanly


def _within(seconds: float, cond: Callable[[], bool]) -> bool:
    """Poll ``cond`` until it holds or ``seconds`` passed (the host may be loaded)."""
    deadline = time.monotonic() + seconds
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _node(net: canopen.Network, node_id: int, dcf: str) -> canopen.BaseNode402:
    node = canopen.BaseNode402(node_id, str(DEVICES / dcf))
    net.add_node(node)
    node.sdo.RESPONSE_TIMEOUT = 1.0
    return node


def _exercise(net: canopen.Network, node: canopen.BaseNode402, mode: str, target: int) -> None:
    # heartbeat before any SYNC (the twin's own clock), then NMT and SDO
    node.nmt.wait_for_heartbeat(2.0)
    assert node.nmt.state == "PRE-OPERATIONAL"
    # the vendor its device file gives (Elmo's EDS: 0x9A), else the module data's (SCHUNK's
    # DCF leaves 0x1018 blank; pb145's sidecar says 0xF1E0)
    vendor = (
        0x9A if "Elmo" in str(node.object_dictionary.device_information.vendor_name) else 0xF1E0
    )
    assert node.sdo[0x1018][1].raw == vendor
    assert node.sdo[0x1000].raw & 0xFFFF == 0x0192  # CiA 402
    # PDOs: controlword + mode + setpoint in RPDO 1 (event driven), state in TPDO 1 (SYNC)
    node.rpdo.read()
    node.tpdo.read()
    setpoint = {"INTERPOLATED POSITION": (0x60C1, 1), "CYCLIC SYNCHRONOUS POSITION": (0x607A, 0),
                "CYCLIC SYNCHRONOUS TORQUE": (0x6071, 0)}[mode]  # fmt: skip
    rp = node.rpdo[1]
    rp.clear()
    rp.add_variable(0x6040)
    rp.add_variable(0x6060)
    sp = rp.add_variable(*setpoint) if setpoint[1] else rp.add_variable(setpoint[0])
    rp.trans_type = 255
    rp.enabled = True
    tp = node.tpdo[1]
    tp.clear()
    tp.add_variable(0x6041)
    tp.add_variable(0x6061)
    tp.add_variable(0x6064)
    tp.trans_type = 1
    tp.enabled = True
    node.pdo.save()
    node.setup_402_state_machine(read_pdos=False)
    node.nmt.state = "OPERATIONAL"
    net.sync.start(0.01)
    # udp_multicast echoes a bus's own frames, so canopen takes RPDO 1 for periodic: send it
    # periodically (every 10 ms), as a cyclic master does
    rp.start(0.01)
    time.sleep(0.1)
    position = node.tpdo[1][0x6064]
    start = position.raw
    sp.raw = start if setpoint != (0x6071, 0) else 0
    node.op_mode = mode
    assert node.op_mode == mode
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    # a commanded move, followed by the drive's own loop (torque: the axis moves)
    sp.raw = target if setpoint == (0x6071, 0) else start + target
    rp[0x6040].raw = 0x1F if mode == "INTERPOLATED POSITION" else 0x0F

    def done() -> bool:
        moved = position.raw - start
        if setpoint == (0x6071, 0):
            return abs(moved) > 100
        return abs(moved - target) < 0.05 * abs(target)

    assert _within(3.0, done), (position.raw - start, target)
    # quick stop
    node.state = "QUICK STOP ACTIVE"
    assert node.state == "QUICK STOP ACTIVE"
    # a fault (an unsupported mode written with the drive enabled is refused; the fault
    # comes from the drive losing its master's heartbeat: 0x1016 watches node 127)
    node.sdo[0x1016][1].raw = 127 << 16 | 50
    hb = net.send_periodic(0x77F, b"\x05", 0.02)
    time.sleep(0.2)
    hb.stop()
    assert _within(3.0, lambda: node.state == "FAULT")
    hb = net.send_periodic(0x77F, b"\x05", 0.02)  # the master is back: the cause is gone
    time.sleep(0.1)
    node.reset_from_fault()
    assert node.state == "OPERATION ENABLED"
    assert node.statusword & 0x08 == 0
    hb.stop()


@pytest.mark.parametrize("served", ["lwa4p_powerball.toml"], indirect=True)
def test_powerball_twin_answers_a_canopen_master_in_interpolated_position(served) -> None:  # type: ignore[no-untyped-def]
    net, _ = served
    node = _node(net, 3, "Schunk_0_63.dcf")
    assert not node.is_op_mode_supported("CYCLIC SYNCHRONOUS TORQUE")  # 0x6502 = 0x62
    _exercise(net, node, "INTERPOLATED POSITION", 20_000)  # 20 deg in 0.001 deg


@pytest.mark.parametrize("served", ["lwa4p_elmo.toml"], indirect=True)
def test_elmo_twin_answers_a_canopen_master_in_csp_and_cst(served) -> None:  # type: ignore[no-untyped-def]
    net, _ = served
    node = _node(net, 1, "Elmo.dcf")
    _exercise(net, node, "CYCLIC SYNCHRONOUS POSITION", 200_000)  # counts
    other = _node(net, 2, "Elmo.dcf")
    _exercise(net, other, "CYCLIC SYNCHRONOUS TORQUE", 100)  # per mille


@pytest.mark.parametrize("torque_actual", [False, True])
def test_real_drives_in_position_mode_give_applied_torques_only_through_0x6077(
    torque_actual: bool,
) -> None:
    """The master on a bus it has no twin of (``backend="can"``, as on real drives) in mode 7:
    without 0x6077 in the transmit PDOs the torque the drives apply is not known and the
    plant says so; with it, every cycle's torque actual is recorded once each drive has sent
    its first TPDO."""
    from flexauto.assembly.assembly import Assembly
    from flexauto.backends.can import CanConfig, CanFault, make_can_plant

    channel = f"239.74.{random.randint(1, 250)}.{random.randint(1, 250)}"
    proc = _serve("lwa4p_powerball.toml", channel)
    cfg = CanConfig.load(REPO / "configs" / "lwa4p_powerball.toml").with_(
        interface="udp_multicast", channel=channel, torque_actual=torque_actual
    )
    try:
        plant = make_can_plant(Assembly.from_string(DOOR), cfg, backend="can", hardware=True)
        try:
            assert plant.position_mode and plant.twin is None
            cycles = 0
            with contextlib.suppress(CanFault):  # a loaded host may miss a deadline
                for _ in range(50):
                    plant.advance()
                    cycles += 1
            applied = plant.drive_torque(cycles)
        finally:
            plant.close()
    finally:
        proc.terminate()
        proc.wait(10)
    assert applied is not None
    if torque_actual:
        assert plant.torque_unjudged == "" and applied.source.startswith("0x6077")
        assert applied.tau is not None and applied.tau.shape == (cycles, 7) and cycles > 0
        # a drive's torque is unknown (nan) until its first TPDO has arrived (over UDP the
        # first cycle's may come after the master reads it); from then on every cycle has it
        known = np.isfinite(applied.tau[:, :6]).all(axis=1)  # (cycles,)
        first = int(np.argmax(known))
        assert known[first] and first < 5, applied.tau[:6]
        assert known[first:].all() and applied.resolution[:6].min() > 0
    else:
        assert applied.tau is None and "do not map 0x6077 torque actual" in applied.source
        assert applied.source == plant.torque_unjudged
