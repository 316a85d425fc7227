"""Press-depth calibration: make the pressing force what the task asks for.

:func:`~flexauto.backends.press_depth` assumes a rigid surface. MuJoCo's contacts are soft:
at 20 N the pen tip sinks about 2 mm into the door, so the spring is compressed less and
pushes less (about 17.6 N). Before the run, one static hold in a private copy of the world
measures it: the arm is put at the IK solution of a mid-contact pose of the reference the run
tracks (for a ranked time law the ranked path's, whose orientation about the tool axis and
position can differ from the raw task's), with the slide compressed so that the tip just
touches; the IK is solved by continuation along that reference from the planned start, so on
the branch the run follows. The passivity-based law holds it for ``hold`` seconds, and the
force deficit divided by the spring rate is added to the depth.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions
from flexauto.control.clik import Clik
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.tracker import PassivityTracker
from flexauto.geometry import quat_to_matrix

__all__ = ["CONTINUATION_STEPS", "press_correction"]

CONTINUATION_STEPS = 40  # IK solves from the planned start to the held pose (at most)


def press_correction(
    world: mujoco.MjModel,
    assembly: Assembly,
    arm: ControlModel,
    gains: Gains,
    reference: TaskReference,
    depth: float,
    force: float,
    wrench_tcp: npt.ArrayLike,
    seed: npt.ArrayLike,
    hold: float = 0.4,
) -> tuple[float, float]:
    """Extra depth [m] that brings the held contact force to ``force`` [N].

    Args:
        world: The compiled world (not modified).
        assembly: The assembly.
        arm: The controller's model.
        gains: Controller gains.
        reference: What the run tracks: its poses, pressed ``depth`` into the surface where
            its ``contact`` signal is 1 (for a ranked time law the ranked path's poses).
        depth: The rigid-surface compression the reference presses with [m].
        force: Target pressing force [N].
        wrench_tcp: Expected tool wrench, tcp axes (fed forward as in the run).  # (6,)
        seed: Arm configuration near the task (the planned start) [rad].  # (n,)
        hold: Length of the static hold [s].

    Returns:
        ``(extra_depth, measured_force)``; ``(0, nan)`` when the tool has no spring, no
        reference pose is fully in contact or the IK on the way to that pose fails.
    """
    slide = [i for i in arm.passive if assembly.joints[i].joint.stiffness > 0]
    weight = reference.signals.get("contact", np.zeros(len(reference)))
    touching = np.flatnonzero(np.asarray(weight) >= 1.0)
    if not slide or touching.size == 0:
        return 0.0, float("nan")
    k = int(touching[touching.size // 2])
    P, Q = reference.p, reference.quat
    clik = Clik(arm, gains)
    # the IK branch the run follows: by continuation along the reference from the planned
    # start (one solve from the start can land on another branch of a redundant arm, one that
    # collides, and the hold then measures nothing)
    q = np.asarray(seed, dtype=float)
    for i in np.unique(np.linspace(0, k, min(k, CONTINUATION_STEPS) + 1).round().astype(int)):
        q, err = clik.pose_ik(q, P[i], Q[i], iterations=200)
        if err > 1e-5:
            return 0.0, float("nan")
    j = slide[0]
    info = assembly.joints[j].joint
    q0 = arm.full_q(q)
    q0[j] = info.upper - depth  # the tip just touches the surface
    R = quat_to_matrix(Q[k])
    measured = _held_force(world, assembly, arm, gains, q0, q, R, wrench_tcp, hold)
    return (force - measured) / info.stiffness, measured


def _held_force(
    world: mujoco.MjModel,
    assembly: Assembly,
    arm: ControlModel,
    gains: Gains,
    q0: np.ndarray,
    q: np.ndarray,
    R: np.ndarray,
    wrench_tcp: npt.ArrayLike,
    hold: float,
) -> float:
    """Mean contact force [N] over the second half of a static hold of ``hold`` [s]: the
    passivity-based law holds the arm at ``q`` (n,) [rad] from ``q0`` (nv,) in a private copy
    of ``world``, the expected wrench fed forward in the tcp orientation ``R`` (3, 3)."""
    plant = MujocoPlant(copy.deepcopy(world), assembly, PlantOptions(quantization=0.0), q0)
    tracker = PassivityTracker(arm, gains)
    w = np.asarray(wrench_tcp, dtype=float)
    wrench = np.concatenate([R @ w[:3], R @ w[3:]])
    zero = np.zeros(arm.n)
    ticks = max(2, round(hold / plant.control_period))
    forces = []
    with plant.running():
        for i in range(ticks):
            s = plant.read()
            tau = np.zeros(arm.nv)
            tau[arm.arm] = tracker(s.q, s.qd, q, zero, zero, wrench).tau
            plant.apply(tau)
            plant.advance()
            if i >= ticks // 2:
                forces.append(plant.contact_force())
    return float(np.mean(forces))
