"""Controller generation (paper Section II-C): from module data to torques at 500 Hz.

The second-order CLIK of eqs. (1)-(2) turns the task-space reference into ``q_d, q̇_d, q̈_d``
online; the passivity-based law ``u = NE*(q, q̇, q̇_a, q̈_a) + K r`` tracks them; the
start-up solves the IK at the first pose and moves there point-to-point. :func:`run_task`
runs a whole task on the MuJoCo twin (or any :class:`~flexauto.backends.Plant`); campaigns
over many runs (:func:`~flexauto.pipeline.validate_scene`) live in :mod:`flexauto.pipeline`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.control.clik import Clik, ClikState, dls_inverse, orientation_error
    from flexauto.control.controller import PHASES, Command, Controller
    from flexauto.control.dynamics import DynamicsTerms, ModifiedNewtonEuler
    from flexauto.control.gains import Gains
    from flexauto.control.metrics import run_metrics
    from flexauto.control.model import ControlModel, arm_joint_mask
    from flexauto.control.planner import StartPlan, plan_start
    from flexauto.control.reference import TaskReference, load_traj
    from flexauto.control.run import RunOptions, RunResult, run_task
    from flexauto.control.startup import PointToPoint, StartupMove, collision_free_via
    from flexauto.control.tracker import GripperLaw, PassivityTracker

__all__ = [
    "PHASES",
    "Clik",
    "ClikState",
    "Command",
    "ControlModel",
    "Controller",
    "DynamicsTerms",
    "Gains",
    "GripperLaw",
    "ModifiedNewtonEuler",
    "PassivityTracker",
    "PointToPoint",
    "RunOptions",
    "RunResult",
    "StartPlan",
    "StartupMove",
    "TaskReference",
    "arm_joint_mask",
    "collision_free_via",
    "dls_inverse",
    "load_traj",
    "orientation_error",
    "plan_start",
    "run_metrics",
    "run_task",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
