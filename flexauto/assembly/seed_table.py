"""Starts for the IK: forward-kinematics samples of an arm, searchable by tcp pose.

:class:`SeedTable` draws joint positions uniformly within the solver's limits, takes their
tcp poses (:func:`fk_batch`, vectorised numpy over the samples) and finds the samples nearest
to a target: an exact k-d tree (:mod:`flexauto.assembly.kdtree`) over the position [m] and the
rotation matrix's entries times ``w`` (:data:`~flexauto.assembly.ik_residual.ROT_WEIGHT`;
with a free tool axis only the tcp z axis's), the metric of the IK's weighted residual to
first order. :meth:`SeedTable.nearest_turned` searches the same samples up to turns of the
arm's first and last joints (:mod:`flexauto.assembly.seed_turns`): nearer starts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.assembly.ik_residual import ROT_WEIGHT
from flexauto.assembly.kdtree import NearestTree
from flexauto.assembly.seed_turns import TurnedTable
from flexauto.geometry import SE3

if TYPE_CHECKING:
    from flexauto.assembly.ik import PoseIK

__all__ = ["SeedTable", "fk_batch"]


def _homogeneous(M: pin.SE3) -> np.ndarray:
    return np.array(M.homogeneous)


def fk_batch(robot_model: pin.Model, tcp_frame: int, q: npt.ArrayLike) -> np.ndarray:
    """Tcp poses for many full joint vectors, as homogeneous matrices (vectorised numpy).

    Args:
        robot_model: A pinocchio model of revolute-z / prismatic-z joints.
        tcp_frame: Frame id of the tcp.
        q: Joint positions, model order.  # (N, nq)

    Returns:
        Tcp poses in the world.  # (N, 4, 4)
    """
    model = robot_model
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
    f = model.frames[tcp_frame]
    return frames[f.parentJoint] @ _homogeneous(f.placement)


class SeedTable:
    """Forward-kinematics samples of an arm, searchable by tcp pose.

    Args:
        ik: The solver whose arm (limits, tool values) is sampled.
        size: Number of uniform random samples within the limits.
        seed: Random seed.
    """

    def __init__(self, ik: PoseIK, size: int, seed: int) -> None:
        self.free_axis = ik.free_axis
        self._ik = ik
        self._turned: TurnedTable | None = None  # built at the first nearest_turned
        rng = np.random.default_rng(seed)
        qa = rng.uniform(ik.lower, ik.upper, size=(size, ik.n))  # (size, n)
        Q = np.repeat(ik.q_tool[None, :], size, axis=0)
        Q[:, ik.arm.arm] = qa
        T = fk_batch(ik.arm.robot.model, ik.arm.robot.tcp_frame, Q)
        self.q = qa
        self._tree = NearestTree(self._features(T[:, :3, :3], T[:, :3, 3]))
        self._feat = self._tree.point  # the query's features are written here
        self._feat_p, self._feat_r = self._feat[:3], self._feat[3:]  # (views made once)
        self._feat_R = None if self.free_axis else self._feat_r.reshape(3, 3)  # (3, 3) view

    def _features(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        if self.free_axis:
            return np.hstack([p, ROT_WEIGHT * R[..., :, 2]])
        return np.hstack([p, ROT_WEIGHT * R.reshape(-1, 9)])

    def nearest(self, target: SE3, k: int) -> np.ndarray:
        """Arm positions of the ``k`` samples nearest to ``target``, nearest first.  # (k, n)"""
        self._feat_p[:] = target.translation
        if self._feat_R is None:
            np.multiply(target.rotation[:, 2], ROT_WEIGHT, out=self._feat_r)
        else:
            np.multiply(target.rotation, ROT_WEIGHT, out=self._feat_R)
        if k == 1:
            i = self._tree.nearest()
            return self.q[i : i + 1]
        return self.q[self._tree.nearest_k(k)]

    def nearest_turned(self, target: SE3, k: int) -> np.ndarray:
        """Starts from the ``k`` samples nearest to ``target`` up to turns of the first and
        last arm joints, each turned onto it (:class:`~flexauto.assembly.seed_turns.
        TurnedTable`), nearest first; :meth:`nearest`'s samples where the first arm joint is
        not revolute on the world.  # (k, n)"""
        turned = self._turned
        if turned is None:
            if not TurnedTable.usable(self._ik):
                return self.nearest(target, k)
            ik = self._ik
            Q = np.repeat(ik.q_tool[None, :], len(self.q), axis=0)
            Q[:, ik.arm.arm] = self.q
            T = fk_batch(ik.arm.robot.model, ik.arm.robot.tcp_frame, Q)  # (N, 4, 4)
            turned = self._turned = TurnedTable(ik, self.q, T)
        return turned.nearest(target, k)

    def __len__(self) -> int:
        return len(self.q)

    def __repr__(self) -> str:
        return f"SeedTable(samples={len(self.q)}, free_axis={self.free_axis})"
