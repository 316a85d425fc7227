"""Inverse kinematics: adaptive Levenberg–Marquardt from seeded starts.

Written for synthesis, where one solver is built per candidate assembly and then solves a few
hundred poses: the solver precomputes a table of forward-kinematics samples (batched FK in
numpy, seeded by the assembly string) and starts from the nearest table entries of a target
(a k-d tree over position and scaled orientation), then iterates damped least squares with
the damping adapted to the error (Sugihara's rule ``λ = μ (½ eᵀWe) + λ₀``; ``μ`` grows on a
rejected step and shrinks on an accepted one). Joint limits are enforced by clipping each
step. Along a path, each solve is warm-started from the previous solution.

With ``free_axis`` (an axially symmetric tool) only the tcp position and the direction of the
tcp z axis are constrained: the orientation residual is ``z × z_d`` scaled to the angle, and
the Jacobian rows are projected orthogonally to ``z``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg import lapack
from scipy.spatial import cKDTree

from flexauto.geometry import SE3
from flexauto.synthesis.candidate import CandidateArm, candidate_seed

__all__ = ["POSITION_TOL", "ROTATION_TOL", "IKResult", "IKSolver", "fk_batch"]

POSITION_TOL = 1e-4  # [m], 0.1 mm
ROTATION_TOL = np.deg2rad(0.1)  # [rad], 0.1 deg
_ROT_WEIGHT = 0.3  # [m/rad]: orientation error counts like this length in the residual
_STALL_ITER = 15  # after this many iterations ...
_STALL_COST = 5e-5  # ... a start whose ½|e|² is still above this (about 1 cm) is given up


class IKResult(NamedTuple):
    """One IK solve.

    Attributes:
        q: Arm joint positions [rad] (best found, also on failure).  # (n,)
        success: Whether both tolerances were met.
        position_error: Remaining tcp position error [m].
        rotation_error: Remaining orientation (or tool-axis) error [rad].
        iterations: LM iterations used.
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


def _homogeneous(M: pin.SE3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = M.rotation
    T[:3, 3] = M.translation
    return T


def _spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A x = b`` for a symmetric positive definite ``A`` (LAPACK ``dposv``)."""
    _, x, info = lapack.dposv(A, b)
    return x if info == 0 else np.linalg.lstsq(A, b, rcond=None)[0]


def fk_batch(arm: CandidateArm, q: npt.ArrayLike) -> np.ndarray:
    """Tcp poses for many full joint vectors, as homogeneous matrices.

    Args:
        arm: The arm model.
        q: Joint positions, model order.  # (N, nq)

    Returns:
        Tcp poses in the world.  # (N, 4, 4)
    """
    model = arm.robot.model
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    N = Q.shape[0]
    frames: list[np.ndarray] = [np.broadcast_to(np.eye(4), (N, 4, 4))]
    for j in range(1, model.njoints):
        T = frames[model.parents[j]] @ _homogeneous(model.jointPlacements[j])
        x = Q[:, model.idx_qs[j]]
        M = np.zeros((N, 4, 4))
        M[:, 3, 3] = 1.0
        if model.joints[j].shortname() == "JointModelRZ":
            c, s = np.cos(x), np.sin(x)
            M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1], M[:, 2, 2] = c, -s, s, c, 1.0
        else:  # JointModelPZ
            M[:, 0, 0] = M[:, 1, 1] = M[:, 2, 2] = 1.0
            M[:, 2, 3] = x
        frames.append(T @ M)
    f = model.frames[arm.robot.tcp_frame]
    return frames[f.parentJoint] @ _homogeneous(f.placement)


class IKSolver:
    """Seeded multi-start adaptive-LM IK for one assembly.

    Args:
        arm: The arm model (placed at the task's base pose).
        free_axis: Leave rotation about the tcp z axis free.
        table_size: Forward-kinematics samples in the seed table.
        max_iter: LM iterations per start.
        seed: Seed of the table (default: from the assembly string).
    """

    def __init__(
        self,
        arm: CandidateArm,
        free_axis: bool = False,
        table_size: int = 4096,
        max_iter: int = 40,
        seed: int | None = None,
    ) -> None:
        self.arm = arm
        self.free_axis = free_axis
        self.max_iter = max_iter
        self._model = arm.robot.model
        self._data = self._model.createData()
        self._fid = arm.robot.tcp_frame
        self._diag = np.arange(arm.n) * (arm.n + 1)  # flat indices of a diagonal
        a = arm.arm
        contiguous = a.size > 0 and bool(np.all(np.diff(a) == 1))
        # a slice (a view, no copy) when the arm joints come first, as they do before a tool
        self._cols: slice | np.ndarray = slice(int(a[0]), int(a[-1]) + 1) if contiguous else a
        rng = np.random.default_rng(candidate_seed(arm.assembly.sequence) if seed is None else seed)
        qa = rng.uniform(arm.lower, arm.upper, size=(table_size, arm.n))
        T = fk_batch(arm, arm.full_path(qa))
        self._table_q = qa
        self._tree = cKDTree(self._features(T[:, :3, :3], T[:, :3, 3]))

    def _features(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        if self.free_axis:
            return np.hstack([p, _ROT_WEIGHT * R[..., :, 2]])
        return np.hstack([p, _ROT_WEIGHT * R.reshape(-1, 9)])

    def seeds(self, target: SE3, k: int) -> np.ndarray:
        """Arm joint positions of the ``k`` table samples nearest to ``target``.  # (k, n)"""
        R = target.rotation
        rot = R[:, 2] if self.free_axis else R.ravel()
        feat = np.concatenate([target.translation, _ROT_WEIGHT * rot])
        _, idx = self._tree.query(feat, k=min(k, len(self._table_q)))
        return self._table_q[np.atleast_1d(idx)]

    def _residual(self, target: SE3, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Weighted residual, its Jacobian (arm columns), position and rotation errors."""
        J6 = pin.computeFrameJacobian(
            self._model, self._data, q, self._fid, pin.LOCAL_WORLD_ALIGNED
        )
        M = self._data.oMf[self._fid]
        R = M.rotation
        e = np.empty(6)
        e[:3] = self._target_p - M.translation
        J = J6[:, self._cols]
        if self.free_axis:
            z = R[:, 2]
            x0, x1, x2 = z.tolist()
            y0, y1, y2 = self._target_zl
            c = (x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0)  # z × z_d
            s = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            co = x0 * y0 + x1 * y1 + x2 * y2
            ang = math.atan2(s, co)
            if s > 1e-12:
                k = ang / s
                e[3], e[4], e[5] = c[0] * k, c[1] * k, c[2] * k
            else:
                e[3:] = 0.0 if co > 0 else np.cross(z, R[:, 0]) * np.pi
            J[3:] -= z[:, None] * (z @ J[3:])[None, :]
        else:
            w = pin.log3(self._target_R @ R.T)
            e[3:] = w
            ang = float(np.sqrt(w @ w))
        pos = float(np.sqrt(e[:3] @ e[:3]))
        e[3:] *= _ROT_WEIGHT
        J[3:] *= _ROT_WEIGHT
        return e, J, pos, ang

    def solve(
        self,
        target: SE3,
        q0: npt.ArrayLike,
        closed: bool = False,
        max_iter: int | None = None,
        precision: float = 1.0,
    ) -> IKResult:
        """Solve for ``target`` from the arm start ``q0``.

        Args:
            target: Desired tcp pose in the world.
            q0: Start [rad].  # (n,)
            closed: Gripper fingers closed (they do not move the tcp; kept for completeness).
            max_iter: Iteration limit (default: the solver's).
            precision: Factor on both tolerances (below 1 for a smooth joint path).
        """
        arm = self.arm
        self._target_p = target.translation
        self._target_R = target.rotation
        self._target_z = target.rotation[:, 2].copy()
        self._target_zl = self._target_z.tolist()
        q = arm.full(
            np.minimum(np.maximum(np.asarray(q0, dtype=float), arm.lower), arm.upper), closed
        )
        idx, lo, hi = self._cols, arm.lower, arm.upper
        e, J, pos, ang = self._residual(target, q)
        cost = 0.5 * float(e @ e)
        mu, lam0 = 1.0, 1e-9
        diag = self._diag
        it = 0
        limit = self.max_iter if max_iter is None else max_iter
        ptol, rtol = POSITION_TOL * precision, ROTATION_TOL * precision
        qa_cur = q[idx].copy()
        while it < limit:
            if pos <= ptol and ang <= rtol:
                return IKResult(qa_cur, True, pos, ang, it)
            if it >= _STALL_ITER and cost > _STALL_COST:
                break  # still far away after many steps: a poor start, let the next one try
            it += 1
            lam = mu * cost + lam0
            A = J.T @ J
            A.flat[diag] += lam
            dq = _spd_solve(A, J.T @ e)
            qa = qa_cur + dq
            if (qa < lo).any() or (qa > hi).any():  # hold joints that would leave their range
                out = (qa < lo) | (qa > hi)
                Jf = J.copy()
                Jf[:, out] = 0.0
                step = np.minimum(np.maximum(qa, lo), hi) - qa_cur
                Af = Jf.T @ Jf
                Af.flat[diag] += lam
                dq = _spd_solve(Af, Jf.T @ (e - J[:, out] @ step[out]))
                dq[out] = step[out]
                qa = np.minimum(np.maximum(qa_cur + dq, lo), hi)
            q_new = q.copy()
            q_new[idx] = qa
            e2, J2, pos2, ang2 = self._residual(target, q_new)
            cost2 = 0.5 * float(e2 @ e2)
            if cost2 < cost:
                q, e, J, pos, ang, cost, qa_cur = q_new, e2, J2, pos2, ang2, cost2, qa
                mu = max(mu * 0.3, 1e-3)
            else:
                mu *= 6.0
                if mu > 1e6:
                    break
        ok = pos <= POSITION_TOL and ang <= ROTATION_TOL
        return IKResult(q[idx].copy(), ok, pos, ang, it)

    def solve_seeded(self, target: SE3, starts: int = 8, closed: bool = False) -> IKResult:
        """Solve from the nearest table samples, one after the other, until one succeeds.

        Returns:
            The first successful result, else the one with the smallest position error.
        """
        best: IKResult | None = None
        for q0 in self.seeds(target, starts):
            res = self.solve(target, q0, closed)
            if res.success:
                return res
            if best is None or res.position_error < best.position_error:
                best = res
        assert best is not None
        return best

    def tcp(self, q_arm: npt.ArrayLike, closed: bool = False) -> SE3:
        """Tcp pose for arm positions ``q_arm``."""
        return self.arm.robot.tcp_pose(self.arm.full(q_arm, closed), self._data)

    def __repr__(self) -> str:
        return (
            f"IKSolver({self.arm.assembly.sequence!r}, free_axis={self.free_axis}, "
            f"table={len(self._table_q)})"
        )
