"""One-configuration collision verdict against bare MuJoCo and against timor (issue 9/13).

    python benchmarks/bench_collision.py [--peer-python TIMOR_ENV/bin/python]

Prints, on one line per world: the verdict's median time per configuration on the world as
assembled (``CollisionRules.build``) and on its collision-only model
(``CollisionRules.compile``: no visual geoms, only the counted pairs, as explicit pairs), the
reference (bare ``mj_kinematics`` + ``mj_collision`` on the world as assembled, the same
configurations, measured in the same run), their ratios (target <= 2) and the machine's load.
Configurations are random within the joint limits (a share of them collide, so the
contact-reading path is timed too); the two verdicts are checked equal on every one.

Then, per IMPROV assembly of ``bench_ik.py``, the robot alone: flexauto's check (self
collisions, collision-only model), as the named verdict (``CollisionRules.verdict``) and as a
yes/no (``collides``, the form timor answers in), against timor-python's
``has_self_collision`` (hpp-fcl on the database's meshes) on the same configurations in the
same run, their ratios (target: flexauto >= 2x faster) and how often the verdicts agree; then
where flexauto's time goes (qpos, + ``mj_kinematics``, + ``mj_collision`` on the model or on
the narrow-phase copy the verdict runs it on, the verdict) on the free and the colliding
configurations. timor is timed twice:

- with its default pairs (``ignore_collisions="via_joint"``): they flag a joint module's
  sphere against the next link in every configuration away from home, so all 500 collide and
  its check returns at the first pair it tests -- the check is real but answers a different
  question, and stopping early favours its time;
- with ``rigid_via_joint``, the pair set that matches flexauto's (no pair within a module or
  between neighbours): like for like; it still returns at the first colliding pair, as a yes/no
  verdict may (flexauto's MuJoCo call tests every pair).

The IMPROV checks are timed past ``NARROW_AFTER`` (1,000 checks of one rule set: the two
equality passes), so on the narrow-phase copy (``CollisionRules.collider``), as a long run of
checks is; the copy (about 0.2 ms here) is made once, before the timed passes.

MuJoCo collides meshes by their convex hulls (and the database's convex pieces), hpp-fcl by
the meshes, so near-touching configurations differ. timor runs in its own environment (see
``bench_ik.py``). Not a test.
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
from flexauto.backends.scene import SceneSetup, build_world, world_spec
from flexauto.modules.library import ModuleLibrary

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ik import ASSEMBLIES, DB, peer_python, run_timor  # (sibling script)

WORLDS = (
    ("door", "base,pb145,link350,pb145,link350,pb115,pen"),
    ("pick_place", "base,pb145,link350,pb145,link350,pb115,gripper"),
)


def _passes_us(fn, qs: np.ndarray, repeat: int = 7, cpu: list[float] | None = None) -> list[float]:  # type: ignore[no-untyped-def]
    """``repeat`` passes over ``qs``: the wall time per configuration of each [us]; the
    thread's CPU time per configuration of each is appended to ``cpu``."""
    times = []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.thread_time()
        for q in qs:
            fn(q)
        times.append((time.perf_counter() - t0) / len(qs) * 1e6)
        if cpu is not None:
            cpu.append((time.thread_time() - c0) / len(qs) * 1e6)
    return times


def _median_us(fn, qs: np.ndarray, repeat: int = 7) -> float:  # type: ignore[no-untyped-def]
    return float(np.median(_passes_us(fn, qs, repeat)))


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
    scene = SceneSetup.load(None)
    world = build_world(assembly, scene)
    rules = CollisionRules.compile(world_spec(assembly, scene, visual=False), assembly)
    arm = ArmModel.from_assembly(assembly)
    qs = arm.full_path(np.random.default_rng(0).uniform(arm.arm_lower, arm.arm_upper, (500, arm.n)))
    data, bare = mujoco.MjData(rules.model), mujoco.MjData(world)
    verdicts = np.array([bool(rules.verdict(q, data)) for q in qs])
    assert [rules.collides(q, data) for q in qs] == verdicts.tolist(), "yes/no differs"
    cpu: list[float] = []
    cpu_yn: list[float] = []
    ours = _passes_us(lambda q: rules.verdict(q, data), qs, cpu=cpu)
    ours_yn = _passes_us(lambda q: rules.collides(q, data), qs, cpu=cpu_yn)
    ref = _median_us(lambda q: _bare(world, bare, rules, q), qs)
    peer = None
    if python is not None:
        peer = run_timor(python, assembly.sequence, np.eye(4)[None], qs[0], 0, q_collide=qs)
        # flexauto's passes before and after timor's: a load that drifts favours neither
        ours += _passes_us(lambda q: rules.verdict(q, data), qs, cpu=cpu)
        ours_yn += _passes_us(lambda q: rules.collides(q, data), qs, cpu=cpu_yn)
    fig, fig_cpu = float(np.median(ours)), float(np.median(cpu))
    yn, yn_cpu = float(np.median(ours_yn)), float(np.median(cpu_yn))
    line = (f"self-collision {assembly.sequence}: flexauto named verdict {fig:.1f} us/config "
            f"(thread CPU {fig_cpu:.1f} us), yes/no (collides) {yn:.1f} us ({yn_cpu:.1f} us), "
            f"medians of {len(ours)} passes ({verdicts.sum()}/{len(qs)} collide; bare MuJoCo "
            f"on the world as assembled {ref:.1f} us, {fig / ref:.2f}x)")  # fmt: skip
    for tag, what in (("", "default pairs"), ("_rvj", "rigid_via_joint pairs")):
        if peer is None:
            break
        theirs, t_us = peer[f"collide{tag}"], float(peer[f"collide_s{tag}"]) * 1e6
        t_cpu = float(peer[f"collide_cpu_s{tag}"]) * 1e6
        line += (f" | timor has_self_collision (a yes/no), {what}: {t_us:.1f} us ({theirs.sum()} "
                 f"collide, thread CPU {t_cpu:.1f} us): flexauto named {t_us / fig:.2f}x / "
                 f"yes/no {t_us / yn:.2f}x faster (target >= 2x; thread CPU {t_cpu / fig_cpu:.2f}x"
                 f" / {t_cpu / yn_cpu:.2f}x), verdicts agree on "
                 f"{np.mean(verdicts == theirs):.1%}")  # fmt: skip
    print(f"{line} | load {os.getloadavg()[0]:.2f}")
    _breakdown(rules, data, qs, verdicts)


def _breakdown(rules: CollisionRules, data: mujoco.MjData, qs: np.ndarray, hit: np.ndarray) -> None:
    """Where one verdict's time goes on the collision-only model: thread-CPU medians of
    alternating passes over the free and the colliding configurations (``mj_collision`` on
    the model, and on the copy the verdict runs it on, ``CollisionRules.collider``)."""
    m, idx = rules.model, rules.qpos

    def setq(q: np.ndarray) -> None:
        data.qpos[idx] = q

    def kin(q: np.ndarray) -> None:
        data.qpos[idx] = q
        mujoco.mj_kinematics(m, data)

    def both(q: np.ndarray) -> None:
        data.qpos[idx] = q
        mujoco.mj_kinematics(m, data)
        mujoco.mj_collision(m, data)

    def narrow(q: np.ndarray) -> None:
        data.qpos[idx] = q
        mujoco.mj_kinematics(m, data)
        mujoco.mj_collision(rules.collider, data)

    steps = {"qpos": setq, "+ mj_kinematics": kin, "+ mj_collision": both}
    steps["(mj_collision on the narrow-phase copy instead)"] = narrow
    steps["verdict"] = lambda q: rules.verdict(q, data)  # type: ignore[assignment]
    parts = []
    for name, sub in (("free", qs[~hit]), ("colliding", qs[hit])):
        cpu: dict[str, list[float]] = {k: [] for k in steps}
        for _ in range(7):
            for k, fn in steps.items():
                _passes_us(fn, sub, repeat=1, cpu=cpu[k])
        parts.append(f"{name} ({len(sub)}): " + ", ".join(
            f"{k} {np.median(v):.2f}" for k, v in cpu.items()))  # fmt: skip
    print(f"  where the time goes, {rules.model.npair} pairs, thread CPU us per config, "
          f"cumulative: {'; '.join(parts)} | load {os.getloadavg()[0]:.2f}")  # fmt: skip


def _bench_world(scene_name: str, sequence: str) -> None:
    assembly = Assembly.from_string(sequence)
    scene = SceneSetup.load(scene_name)
    world = build_world(assembly, scene, scene.frames)
    bodies = scene.raw.get("scene", {}).get("collision_bodies")
    rules = CollisionRules.build(world, assembly, bodies)
    spec = world_spec(assembly, scene, scene.frames, visual=False)
    only = CollisionRules.compile(spec, assembly, bodies)
    arm = ArmModel.from_assembly(assembly)
    rng = np.random.default_rng(0)
    qa = rng.uniform(arm.arm_lower, arm.arm_upper, size=(500, arm.n))
    qs = arm.full_path(qa)
    data, data_only = mujoco.MjData(world), mujoco.MjData(only.model)
    verdicts = [rules.verdict(q, data) for q in qs]
    assert verdicts == [only.verdict(q, data_only) for q in qs], "the two models disagree"
    colliding = sum(map(bool, verdicts))
    cpu: dict[str, list[float]] = {"ref": [], "fig": [], "only": []}
    ref = float(np.median(_passes_us(lambda q: _bare(world, data, rules, q), qs, cpu=cpu["ref"])))
    fig = float(np.median(_passes_us(lambda q: rules.verdict(q, data), qs, cpu=cpu["fig"])))
    fig_only = float(
        np.median(_passes_us(lambda q: only.verdict(q, data_only), qs, cpu=cpu["only"]))
    )
    c_ref, c_fig, c_only = (float(np.median(cpu[k])) for k in ("ref", "fig", "only"))
    load = os.getloadavg()[0]
    print(
        f"collision verdict {scene_name}: world as assembled {fig:.1f} us/config, "
        f"collision-only model {fig_only:.1f} us; reference mj_kinematics + mj_collision on "
        f"the world {ref:.1f} us; ratio {fig / ref:.2f} / {fig_only / ref:.2f} (target <= 2); "
        f"thread CPU {c_fig:.1f} / {c_only:.1f} vs {c_ref:.1f} us: {c_fig / c_ref:.2f} / "
        f"{c_only / c_ref:.2f}; "
        f"{colliding}/{len(qs)} configs collide, same verdicts; load {load:.2f}"
    )


if __name__ == "__main__":
    main()
