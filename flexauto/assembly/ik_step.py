"""One damped step of the IK's Levenberg–Marquardt loops, held at the joint limits.

A :class:`Linearisation` holds the normal equations of the accepted point in preallocated
buffers: ``G = [W J | W e]`` and ``H = GᵀG``, whose top-left block is ``A = JᵀW²J``, whose
last column is ``b = JᵀW²e`` and whose corner is ``eᵀW²e`` (one matrix product for the three;
the damping ``λ`` is added to ``A``'s diagonal in place).

:class:`JointRange` takes the next trial from them (:meth:`JointRange.next_trial`): LAPACK's
``dposv`` solves ``(A + λI) dq = b``; a trial that would leave a joint range is re-solved
with those joints held at their limits (the free joints' block of the damped equations,
their right-hand side plus the coupling to the held joints' move; the held rows and columns
replaced by the identity, so their solved move is 0). The limit test runs on Python floats
(one ``min`` and one ``max`` when every joint has the same range, as on the IMPROV arms), and
the re-solve of a finite trial finds its held joints on Python floats and looks the free
block's mask up per set of held joints: the same products as the plain masked form
(:meth:`JointRange.held_step`, kept for a failed factorisation), bit for bit.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

__all__ = ["JointRange", "Linearisation"]

_dposv, _subtract = lapack.dposv, np.subtract


class Linearisation:
    """One linearisation in preallocated buffers: ``G = [W J | W e]`` and ``H = Gᵀ G``.

    Args:
        n: Number of arm joints.
    """

    __slots__ = ("A", "G", "GJ", "Ge", "Gt", "GtJ", "H", "b", "diag")

    def __init__(self, n: int) -> None:
        self.Gt = np.zeros((n + 1, 6))  # Gᵀ in C order (np.dot writes its row blocks)  # (n+1, 6)
        self.G = self.Gt.T  # (6, n+1)
        self.GtJ = self.Gt[:n]  # (W J)ᵀ  # (n, 6)
        self.GJ = self.G[:, :n]  # W J  # (6, n)
        self.Ge = self.Gt[n]  # W e  # (6,)
        self.H = np.zeros((n + 1, n + 1))  # (n+1, n+1)
        self.A = self.H[:n, :n]
        self.b = self.H[:n, n]
        self.diag = self.H.ravel()[: n * (n + 2) : n + 2]  # A's diagonal (a view)  # (n,)

    def __reduce__(self) -> tuple[type, tuple[int]]:
        # rebuilt, not copied: pickle copies each view into an array of its own, and a
        # loop writing G would then form H from a stale Gᵀ (its contents are formed anew
        # at a solve's first point)
        return (Linearisation, (len(self.b),))

    def __repr__(self) -> str:
        return f"Linearisation(n={len(self.b)})"


class JointRange:
    """The joint ranges a step is held in, and the step itself.

    Args:
        lower: Lowest position of each arm joint [rad] or [m].  # (n,)
        upper: Highest position of each arm joint [rad] or [m].  # (n,)
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.lower = np.array(lower, dtype=float)  # (n,)
        self.upper = np.array(upper, dtype=float)  # (n,)
        self.lower_l, self.upper_l = self.lower.tolist(), self.upper.tolist()
        # one range for all joints (as on the IMPROV arms): the limit test is a min and a max
        uniform = len(set(self.lower_l)) == 1 and len(set(self.upper_l)) == 1
        self._uniform = (self.lower_l[0], self.upper_l[0]) if uniform else None
        self._masks: dict[int, tuple[np.ndarray, np.ndarray, tuple[int, ...]]] = {}

    def next_trial(self, L: Linearisation, qa: np.ndarray) -> np.ndarray:
        """The next trial from the accepted ``qa`` (n,): the damped normal equations
        ``L.A dq = L.b`` solved (``dq``'s buffer is new each call, so it holds the trial), and
        held at the limits where it leaves one or the solve fails.  # (n,)"""
        _, dq, info = _dposv(L.A, L.b)
        q = _subtract(qa, dq, out=dq)
        if info != 0:
            return self.held_step(L, qa, q)
        ql = q.tolist()  # finite: the factorisation succeeded
        lim = self._uniform
        if lim is not None:
            if min(ql) < lim[0] or max(ql) > lim[1]:  # a limit left
                return self.held_fast(L, qa, ql)
            return q
        # equal lengths: zip's strict keyword alone costs a twentieth of a step
        for x, lo, hi in zip(ql, self.lower_l, self.upper_l):  # noqa: B905
            if x < lo or x > hi:  # a limit left
                return self.held_fast(L, qa, ql)
        return q

    def held_step(self, L: Linearisation, qa: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Re-solve with the joints that would leave their range held at the limit.

        From the damped normal equations in ``L``: the free joints' block, their right-hand
        side plus the coupling to the held joints' move; the held rows and columns are
        replaced by the identity (their solved move is 0).  # (n,)
        """
        lo, hi = self.lower, self.upper
        held = np.minimum(np.maximum(step, lo), hi)
        free = held == step  # (n,) the joints the step keeps inside their range
        h = held - qa  # (n,) the held joints' move
        h[free] = 0.0
        A = L.A * np.multiply.outer(free, free)  # (n, n)
        A.ravel()[:: len(lo) + 1] += ~free
        rhs = (L.b + L.A @ h) * free  # (n,)
        _, dq, info = lapack.dposv(A, rhs)
        if info != 0:
            dq = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return np.minimum(np.maximum(qa - dq + h, lo), hi)

    def held_fast(self, L: Linearisation, qa: np.ndarray, step: list[float]) -> np.ndarray:
        """:meth:`held_step` for a finite ``step`` (the factorisation succeeded), bit for bit:
        the held joints and their moves found on Python floats, the mask of the free joints'
        block looked up per set of held joints (the same products, the held diagonal 1).
        # (n,)"""
        lo_l, hi_l = self.lower_l, self.upper_l
        hl = [0.0] * len(step)  # the held joints' move, 0 for the free ones
        key = 0
        for i, (x, a) in enumerate(zip(step, qa.tolist())):  # noqa: B905
            if x < lo_l[i]:
                hl[i], key = lo_l[i] - a, key | 1 << i
            elif x > hi_l[i]:
                hl[i], key = hi_l[i] - a, key | 1 << i
        masks = self._masks.get(key)
        if masks is None:
            free = np.array([0.0 if key >> i & 1 else 1.0 for i in range(len(step))])
            held = tuple(i for i in range(len(step)) if key >> i & 1)
            masks = self._masks[key] = (np.multiply.outer(free, free), free, held)
        mask, free, held = masks
        A = L.A * mask  # (n, n)
        for j in held:
            A[j, j] = 1.0
        h = np.array(hl)  # (n,)
        rhs = (L.b + L.A @ h) * free  # (n,)
        _, dq, info = _dposv(A, rhs)
        if info != 0:
            dq = np.linalg.lstsq(A, rhs, rcond=None)[0]
        q = qa - dq
        q += h
        np.maximum(q, self.lower, out=q)
        return np.minimum(q, self.upper, out=q)

    def __repr__(self) -> str:
        return f"JointRange(n={len(self.lower_l)}, uniform={self._uniform is not None})"
