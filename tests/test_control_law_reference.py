"""The optimised controller equals the straightforward reference law (tests/reference_law.py)
to 1e-12 over a recorded closed-loop door run: every phase (start-up IK, point-to-point,
tracking with contact feedforward, hold) and both CLIK branches (pseudo-inverse and damped)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from reference_law import ReferenceClik, ReferenceController, path_reference

from flexauto.assembly.assembly import Assembly
from flexauto.backends import MujocoPlant, PlantOptions, SceneSetup, build_world, plan_contact
from flexauto.control import Clik, ClikState, Controller, ControlModel, Gains, TaskReference
from flexauto.control.reference import load_traj
from flexauto.geometry import matrix_to_quat

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"
SEED = np.array([0.0, 0.6, -1.2, 0.0, -0.9, 0.0])  # a start near the door's first pose


@pytest.fixture(scope="module")
def door_run() -> dict[str, np.ndarray]:
    """A recorded closed-loop door run: the measurements, the library's torques, those of the
    same controller on its general path only (no fused tracking tick) and the reference law's
    torques on the same measurements, tick by tick; and on which ticks the fused tick ran."""
    assembly = Assembly.from_string(SEQ)
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene)
    data = load_traj(FIX / "door_traj.npz")
    contact = plan_contact(world, data["position"], data["quaternion"], 0.01)
    # 0.75 of the 1.5 x re-timing run_task uses: a faster task, nearer the limits
    ref = TaskReference.from_arrays(
        data["t"] * 1.2, contact.position, data["quaternion"], 0.002, {"contact": contact.weight}
    )
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    ctl = Controller(arm, ref, Gains(), scene.wrench, ik_seed=SEED)
    general = Controller(arm, ref, Gains(), scene.wrench, ik_seed=SEED)
    general._fused = general._fused_move = None
    fused, move, ran, moved = ctl._fused, ctl._fused_move, [], []
    assert fused is not None and move is not None  # a 6-DOF task, the arm's joints first

    def counted(*args):  # type: ignore[no-untyped-def]
        out = fused(*args)
        ran[-1] = out is not None
        return out

    def counted_move(*args):  # type: ignore[no-untyped-def]
        out = move(*args)
        moved[-1] = out is not None
        return out

    ctl._fused, ctl._fused_move = counted, counted_move
    law = ReferenceController(arm, ref, Gains(), scene.wrench, SEED)
    plant = MujocoPlant(world, assembly, PlantOptions())
    qs, taus, general_taus, ref_taus, phases, commands, limited = [], [], [], [], [], [], []
    while True:
        s = plant.read()
        ran.append(False)
        moved.append(False)
        cmd = ctl.step(s.q, s.qd)
        commands.append((cmd, general.step(s.q, s.qd)))
        qs.append(np.concatenate([s.q, s.qd]))
        taus.append(cmd.tau)
        general_taus.append(commands[-1][1].tau)
        ref_taus.append(law.step(np.array(s.q), np.array(s.qd)))
        phases.append(cmd.phase)
        limited.append(ctl.limited)
        plant.apply(cmd.tau)
        plant.advance()
        if cmd.ref_index >= len(ref) + 50:
            break
    return {
        "x": np.array(qs),
        "tau": np.array(taus),
        "tau_ref": np.array(ref_taus),
        "tau_general": np.array(general_taus),
        "phase": np.array(phases),
        "fused": np.array(ran),
        "moved": np.array(moved),
        "limited": np.array(limited),
        "commands": commands,  # type: ignore[dict-item]
    }


def test_torques_equal_the_reference_law_over_a_recorded_run(door_run) -> None:
    tau, tau_ref = door_run["tau"], door_run["tau_ref"]
    assert set(np.unique(door_run["phase"])) == {0, 1, 2, 3}  # every phase ran
    assert np.abs(tau).max() > 1.0  # a real run, not all zeros
    np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(door_run["tau_general"], tau_ref, rtol=0, atol=1e-12)


def test_the_fused_tracking_tick_is_the_general_path_bit_for_bit(door_run) -> None:
    """Every field of every command equals the general path's exactly. The fused tick ran on
    every tracking tick but those where a speed or position limit clipped the CLIK step
    (this faster run has some: there it hands the tick back to the general path), and the
    fused move on every start-up move tick but the last."""
    fused, limited, moved = door_run["fused"], door_run["limited"], door_run["moved"]
    tracking = np.array([cmd.ref_index >= 0 for cmd, _ in door_run["commands"]])
    assert not fused[~tracking].any()
    assert np.array_equal(fused[tracking], ~limited[tracking])
    assert fused.sum() > 1000 and limited[tracking].sum() > 10  # both paths ran
    p2p = door_run["phase"] == 1
    assert not moved[~p2p].any() and moved.sum() == p2p.sum() - 1 > 500
    for (cmd, general), ran in zip(door_run["commands"], fused, strict=True):
        for a, b in zip(cmd, general, strict=True):
            assert np.array_equal(a, b), (ran, cmd, general)


def test_the_clik_equals_the_reference_in_both_inverse_branches() -> None:
    """Near a singularity (wrist aligned) the damped branch, elsewhere the pseudo-inverse."""
    arm = ControlModel.from_assembly(Assembly.from_string(SEQ))
    clik, ref = Clik(arm, Gains()), ReferenceClik(arm, Gains())
    rng = np.random.default_rng(3)
    branches = set()
    for k in range(60):
        q = rng.uniform(-1.0, 1.0, 6)
        if k % 2:
            q[4] = 1e-3 * rng.normal()  # wrist nearly singular
        qd = rng.normal(size=6)
        target = arm.tcp_pose(q + 0.05 * rng.normal(size=6))
        quat = matrix_to_quat(target.rotation)
        v, a, w, wd = (rng.normal(size=3) for _ in range(4))
        new = clik.step(ClikState(q, qd, np.zeros(6)), 0.002, target.translation, v, a, quat, w, wd)
        q1, qd1, qdd1, smin = ref.step(q, qd, 0.002, target.translation, v, a, quat, w, wd)
        branches.add(smin < Gains().dls_sigma)
        np.testing.assert_allclose(new.q, q1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(new.qd, qd1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(new.qdd, qdd1, rtol=0, atol=1e-9)  # (qd1 - qd) / dt
        assert new.sigma_min == pytest.approx(smin, abs=1e-12)
    assert branches == {True, False}


def test_the_fused_tick_equals_the_general_path_on_random_states() -> None:
    """Tracking ticks from random CLIK states near a smooth reference whose wrist passes
    through alignment (so both the pseudo-inverse and the damped branch run), random
    measurements, contact on every other tick: the fused tick's command and next CLIK state
    equal the general path's bit for bit."""
    scene = SceneSetup.load("door")
    arm = ControlModel.from_assembly(Assembly.from_string(SEQ), scene.base_pose)
    t = np.arange(0.0, 2.0, 0.002)
    path = SEED + np.outer(np.sin(0.5 * np.pi * t), [0.3, -0.2, 0.25, 0.4, 0.0, 0.5])  # (T, 6)
    path[:, 4] = 0.05 * np.cos(0.5 * np.pi * t)  # the wrist aligns around t = 1 s
    ref = path_reference(arm, t, path)
    fast = Controller(arm, ref, Gains(), scene.wrench)
    general = Controller(arm, ref, Gains(), scene.wrench)
    general._fused = general._fused_move = None
    rng = np.random.default_rng(5)
    branches, ran = set(), 0
    velocity = np.gradient(path, t, axis=0)
    for _ in range(300):
        k = int(rng.integers(0, len(ref) - 1))
        q0 = path[k] + 1e-5 * rng.normal(size=6)
        qd0 = velocity[k] + 1e-4 * rng.normal(size=6)
        q = arm.full_q(q0 + 1e-2 * rng.normal(size=6))
        qd = np.append(qd0 + 0.05 * rng.normal(size=6), 0.0)
        for ctl in (fast, general):
            ctl.phase, ctl._phase_start, ctl._tick, ctl.ik_steps = 2, 0, k, 1
            ctl._track_q, ctl._track_qd = q0.tolist(), qd0.tolist()
        a, b = fast.step(q, qd), general.step(q, qd)
        if not fast.limited:  # (a clipped step ran the general path in both)
            ran += 1
            branches.add(fast.sigma_min < Gains().dls_sigma)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y), (k, a, b)
        assert fast._track_q == general._track_q and fast._track_qd == general._track_qd
        assert fast.sigma_min == general.sigma_min
    assert branches == {True, False} and ran > 250, (branches, ran)
