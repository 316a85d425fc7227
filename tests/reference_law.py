"""The controller law as it was written before the speed work (issue 13), kept as the
straightforward reference the optimised :class:`flexauto.control.Controller` must equal to
1e-12 over a recorded run (``tests/test_control_law_reference.py``).

It is a plain transcription of the equations with numpy temporaries everywhere: eq. (1) CLIK
(pseudo-inverse with Maciejewski-Klein variable damping, null-space damping, tool-axis
projection), semi-implicit Euler with the limit guards, the half-period ZOH shift, the
passivity-based law ``u = M q̈_a + C q̇_a + g + f(q̇_a) + K r`` (+ ``Jᵀ w``), torque
saturation and the synchronised gripper law. Only the public model (:class:`ControlModel`), the
reference (:class:`TaskReference`) and :class:`PointToPoint` are shared with the library.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesdd

from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.startup import PointToPoint
from flexauto.geometry import quat_to_matrix


def path_reference(arm: ControlModel, t: np.ndarray, path: np.ndarray) -> TaskReference:
    """The reference along joint path ``path`` (T, n) at times ``t`` [s] (T,): the arm's tcp
    poses, 2 ms period, contact on every other tick (the fused-tick equality tests' input)."""
    poses = [arm.tcp_pose(qk) for qk in path]
    return TaskReference.from_arrays(
        t,
        np.array([T.translation for T in poses]),
        np.array([T.quaternion for T in poses]),
        0.002,
        {"contact": np.where(np.arange(t.size) % 2 == 0, 1.0, 0.0)},
    )


def orientation_error(qr: np.ndarray, qf: np.ndarray) -> np.ndarray:
    """``e_o = η_fk ε_r − η_r ε_fk − S(ε_r) ε_fk`` (shorter rotation)."""
    if float(qr @ qf) < 0.0:
        qr = -qr
    return qf[0] * qr[1:] - qr[0] * qf[1:] - np.cross(qr[1:], qf[1:])


def dls_inverse(J: np.ndarray, sigma0: float, lambda_max: float) -> tuple[np.ndarray, float]:
    U, s, Vt, _ = dgesdd(J, full_matrices=0)  # scipy's LAPACK, as the law has always used
    smin = float(s[-1])
    lam2 = 0.0 if smin >= sigma0 else (1.0 - (smin / sigma0) ** 2) * lambda_max**2
    return (Vt.T * (s / (s * s + lam2))) @ U.T, smin


class ReferenceClik:
    def __init__(self, arm: ControlModel, gains: Gains, limit_margin: float = 0.02) -> None:
        self.arm, self.g = arm, gains
        self.free = arm.n < 6
        self.data = arm.model.createData()
        idx = arm.arm
        self.lo = arm.lower[idx] + limit_margin
        self.hi = arm.upper[idx] - limit_margin
        self.vmax = arm.velocity[idx]

    def kinematics(self, q: np.ndarray, qd: np.ndarray):
        m, d, arm = self.arm.model, self.data, self.arm
        qf = arm.full_q(q)
        vf = np.zeros(arm.nv)
        vf[arm.arm] = qd
        pin.forwardKinematics(m, d, qf, vf, np.zeros(arm.nv))
        pin.computeJointJacobians(m, d)
        pin.updateFramePlacements(m, d)
        fid = arm.robot.tcp_frame
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:, arm.arm]
        acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        M = d.oMf[fid]
        quat = pin.Quaternion(M.rotation)
        quat = np.array([quat.w, quat.x, quat.y, quat.z])
        return np.array(M.translation), quat, J, np.concatenate([acc.linear, acc.angular])

    def step(self, q, qd, dt, p_r, v_r, a_r, quat_r, w_r, wd_r):
        """One guarded CLIK step: ``(q, qd, qdd, sigma_min)`` of the next tick."""
        g = self.g
        p, quat, J, Jdqd = self.kinematics(q, qd)
        e_p = p_r - p
        e_o = orientation_error(np.asarray(quat_r, dtype=float), quat)
        twist = J @ qd
        nu = np.concatenate(
            [
                a_r + g.kv * (v_r - twist[:3]) + g.kp * e_p,
                wd_r + g.kw * (w_r - twist[3:]) + g.ko * e_o,
            ]
        )
        rhs = nu - Jdqd
        if self.free:
            w, x, y, zq = quat
            z = np.array([2 * (x * zq + w * y), 2 * (y * zq - w * x), 1 - 2 * (x * x + y * y)])
            basis = np.linalg.svd(np.eye(3) - np.outer(z, z))[0][:, :2]
            P = np.zeros((5, 6))
            P[:3, :3] = np.eye(3)
            P[3:, 3:] = basis.T
            J, rhs = P @ J, P @ rhs
        Jinv, smin = dls_inverse(J, g.dls_sigma, g.dls_lambda)
        qdd = Jinv @ rhs
        if J.shape[0] < J.shape[1]:
            qdd = qdd - g.kappa * (qd - Jinv @ (J @ qd))
        qd_new = qd + dt * qdd
        qd_new = np.clip(qd_new, -self.vmax, self.vmax)
        q_new = q + dt * qd_new
        clipped = np.clip(q_new, self.lo, self.hi)
        qd_new = np.where(clipped != q_new, 0.0, qd_new)
        return clipped, qd_new, (qd_new - qd) / dt, smin

    def task_error(self, q, p_r, quat_r) -> float:
        p, quat, _, _ = self.kinematics(q, np.zeros(self.arm.n))
        e_o = orientation_error(np.asarray(quat_r, dtype=float), quat)
        if self.free:
            w, x, y, zq = quat
            z = np.array([2 * (x * zq + w * y), 2 * (y * zq - w * x), 1 - 2 * (x * x + y * y)])
            e_o = e_o - (e_o @ z) * z
        return float(np.linalg.norm(np.concatenate([p_r - p, e_o])))


class ReferenceTracker:
    def __init__(self, arm: ControlModel, gains: Gains) -> None:
        self.arm, self.g = arm, gains
        self.data = arm.model.createData()
        M0 = self.mass(arm.q_tool_nominal)
        self.K = gains.tracker_bandwidth * np.diag(M0)[arm.arm]
        self.limit = arm.peak_torque[arm.arm]

    def mass(self, q: np.ndarray) -> np.ndarray:
        M = np.array(pin.crba(self.arm.model, self.data, q))
        return np.triu(M) + np.triu(M, 1).T

    def __call__(self, q, qd, q_d, qd_d, qdd_d, wrench):
        arm, g, idx = self.arm, self.g, self.arm.arm
        e = q_d - q[idx]
        ed = qd_d - qd[idx]
        r = ed + g.k_v * e
        qd_a = qd.copy()
        qd_a[idx] = qd_d + g.k_v * e
        qdd_a = np.zeros(arm.nv)
        qdd_a[idx] = qdd_d + g.k_v * ed
        m, d = arm.model, self.data
        M = self.mass(q)
        C = np.array(pin.computeCoriolisMatrix(m, d, q, qd))
        grav = np.array(pin.computeGeneralizedGravity(m, d, q))
        fric = arm.robot.viscous * qd_a + arm.robot.coulomb * np.tanh(qd_a / g.coulomb_smoothing)
        tau = (M @ qdd_a + C @ qd_a + grav + fric)[idx] + self.K * r
        if wrench is not None:
            qn = arm.full_q(q[idx])
            J = pin.computeFrameJacobian(m, d, qn, arm.robot.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
            tau = tau + J[:, idx].T @ wrench
        return np.clip(tau, -self.limit, self.limit)


class ReferenceController:
    """Phases ``ik → p2p → track → hold`` as :class:`flexauto.control.Controller` runs them
    (no guard trips: the recorded runs stay within the limits)."""

    def __init__(
        self,
        arm: ControlModel,
        reference: TaskReference,
        gains: Gains,
        wrench_tcp: np.ndarray | None,
        ik_seed: np.ndarray | None,
    ) -> None:
        self.arm, self.ref, self.g = arm, reference, gains
        self.clik = ReferenceClik(arm, gains)
        self.tracker = ReferenceTracker(arm, gains)
        self.wrench_tcp = wrench_tcp
        self.ik_seed = ik_seed
        self.dt = reference.dt
        self.phase, self.tick, self.start, self.ik_steps = 0, 0, 0, 0
        self.p2p: PointToPoint | None = None

    def _ik(self) -> None:
        s = self.ref.sample(0)
        z = np.zeros(3)
        for _ in range(200):
            q, qd, _, _ = self.clik.step(*self.ik_state, self.dt, s.p, z, z, s.quat, z, z)
            self.ik_state = (q, qd)
            self.ik_steps += 1
            if self.ik_steps % 10 == 0:
                err = self.clik.task_error(q, s.p, s.quat)
                if err < self.g.ik_tolerance and float(np.abs(qd).max()) < 1e-4:
                    idx = self.arm.arm
                    self.p2p = PointToPoint.within_limits(
                        self.q_rest,
                        q,
                        self.arm.velocity[idx],
                        self.arm.acceleration[idx],
                        self.g.p2p_speed_scale,
                    )
                    self.phase, self.start = 1, self.tick + 1
                    return

    def step(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        arm, n = self.arm, self.arm.n
        if self.tick == 0:
            self.q_rest = q[arm.arm].copy()
            seed = self.q_rest if self.ik_seed is None else self.ik_seed
            self.ik_state = (seed.copy(), np.zeros(n))
            self.state = (self.q_rest.copy(), np.zeros(n))
        k = -1
        if self.phase == 0:
            self._ik()
            q_d, qd_d, qdd_d = self.q_rest, np.zeros(n), np.zeros(n)
        elif self.phase == 1:
            assert self.p2p is not None
            t = (self.tick - self.start + 1) * self.dt
            q_d, qd_d, qdd_d = self.p2p(t)
            if t >= self.p2p.duration:
                self.phase, self.start = 2, self.tick + 1
                self.state = (self.p2p.q1, np.zeros(n))
        else:
            k = self.tick - self.start
            s = self.ref.sample(k)
            v, a, w, wd = s.v, s.a, s.w, s.wd
            if k >= len(self.ref) - 1:
                v, a, w, wd = 0 * v, 0 * a, 0 * w, 0 * wd
                self.phase = 3
            q0, qd0 = self.state
            q1, qd1, qdd1, _ = self.clik.step(q0, qd0, self.dt, s.p, v, a, s.quat, w, wd)
            h = 0.5 * self.dt
            q_d, qd_d, qdd_d = q0 + h * qd0 + 0.5 * h * h * qdd1, qd0 + h * qdd1, qdd1
            self.state = (q1, qd1)
        tau = np.zeros(arm.nv)
        tau[arm.arm] = self.tracker(q, qd, q_d, qd_d, qdd_d, self._wrench(k))
        if arm.grippers.size:
            g = self.g
            grip = float(np.clip(self.ref.signal("grip", max(k, 0)), 0.0, 1.0))
            lo, hi = arm.lower[arm.grippers], arm.upper[arm.grippers]
            # the synchronised parallel gripper (issue 10, H-grip): a squeeze on the fingers'
            # mean limited at the grip force, plus a centring PD on each finger's offset from
            # that mean, clipped at the drives' peak force (was one force-limited PD per finger)
            peak = arm.peak_torque[arm.grippers]
            limit = np.min(np.minimum(g.grip_force, peak))
            e = lo + grip * (hi - lo) - q[arm.grippers]
            v = qd[arm.grippers]
            squeeze = np.clip(g.grip_kp * np.mean(e) - g.grip_kd * np.mean(v), -limit, limit)
            centring = g.grip_kp * (e - np.mean(e)) - g.grip_kd * (v - np.mean(v))
            tau[arm.grippers] = np.clip(squeeze + centring, -peak, peak)
        self.tick += 1
        return tau

    def _wrench(self, k: int) -> np.ndarray | None:
        if k < 0 or self.wrench_tcp is None or not self.g.contact_feedforward:
            return None
        weight = self.ref.signal("contact", k)
        if weight == 0.0:
            return None
        R = quat_to_matrix(self.ref.quat[min(k, len(self.ref) - 1)])
        w = self.wrench_tcp * weight
        return np.concatenate([R @ w[:3], R @ w[3:]])
