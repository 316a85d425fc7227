"""The shipped scenes: files, MJCF, task.toml, geometry of the demonstrations, generator."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from flexauto.demos import DemoSet, read_frames_json
from flexauto.pbd import TaskModel

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"


def _task(name: str) -> dict:
    return tomllib.loads((SCENES / name / "task.toml").read_text())


def _axes(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # (N, 3, 3), columns = tool axes


@pytest.mark.parametrize("name", ["door", "pick_place"])
def test_task_toml_and_mjcf(name: str) -> None:
    task = _task(name)
    t = task["task"]
    assert t["samples"] == 20 and len(t["wrench"]) == 6 and t["required_dof"] in (5, 6)
    assert task["robot"]["base_quaternion"] == [1.0, 0.0, 0.0, 0.0]
    model = mujoco.MjModel.from_xml_path(str(SCENES / name / task["scene"]["mjcf"]))
    bodies = {model.body(i).name for i in range(model.nbody)}
    assert set(task["scene"]["collision_bodies"]) <= bodies
    frames = read_frames_json(SCENES / name / t["frames"])
    assert set(frames) == set(task["frames"])
    for n, f in frames.items():
        assert np.allclose(f.translation, task["frames"][n]["position"])
    if name == "door":
        assert t["tool"] == "pen" and t["required_dof"] == 5 and t["free_tool_axis_rotation"]
        assert t["wrench"] == [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]
    else:
        assert t["tool"] == "gripper" and "object" in bodies
        assert model.jnt_type[model.body("object").jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
        mass = model.body("object").mass[0]
        assert np.isclose(mass, t["object_mass"]) and np.isclose(t["wrench"][2], -9.81 * mass)
        assert [e["grip"] for e in t["events"]] == ["rise", "fall"]


@pytest.mark.parametrize(("name", "count"), [("door", 3), ("pick_place", 9)])
def test_demonstrations_are_reachable(name: str, count: int) -> None:
    ds = DemoSet.from_folder(SCENES / name / "demos")
    assert len(ds) == count
    for d in ds.demos:
        r = np.linalg.norm(d.position, axis=1)
        assert r.min() > 0.35 and r.max() < 0.75, d.name
        assert d.position[:, 2].min() > 0.15, d.name
        z = _axes(d.quaternion)[:, :, 2]
        horiz = d.position[:, :2] / np.linalg.norm(d.position[:, :2], axis=1, keepdims=True)
        assert np.max(-np.sum(z[:, :2] * horiz, axis=1)) < 0.5, d.name  # never back at the base
    if name == "pick_place":
        assert set(ds.extra_names) == {"grip"}
        assert all({0.0, 1.0} <= set(np.round(d.extras["grip"], 6)) for d in ds.demos)


def test_door_path_on_the_mesh_with_the_pen_into_it() -> None:
    door = read_frames_json(SCENES / "door" / "frames.json")["door"]
    mesh = trimesh.load(SCENES / "door" / "meshes" / "door.stl")
    with np.load(SCENES / "door" / "ground_truth.npz") as z:
        s, pos, q = z["s"], z["position"], z["quaternion"]
    contact = (s > 0.16) & (s < 0.84)
    local = door.inverse().apply(pos[contact])
    pts = local[::20]
    # the front face is a height field x(y, z): find the facet under each point (yz projection)
    front = mesh.face_normals[:, 0] < -0.5
    tris = mesh.triangles[front]  # (F, 3, 3)
    a, b, c = tris[:, 0, 1:], tris[:, 1, 1:], tris[:, 2, 1:]
    v0, v1 = b - a, c - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    rel = pts[:, None, 1:] - a[None]
    u = (rel[..., 0] * v1[:, 1] - rel[..., 1] * v1[:, 0]) / det
    v = (v0[:, 0] * rel[..., 1] - v0[:, 1] * rel[..., 0]) / det
    inside = (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
    assert np.all(inside.any(axis=1))
    tri = inside.argmax(axis=1)
    x = (1 - u - v)[np.arange(len(pts)), tri] * tris[tri, 0, 0]
    x += (
        u[np.arange(len(pts)), tri] * tris[tri, 1, 0]
        + v[np.arange(len(pts)), tri] * tris[tri, 2, 0]
    )
    assert np.max(np.abs(x - pts[:, 0])) < 5e-4  # on the surface (facets are 12 mm wide)
    normals = mesh.face_normals[front][tri]  # outward: towards the robot
    z_local = (door.rotation.T @ _axes(q[contact][::20])[:, :, 2].T).T
    assert np.min(np.sum(z_local * -normals, axis=1)) > 0.99
    assert pos[contact][:, 0].min() >= 0.5 and pos[contact][:, 0].max() <= 0.65
    assert pos[contact][:, 2].min() >= 0.25 and pos[contact][:, 2].max() <= 0.5
    assert np.ptp(pos[contact][:, 1]) > 0.28


@pytest.mark.parametrize("name", ["door", "pick_place"])
def test_reproduction_for_the_shipped_frames_is_reachable(name: str) -> None:
    model = TaskModel.fit(DemoSet.from_folder(SCENES / name / "demos", samples=120), components=12)
    traj = model.reproduce(SCENES / name / "frames.json", samples=100)
    r = np.linalg.norm(traj.position, axis=1)
    assert r.min() > 0.35 and r.max() < 0.75 and traj.position[:, 2].min() > 0.15


def test_generator_reproduces_the_committed_files(tmp_path: Path) -> None:
    cmd = [sys.executable, str(ROOT / "tools" / "make_scenes.py"), "--root", str(tmp_path)]
    subprocess.run(cmd, check=True, capture_output=True)
    for rel in ("door/task.toml", "door/scene.xml", "pick_place/demos/pp_23.frames.json",
                "pick_place/frames.json", "pick_place/task.toml"):  # fmt: skip
        assert (tmp_path / "scenes" / rel).read_text() == (SCENES / rel).read_text(), rel
    for rel in ("door/demos/door_2.csv", "pick_place/demos/pp_23.csv"):
        new = np.loadtxt(tmp_path / "scenes" / rel, delimiter=",", skiprows=1)
        assert np.allclose(new, np.loadtxt(SCENES / rel, delimiter=",", skiprows=1), atol=1e-8)
