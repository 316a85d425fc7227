"""The whole chain on one scene: demonstrations -> task model -> trajectory -> best robot ->
generated controller run in the MuJoCo twin (``flexauto demo``)."""

from flexauto.pipeline.chain import NEW_PICK_PLACE, SceneOutcome, run_chain

__all__ = ["NEW_PICK_PLACE", "SceneOutcome", "run_chain"]
