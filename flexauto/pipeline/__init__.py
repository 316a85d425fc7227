"""The whole chain on one scene: demonstrations -> task model -> trajectory -> best robot ->
generated controller run in the MuJoCo twin (``flexauto demo``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.pipeline.chain import NEW_PICK_PLACE, SceneOutcome, run_chain

__all__ = ["NEW_PICK_PLACE", "SceneOutcome", "run_chain"]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
