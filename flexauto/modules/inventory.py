"""Inventories over any module library: a module set TOML that names its own library.

A set file may say where its modules come from::

    library = "../../../shared/data/timor_improv/modules.json"   # or a fragment folder
    repair_inertia = true
    end_effectors = ["pen", "gripper"]

    [tools]                    # tools from another library, mounted on the database's flange
    library = "modules_xml"    # the shipped fragments (default), or a folder path
    mount = "eef"              # connector type of the flange the tools sit on (a timor
                               # database's flanges: eef, the one type accepted there)
    size = 1                   # connector size the tools fit (default: the flanges' size)

Paths are relative to the TOML file (``$VARS`` and ``~`` are expanded). The modules of the
database keep their connectors (type, gender, size), which decide what mates with what. When
``[tools]`` is given, every database module whose ``eef`` connector has that type and size
becomes a flange link (its ``eef`` connector a distal connector, ``tcp`` removed), and every
tool gets a proximal connector of that type and size: only flanges take tools, and a flange
whose ``eef`` connector has another size (IMPROV's L7, size 3) takes none: it becomes a link
without a distal connector, so no assembly uses it (the tools close every chain). Without
``size`` the tools fit the database's flanges when they all have one size (timor's geometric
primitive modules: size ``[]``, i.e. 0); when the flanges differ, or no flange has the size
given, the set is refused with the sizes found (a silent "no assembly" would hide it).

The combined library's ``root`` is the set file itself, so :meth:`ModuleLibrary.load` of the
TOML path rebuilds it in worker processes and from a robot folder's ``assembly.json``. With
``--module-db PATH --inventory counts.toml`` the root is ``PATH::counts.toml``.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from flexauto.errors import ModuleError
from flexauto.files import read_json, read_toml
from flexauto.modules.data import Connector, ModuleData, size_text
from flexauto.modules.library import ModuleLibrary, default_library_dir
from flexauto.modules.timor_fields import connector_gender, connector_size, entries

__all__ = ["SEPARATOR", "inventory_library", "read_set_toml", "resolve_path"]

Size = float | tuple[float, ...]  # a connector size (see flexauto.modules.data.sizes_fit)

SEPARATOR = "::"  # between a --module-db override and the inventory file in a library root
_TOOL_KEYS = {"library", "mount", "size"}


def read_set_toml(path: Path) -> dict[str, Any]:
    """The content of a set file.

    Raises:
        ModuleError: The file is unreadable, not UTF-8 or not valid TOML.
    """
    return read_toml(path, ModuleError)


def resolve_path(value: object, base: Path, where: str) -> Path:
    """A path from a set file: ``$VARS`` and ``~`` expanded, relative to ``base``.

    Raises:
        ModuleError: ``value`` is not a string.
    """
    if not isinstance(value, str) or not value:
        raise ModuleError(f"{where} = {value!r} must be a path (string)")
    path = Path(os.path.expanduser(os.path.expandvars(value)))
    return path if path.is_absolute() else (base / path).resolve()


def _eef_connectors(db: Path) -> dict[str, tuple[str, Size]]:
    """Module ID -> (gender, size) of its ``eef`` connector, read from a timor database."""
    out: dict[str, tuple[str, Size]] = {}
    raw = read_json(db, ModuleError, max_depth=64, allow_nan=True)
    for entry in raw.get("modules", []) if isinstance(raw, dict) else raw:
        mid = str(entry.get("header", {}).get("ID", ""))
        where = f"{db}: module '{mid}'"
        for body in entries(entry, "bodies", where):
            for c in entries(body, "connectors", where):
                if c.get("type") == "eef":
                    size = connector_size(c.get("size"), f"{db}: module '{mid}', eef connector")
                    out[mid] = (connector_gender(c.get("gender")), size)
    return out


def _flange(module: ModuleData, mount: str, gender: str, size: Size) -> ModuleData:
    """``module`` with its tcp turned into a distal connector tools mate with."""
    assert module.tcp is not None
    body, pose = module.tcp
    distal = Connector("distal", body, pose, mount, gender, size)
    return replace(module, kind="link", connectors=(*module.connectors, distal), tcp=None)


def _tool(module: ModuleData, mount: str, size: Size, where: str) -> ModuleData:
    """``module`` (an end-effector) with a proximal connector of the flange's type and size."""
    old = module.connector("proximal")
    if module.kind != "eef" or old is None:
        raise ModuleError(
            f"{where}: tool {module.name!r} is a {module.kind} module"
            f"{'' if old else ' without a proximal connector'}; tools must be end-effectors"
        )
    new = Connector("proximal", old.body, old.pose, mount, "f", size)
    others = tuple(c for c in module.connectors if c.name != "proximal")
    return replace(module, connectors=(new, *others))


def _library_path(raw: dict[str, Any], path: Path, module_db: Path | str | None) -> Path:
    """The module library of a set file: ``module_db``, else the file's ``library``.

    Raises:
        ModuleError: Neither is given, or the library does not exist.
    """
    if module_db is not None:
        db = Path(module_db).resolve()
    elif "library" in raw:
        db = resolve_path(raw["library"], path.parent, f"{path}: library")
    else:
        raise ModuleError(
            f'{path}: names no module library; add library = "<modules.json or folder>" '
            "or give --module-db PATH"
        )
    if not db.exists():
        raise ModuleError(f"{path}: library {db} not found")
    return db


def _tool_size(
    base: ModuleLibrary,
    eefs: dict[str, tuple[str, Size]],
    size: object,
    where: str,
    counted: set[str] | None = None,
) -> Size:
    """The connector size the tools fit: ``[tools] size``, else the flanges' one size (of
    the flanges the set counts, ``counted``, when it counts any; else of the database's).

    Raises:
        ModuleError: ``size`` is not a number; no flange of the database has that size; or
            ``size`` is not given and the flanges have several sizes.
    """
    if size is not None and (not isinstance(size, int | float) or isinstance(size, bool)):
        raise ModuleError(f"{where}: tools.size = {size!r} must be a number")
    flanges: dict[Size, list[str]] = {}
    for name, module in base.modules.items():
        if module.kind == "eef" and module.tcp is not None and name in eefs:
            flanges.setdefault(eefs[name][1], []).append(module.label)
    found = "; ".join(f"size {size_text(s)}: {', '.join(sorted(n))}"
                      for s, n in sorted(flanges.items(), key=lambda kv: repr(kv[0])))  # fmt: skip
    if size is None:
        mine = {eefs[n][1] for n in counted or () if n in eefs and base.modules[n].kind == "eef"}
        if len(mine) == 1:  # the set's own flanges agree: the database's others do not matter
            return next(iter(mine))
        if len(flanges) > 1:
            raise ModuleError(
                f"{where}: the database's flanges (eef connectors) differ ({found}); "
                "say which the tools fit: [tools] size = <one of those sizes>"
            )
        return next(iter(flanges), 1.0)  # a fragment folder has no eef sizes: 1 as before
    if flanges and float(size) not in flanges:
        raise ModuleError(
            f"{where}: tools.size = {size!r} fits no flange of the database ({found})"
        )
    return float(size)


def _with_flanges(
    base: ModuleLibrary, eefs: dict[str, tuple[str, Size]], mount: str, size: Size
) -> dict[str, ModuleData]:
    """The modules of ``base`` with every end-effector turned into a tool flange.

    A flange whose connector size is not ``size`` (no tool fits it) becomes a plain link.
    """
    modules: dict[str, ModuleData] = {}
    for name, module in base.modules.items():
        gender, csize = eefs.get(name, ("m", size))
        if module.kind == "eef" and module.tcp is not None:
            if csize == size:
                module = _flange(module, mount, gender, csize)
            else:  # a flange no tool fits: it can neither close the chain nor be followed
                module = replace(module, kind="link", tcp=None)
        modules[name] = module
    return modules


def inventory_library(path: Path | str, module_db: Path | str | None = None) -> ModuleLibrary:
    """The library a set file names (with its tools mounted), or None when it names none.

    Args:
        path: The set TOML.
        module_db: A database or folder that replaces the file's ``library`` (``--module-db``).

    Raises:
        ModuleError: The file names no library and none is given, the library cannot be read,
            a tool is unknown or not an end-effector, or ``[tools]`` has unknown keys.
    """
    path = Path(path).resolve()
    raw = read_set_toml(path)
    db = _library_path(raw, path, module_db)
    repair = raw.get("repair_inertia", False)
    if not isinstance(repair, bool):
        raise ModuleError(f"{path}: repair_inertia = {repair!r} must be true or false")
    base = ModuleLibrary.load(db, repair=repair)
    tools = raw.get("tools")
    if tools is None:
        return base
    if not isinstance(tools, dict) or set(tools) - _TOOL_KEYS:
        bad = sorted(set(tools) - _TOOL_KEYS) if isinstance(tools, dict) else tools
        raise ModuleError(f"{path}: [tools] has {bad!r}; accepted keys: {sorted(_TOOL_KEYS)}")
    mount = str(tools.get("mount", "eef"))
    eefs = _eef_connectors(db) if db.suffix == ".json" else {}
    if eefs and mount != "eef":  # a timor database marks its flanges by connector type eef
        flanges = ", ".join(sorted(base.modules[n].label for n in eefs if n in base.modules))
        raise ModuleError(
            f"{path}: tools.mount = {mount!r} is no flange connector type of the database "
            f'(eef: {flanges}); accepted: mount = "eef"'
        )
    counts = raw.get("modules", {})
    counted = (
        {base.resolve(str(k)) for k, v in counts.items() if v}
        if isinstance(counts, dict)
        else set()
    )
    size = _tool_size(base, eefs, tools.get("size"), str(path), counted & set(base.modules))
    lib_value = tools.get("library", "modules_xml")
    folder = (
        default_library_dir()
        if lib_value == "modules_xml"
        else resolve_path(lib_value, path.parent, f"{path}: tools.library")
    )
    tool_lib = ModuleLibrary.load(folder)
    modules = _with_flanges(base, eefs, mount, size)
    names = raw.get("end_effectors", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ModuleError(f"{path}: end_effectors = {names!r} must be a list of tool names")
    for name in names:
        if name not in tool_lib:
            tools_there = sorted(k for k, m in tool_lib.modules.items() if m.kind == "eef")
            raise ModuleError(
                f"{path}: end_effectors: unknown tool {name!r} in {tool_lib.root}; its "
                f"end-effectors: {', '.join(tools_there)}"
            )
        key = tool_lib.resolve(name)
        if key in modules:
            raise ModuleError(
                f"{path}: tool {name!r} of {tool_lib.root} has the name of a module of {db}"
            )
        modules[key] = _tool(tool_lib[name], mount, size, str(path))
    root = Path(f"{db}{SEPARATOR}{path}") if module_db is not None else path
    return ModuleLibrary(root, modules, dict(base.defects), base.repairs, dict(base.defect_aliases))
