"""Starts for the IK turned about the arm's first and last joints: the seed table's poses up to
two rotations.

Turning the first arm joint (revolute, on the world) by ``a`` turns every tcp pose about its
axis: ``M(q₁ + a) = B Rz(a) B⁻¹ M(q₁)`` (``B``: the joint's placement). Turning the last one
(revolute, the tcp downstream of it) by ``b`` turns the tcp about the last axis:
``M(q_n + b) = M(q_n) F⁻¹ Rz(b) F`` (``F``: the tcp in the last joint's frame). So each table
sample stands for a two-parameter family of reachable poses, and the table can be searched
up to both turns: every pose is brought to a canonical form, the last joint turned until
the first joint's axis lies in the x-z plane of the last joint's frame (its angle ``ψ``),
then the pose turned about the first axis until the tcp lies in the x-z plane of the first
joint's frame (its azimuth ``φ``). A target's nearest canonical sample, with
``q₁ += φ_target - φ_sample`` and ``q_n += ψ_sample - ψ_target``, reaches the pose of the
sample turned onto the target. In the seed metric (position [m], rotation entries times
:data:`~flexauto.assembly.ik_residual.ROT_WEIGHT`; the rotation entries taken in the last
joint's frame, which keeps Frobenius distances) that pose is as far from the target as the two
canonical forms are from each other when the tcp lies on the last joint's axis (the first turn
is a rigid motion of both; the second moves an off-axis tcp by ``ΔR t``, ``t`` the tcp's
offset from the axis: on the first IMPROV arm, 33 mm off the axis, a few mm).
A table of N samples of a 6-joint arm then spaces its starts like a plain table of N samples
of a 4-dimensional space.

A turned joint is put back into its range by a full turn where that fits. Where it does not
(the gap of a ±170° joint) the start would be clipped into the range, and from such starts the
first IMPROV arm's LM failed 8 times in 11 (the second's 6 in 13): the first start is the
nearest sample whose turned joints fit (:data:`LOOK`). On the IMPROV arms (16,384 samples,
the 200 targets of ``benchmarks/bench_ik.py``) the first start then succeeds on 192 / 181
targets instead of the plain nearest sample's 152 / 146, and a target takes a median of 3 / 4
LM trials instead of 5 / 6 (mean 4.2 / 6.6 instead of 9.7 / 10.7, restarts included).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from flexauto.assembly.ik_residual import ROT_WEIGHT
from flexauto.assembly.kdtree import NearestTree
from flexauto.geometry import SE3

if TYPE_CHECKING:
    from flexauto.assembly.ik import PoseIK

__all__ = ["TurnedTable"]

_TWO_PI = 2.0 * math.pi
_NOT_21 = [0, 1, 2, 3, 4, 5, 6, 8]  # the rotation's entries but R[2, 1]
LOOK = 8
"""Samples :meth:`TurnedTable.nearest` looks through for a first start whose turned joints fit
their ranges."""
_atan2, _hypot, _dot = math.atan2, math.hypot, np.dot


def _joint_of(model: pin.Model, iq: int) -> int:
    """The model joint whose (first) position index is ``iq``."""
    return next(j for j in range(1, model.njoints) if model.idx_qs[j] == iq)


def _turn(x: float, d: float, lo: float, hi: float) -> float:
    """``x`` turned by ``d`` (taken in [-π, π)), by a full turn back into [lo, hi] if it fits."""
    y = x + (d + math.pi) % _TWO_PI - math.pi
    if y > hi and y - _TWO_PI >= lo:
        return y - _TWO_PI
    if y < lo and y + _TWO_PI <= hi:
        return y + _TWO_PI
    return y


class TurnedTable:
    """A seed table's samples searchable up to turns of the first and last arm joints.

    Args:
        ik: The solver whose table it is.
        q: The table's arm positions [rad].  # (N, n)
        T: Their tcp poses in the world.  # (N, 4, 4)

    Use :meth:`usable` first: the first arm joint must be revolute on the world.
    """

    def __init__(self, ik: PoseIK, q: np.ndarray, T: np.ndarray) -> None:
        model, a = ik.arm.robot.model, ik.arm.arm
        self.free_axis = ik.free_axis
        self.q = q  # (N, n)
        self._lo = ik.lower[[0, -1]].tolist()
        self._hi = ik.upper[[0, -1]].tolist()
        B = model.jointPlacements[_joint_of(model, int(a[0]))]
        eye = bool((B.rotation == np.eye(3)).all()) and not B.translation.any()
        self._base = None if eye else (B.rotation.T.copy(), B.translation.copy())
        last = _joint_of(model, int(a[-1]))
        fid = ik.arm.robot.tcp_frame
        # the wrist turn: the last arm joint revolute and the tcp downstream of it
        self._wrist = (
            a.size > 1
            and model.joints[last].shortname() == "JointModelRZ"
            and last in model.supports[model.frames[fid].parentJoint].tolist()
        )
        RF, tF = np.eye(3), np.zeros(3)
        if self._wrist:
            d = model.createData()
            qt = ik.q_tool.copy()
            qt[a] = 0.5 * (ik.lower + ik.upper)
            pin.framesForwardKinematics(model, d, qt)
            F = d.oMi[last].actInv(d.oMf[fid])  # the tcp in the last joint's frame
            RF, tF = F.rotation.copy(), F.translation.copy()
        self._RFt, self._tF, self._zF = RF.T.copy(), tF.tolist(), RF[:, 2].tolist()
        feat, self.phi, self.psi = self.features(T)  # (N, d), (N,), (N,)
        self._tree = NearestTree(feat)
        self._feat = self._tree.point  # the query's features are written here
        self._W = np.empty((3, 3))  # the query's rotation in the last joint's frame
        # the samples' turned joints and angles as Python floats (fast to index one)
        self._q0, self._qn = q[:, 0].tolist(), q[:, -1].tolist()
        self._phis, self._psis = self.phi.tolist(), self.psi.tolist()

    @staticmethod
    def usable(ik: PoseIK) -> bool:
        """Whether the first arm joint of ``ik``'s arm is revolute on the world and moves the
        tcp (a table can be turned about it)."""
        model, a = ik.arm.robot.model, ik.arm.arm
        if a.size == 0:
            return False
        j = _joint_of(model, int(a[0]))
        tcp_joint = model.frames[ik.arm.robot.tcp_frame].parentJoint
        return (
            model.parents[j] == 0
            and model.joints[j].shortname() == "JointModelRZ"
            and j in model.supports[tcp_joint].tolist()
        )

    def features(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The canonical features of tcp poses ``T`` (N, 4, 4) (the same for every pose of
        one turned family: position [m], then the rotation's entries in the last joint's
        frame, or its tcp z axis, times ``w``) and their angles ``φ`` (N,) and ``ψ`` (N,)
        [rad]; as :meth:`nearest` takes them for one target.  # (N, d)"""
        R, p = T[:, :3, :3], T[:, :3, 3]
        if self._base is not None:
            RBt, tB = self._base
            R, p = RBt @ R, (p - tB) @ RBt.T
        W = R @ self._RFt  # the last joint's frame (its rotation)  # (N, 3, 3)
        psi = np.arctan2(W[:, 2, 1], W[:, 2, 0]) if self._wrist else np.zeros(len(T))
        c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
        A = W.copy()
        A[:, :, 0], A[:, :, 1] = c * W[:, :, 0] + s * W[:, :, 1], c * W[:, :, 1] - s * W[:, :, 0]
        p = p + (A - W) @ np.array(self._tF)  # the tcp after the wrist turn
        phi = np.arctan2(p[:, 1], p[:, 0])
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        Rt = A.copy()  # turned about the first axis too
        Rt[:, 0], Rt[:, 1] = c * A[:, 0] + s * A[:, 1], c * A[:, 1] - s * A[:, 0]
        P = np.stack([np.hypot(p[:, 0], p[:, 1]), p[:, 2]], axis=1)  # (y = 0)
        rot = Rt @ np.array(self._zF) if self.free_axis else Rt.reshape(-1, 9)
        if self._wrist and not self.free_axis:
            rot = rot[:, _NOT_21]  # (R[2, 1] = 0 after the wrist turn)
        return np.hstack([P, ROT_WEIGHT * rot]), phi, psi

    def nearest(self, target: SE3, k: int) -> np.ndarray:
        """Arm starts from the ``k`` samples nearest to ``target`` up to the two turns, each
        turned onto it: first the nearest whose turned joints fit their ranges among the
        :data:`LOOK` nearest (the nearest if none does), then the others nearest first.
        # (k, n)"""
        phi, psi = self._query(target)
        if k == 1:
            i = self._tree.nearest()
            (lo0, lo1), (hi0, hi1) = self._lo, self._hi
            x0 = _turn(self._q0[i], phi - self._phis[i], lo0, hi0)
            xn = _turn(self._qn[i], self._psis[i] - psi, lo1, hi1) if self._wrist else lo1
            if not (lo0 <= x0 <= hi0 and lo1 <= xn <= hi1):  # in a range's gap: clipped
                for j in self._tree.nearest_k(LOOK).tolist()[1:]:
                    y0, yn, fits = self._turns(j, phi, psi)
                    if fits:
                        i, x0, xn = j, y0, yn
                        break
            q = self.q[i : i + 1].copy()  # (1, n)
            q[0, 0] = x0
            if self._wrist:
                q[0, -1] = xn
            return q
        order = self._tree.nearest_k(max(k, LOOK)).tolist()
        turns = [self._turns(i, phi, psi) for i in order]
        first = next((r for r in range(min(LOOK, len(order))) if turns[r][2]), 0)
        rows = [first, *(r for r in range(len(order)) if r != first)][:k]
        q = self.q[[order[r] for r in rows]]  # (a copy)  # (k, n)
        q[:, 0] = [turns[r][0] for r in rows]
        if self._wrist:
            q[:, -1] = [turns[r][1] for r in rows]
        return q

    def _turns(self, i: int, phi: float, psi: float) -> tuple[float, float, bool]:
        """Sample ``i``'s first and last joints turned onto a target of angles ``phi`` and
        ``psi`` [rad], and whether both are in their ranges."""
        (lo0, lo1), (hi0, hi1) = self._lo, self._hi
        x0 = _turn(self._q0[i], phi - self._phis[i], lo0, hi0)
        if not self._wrist:
            return x0, 0.0, lo0 <= x0 <= hi0
        xn = _turn(self._qn[i], self._psis[i] - psi, lo1, hi1)
        return x0, xn, lo0 <= x0 <= hi0 and lo1 <= xn <= hi1

    def _query(self, target: SE3) -> tuple[float, float]:
        """Write the canonical features of ``target`` into the tree's query point; its
        angles ``(φ, ψ)`` [rad]."""
        R, p = target.rotation, target.translation
        if self._base is not None:
            RBt, tB = self._base
            R, p = RBt @ R, RBt @ (p - tB)
        W = self._W
        _dot(R, self._RFt, out=W)  # the last joint's frame (its rotation)
        (w00, w01, w02), (w10, w11, w12), (w20, w21, w22) = W.tolist()
        p0, p1, p2 = p.tolist()
        psi, c, s = 0.0, 1.0, 0.0
        if self._wrist:
            h = _hypot(w20, w21)
            if h > 1e-12:
                psi, c, s = _atan2(w21, w20), w20 / h, w21 / h
        a00, a01 = c * w00 + s * w01, c * w01 - s * w00  # the last joint's frame turned by ψ
        a10, a11 = c * w10 + s * w11, c * w11 - s * w10
        a20, a21 = c * w20 + s * w21, c * w21 - s * w20
        f0, f1, _ = self._tF
        p0 += (a00 - w00) * f0 + (a01 - w01) * f1  # the tcp after the wrist turn
        p1 += (a10 - w10) * f0 + (a11 - w11) * f1
        p2 += (a20 - w20) * f0 + (a21 - w21) * f1
        r = _hypot(p0, p1)
        phi, c, s = (_atan2(p1, p0), p0 / r, p1 / r) if r > 1e-12 else (0.0, 1.0, 0.0)
        w = ROT_WEIGHT
        rows = (
            (c * a00 + s * a10, c * a01 + s * a11, c * w02 + s * w12),
            (c * a10 - s * a00, c * a11 - s * a01, c * w12 - s * w02),
            (a20, a21, w22),
        )
        if self.free_axis:
            z0, z1, z2 = self._zF
            self._feat[:] = [r, p2, *[w * (x * z0 + y * z1 + z * z2) for x, y, z in rows]]
        elif self._wrist:
            (b0, b1, b2), (b3, b4, b5), (b6, _, b8) = rows
            self._feat[:] = [r, p2, w * b0, w * b1, w * b2, w * b3, w * b4, w * b5, w * b6,
                             w * b8]  # fmt: skip
        else:
            (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = rows
            self._feat[:] = [r, p2, w * b0, w * b1, w * b2, w * b3, w * b4, w * b5, w * b6,
                             w * b7, w * b8]  # fmt: skip
        return phi, psi

    def __len__(self) -> int:
        return len(self.q)

    def __repr__(self) -> str:
        return f"TurnedTable(samples={len(self.q)}, wrist={self._wrist})"
