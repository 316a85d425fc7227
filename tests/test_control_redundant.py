"""A redundant arm's tracking tick: the fused fast path (flexauto/control/fused_tick.py) is
eq. (1) with its null-space damping, the general path's law, so the run keeps to the
self-motion the ranked joint path has instead of drifting along it."""

from __future__ import annotations

import numpy as np
from reference_law import path_reference

from flexauto.assembly.assembly import Assembly
from flexauto.backends import SceneSetup
from flexauto.control import Controller, ControlModel, Gains
from flexauto.modules.sets import ModuleSet

SEQ = "1,21,4,22,5,23,6,29,15,7,101,pen"  # IMPROV: 8 arm joints (the door's best of 60 s)
START = np.array([-1.258, 1.562, 1.051, -1.208, 1.436, -2.740, -1.868, 0.360])  # its start


def test_the_fused_tick_keeps_the_null_space_damping_on_a_redundant_arm() -> None:
    """An 8-joint arm on a 6-DOF task (J is 6 x 8): tracking ticks from random CLIK states
    near a smooth reference, random measurements, contact on every other tick: the command
    and next CLIK state of the controller as built equal the general path's bit for bit.
    The fused tick dropped ``-kappa (I - J+ J) q̇_d``; on the door best run with the fused
    tick, the arm strayed 19.9 deg from the ranked joint path, 1.3 deg on the general path
    (tools/measure_ranked_path.py)."""
    scene = SceneSetup.load("door")
    library = ModuleSet.load("improv_kit", ee="pen").library
    arm = ControlModel.from_assembly(Assembly.from_string(SEQ, library), scene.base_pose)
    assert arm.n == 8
    t = np.arange(0.0, 2.0, 0.002)
    swing = np.sin(0.5 * np.pi * t)
    path = START + np.outer(swing, [0.2, -0.15, 0.2, 0.25, -0.2, 0.1, 0.3, -0.2])  # (T, 8)
    ref = path_reference(arm, t, path)
    built = Controller(arm, ref, Gains(), scene.wrench)
    general = Controller(arm, ref, Gains(), scene.wrench)
    general._fused = general._fused_move = None
    rng = np.random.default_rng(5)
    velocity = np.gradient(path, t, axis=0)
    self_motion = 0
    for _ in range(200):
        k = int(rng.integers(0, len(ref) - 1))
        q0 = path[k] + 1e-5 * rng.normal(size=8)
        qd0 = velocity[k] + 0.05 * rng.normal(size=8)  # with a null-space part to damp
        q = arm.full_q(q0 + 1e-2 * rng.normal(size=8))
        qd = np.append(qd0 + 0.05 * rng.normal(size=8), np.zeros(arm.nv - 8))
        for ctl in (built, general):
            ctl.phase, ctl._phase_start, ctl._tick, ctl.ik_steps = 2, 0, k, 1
            ctl._track_q, ctl._track_qd = q0.tolist(), qd0.tolist()
        a, b = built.step(q, qd), general.step(q, qd)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y), (k, a, b)
        assert built._track_q == general._track_q and built._track_qd == general._track_qd
        self_motion += not general.limited
    assert self_motion > 150
