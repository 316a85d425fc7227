"""The collision rules as the start-up planner's veto: a callable with its own scratch data.

:class:`CollisionCheck` holds one :class:`~flexauto.backends.collision.CollisionRules` built on
the compiled world and one ``MjData`` of it: calling it is the yes/no check the planner's veto
asks (:meth:`CollisionRules.collides <flexauto.backends.collision.CollisionRules.collides>`),
:meth:`CollisionCheck.verdict` names the collision, :meth:`CollisionCheck.deepest` says how
deep the deepest counted contact is (what a run asks of every measured configuration).
Importable from :mod:`flexauto.backends.collision` as before.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly

__all__ = ["CollisionCheck"]


class CollisionCheck:
    """``CollisionRules`` as a callable veto for the start-up planner (its own ``MjData``).

    Args:
        model: Compiled world (robot in scene).
        assembly: The assembly in it.
        scene_bodies: The scene's collision bodies (None: every non-robot body but
            ``exclude``).
        exclude: Bodies never counted when no list is given (the task's object).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        assembly: Assembly,
        scene_bodies: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
    ) -> None:
        from flexauto.backends.collision import CollisionRules  # (collision re-exports this)

        self.rules = CollisionRules.build(model, assembly, scene_bodies, exclude)
        self.data = mujoco.MjData(model)
        self.last: str = ""

    def verdict(self, q: npt.ArrayLike) -> str:
        """Empty if robot configuration ``q`` is free, else the collision.  # (nq_robot,)"""
        self.last = self.rules.verdict(q, self.data)
        return self.last

    def deepest(self, q: npt.ArrayLike) -> tuple[float, str]:
        """:meth:`CollisionRules.deepest` at robot configuration ``q``: depth [m] and what
        touches what.  # (nq_robot,)"""
        return self.rules.deepest(q, self.data)

    def __call__(self, q: npt.ArrayLike) -> bool:
        """Whether robot configuration ``q`` collides (not named: :attr:`last` is what
        :meth:`verdict` said last).  # (nq_robot,)"""
        return self.rules.collides(q, self.data)
