"""Dynamic feasibility in MuJoCo: the time-scaled trajectory replayed with ``mj_inverse``.

The candidate's MJCF, placed in the scene, is set to ``(q, q̇, q̈)`` of every sample and
``mj_inverse`` gives the generalised forces (mass matrix with rotor armature, bias forces,
joint damping and springs — the pen's spring included). The contact with the workpiece is
the task wrench: the tool pushes on the workpiece with ``F`` (the pen's 20 N), so the joints
must also supply ``Jᵀ F`` (MuJoCo's tcp Jacobian). MuJoCo's soft contacts and its frictionloss
constraint are switched off for the inverse (their forces would depend on penetration and on
the constraint solver); the Coulomb friction ``τ_c sign(q̇)`` is added instead. The resulting
actuator torques must stay within every actuator's ``ctrlrange``.

A joint that moves no mass (every body beyond it massless, no rotor inertia: a timor database
may give bodies no mass) leaves the mass matrix singular: MuJoCo warns at every step and the
controller cannot be designed. Such a candidate is eliminated here first, naming the joint
(:func:`massless_joint`).
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.synthesis.candidate import Candidate, Elimination, StageOutcome
from flexauto.synthesis.collision import SceneModel
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import moving_sign

__all__ = ["MIN_JOINT_INERTIA", "DynamicReplayStage", "massless_joint", "mujoco_torques"]

MIN_JOINT_INERTIA = 1e-12  # [kg m^2] or [kg]: a joint moving less moves nothing


def massless_joint(sm: SceneModel) -> str:
    """Empty if every robot joint moves some inertia, else which does not (MuJoCo's diagonal
    of the mass matrix at ``qpos0``, ``dof_M0``: the inertia beyond the joint about or along
    its axis plus the rotor's, positive for any body with mass and inertia)."""
    m = sm.model
    for k in sm.dof:
        if m.dof_M0[k] <= MIN_JOINT_INERTIA:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.dof_jntid[k]))
            return (
                f"joint {name} moves no mass: every body beyond it is massless and its drive "
                f"has no rotor inertia (mass matrix diagonal {m.dof_M0[k]:.3g}); the module "
                "data must give the bodies a joint moves a mass and inertia"
            )
    return ""


def mujoco_torques(
    sm: SceneModel, task: SynthesisTask, traj: dict[str, np.ndarray], coulomb: np.ndarray
) -> np.ndarray:
    """Generalised forces of the robot joints along ``traj``, from ``mj_inverse``.

    Args:
        sm: The candidate in its scene.
        task: The task (for the wrench at each sample's step).
        traj: ``q, qd, qdd`` (robot joints, model order) and ``step`` per sample.
        coulomb: Coulomb friction per robot joint [N m] / [N].  # (nq_robot,)

    Returns:
        Forces the joints must provide [N m] / [N].  # (N, nq_robot)
    """
    m = sm.model
    saved = m.opt.disableflags
    m.opt.disableflags = (
        saved
        | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        | int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    )
    try:
        d = mujoco.MjData(m)
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        q, qd, qdd = traj["q"], traj["qd"], traj["qdd"]
        out = np.empty_like(q)
        for i in range(q.shape[0]):
            d.qpos[sm.qpos] = q[i]
            d.qvel[sm.dof] = qd[i]
            mujoco.mj_forward(m, d)  # positions, velocities, passive forces
            d.qacc[:] = 0.0
            d.qacc[sm.dof] = qdd[i]  # after mj_forward, which overwrites qacc
            mujoco.mj_inverse(m, d)
            mujoco.mj_jacSite(m, d, jacp, jacr, site)
            F = task.world_wrench(int(traj["step"][i]), d.site_xmat[site].reshape(3, 3))
            tau = d.qfrc_inverse + jacp.T @ F[:3] + jacr.T @ F[3:]
            out[i] = tau[sm.dof] + coulomb * moving_sign(qd[i])
        return out
    finally:
        m.opt.disableflags = saved


def actuator_violation(sm: SceneModel, tau: np.ndarray, traj: dict[str, np.ndarray]) -> str:
    """Empty if every actuator's torque stays in its ``ctrlrange``, else the worst one.

    An actuator without a ``ctrlrange`` (``ctrllimited`` off: module data with an infinite
    peak torque, e.g. timor's prismatic ``J1``) has no limit to exceed."""
    m = sm.model
    dof_index = {int(a): k for k, a in enumerate(sm.dof)}
    worst, why = 1.0 + 1e-6, ""
    for a in range(m.nu):
        jnt = int(m.actuator_trnid[a, 0])
        k = dof_index.get(int(m.jnt_dofadr[jnt]))
        if k is None:
            continue
        lo, hi = m.actuator_ctrlrange[a]
        if not m.actuator_ctrllimited[a] or not lo < hi:  # an unlimited drive (peak inf)
            continue
        limit = max(abs(lo), abs(hi))
        i = int(np.argmax(np.abs(tau[:, k])))
        ratio = abs(tau[i, k]) / limit
        if ratio > worst:
            worst = ratio
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
            why = (
                f"actuator {name} needs {abs(tau[i, k]):.2f} > {limit:.2f} (mj_inverse) "
                f"at t={traj['t'][i]:.3f} s"
            )
    return why


class DynamicReplayStage:
    """Replay the time-scaled trajectory in MuJoCo and check the actuator limits."""

    name = "dynamics"

    def apply(
        self, candidates: list[Candidate], task: SynthesisTask, library: object
    ) -> StageOutcome:
        """Keep the candidates whose MuJoCo torques fit; store them as the trajectory's ``tau``."""
        return StageOutcome.partition(candidates, lambda c: self.replay(c, task, library))

    def replay(
        self, cand: Candidate, task: SynthesisTask, library: object
    ) -> Candidate | Elimination:
        """The candidate with MuJoCo's torques, or why it is infeasible."""
        assert cand.trajectory is not None, "the time scaling stage runs first"
        assembly = Assembly.from_names(cand.names, library)  # type: ignore[arg-type]
        sm = SceneModel.build(
            assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames
        )
        massless = massless_joint(sm)
        if massless:
            return Elimination(cand.sequence, self.name, massless)
        coulomb = np.array([info.joint.friction_coulomb for info in assembly.joints])
        tau = mujoco_torques(sm, task, cand.trajectory, coulomb)
        why = actuator_violation(sm, tau, cand.trajectory)
        if why:
            return Elimination(cand.sequence, self.name, why)
        dev = float(np.max(np.abs(tau - cand.trajectory["tau"])))
        # The pen's spring (MuJoCo passive force) against the contact force: ~0 while pressing.
        passive = np.array([info.joint.passive for info in assembly.joints])
        active = task.wrench_active[cand.trajectory["step"]]
        balance = (
            float(np.max(np.abs(tau[np.ix_(active, passive)])))
            if passive.any() and active.any()
            else 0.0
        )
        traj = dict(cand.trajectory, tau=tau)
        dt = np.diff(traj["t"])
        power = np.abs(tau * traj["qd"]).sum(axis=1)
        energy = float(np.sum(0.5 * (power[1:] + power[:-1]) * dt))
        metrics = dict(cand.metrics, energy=energy, torque_model_gap=dev, passive_residual=balance)
        return replace(cand, trajectory=traj, metrics=metrics)
