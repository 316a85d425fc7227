"""Plants the generated controller drives: the MuJoCo digital twin (CAN backends follow).

Every backend implements :class:`Plant` (read joint state, apply torques, advance one control
period, close), so the same :class:`~flexauto.control.Controller` runs on any of them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.backends.base import JointState, Plant
    from flexauto.backends.collision import CollisionCheck
    from flexauto.backends.contact import ContactPlan, plan_contact, press_depth
    from flexauto.backends.disturbance import ForcePulse
    from flexauto.backends.mujoco_plant import ENCODER_RESOLUTION, MujocoPlant, PlantOptions
    from flexauto.backends.scene import SCENES_ROOT, SceneSetup, build_world, find_scene

__all__ = [
    "ENCODER_RESOLUTION",
    "SCENES_ROOT",
    "CollisionCheck",
    "ContactPlan",
    "ForcePulse",
    "JointState",
    "MujocoPlant",
    "Plant",
    "PlantOptions",
    "SceneSetup",
    "build_world",
    "find_scene",
    "plan_contact",
    "press_depth",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
