"""The tcp group of one assembly as the ``tcp collision`` cut checks it
(:mod:`flexauto.synthesis.tcp_group`): its collision geoms in the tcp frame, the pairs they
form with the scene and the world group, how deep each pair may touch (:class:`GroupShape`,
built by :class:`~flexauto.synthesis.tcp_shape.TcpShapes`), and the other geoms' bounding
boxes and planes the depth bounds need (:class:`PairBounds`)."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL
from flexauto.synthesis.rest import REST_MARGIN
from flexauto.synthesis.wrist import FLOAT_SLACK

__all__ = ["TCP_MARGIN", "GroupShape", "PairBounds"]

TCP_MARGIN = REST_MARGIN  # [m]: a contact must be this much deeper than its limit to count


class PairBounds(NamedTuple):
    """The other geoms of the pairs, for the depth bounds (world axes, fixed while checked).

    Attributes:
        solid: Pairs whose other geom is not a plane.  # (S,)
        centre: Their other geom's centre [m].  # (S, 3)
        frame: Its axes (columns).  # (S, 3, 3)
        lo: Its bounding box's low corner in those axes, about the centre [m].  # (S, 3)
        hi: The high corner [m].  # (S, 3)
        flat: Pairs whose other geom is a plane.  # (F,)
        point: A point of the plane [m].  # (F, 3)
        up: Its normal.  # (F, 3)
        box: The tcp group geom's bounding box in its own frame (centre, half sizes).  # (F, 6)
    """

    solid: np.ndarray
    centre: np.ndarray
    frame: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    flat: np.ndarray
    point: np.ndarray
    up: np.ndarray
    box: np.ndarray

    @classmethod
    def of(
        cls, m: mujoco.MjModel, d: mujoco.MjData, mine: np.ndarray, first: np.ndarray,
        second: np.ndarray,
    ) -> PairBounds:  # fmt: skip
        """The bounds of the pairs ``(mine[first], second)`` with ``d`` as placed."""
        plane = m.geom_type[second] == mujoco.mjtGeom.mjGEOM_PLANE
        solid, flat = np.flatnonzero(~plane), np.flatnonzero(plane)
        h, f = second[solid], second[flat]
        box = m.geom_aabb[h]
        return cls(
            solid, d.geom_xpos[h].copy(), d.geom_xmat[h].reshape(-1, 3, 3).copy(),
            box[:, :3] - box[:, 3:], box[:, :3] + box[:, 3:], flat, d.geom_xpos[f].copy(),
            d.geom_xmat[f].reshape(-1, 3, 3)[:, :, 2].copy(), m.geom_aabb[mine[first[flat]]],
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class GroupShape:
    """The geoms rigid with the tcp of one assembly and the geoms they may hit.

    Attributes:
        geoms: The tcp group's collision geoms (ids in the :class:`TcpGroup`'s model).  # (K,)
        position: Their centres in the tcp frame [m].  # (K, 3)
        rotation: Their orientations in the tcp frame.  # (K, 3, 3)
        reach: Farthest distance of a point of each from the tcp [m] (bounding sphere).  # (K,)
        radius: Farthest distance of a point of each from the tool axis [m].  # (K,)
        first: Per pair, the tcp group geom (index into ``geoms``).  # (P,)
        second: Per pair, the other geom (scene or world group, model id).  # (P,)
        limit: Per pair, how deep a contact may be without being a collision [m].  # (P,)
        fixed: The world group's geoms and their world poses (centre, 3x3 orientation).
        names: Per tcp group geom, its body as the assembled model names it (``m<k>_<body>``).
        bounds: What the depth bounds of the pairs need of the other geoms (they do not move).
    """

    geoms: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    reach: np.ndarray
    radius: np.ndarray
    first: np.ndarray
    second: np.ndarray
    limit: np.ndarray
    fixed: tuple[np.ndarray, np.ndarray, np.ndarray]
    names: tuple[str, ...]
    bounds: PairBounds

    @functools.cached_property
    def need(self) -> np.ndarray:
        """Per pair, the depth at a tcp pose beyond which the pair collides at every pose
        within the IK's tolerances of it: the limit, plus the farthest a point of the tcp
        group's geom can move (``POSITION_TOL + reach ROTATION_TOL``), ``TCP_MARGIN`` and
        rounding [m].  # (P,)"""
        move = POSITION_TOL + self.reach * ROTATION_TOL + FLOAT_SLACK + TCP_MARGIN  # (K,)
        return self.limit + move[self.first]

    def __repr__(self) -> str:
        return f"GroupShape(geoms={len(self.geoms)}, pairs={len(self.first)})"
