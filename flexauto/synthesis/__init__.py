"""Robot generator: hierarchical synthesis of the optimal modular assembly for a task.

Stages, in order: rules (the enumerator) -> DOF -> reach -> kinematic + static (seeded
adaptive-LM IK along the path, static torques) -> collision (MuJoCo contacts) -> time scaling
(toppra) -> dynamics (``mj_inverse`` replay) -> rank; the rules, DOF and reach stages are one
pruned tree search (:class:`PrunedSearch`) that cuts partial assemblies early. Entry points:
:class:`SynthesisTask`, :func:`synthesize`, :func:`write_outputs`, :func:`check_assembly`,
:class:`IKSolver`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination, StageOutcome
    from flexauto.synthesis.cheap import DofStage, ModuleTable, ReachStage, RulesStage
    from flexauto.synthesis.closed_loop import (
        ClosedLoopOutcome,
        ClosedLoopStage,
        closed_loop_stage,
    )
    from flexauto.synthesis.collision import CollisionStage, SceneModel
    from flexauto.synthesis.dynamics import DynamicReplayStage, mujoco_torques
    from flexauto.synthesis.executor import (
        LocalExecutor,
        RayExecutor,
        SerialExecutor,
        make_executor,
    )
    from flexauto.synthesis.feasibility import FeasibilityReport, PoseCheck, check_assembly
    from flexauto.synthesis.ik import IKResult, IKSolver, fk_batch
    from flexauto.synthesis.journal import Journal, read_journal
    from flexauto.synthesis.kinematic import KinematicStaticStage, static_torques
    from flexauto.synthesis.pipeline import FunnelRow, SynthesisResult, evaluate, synthesize
    from flexauto.synthesis.rank import OBJECTIVES, RankEntry, rank
    from flexauto.synthesis.report import result_json, write_outputs
    from flexauto.synthesis.search import PrunedSearch, SearchStats
    from flexauto.synthesis.task import SynthesisTask
    from flexauto.synthesis.timing import TimeScalingStage, joint_torques

__all__ = [
    "OBJECTIVES",
    "Candidate",
    "CandidateArm",
    "ClosedLoopOutcome",
    "ClosedLoopStage",
    "CollisionStage",
    "DofStage",
    "DynamicReplayStage",
    "Elimination",
    "FeasibilityReport",
    "FunnelRow",
    "IKResult",
    "IKSolver",
    "Journal",
    "KinematicStaticStage",
    "LocalExecutor",
    "ModuleTable",
    "PoseCheck",
    "PrunedSearch",
    "RankEntry",
    "RayExecutor",
    "ReachStage",
    "RulesStage",
    "SceneModel",
    "SearchStats",
    "SerialExecutor",
    "StageOutcome",
    "SynthesisResult",
    "SynthesisTask",
    "TimeScalingStage",
    "check_assembly",
    "closed_loop_stage",
    "evaluate",
    "fk_batch",
    "joint_torques",
    "make_executor",
    "mujoco_torques",
    "rank",
    "read_journal",
    "result_json",
    "static_torques",
    "synthesize",
    "write_outputs",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
