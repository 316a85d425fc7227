"""flexauto: flexible automation by demonstration.

Demonstrations -> Riemannian TP-GMM task model -> the best modular robot for the task ->
its generated controller, proven in a MuJoCo digital twin and run over CAN.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.assembly import (
        Assembly,
        DHTable,
        RobotModel,
        build_mjmodel,
        build_pinocchio,
        count_assemblies,
        dh_table,
        iter_assemblies,
        load_robot,
        place_in_scene,
        raw_orderings,
        write_robot_dir,
    )
    from flexauto.backends import (
        ForcePulse,
        JointState,
        MujocoPlant,
        Plant,
        PlantOptions,
        find_scene,
    )
    from flexauto.backends.can import CanConfig, CanFault, CanPlant, CanTwin, make_can_plant
    from flexauto.control import (
        Controller,
        ControlModel,
        Gains,
        RunOptions,
        RunResult,
        TaskReference,
        run_task,
    )
    from flexauto.demos import Demonstration, DemoSet
    from flexauto.errors import (
        AssemblyError,
        BackendError,
        ControlError,
        DemoError,
        FlexautoError,
        FlexautoWarning,
        ModelError,
        ModuleError,
        PbdError,
        SceneError,
        SynthesisError,
    )
    from flexauto.geometry import SE3
    from flexauto.modules import ModuleData, ModuleLibrary, ModuleSet
    from flexauto.pbd import (
        TPGMM,
        Manifold,
        TaskFrame,
        TaskModel,
        TaskTrajectory,
        gaussian_product,
        select_components,
    )
    from flexauto.pipeline import ValidationReport, run_chain, validate_scene
    from flexauto.synthesis import (
        FeasibilityReport,
        IKSolver,
        SynthesisResult,
        SynthesisTask,
        check_assembly,
        make_executor,
        synthesize,
        write_outputs,
    )
    from flexauto.viz import save_run

__version__ = "0.1.0"
__all__ = [
    "SE3",
    "TPGMM",
    "Assembly",
    "AssemblyError",
    "BackendError",
    "CanConfig",
    "CanFault",
    "CanPlant",
    "CanTwin",
    "ControlError",
    "ControlModel",
    "Controller",
    "DHTable",
    "DemoError",
    "DemoSet",
    "Demonstration",
    "FeasibilityReport",
    "FlexautoError",
    "FlexautoWarning",
    "ForcePulse",
    "Gains",
    "IKSolver",
    "JointState",
    "Manifold",
    "ModelError",
    "ModuleData",
    "ModuleError",
    "ModuleLibrary",
    "ModuleSet",
    "MujocoPlant",
    "PbdError",
    "Plant",
    "PlantOptions",
    "RobotModel",
    "RunOptions",
    "RunResult",
    "SceneError",
    "SynthesisError",
    "SynthesisResult",
    "SynthesisTask",
    "TaskFrame",
    "TaskModel",
    "TaskReference",
    "TaskTrajectory",
    "ValidationReport",
    "__version__",
    "build_mjmodel",
    "build_pinocchio",
    "check_assembly",
    "count_assemblies",
    "dh_table",
    "find_scene",
    "gaussian_product",
    "iter_assemblies",
    "load_robot",
    "make_can_plant",
    "make_executor",
    "place_in_scene",
    "raw_orderings",
    "run_chain",
    "run_task",
    "save_run",
    "select_components",
    "synthesize",
    "validate_scene",
    "write_outputs",
    "write_robot_dir",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
