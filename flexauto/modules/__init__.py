"""Module data, module libraries (MJCF fragments, timor databases) and module sets."""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.modules.data import Body, Connector, Geom, Identity, Inertial, Joint, ModuleData
    from flexauto.modules.inventory import inventory_library
    from flexauto.modules.library import ModuleLibrary, default_library_dir
    from flexauto.modules.sets import AssemblyRules, ModuleSet

__all__ = [
    "AssemblyRules",
    "Body",
    "Connector",
    "Geom",
    "Identity",
    "Inertial",
    "Joint",
    "ModuleData",
    "ModuleLibrary",
    "ModuleSet",
    "default_library_dir",
    "inventory_library",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
