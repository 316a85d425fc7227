"""The CAN path end to end on the virtual bus: discovery, the twin, tracking vs MuJoCo."""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.backends.base import Plant
from flexauto.backends.can import AssemblyMismatch, CanConfig, ds402, make_can_plant
from flexauto.backends.mujoco_plant import MujocoPlant
from flexauto.backends.scene import SceneSetup, build_world
from flexauto.errors import BackendError
from flexauto.geometry import SE3

DOOR = "base,pb145,link350,pb145,link350,pb115,pen"
Q0 = np.array([0.0, 0.6, 0.0, 0.9, 0.0, 0.5, 0.0])


def config(**kw: object) -> CanConfig:
    """The twin config on a channel of its own (tests never share a virtual bus)."""
    base = CanConfig.load(Path(__file__).resolve().parents[1] / "configs" / "can_twin.toml")
    return base.with_(channel=f"test-{uuid.uuid4().hex[:8]}", **kw)


def q_start(assembly: Assembly) -> np.ndarray:
    q = Q0.copy()
    q[-1] = assembly.joints[-1].joint.upper  # the pen's slide at its rest
    return q


def run_pd(
    plant: Plant,
    assembly: Assembly,
    seconds: float,
    out: Path | None = None,
    base: SE3 | None = None,
) -> dict:
    """Gravity compensation + PD along a short joint trajectory; writes ``log.npz``."""
    robot = build_pinocchio(assembly, base)
    data = robot.data()
    active = np.array([not i.joint.passive for i in assembly.joints])
    kp, kd = 300.0, 30.0
    q0 = q_start(assembly)
    log: dict[str, list] = {"t": [], "q": [], "q_ref": [], "tau": []}
    n = round(seconds / plant.control_period)
    try:
        for k in range(n):
            s = plant.read()
            t = k * plant.control_period
            q_ref = q0 + 0.15 * np.sin(np.pi * t) * active
            qd_ref = 0.15 * np.pi * np.cos(np.pi * t) * active
            g = pin.computeGeneralizedGravity(robot.model, data, s.q)
            ff = g + robot.friction(qd_ref, smoothing=0.05)
            tau = (ff + kp * (q_ref - s.q) + kd * (qd_ref - s.qd)) * active
            plant.apply(tau)
            plant.advance()
            for key, v in (("t", t), ("q", s.q), ("q_ref", q_ref), ("tau", tau)):
                log[key].append(v)
    finally:
        if out is not None:
            np.savez(out, **{k: np.asarray(v) for k, v in log.items()})
    return log


def tracking_rms(path: Path) -> float:
    log = np.load(path)
    err = (log["q_ref"] - log["q"])[:, :6]
    return float(np.sqrt(np.mean(err**2)))


@pytest.fixture(scope="module")
def door() -> Assembly:
    return Assembly.from_string(DOOR)


def twin_plant(assembly: Assembly) -> MujocoPlant:
    return MujocoPlant(build_mjmodel(assembly), assembly, q0=q_start(assembly))


@pytest.mark.parametrize("scene", [None, "door"])
def test_lockstep_twin_tracks_like_the_mujoco_plant(
    door: Assembly, scene: str | None, tmp_path: Path
) -> None:
    setup = SceneSetup.load(scene)

    def world() -> MujocoPlant:
        return MujocoPlant(build_world(door, setup), door, q0=q_start(door))

    run_pd(world(), door, 2.0, tmp_path / "mujoco.npz", setup.base_pose)
    with make_can_plant(door, config(), twin_plant=world()) as plant:
        run_pd(plant, door, 2.0, tmp_path / "can.npz", setup.base_pose)
        stats = plant.info()["stats"]
    rms_mj, rms_can = tracking_rms(tmp_path / "mujoco.npz"), tracking_rms(tmp_path / "can.npz")
    print(f"tracking RMS: MuJoCo {rms_mj:.5f} rad, CAN twin {rms_can:.5f} rad")
    assert rms_mj < (0.02 if scene is None else 0.1)  # a link touches the door here
    assert rms_can <= 1.5 * rms_mj, (rms_can, rms_mj)
    assert stats["missed_pdos"] == 0  # type: ignore[index]


def test_one_percent_frame_loss_is_ridden_through(door: Assembly, tmp_path: Path) -> None:
    ref = twin_plant(door)
    run_pd(ref, door, 2.0, tmp_path / "mujoco.npz")
    with make_can_plant(door, config(), twin_plant=twin_plant(door), inject="drop:0.01") as plant:
        run_pd(plant, door, 2.0, tmp_path / "can.npz")
        assert plant.twin is not None and plant.twin.frames_dropped > 10
    assert tracking_rms(tmp_path / "can.npz") <= 1.5 * tracking_rms(tmp_path / "mujoco.npz")


def test_lockstep_is_deterministic(door: Assembly, tmp_path: Path) -> None:
    logs = []
    for name in ("a", "b"):
        with make_can_plant(door, config(), twin_plant=twin_plant(door), inject="drop:0.05") as p:
            run_pd(p, door, 0.4, tmp_path / f"{name}.npz")
        logs.append(np.load(tmp_path / f"{name}.npz")["q"])
    np.testing.assert_array_equal(logs[0], logs[1])


def test_discovery_returns_the_planned_assembly(door: Assembly) -> None:
    with make_can_plant(door, config(), enable=False) as plant:
        assert ",".join(name for name, _ in plant.discovered) == DOOR
        assert [ids for _, ids in plant.discovered][1] == (2, 3)  # pb145: two axes
        assert plant.identities[1].is_drive and not plant.identities[0].is_drive
        assert plant.twin is not None
        states = plant.twin.states()
        assert all(s is not ds402.State.OPERATION_ENABLED for s in states.values())


def test_swapped_modules_are_refused_with_both_sequences(door: Assembly) -> None:
    swapped = Assembly.from_string("base,pb115,link350,pb145,link350,pb145,pen")
    with pytest.raises(AssemblyMismatch) as err:
        make_can_plant(door, config(), twin_assembly=swapped)
    msg = str(err.value)
    assert DOOR in msg and swapped.sequence in msg
    assert "module 1: planned pb145, found pb115" in msg


def test_gripper_tool_node_carries_both_fingers_at_the_full_rate() -> None:
    grip = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,gripper")
    with pytest.raises(BackendError, match="torque_actual = false"):
        make_can_plant(grip, config())  # 8-byte arm PDOs + the tool node: 83.2 %
    with make_can_plant(grip, config(torque_actual=False)) as plant:
        assert plant.busload.bits_per_cycle == 55 + 6 * (95 + 115) + 2 * 115
        assert plant.busload.load < 0.8
        nodes = {n.node_id for n in plant.nodes}
        assert nodes == set(range(1, 11)) and plant.drives[-1].node_id == 10
        assert [n for n, _ in plant.discovered][-1] == "gripper"
        q0 = plant.read().q
        for _ in range(20):
            s = plant.read()
            tau = np.zeros(len(s.q))
            tau[6:] = [10.0, -10.0]  # open one finger, close the other
            plant.apply(tau)
            plant.advance()
        stats = plant.info()["stats"]
        q = plant.read().q
    assert stats["missed_pdos"] == 0  # type: ignore[index]
    assert q[6] > q0[6] + 1e-4 and q[7] <= q0[7] + 1e-6  # both fingers moved every cycle


def test_frames_that_do_not_fit_the_cycle_arrive_late(door: Assembly) -> None:
    from flexauto.backends.can import CanFault

    with make_can_plant(door, config(), twin_plant=twin_plant(door)) as plant:
        assert plant.twin is not None
        plant.twin.config = plant.twin.config.with_(bitrate=500_000)  # a slower real bus
        with pytest.raises(CanFault) as err:
            run_pd(plant, door, 0.5)
        assert plant.twin.frames_late > 0
    assert err.value.kind == "missed-pdo" and err.value.node in (2, 3, 5, 6, 8, 9)


def test_observe_forwards_the_twin_simulation(door: Assembly) -> None:
    with make_can_plant(door, config(), twin_plant=twin_plant(door)) as plant:
        obs = plant.observe()
    assert obs["tcp_position"].shape == (3,) and "force" in obs


def test_no_sdo_during_cyclic_operation(door: Assembly) -> None:
    with make_can_plant(door, config(), twin_plant=twin_plant(door)) as plant:
        run_pd(plant, door, 0.2)
        assert plant.twin is not None
        assert plant.twin.cycles == 100 and plant.twin.sdo_during_cyclic == 0
        assert plant.twin.remap_refusals == 0  # the master cleared sub-index 0 first


def test_twin_drive_refuses_remapping_without_clearing(door: Assembly) -> None:
    import canopen

    from flexauto.backends.can import make_twin
    from flexauto.backends.can.bus import FastNetwork
    from flexauto.backends.can.od import build_od

    cfg = config()
    twin = make_twin(door, cfg, twin_plant(door))
    twin.start_thread()
    net = FastNetwork()
    net.connect(interface="virtual", channel=cfg.channel)
    try:
        node = canopen.RemoteNode(2, build_od(twin.nodes[1].identity))
        net.add_node(node)
        with pytest.raises(canopen.SdoAbortedError):  # PDO still enabled
            node.sdo.download(0x1A00, 1, (0x60410010).to_bytes(4, "little"))
        node.sdo.download(0x1800, 1, (0x182 | 0x8000_0000).to_bytes(4, "little"))
        node.sdo.download(0x1A00, 0, b"\x01")
        with pytest.raises(canopen.SdoAbortedError):  # count not cleared
            node.sdo.download(0x1A00, 1, (0x60410010).to_bytes(4, "little"))
        node.sdo.download(0x1A00, 0, b"\x00")
        node.sdo.download(0x1A00, 1, (0x60410010).to_bytes(4, "little"))
        assert twin.remap_refusals == 2
    finally:
        net.disconnect()
        twin.close()
