"""A library of modules: our MJCF fragments (``modules_xml/``) or a timor database."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from flexauto.errors import ModuleError
from flexauto.modules.data import ModuleData
from flexauto.modules.mjcf_fragment import load_fragment
from flexauto.modules.plausibility import check_module
from flexauto.modules.timor import read_timor_json, repair_inertia
from flexauto.paths import data_dir

__all__ = ["ModuleLibrary", "default_library_dir"]


def default_library_dir() -> Path:
    """``$FLEXAUTO_MODULES`` or the ``modules_xml/`` folder shipped beside the package."""
    env = os.environ.get("FLEXAUTO_MODULES")
    return Path(env) if env else data_dir("modules_xml")


@dataclass(frozen=True)
class ModuleLibrary:
    """Modules by name.

    A module whose data is defective stays in ``defects`` and raises its error when it is
    asked for, so one bad module of a database does not block assemblies of the others.

    Attributes:
        root: Folder or database file the library was read from.
        modules: Valid modules by name.
        defects: Errors of the defective modules by name.
        repairs: What ``repair_inertia`` changed, one line per body.
        defect_aliases: A defective timor module's header name -> its ID (so a set naming
            it by name gets its error, not "unknown module").
    """

    root: Path
    modules: dict[str, ModuleData]
    defects: dict[str, ModuleError] = field(default_factory=dict)
    repairs: tuple[str, ...] = ()
    defect_aliases: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_folder(cls, folder: Path | str | None = None) -> ModuleLibrary:
        """Read every ``*.xml`` fragment (with its sidecar ``*.toml``) of ``folder``.

        Raises:
            ModuleError: A fragment is invalid, or two modules have the same name.
        """
        root = Path(folder) if folder is not None else default_library_dir()
        if not root.is_dir():
            raise ModuleError(f"{root}: module library folder not found")
        modules: dict[str, ModuleData] = {}
        for path in sorted(root.glob("*.xml")):
            module = load_fragment(path, root)
            check_module(module)
            if module.name in modules:
                raise ModuleError(
                    f"{path}: duplicate module name '{module.name}' "
                    f"(also in {modules[module.name].source.name}); names must be unique"
                )
            modules[module.name] = module
        if not modules:
            raise ModuleError(f"{root}: no module fragments (*.xml) found")
        return cls(root, modules)

    @classmethod
    def from_timor_json(cls, path: Path | str, *, repair: bool = False) -> ModuleLibrary:
        """Read a timor / CoBRA ``modules.json``.

        Args:
            path: The database file.
            repair: Fix inertias that violate the triangle inequality (see ``repairs``).

        Raises:
            ModuleError: The file is malformed or two modules share an ID.
        """
        path = Path(path)
        modules: dict[str, ModuleData] = {}
        defects: dict[str, ModuleError] = {}
        aliases: dict[str, str] = {}
        repairs: list[str] = []
        for module in read_timor_json(path):
            if module.name in modules or module.name in defects:
                raise ModuleError(f"{path}: duplicate module ID '{module.name}'")
            if repair:
                module, changed = repair_inertia(module)
                repairs.extend(changed)
            try:
                check_module(module, allow_massless_bodies=True)
            except ModuleError as exc:
                defects[module.name] = exc
                if module.alias:
                    aliases[module.alias] = module.name
                continue
            modules[module.name] = module
        return cls(path, modules, defects, tuple(repairs), aliases)

    @classmethod
    def load(cls, module_db: Path | str | None = None, *, repair: bool = False) -> ModuleLibrary:
        """A timor database when ``module_db`` is a ``.json`` file, the library a module set
        names when it is a ``.toml`` set file (``DB::set.toml``: that set over ``DB``, see
        :mod:`flexauto.modules.inventory`), else a fragment folder."""
        if module_db is not None and str(module_db).endswith(".toml"):
            from flexauto.modules.inventory import SEPARATOR, inventory_library

            db, _, toml = str(module_db).rpartition(SEPARATOR)
            return inventory_library(toml, db or None)
        if module_db is not None and Path(module_db).suffix == ".json":
            return cls.from_timor_json(module_db, repair=repair)
        return cls.from_folder(module_db)

    def resolve(self, name: str) -> str:
        """The module name for ``name`` (a name, or a timor module's header name)."""
        if name in self.modules or name in self.defects:
            return name
        for key, module in self.modules.items():
            if module.alias == name:
                return key
        return self.defect_aliases.get(name, name)

    def __getitem__(self, name: str) -> ModuleData:
        key = self.resolve(name)
        if key in self.defects:
            raise self.defects[key]
        if key not in self.modules:
            # a fragment renamed on disk keeps its <mujoco model="..."> name: say which
            hint = "".join(
                f"; {m.source.name} names its module {k!r} (<mujoco model>)"
                for k, m in self.modules.items()
                if m.source.suffix == ".xml" and m.source.stem == name
            )
            raise ModuleError(
                f"{self.root}: unknown module {name!r}; known: "
                f"{', '.join(sorted(self.modules))}{hint}"
            )
        return self.modules[key]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and self.resolve(name) in self.modules

    def __iter__(self) -> Iterator[str]:
        return iter(self.modules)

    def __len__(self) -> int:
        return len(self.modules)

    def __repr__(self) -> str:
        bad = f", {len(self.defects)} defective" if self.defects else ""
        return f"ModuleLibrary({self.root.name!r}, {len(self.modules)} modules{bad})"
