"""New task contexts move the scene: the frames stored in traj.npz reach the collision model."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import compile_spec, place_in_scene
from flexauto.errors import ModelError, SynthesisError
from flexauto.geometry import SE3, rot_z
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.collision import SceneModel
from flexauto.synthesis.task import SynthesisTask

PAPER = "base,pb145,link350,pb145,link350,pb115,pen"


def _traj(path: Path, frames: dict[str, SE3] | None) -> Path:
    t = np.linspace(0, 1, 30)
    arrays: dict[str, np.ndarray] = {
        "t": t,
        "position": np.column_stack([0.45 + 0 * t, 0.1 * t, 0.4 + 0 * t]),
        "quaternion": np.tile([0.7071067811865476, 0, 0.7071067811865476, 0], (30, 1)),
    }
    if frames is not None:
        doc = {n: {"position": f.translation.tolist(), "quaternion": f.quaternion.tolist()}
               for n, f in frames.items()}  # fmt: skip
        arrays["frames_json"] = np.array(json.dumps({"frames": doc}))
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return path


def test_frames_move_scene_bodies(repo_root: Path, library: ModuleLibrary, tmp_path: Path) -> None:
    moved = SE3(rot_z(np.deg2rad(20)), [0.6, 0.2, 0.35])
    task = SynthesisTask.from_files(
        _traj(tmp_path / "traj.npz", {"door": moved}), repo_root / "scenes" / "door" / "task.toml"
    )
    assert task.frames is not None and task.frames["door"].is_close(moved, 1e-12)
    assembly = Assembly.from_string(PAPER, library)
    sm = SceneModel.build(
        assembly, task.scene_xml, task.base_pose, task.collision_bodies, task.frames
    )
    data = mujoco.MjData(sm.model)
    mujoco.mj_kinematics(sm.model, data)
    assert np.allclose(data.body("door").xpos, moved.translation, atol=1e-12)
    assert np.allclose(data.body("door").xmat.reshape(3, 3), moved.rotation, atol=1e-12)
    still = SynthesisTask.from_files(
        _traj(tmp_path / "t0.npz", None), repo_root / "scenes" / "door" / "task.toml"
    )
    assert still.frames is None


def test_object_follows_pick(repo_root: Path, library: ModuleLibrary) -> None:
    scene = repo_root / "scenes" / "pick_place" / "scene.xml"
    assembly = Assembly.from_string(PAPER.replace("pen", "gripper"), library)
    default = compile_spec(place_in_scene(assembly, scene), "default")
    pick = SE3(rot_z(0.3), [0.33, -0.2, 0.16])
    moved = compile_spec(
        place_in_scene(assembly, scene, frames={"pick": pick}, follower="object"), "moved"
    )
    d0, d1 = mujoco.MjData(default), mujoco.MjData(moved)
    mujoco.mj_kinematics(default, d0)
    mujoco.mj_kinematics(moved, d1)
    site0, site1 = d0.site("pick"), d1.site("pick")
    rel0 = site0.xmat.reshape(3, 3).T @ (d0.body("object").xpos - site0.xpos)
    rel1 = site1.xmat.reshape(3, 3).T @ (d1.body("object").xpos - site1.xpos)
    assert np.allclose(rel0, rel1, atol=1e-12)
    assert not np.allclose(d0.body("object").xpos, d1.body("object").xpos)


def test_unknown_frame_and_bad_frames_json(
    repo_root: Path, library: ModuleLibrary, tmp_path: Path
) -> None:
    scene = repo_root / "scenes" / "door" / "scene.xml"
    with pytest.raises(ModelError, match="frame 'hood' matches no body or site"):
        place_in_scene(Assembly.from_string(PAPER, library), scene, frames={"hood": SE3.identity()})
    bad = tmp_path / "bad.npz"
    t = np.linspace(0, 1, 5)
    np.savez(bad, t=t, position=np.zeros((5, 3)), quaternion=np.tile([1.0, 0, 0, 0], (5, 1)),
             frames_json=np.array("{not json"))  # fmt: skip
    with pytest.raises(SynthesisError, match=r"bad\.npz: frames_json: invalid JSON"):
        SynthesisTask.from_files(bad, repo_root / "scenes" / "door" / "task.toml")
