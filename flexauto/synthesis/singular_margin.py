"""How near a pressing joint path passes to a singularity of the controller's Jacobian.

The run's CLIK (:mod:`flexauto.control.clik`) inverts the tcp Jacobian ``J`` (world-aligned,
arm columns; its angular rows projected normal to the tool axis when an arm of fewer than 6
joints leaves the tool-axis rotation free, as the CLIK does) and damps the inverse where its
smallest singular value ``σ_min`` falls below ``Gains.dls_sigma`` (``σ_0``, 0.02). The time
scaling ranks the joint path the kinematic stage found, but the run presses on a reference
moved deeper along the tool axis by the press calibration (the twin's soft contact gives
~2.4 mm at 20 N: :mod:`flexauto.control.calibrate`), so its flange path is millimetres off the
ranked one. Where the ranked path passes that near a singularity, those millimetres change
the joint motion itself: on ``flexauto validate --scene door --seed 0`` context 3 (the paper
arm's wrist, ``m5_j1`` nearly parallel to ``m7_j2``) the ranked path passes at
``σ_min = 0.0070`` and needs 0.61 of ``m5_j1``'s velocity limit, while the exact IK of the
calibrated reference needs 1.35 (a wrist turn of 0.5 rad, ``m7_j2`` swinging with it) and the
CLIK's damped inverse 2.0: the guarded run clips both joints at their limits for ~0.4 s and
presses 2.08 mm RMS against the 1 mm bar, while ``check`` passed. No time law of about the
ranked duration is pressed within the bar: the ranked law stretched uniformly x1.25 / x1.5
/ x2 presses 1.43 / 1.20 / 1.00 mm, and slowing only the damped part (velocity limits
scaled by ``σ_min / σ_0`` there) 3.00 mm (the CLIK then creeps nearer the singularity).

So the time scaling refuses a path that presses where ``σ_min < SINGULAR_FLOOR``
(:func:`singular_failure`), half the controller's damping threshold: there the damped
least squares has reached 3/4 of its largest damping ``λ_max²`` and follows about 5 % of the
motion along the weakest direction. The factor 1/2 is placed by measurement, not derived:
the demo door best on 48 validate contexts (seeds 0-7, 6 each; 43 pass check's other stages)
presses 0.20-0.39 mm RMS where its ranked path keeps ``σ_min >= 0.0127`` (36 contexts),
0.43 / 0.65 mm at 0.0110 / 0.0117, 0.73 / 0.86 mm at 0.0095 / 0.0089, and 1.40-2.08 mm
(failing the 1 mm bar) at 0.0070-0.0077 (3): the floor refuses those 3 and the 2 that press
at 73-86 % of the bar; the lead's seeds 11-13 add three refusals at 0.0032-0.0055, two of
which fail on the task's own timing too. Pressing is where the task's wrench acts with a force
along the tool axis (:func:`~flexauto.synthesis.candidate.task_press_force`); transits and
placements keep their wider path bars and are not judged.

The millimetres come from the twin: a stiffer pen-tip contact (``solref 0.005``: 0.29 mm
give) makes every one of those contexts press within the bar on its ranked law, but then the
generated wipe world, pressing at the pen's 10 N preload, holds its force band on only 87-88 %
of the ticks (README, "Pressing near a singularity"), so the contact stays and this floor
guards the ranking.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from flexauto.control.gains import Gains
from flexauto.synthesis.candidate import CandidateArm, task_press_force
from flexauto.synthesis.task import SynthesisTask

__all__ = ["SINGULAR_FLOOR", "controller_sigma", "pressing_sigma", "singular_failure"]

SINGULAR_FLOOR = 0.5 * Gains().dls_sigma
"""Smallest ``σ_min`` of the controller's tcp Jacobian a pressing path may pass at (0.01)."""


def controller_sigma(arm: CandidateArm, q: np.ndarray) -> np.ndarray:
    """The smallest singular value of the tcp Jacobian the CLIK inverts at each full
    configuration ``q`` (N, nq): world-aligned, the arm's columns, the angular rows projected
    normal to the tool axis where an arm of fewer than 6 joints leaves it free (the tool joints
    as given: the CLIK's own model has the pen extended, the ranked path pressed 10 mm, which
    moves ``σ_min`` by less than 1e-4 on the door paths). # (N,)"""
    r = arm.robot
    model, data = r.model, r.data()
    free = arm.n < 6  # the CLIK's default (Clik(free_tool_axis=None))
    jac = np.empty((len(q), 5 if free else 6, arm.n))
    for i, qi in enumerate(q):
        J = pin.computeFrameJacobian(model, data, qi, r.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
        J = J.reshape(6, -1)[:, arm.arm]  # (6, n); pinocchio gives (6,) when nv = 1
        if free:
            z = data.oMf[r.tcp_frame].rotation[:, 2]
            basis = np.linalg.svd(np.eye(3) - np.outer(z, z))[0][:, :2]  # (3, 2)
            J = np.vstack([J[:3], basis.T @ J[3:]])  # (5, n)
        jac[i] = J
    return np.linalg.svd(jac, compute_uv=False)[:, -1]  # one batched LAPACK call


def pressing_sigma(
    arm: CandidateArm, task: SynthesisTask, traj: dict[str, np.ndarray]
) -> tuple[float, float] | None:
    """The smallest controller ``σ_min`` (:func:`controller_sigma`) over the samples of the
    time-scaled ``traj`` where the tool presses, and its time [s]; None where it never
    presses (no wrench force along the tool axis, or none of the samples)."""
    if task_press_force(task) <= 0.0:
        return None
    pressing = np.asarray(task.wrench_active, dtype=bool)[np.asarray(traj["step"], dtype=int)]
    if not pressing.any():
        return None
    sigma = controller_sigma(arm, np.asarray(traj["q"])[pressing])
    k = int(np.argmin(sigma))
    return float(sigma[k]), float(np.asarray(traj["t"])[pressing][k])


def singular_failure(sigma: tuple[float, float] | None) -> str:
    """Why a path pressing at ``sigma`` (:func:`pressing_sigma`) is refused ("" when not)."""
    if sigma is None or sigma[0] >= SINGULAR_FLOOR:
        return ""
    return (
        f"presses near a singularity: the controller's tcp Jacobian has sigma_min "
        f"{sigma[0]:.4f} at t={sigma[1]:.3f} s (< {SINGULAR_FLOOR:g}, half the damping "
        f"threshold dls_sigma {Gains().dls_sigma:g}): the run's press calibration moves the "
        "flange millimetres off this path, which changes the joint motion there (a wrist "
        "turn beyond the velocity limits)"
    )
