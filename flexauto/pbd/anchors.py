"""What a frame sees of the other task frames and of the tool, as vectors.

The frame conditioning (:mod:`flexauto.pbd.context`) writes each frame's local tool pose as four
vectors (the tool position and its three axes scaled to :data:`RADIUS`, :func:`tool_vectors`)
and regresses them on the other frames' origins and axis tips seen from that frame
(:func:`anchors`): a motion made of poses rigidly attached to frames is linear in those.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexauto.geometry import qmatrix
from flexauto.pbd.frames import TaskFrame

__all__ = ["RADIUS", "anchors", "tool_vectors"]

RADIUS = 0.1  # [m] axis tips of frames and tool: makes the gains of axes and origins alike


def anchors(frames: Sequence[TaskFrame], j: int) -> np.ndarray:
    """The other frames' origins and axis tips seen from frame ``j``.  # (3, 4 (P - 1))

    For every other frame ``k``: ``A_j⁻¹ (b_k - b_j)`` and ``RADIUS A_j⁻¹ A_k e_i`` (the axis tips
    relative to that origin).
    """
    fj = frames[j]
    cols = []
    for k, fk in enumerate(frames):
        if k == j:
            continue
        cols.append(np.linalg.solve(fj.A, fk.b - fj.b)[:, None])
        cols.append(RADIUS * np.linalg.solve(fj.A, fk.A))
    return np.hstack(cols) if cols else np.zeros((fj.b.size, 0))


def tool_vectors(x: np.ndarray) -> np.ndarray:
    """Position and ``RADIUS`` times the axes of local poses ``[x, y, z, qw, qx, qy, qz, ...]``.

    Shapes: ``(T, A) -> (T, 4, 3)``.
    """
    q = x[:, 3:7] / np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
    return np.concatenate([x[:, None, :3], RADIUS * np.swapaxes(qmatrix(q), 1, 2)], axis=1)
