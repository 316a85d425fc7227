"""One-configuration collision verdict against bare MuJoCo collision detection (issue 9/13).

    python benchmarks/bench_collision.py

Prints, on one line per world: the verdict's median time per configuration, the reference
(bare ``mj_kinematics`` + ``mj_collision`` on the same configurations, measured in the same
run), their ratio (target <= 2) and the machine's load. Configurations are random within the
joint limits (a share of them collide, so the contact-reading path is timed too). Not a test.
"""

from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.backends.collision import CollisionRules
from flexauto.backends.scene import SceneSetup, build_world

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
    for scene_name, sequence in WORLDS:
        _bench_world(scene_name, sequence)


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

    def bare(q: np.ndarray) -> None:
        data.qpos[rules.qpos] = q
        mujoco.mj_kinematics(world, data)
        mujoco.mj_collision(world, data)

    def verdict(q: np.ndarray) -> None:
        rules.verdict(q, data)

    verdict(qs[0])
    colliding = sum(bool(rules.verdict(q, data)) for q in qs)
    ref = _median_us(bare, qs)
    fig = _median_us(verdict, qs)
    load = os.getloadavg()[0]
    print(
        f"collision verdict {scene_name}: {fig:.1f} us/config; reference mj_kinematics + "
        f"mj_collision {ref:.1f} us; ratio {fig / ref:.2f} (target <= 2); "
        f"{colliding}/{len(qs)} configs collide; load {load:.2f}"
    )


if __name__ == "__main__":
    main()
