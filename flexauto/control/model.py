"""The controller's view of an assembly: the one arm model.

The controller uses :class:`~flexauto.assembly.arm.ArmModel` (joint split, limits, tool
convention, pinocchio model from module data), the same model synthesis and ``check`` use.
Model mismatch for robustness tests (payload, friction) is applied on the controller's side
only, with :meth:`ArmModel.with_model_error` (or the ``payload_error`` / ``friction_error`` /
``payload_mass`` arguments of :meth:`ArmModel.from_assembly`).
"""

from __future__ import annotations

from flexauto.assembly.arm import ArmModel, arm_joint_mask

__all__ = ["ControlModel", "arm_joint_mask"]

ControlModel = ArmModel  # the name the controller code and its users know
