"""Campaigns over the stages below.

:func:`run_chain` is the whole chain on one scene: demonstrations -> task model -> trajectory ->
best robot -> generated controller run in the MuJoCo twin (``flexauto demo``).
:func:`validate_scene` runs many new task contexts through reproduce -> check -> run
(``flexauto validate``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.pipeline.chain import NEW_PICK_PLACE, SceneOutcome, run_chain
    from flexauto.pipeline.validate import ContextResult, ValidationReport, validate_scene

__all__ = [
    "NEW_PICK_PLACE",
    "ContextResult",
    "SceneOutcome",
    "ValidationReport",
    "run_chain",
    "validate_scene",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
