"""One-configuration collision verdict against bare MuJoCo and against timor (issue 9/13).

    python benchmarks/bench_collision.py [--peer-python TIMOR_ENV/bin/python]

Prints, on one line per world: the verdict's median time per configuration, the reference
(bare ``mj_kinematics`` + ``mj_collision`` on the same configurations, measured in the same
run), their ratio (target <= 2) and the machine's load. Configurations are random within the
joint limits (a share of them collide, so the contact-reading path is timed too).

Then, per IMPROV assembly of ``bench_ik.py``, the robot alone: flexauto's verdict (self
collisions) against timor-python's ``has_self_collision`` (hpp-fcl on the database's meshes)
on the same configurations in the same run, their ratio (target: flexauto >= 2x faster) and
how often the two verdicts agree (MuJoCo collides meshes by their convex hulls, hpp-fcl by
the meshes, so a share of near-touching configurations differ). timor runs in its own
environment (see ``bench_ik.py``). Not a test.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.backends.collision import CollisionRules
from flexauto.backends.scene import SceneSetup, build_world
from flexauto.modules.library import ModuleLibrary

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ik import ASSEMBLIES, DB, peer_python, run_timor  # (sibling script)

WORLDS = (
    ("door", "base,pb145,link350,pb145,link350,pb115,pen"),
    ("pick_place", "base,pb145,link350,pb145,link350,pb115,gripper"),
)


def _median_us(fn, qs: np.ndarray, repeat: int = 7) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for q in qs:
            fn(q)
        times.append((time.perf_counter() - t0) / len(qs))
    return float(np.median(times) * 1e6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--peer-python", default=None, help="interpreter of a timor environment")
    args = ap.parse_args()
    for scene_name, sequence in WORLDS:
        _bench_world(scene_name, sequence)
    python = peer_python(args.peer_python)
    library = ModuleLibrary.load(DB, repair=True)
    for sequence in ASSEMBLIES:
        _bench_improv(Assembly.from_string(sequence, library), python)


def _bare(world: mujoco.MjModel, data: mujoco.MjData, rules: CollisionRules, q: np.ndarray) -> None:
    """The floor: MuJoCo's kinematics and collision detection alone."""
    data.qpos[rules.qpos] = q
    mujoco.mj_kinematics(world, data)
    mujoco.mj_collision(world, data)


def _bench_improv(assembly: Assembly, python: str | None) -> None:
    world = build_world(assembly, SceneSetup.load(None))
    rules = CollisionRules.build(world, assembly)
    arm = ArmModel.from_assembly(assembly)
    qs = arm.full_path(np.random.default_rng(0).uniform(arm.arm_lower, arm.arm_upper, (500, arm.n)))
    data = mujoco.MjData(world)
    ours = np.array([bool(rules.verdict(q, data)) for q in qs])
    fig = _median_us(lambda q: rules.verdict(q, data), qs)
    ref = _median_us(lambda q: _bare(world, data, rules, q), qs)
    line = (f"self-collision {assembly.sequence}: flexauto {fig:.1f} us/config "
            f"({ours.sum()}/{len(qs)} collide; bare MuJoCo {ref:.1f} us, "
            f"{fig / ref:.2f}x)")  # fmt: skip
    if python is not None:
        peer = run_timor(python, assembly.sequence, np.eye(4)[None], qs[0], 0, q_collide=qs)
        theirs, t_us = peer["collide"], float(peer["collide_s"]) * 1e6
        # timor's default pair set flags touching neighbours too (it said 500/500 collide on
        # 2026-12-15), and it returns at the first colliding pair, which favours timor's time.
        line += (f" | timor has_self_collision {t_us:.1f} us ({theirs.sum()} collide) | "
                 f"flexauto {t_us / fig:.2f}x faster (target >= 2x) | verdicts agree on "
                 f"{np.mean(ours == theirs):.1%}")  # fmt: skip
    print(f"{line} | load {os.getloadavg()[0]:.2f}")


def _bench_world(scene_name: str, sequence: str) -> None:
    assembly = Assembly.from_string(sequence)
    scene = SceneSetup.load(scene_name)
    world = build_world(assembly, scene, scene.frames)
    bodies = scene.raw.get("scene", {}).get("collision_bodies")
    rules = CollisionRules.build(world, assembly, bodies)
    arm = ArmModel.from_assembly(assembly)
    rng = np.random.default_rng(0)
    qa = rng.uniform(arm.arm_lower, arm.arm_upper, size=(500, arm.n))
    qs = arm.full_path(qa)
    data = mujoco.MjData(world)

    def verdict(q: np.ndarray) -> None:
        rules.verdict(q, data)

    verdict(qs[0])
    colliding = sum(bool(rules.verdict(q, data)) for q in qs)
    ref = _median_us(lambda q: _bare(world, data, rules, q), qs)
    fig = _median_us(verdict, qs)
    load = os.getloadavg()[0]
    print(
        f"collision verdict {scene_name}: {fig:.1f} us/config; reference mj_kinematics + "
        f"mj_collision {ref:.1f} us; ratio {fig / ref:.2f} (target <= 2); "
        f"{colliding}/{len(qs)} configs collide; load {load:.2f}"
    )


if __name__ == "__main__":
    main()
