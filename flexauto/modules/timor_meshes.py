"""The geometry of a timor module body: its geometry entries (box, cylinder, sphere, mesh,
empty) as geoms, and collision meshes given as VRML ``.wrl`` convex decompositions (MuJoCo
cannot read VRML) split into their convex pieces, each written once as an STL file into a
cache folder (``$FLEXAUTO_CACHE`` or ``~/.cache/flexauto``, keyed by the file's content hash).
A mesh of another unreadable format is left out (the body's visual mesh replaces it,
:mod:`flexauto.modules.timor`)."""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.errors import ModuleError
from flexauto.modules.data import Geom
from flexauto.modules.plausibility import check_mesh_path
from flexauto.modules.timor_fields import length
from flexauto.modules.timor_fields import pose as read_pose

__all__ = ["timor_geoms", "vrml_convex_pieces"]

_MESH_FORMATS = (".stl", ".obj", ".msh")
_VRML_POINTS = re.compile(r"point\s*\[([^\]]*)\]")


def _cache_dir() -> Path:
    """``$FLEXAUTO_CACHE``, else ``~/.cache/flexauto``; with the cache off (``off``, ``0``,
    as for the scene cache) a temporary folder of this process: the pieces must be files
    for MuJoCo, and a folder named ``off`` in the working directory is no place for them."""
    env = os.environ.get("FLEXAUTO_CACHE")
    if env is not None and env.strip().lower() in ("off", "0", ""):
        return Path(tempfile.gettempdir()) / f"flexauto-nocache-{os.getpid()}"
    return Path(env) if env else Path.home() / ".cache" / "flexauto"


def vrml_convex_pieces(path: Path) -> list[Path]:
    """STL files of the convex pieces of a VRML convex decomposition (cached).

    Each ``point [...]`` block of the file is one piece; its convex hull (trimesh) is what
    MuJoCo collides with anyway. Hand-written: no maintained Python VRML reader exists.
    """
    import trimesh  # local: only databases with VRML pieces need it

    text = path.read_text(errors="replace")
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    folder = _cache_dir() / "convex" / f"{path.stem}-{digest}"
    blocks = _VRML_POINTS.findall(text)
    pieces = [folder / f"piece{i}.stl" for i in range(len(blocks))]
    if all(p.is_file() for p in pieces):
        return pieces
    folder.mkdir(parents=True, exist_ok=True)
    for block, target in zip(blocks, pieces, strict=True):
        points = np.array(block.replace(",", " ").split(), dtype=float).reshape(-1, 3)
        hull = trimesh.convex.convex_hull(points)
        tmp = target.with_suffix(f".{os.getpid()}.tmp")
        hull.export(tmp, file_type="stl")
        os.replace(tmp, target)
    return pieces


def timor_geoms(
    entries: list[dict[str, Any]], collision: bool, db_dir: Path, where: str
) -> list[Geom]:
    out = []
    for g in entries:
        kind, p = g.get("type"), g.get("parameters", {})
        kind = kind.lower() if isinstance(kind, str) else kind  # timor's GeometryType: BOX, box
        if kind == "empty":  # timor's EmptyGeometry: no shape
            continue
        pose = read_pose(g.get("pose", np.eye(4).tolist()), where)
        if kind == "box":
            x, y, z = (length(p, k, where) for k in "xyz")
            out.append(Geom("box", (x / 2, y / 2, z / 2), pose, collision))
        elif kind == "cylinder":
            r, z = length(p, "r", where), length(p, "z", where)
            out.append(Geom("cylinder", (r, z / 2), pose, collision))
        elif kind == "sphere":
            out.append(Geom("sphere", (length(p, "r", where),), pose, collision))
        elif kind == "mesh":
            path = db_dir / re.sub("^package://", "", str(p["file"]))  # as timor reads it
            scale = tuple(float(s) for s in p.get("scale", (1.0, 1.0, 1.0)))
            if path.suffix.lower() == ".wrl":
                check_mesh_path(path, db_dir, where)
                for piece in vrml_convex_pieces(path.resolve()):
                    out.append(Geom("mesh", (), pose, collision, piece, scale))  # type: ignore[arg-type]
                continue
            if path.suffix.lower() not in _MESH_FORMATS:
                continue  # replaced by the visual mesh below
            mesh = check_mesh_path(path, db_dir, where)
            out.append(Geom("mesh", (), pose, collision, mesh, scale))  # type: ignore[arg-type]
        elif kind is not None:
            raise ModuleError(
                f"{where}: geometry type {kind!r}; accepted: box, cylinder, sphere, mesh, empty"
            )
    return out
