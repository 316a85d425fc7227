"""``run.rrd``: a rerun recording (rerun-sdk 0.41) of a run on the twin.

Entities: ``world/scene/<geom>`` (static scene geometry), ``world/robot/<body>`` (robot meshes
with a transform per logged frame, from replaying ``q`` through MuJoCo), ``world/reference``
and ``world/actual`` (tcp paths), ``world/task_gaussians`` (2σ position ellipsoids of the
task model's trajectory, when the run has them) and the scalars ``signals/...`` (errors,
force, torques) on the ``time`` timeline. Meshes are in metres (MuJoCo has scaled them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from flexauto.control.metrics import orientation_errors
from flexauto.viz.rrd import ellipsoids, recording

__all__ = ["log_run"]


def _xyzw(wxyz: np.ndarray) -> rr.Quaternion:
    return rr.Quaternion(xyzw=np.concatenate([wxyz[1:], wxyz[:1]]))


def _geom_archetype(model: mujoco.MjModel, g: int) -> Any | None:
    kind = model.geom_type[g]
    rgba = model.geom_rgba[g]
    color = (np.clip(rgba, 0, 1) * 255).astype(np.uint8)
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        return rr.Mesh3D(
            vertex_positions=model.mesh_vert[v0 : v0 + nv],
            triangle_indices=model.mesh_face[f0 : f0 + nf],
            albedo_factor=color,
        )
    size = model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color])
    if kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        return rr.Boxes3D(half_sizes=[[size[0], size[0], size[1]]], colors=[color])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color])
    return None


def _visual(model: mujoco.MjModel, g: int, robot: bool) -> bool:
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
        return False
    return model.geom_group[g] == 2 if robot else model.geom_group[g] < 3


def log_run(result: Any, path: Path | str, rate: float = 25.0) -> Path:
    """Write the recording of ``result`` (a :class:`~flexauto.control.run.RunResult` with
    its ``world`` model) atomically to ``path``; robot frames at ``rate`` [Hz]."""
    path = Path(path)
    log, model = result.log, result.world
    with recording(path, "flexauto_run") as rec:
        robot_bodies = _log_geometry(rec, model, [str(n) for n in log["joint_names"]])
        rec.log("world/reference", rr.LineStrips3D([log["ref_position"]], radii=0.001), static=True)
        rec.log("world/actual", rr.LineStrips3D([log["tcp_position"]], radii=0.0015), static=True)
        if "task_position" in log and "task_covariance" in log:
            sel = slice(None, None, max(1, len(log["task_position"]) // 40))
            c, h, q = ellipsoids(log["task_position"][sel], log["task_covariance"][sel, :3, :3])
            rec.log("world/task_gaussians", rr.Ellipsoids3D(centers=c, half_sizes=h, quaternions=q),
                    static=True)  # fmt: skip
        _log_motion(rec, model, log, robot_bodies, rate)
    return path


def _log_geometry(rec: rr.RecordingStream, model: mujoco.MjModel, joints: list[str]) -> list[int]:
    """Static geometry; returns the ids of the robot's moving bodies."""
    # the assembler names every robot body m<k>_<body> (k: module index)
    last = max(int(n.split("_", 1)[0][1:]) for n in joints)  # the tool module's index
    prefixes = tuple(f"m{k}_" for k in range(last + 1))
    bodies = {b for b in range(model.nbody) if model.body(b).name.startswith(prefixes)}
    free = {
        b
        for b in range(model.nbody)
        if model.body_jntnum[b] > 0
        and model.jnt_type[model.body_jntadr[b]] == mujoco.mjtJoint.mjJNT_FREE
    }
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        mine = body in bodies or body in free
        if not _visual(model, g, body in bodies):
            continue
        arch = _geom_archetype(model, g)
        if arch is None:
            continue
        name = model.geom(g).name or f"geom{g}"
        if mine:
            entity = f"world/robot/{model.body(body).name}/{name}"
            pos, quat = model.geom_pos[g], model.geom_quat[g]
        else:
            entity = f"world/scene/{name}"
            pos = data.geom_xpos[g]
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
        rec.log(entity, rr.Transform3D(translation=pos, quaternion=_xyzw(quat)), static=True)
        rec.log(entity, arch, static=True)
    return sorted(bodies | free)


def _log_motion(
    rec: rr.RecordingStream, model: mujoco.MjModel, log: dict[str, np.ndarray],
    bodies: list[int], rate: float,
) -> None:  # fmt: skip
    data = mujoco.MjData(model)
    names = [str(n) for n in log["joint_names"]]
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in names]
    t = log["t"] - log["t"][0]
    stride = max(1, round(1.0 / (rate * max(float(np.median(np.diff(t))), 1e-6))))
    pos_err = np.linalg.norm(log["tcp_position"] - log["ref_position"], axis=1) * 1e3
    ori_err = np.rad2deg(orientation_errors(log["ref_quaternion"], log["tcp_quaternion"]))
    for k in range(0, len(t), stride):
        rec.set_time("time", duration=float(t[k]))
        data.qpos[qadr] = log["q"][k]
        if "object_pose" in log:
            obj = model.body("object").id
            adr = model.jnt_qposadr[model.body_jntadr[obj]]
            data.qpos[adr : adr + 7] = log["object_pose"][k]
        mujoco.mj_kinematics(model, data)
        for b in bodies:
            pose = rr.Transform3D(translation=data.xpos[b], quaternion=_xyzw(data.xquat[b]))
            rec.log(f"world/robot/{model.body(b).name}", pose)
        rec.log("world/tcp", rr.Points3D([log["tcp_position"][k]], radii=0.004))
        rec.log("world/target", rr.Points3D([log["ref_position"][k]], radii=0.003))
        rec.log("signals/position_error_mm", rr.Scalars(float(pos_err[k])))
        rec.log("signals/orientation_error_deg", rr.Scalars(float(ori_err[k])))
        rec.log("signals/force_n", rr.Scalars(float(log["force"][k])))
        for j, n in enumerate(names):
            rec.log(f"signals/tau/{n}", rr.Scalars(float(log["tau"][k, j])))
