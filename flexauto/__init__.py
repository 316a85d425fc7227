"""flexauto: flexible automation by demonstration.

Demonstrations -> Riemannian TP-GMM task model -> the best modular robot for the task ->
its generated controller, proven in a MuJoCo digital twin and run over CAN.
"""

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
from flexauto.errors import (
    AssemblyError,
    BackendError,
    ControlError,
    DemoError,
    FlexautoError,
    ModelError,
    ModuleError,
    PbdError,
    SceneError,
    SynthesisError,
)
from flexauto.geometry import SE3
from flexauto.modules import ModuleData, ModuleLibrary, ModuleSet

__version__ = "0.1.0"

__all__ = [
    "SE3",
    "Assembly",
    "AssemblyError",
    "BackendError",
    "ControlError",
    "DHTable",
    "DemoError",
    "FlexautoError",
    "ModelError",
    "ModuleData",
    "ModuleError",
    "ModuleLibrary",
    "ModuleSet",
    "PbdError",
    "RobotModel",
    "SceneError",
    "SynthesisError",
    "__version__",
    "build_mjmodel",
    "build_pinocchio",
    "count_assemblies",
    "dh_table",
    "iter_assemblies",
    "load_robot",
    "place_in_scene",
    "raw_orderings",
    "write_robot_dir",
]
