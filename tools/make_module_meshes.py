"""Generate the STL meshes of the module library (``modules_xml/meshes/``) with trimesh.

Run from the repository root: ``python tools/make_module_meshes.py``. The link mesh is the
published IMPROV ``L1.stl`` (timor-python, MIT), copied unchanged when the shared data folder
is present; every other mesh is generated here. The outputs are committed, so users never
need to run this.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parents[1] / "modules_xml" / "meshes"
SHARED_L1 = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "timor_improv" / "STLfiles" / "L1.stl"
)


def _at(mesh: trimesh.Trimesh, xyz: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh.apply_translation(xyz)
    return mesh


def _cyl(r: float, h: float, z0: float, sections: int = 48) -> trimesh.Trimesh:
    """Cylinder of radius r and height h along z, from z0 to z0 + h."""
    return _at(trimesh.creation.cylinder(radius=r, height=h, sections=sections), (0, 0, z0 + h / 2))


def powerball(
    r_flange: float, h_flange: float, r_ball: float, z_ball: float
) -> dict[str, trimesh.Trimesh]:
    """Input flange, ball and output flange of a PowerBall-like 2-DOF module."""
    ball = trimesh.creation.icosphere(subdivisions=3, radius=r_ball)
    ring = trimesh.creation.annulus(r_min=r_ball * 0.9, r_max=r_ball * 1.04, height=0.012)
    ball = trimesh.util.concatenate([ball, ring])
    return {
        "flange_in": _cyl(r_flange, h_flange, 0.0),
        "ball": _at(ball, (0.0, 0.0, z_ball)),
        "flange_out": _cyl(r_flange, h_flange, -h_flange),
    }


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    meshes: dict[str, trimesh.Trimesh] = {}
    meshes["base"] = trimesh.util.concatenate([_cyl(0.11, 0.012, 0.0), _cyl(0.07, 0.038, 0.012)])
    for name, parts in (
        ("pb145", powerball(0.045, 0.045, 0.09, -0.1163)),
        ("pb115", powerball(0.035, 0.035, 0.07, -0.0898)),
    ):
        for part, mesh in parts.items():
            meshes[f"{name}_{part}"] = mesh
    # Spring-loaded pen: housing with flange, and the sliding tip (cone at the end).
    meshes["pen_body"] = trimesh.util.concatenate([_cyl(0.035, 0.01, 0.0), _cyl(0.018, 0.11, 0.01)])
    cone = trimesh.creation.cone(radius=0.008, height=0.012, sections=32)
    cone.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [1, 0, 0]))
    meshes["pen_tip"] = trimesh.util.concatenate(
        [_cyl(0.008, 0.03, -0.03), _at(cone, (0, 0, 0.012))]
    )
    meshes["pen_tip"].apply_translation((0, 0, -0.012))
    # Two-finger pickup tool: palm with flange, one finger (mirrored in the MJCF).
    palm = trimesh.creation.box(extents=(0.07, 0.08, 0.04))
    meshes["gripper_palm"] = trimesh.util.concatenate(
        [_cyl(0.035, 0.01, 0.0), _at(palm, (0, 0, 0.03))]
    )
    meshes["gripper_finger"] = _at(trimesh.creation.box(extents=(0.012, 0.024, 0.06)), (0, 0, 0.03))
    for name, mesh in meshes.items():
        mesh.export(OUT / f"{name}.stl")
    if SHARED_L1.is_file():
        shutil.copyfile(SHARED_L1, OUT / "link350.stl")
    print(f"wrote {len(meshes)} meshes to {OUT}")


if __name__ == "__main__":
    main()
