"""The exception hierarchy of flexauto.

Every error raised on bad input derives from :class:`FlexautoError`. Its message names the bad
value, where it came from (file, row, module, frame) and what would be accepted. The CLI turns
any of them into one line on stderr and exit code 2.
"""

from __future__ import annotations

__all__ = [
    "AssemblyError",
    "BackendError",
    "ControlError",
    "DemoError",
    "FlexautoError",
    "FlexautoWarning",
    "ModelError",
    "ModuleError",
    "PbdError",
    "SceneError",
    "SynthesisError",
]


class FlexautoError(Exception):
    """Root of all flexauto errors."""


class FlexautoWarning(UserWarning):
    """Input that is read, but not as written (a field ignored as timor ignores it, a pose
    re-orthonormalised); the message names the file and what. The CLI prints it as one
    stderr line ``flexauto CMD: warning: ...``."""


class ModuleError(FlexautoError):
    """A module file, module database or module set is invalid."""


class AssemblyError(FlexautoError):
    """An assembly string or module sequence cannot be built."""


class ModelError(FlexautoError):
    """MuJoCo or pinocchio rejected a model built from module data."""


class DemoError(FlexautoError):
    """A demonstration folder or file is invalid."""


class PbdError(FlexautoError):
    """A task model cannot be learned or reproduced."""


class SceneError(FlexautoError):
    """A scene folder or task configuration is invalid."""


class SynthesisError(FlexautoError):
    """A synthesis task or its configuration is invalid (an infeasible task is a result)."""


class ControlError(FlexautoError):
    """A controller cannot be generated or a run is misconfigured."""


class BackendError(FlexautoError):
    """A plant (MuJoCo, CAN twin, CAN hardware) is misconfigured or failed."""
