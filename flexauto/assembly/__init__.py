"""Assemblies: enumeration, the MJCF assembler, the pinocchio model, D-H table and URDF."""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.assembly.assembly import Assembly, JointInfo
    from flexauto.assembly.dh import DHRow, DHTable, dh_table
    from flexauto.assembly.enumerate import count_assemblies, iter_assemblies, raw_orderings
    from flexauto.assembly.export import write_robot_dir
    from flexauto.assembly.mjcf import assembly_spec, build_mjmodel, compile_spec, place_in_scene
    from flexauto.assembly.pinocchio_model import RobotModel, build_pinocchio
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.assembly.urdf import urdf_string

__all__ = [
    "Assembly",
    "DHRow",
    "DHTable",
    "JointInfo",
    "RobotModel",
    "assembly_spec",
    "build_mjmodel",
    "build_pinocchio",
    "compile_spec",
    "count_assemblies",
    "dh_table",
    "iter_assemblies",
    "load_robot",
    "place_in_scene",
    "raw_orderings",
    "urdf_string",
    "write_robot_dir",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
