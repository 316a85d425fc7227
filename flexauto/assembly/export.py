"""Writing a robot folder: ``robot.xml``, ``robot.urdf``, ``dh.json``, ``assembly.json``.

``robot.xml`` is portable and exact (:func:`~flexauto.assembly.mjcf_xml.portable_xml`): no
``<frame>`` elements (dm_control's ``mjcf.from_path`` reads it) and every mass, inertia and
pose at full double precision, so it compiles to the in-memory model.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.dh import dh_table
from flexauto.assembly.mjcf import assembly_spec, compile_spec
from flexauto.assembly.mjcf_xml import portable_xml
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.assembly.robot_dir import assembly_summary, copy_meshes, write_atomic
from flexauto.assembly.urdf import urdf_string
from flexauto.files import json_text
from flexauto.modules.library import ModuleLibrary

__all__ = ["write_robot_dir"]


def _relocate_meshes(xml: str, meshes: dict[Path, str]) -> str:
    """Point the MJCF's mesh files at the copies inside the robot folder.

    (Writing the spec compiles it, so the paths must stay absolute until then.)
    """
    root = ET.fromstring(xml)
    for mesh in root.iter("mesh"):
        file = mesh.get("file")
        if file is not None and Path(file) in meshes:
            mesh.set("file", meshes[Path(file)])
    for compiler in root.iter("compiler"):
        compiler.attrib.pop("meshdir", None)
    return ET.tostring(root, encoding="unicode") + "\n"


def write_robot_dir(assembly: Assembly, library: ModuleLibrary, out: Path | str) -> dict[str, Path]:
    """Write the models of ``assembly`` into ``out`` (meshes copied to ``out/meshes``).

    Every file is written atomically; the MJCF is compiled before it is written.

    Returns:
        The written files by kind (``mjcf``, ``urdf``, ``dh``, ``assembly``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meshes = copy_meshes(assembly, out)
    spec = assembly_spec(assembly)
    what = f"assembly {assembly.sequence!r}"
    compile_spec(spec, what)
    robot = build_pinocchio(assembly)
    files = {
        "mjcf": out / "robot.xml",
        "urdf": out / "robot.urdf",
        "dh": out / "dh.json",
        "assembly": out / "assembly.json",
    }
    write_atomic(files["mjcf"], _relocate_meshes(portable_xml(spec, what), meshes))
    write_atomic(files["urdf"], urdf_string(robot, meshes))
    write_atomic(files["dh"], json_text(dh_table(robot).to_dict()))
    write_atomic(files["assembly"], json_text(assembly_summary(assembly, library)))
    return files
