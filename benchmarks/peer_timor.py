"""The timor-python 1.1.1 side of ``bench_ik.py``, run offline in timor's own interpreter.

timor 1.1.1 needs pinocchio 2.x, flexauto pinocchio 4.x: they cannot share an environment (or
a process), so ``bench_ik.py`` writes the targets to an ``.npz`` and runs this script with the
interpreter of a separate environment holding timor (``benchmarks/peers-requirements.txt``).
Not a flexauto module: it imports only timor, numpy and the standard
library.

    python peer_timor.py IN.npz OUT.npz

``IN.npz``: ``modules_json`` (path), ``sequence`` (module ids), ``targets (N, 4, 4)``,
``q_check (nq,)``, ``seed``, optionally ``q_collide (M, nq)``. ``OUT.npz``: ``q (N, nq)``
solutions, ``success (N,)`` timor's own flag, ``seconds (N,)`` wall time per solve,
``tcp_check (4, 4)`` timor's FK at ``q_check`` (to confirm both libraries model the same
robot), ``version``; with ``q_collide`` also ``collide (M,)`` timor's self-collision verdicts
(``has_self_collision``, hpp-fcl) and ``collide_s`` the median seconds per configuration of
7 passes (``collide_cpu_s``: the thread's CPU time, which a loaded machine inflates less;
used by ``bench_collision.py``), and the same as ``collide_rvj`` / ``collide_s_rvj``
for timor's ``rigid_via_joint`` pair set (no pair within a module or between neighbouring
modules, as flexauto's).

Offline (../shared/PITFALLS.md): HOME points to a temporary folder (timor and cobra write
config and cache files there), cobra's module-database listing is replaced by an empty set
before timor is imported, and stub JSON schemas are put where timor looks for its schema
cache.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _offline(home: Path) -> None:
    os.environ["HOME"] = str(home)
    schemata = home / "timor_schemata"
    schemata.mkdir(parents=True, exist_ok=True)
    for name in ("PoseSchema", "TaskSchema", "ModuleSchema", "SolutionSchema"):
        stub = {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": name}
        (schemata / f"{name}.json").write_text(json.dumps(stub))
    config = home / ".config"
    config.mkdir(parents=True, exist_ok=True)
    (config / "timor.config").write_text(f"[FILE_LOCATIONS]\nschema_dir = {schemata}\n")
    import cobra  # noqa: F401  (cobra's __init__ hides the submodule; patch the loaded object)

    sys.modules["cobra.robot.robot"].get_available_module_dbs = lambda *a, **k: set()  # type: ignore[attr-defined]


def main() -> None:
    src, dst = Path(sys.argv[1]), Path(sys.argv[2])
    with np.load(src, allow_pickle=False) as z:
        modules_json = str(z["modules_json"])
        sequence = [str(s) for s in z["sequence"]]
        targets = np.array(z["targets"])
        q_check = np.array(z["q_check"])
        seed = int(z["seed"])
        q_collide = np.array(z["q_collide"]) if "q_collide" in z.files else None
    with tempfile.TemporaryDirectory() as home:
        _offline(Path(home))
        import timor
        from timor import ModuleAssembly, ModulesDB
        from timor.utilities.tolerated_pose import ToleratedPose
        from timor.utilities.transformation import Transformation

        db = ModulesDB.from_json_file(Path(modules_json))
        assembly = ModuleAssembly.from_serial_modules(db, sequence)
        robot = assembly.to_pin_robot()
        robot._rng = np.random.default_rng(seed)
        tcp_check = np.array(robot.fk(q_check).homogeneous)
        q_out = np.zeros((len(targets), robot.dof))
        ok = np.zeros(len(targets), dtype=bool)
        seconds = np.zeros(len(targets))
        for k, T in enumerate(targets):
            pose = ToleratedPose(Transformation(T))
            t0 = time.perf_counter()
            q, success = robot.ik(
                pose, ik_method="jacobian_cpp", ignore_self_collisions=True,
                check_self_collisions=False,  # IK alone: flexauto's IK checks no collisions
            )  # fmt: skip
            seconds[k] = time.perf_counter() - t0
            q_out[k], ok[k] = q, success
        extra = {}
        if q_collide is not None:
            extra = _collisions(robot, q_collide)
            # like for like: timor's pairs that match flexauto's (no pair within a module or
            # between neighbours: ../shared/PITFALLS.md), on the same configurations
            same = assembly.to_pin_robot(ignore_collisions="rigid_via_joint")
            extra.update({f"{k}_rvj": v for k, v in _collisions(same, q_collide).items()})
    np.savez(
        dst,
        **extra,
        q=q_out,
        success=ok,
        seconds=seconds,
        tcp_check=tcp_check,
        version=np.array(getattr(timor, "__version__", "1.1.1")),
    )


def _collisions(robot, qs: np.ndarray) -> dict[str, np.ndarray]:  # type: ignore[no-untyped-def]
    verdicts = np.array([robot.has_self_collision(q) for q in qs], dtype=bool)
    passes, cpu = [], []
    for _ in range(7):
        t0, c0 = time.perf_counter(), time.thread_time()
        for q in qs:
            robot.has_self_collision(q)
        passes.append((time.perf_counter() - t0) / len(qs))
        cpu.append((time.thread_time() - c0) / len(qs))
    return {"collide": verdicts, "collide_s": np.array(np.median(passes)),
            "collide_cpu_s": np.array(np.median(cpu))}  # fmt: skip


if __name__ == "__main__":
    main()
