"""A robot folder (``flexauto assemble --out DIR``): models plus what rebuilds them.

``assembly.json`` records the sequence and where its module data came from, so every later
command (``check``, ``run``, ``discover``) rebuilds the same :class:`Assembly` from module
data instead of trusting the exported files. A library inside the shipped data (the
``modules_xml/`` fragments, its ``sets/`` such as ``improv_kit``) is recorded relative to it,
``shipped:modules_xml/sets/improv_kit.toml``, and found again wherever flexauto is installed
(:func:`~flexauto.paths.data_dir`); other libraries by their absolute path. An absolute
path into another checkout's ``modules_xml/`` (what folders made before recorded) that does
not exist here is read as the shipped one.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from flexauto.assembly.assembly import Assembly
from flexauto.errors import AssemblyError, FlexautoError
from flexauto.files import read_json, table
from flexauto.modules.inventory import SEPARATOR
from flexauto.modules.library import ModuleLibrary
from flexauto.paths import data_dir

__all__ = ["assembly_summary", "library_path", "library_ref", "load_robot", "write_atomic"]

SHIPPED = "shipped:"  # a library path relative to the shipped data root (see the docstring)
_SHIPPED_DIR = "modules_xml"


def library_ref(root: Path | str) -> str:
    """How ``assembly.json`` records a library root: ``shipped:<path>`` for a part inside
    the shipped ``modules_xml/``, else its absolute path (parts of a ``DB::set.toml``
    root each so)."""
    shipped = data_dir(_SHIPPED_DIR).resolve()
    parts = []
    for part in str(root).split(SEPARATOR):
        path = Path(part).resolve()
        inside = path == shipped or shipped in path.parents
        parts.append(f"{SHIPPED}{path.relative_to(shipped.parent).as_posix()}" if inside
                     else str(path))  # fmt: skip
    return SEPARATOR.join(parts)


def library_path(ref: str) -> str:
    """The library root ``ref`` (``library_ref``'s form, or an absolute path) names here."""
    parts = []
    for part in ref.split(SEPARATOR):
        path = Path(part.removeprefix(SHIPPED))
        if part.startswith(SHIPPED):
            path = data_dir(_SHIPPED_DIR).parent / path
        elif not path.exists() and _SHIPPED_DIR in path.parts:
            below = path.parts[len(path.parts) - path.parts[::-1].index(_SHIPPED_DIR) :]
            moved = data_dir(_SHIPPED_DIR).joinpath(*below)
            path = moved if moved.exists() else path  # another checkout's shipped data
        parts.append(str(path))
    return SEPARATOR.join(parts)


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``path`` via a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
    os.replace(tmp, path)


def assembly_summary(assembly: Assembly, library: ModuleLibrary) -> dict[str, Any]:
    """The content of ``assembly.json``: sequence, DOF, mass [kg], reach [m], joints."""
    return {
        "sequence": assembly.sequence,
        "library": library_ref(library.root),
        "repair_inertia": bool(library.repairs),
        "dof": assembly.dof,
        "n_joints": len(assembly.joints),
        "mass": round(assembly.mass, 6),
        "reach": round(assembly.reach, 6),
        "modules": [
            {"name": m.name, "kind": m.kind, "type_id": m.identity.type_id, "mass": m.mass}
            for m in assembly.modules
        ],
        "joints": [
            {
                "name": info.name,
                "module": info.module_index,
                "kind": info.joint.kind,
                "lower": info.joint.lower,
                "upper": info.joint.upper,
                "velocity": info.joint.velocity,
                "acceleration": info.joint.acceleration,
                "peak_torque": info.joint.peak_torque,
                "passive": info.joint.passive,
                "on_tcp_chain": info.on_tcp_chain,
            }
            for info in assembly.joints
        ],
    }


def load_robot(folder: Path | str) -> tuple[Assembly, ModuleLibrary]:
    """Rebuild the assembly of a robot folder from its module data.

    Raises:
        AssemblyError: ``assembly.json`` is missing or malformed.
        ModuleError: Its module library can no longer be read.
    """
    path = Path(folder) / "assembly.json"
    if not path.is_file():
        raise AssemblyError(
            f"{folder}: not a robot folder (no assembly.json); "
            "make one with `flexauto assemble --out DIR`"
        )
    raw = table(read_json(path, AssemblyError), str(path), AssemblyError)
    for key, kind in (("sequence", str), ("library", str), ("repair_inertia", bool)):
        if key not in raw and key != "repair_inertia":
            raise AssemblyError(f"{path}: missing key '{key}'")
        if key in raw and not isinstance(raw[key], kind):
            raise AssemblyError(
                f"{path}: '{key}' = {str(raw[key])[:60]!r} must be a {kind.__name__}"
            )
    sequence, lib_path = raw["sequence"], raw["library"]
    try:
        library = ModuleLibrary.load(
            library_path(lib_path), repair=bool(raw.get("repair_inertia", False))
        )
        return Assembly.from_string(sequence, library), library
    except FlexautoError as exc:  # name the robot folder's file the library came from
        raise type(exc)(f"{path}: {exc}") from None


def copy_meshes(assembly: Assembly, out: Path) -> dict[Path, str]:
    """Copy every mesh of ``assembly`` into ``out/meshes``; returns source -> relative path."""
    mapping: dict[Path, str] = {}
    for module in assembly.modules:
        for body in module.bodies:
            for geom in body.geoms:
                if geom.mesh is not None and geom.mesh not in mapping:
                    rel = f"meshes/{geom.mesh.name}"
                    if rel in mapping.values():  # same file name from another folder
                        rel = f"meshes/{module.name}_{geom.mesh.name}"
                    (out / "meshes").mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(geom.mesh, out / rel)
                    mapping[geom.mesh] = rel
    return mapping
