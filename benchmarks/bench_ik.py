"""IK speed against timor-python 1.1.1 ``jacobian_cpp`` on the same targets (issue 13).

    python benchmarks/bench_ik.py [--peer-python /path/to/timor-env/bin/python] [--runs 3]

For each assembly of the IMPROV database (``1,21,14,22,6,23,15,101`` and the repaired-L5
``1,21,4,21,5,23,7,12``): 200 reachable targets (FK of uniform random joint positions, seeded),
solved by flexauto's IK core (``IKSolver.solve_seeded``: the seed table's samples turned onto
the target about the first and last joints, :mod:`flexauto.assembly.seed_turns`, then adaptive
LM, :mod:`flexauto.assembly.ik`; the table time printed includes the turned table) and by
timor's C++ Jacobian IK (random restarts, self-collision checks off: IK alone). Every
solution of both is checked by flexauto's FK (position < 1e-4 m, rotation < 1e-3 rad); the
two models are first checked to agree. Prints per assembly one line: flexauto median and p90
per solve, timor's, the ratios, success rates, and the load average; then where a first
start's time goes (the seed look-up and the LM solve, timed apart, the solve by its number
of LM trials) and the FK line.

``--baseline REV`` also times the IK core of git revision ``REV`` (its ``flexauto/assembly/ik.py``
and the IK modules that imports, loaded beside today's, same table size and seed, built once
as today's, same restarts as
``IKSolver.solve_seeded``), today's and the baseline's taking turns to go first in each run:
the before/after of a change on one line.

timor needs pinocchio 2.x and cannot share flexauto's environment: it runs in its own
interpreter (``--peer-python``, default ``$FLEXAUTO_PEER_PYTHON``), set up with
``python -m venv /tmp/timorenv``, then ``/tmp/timorenv/bin/pip install -r
benchmarks/peers-requirements.txt`` (no extra of pyproject.toml can hold it: timor 1.1.1
needs pinocchio < 3, flexauto pinocchio 4). Without it the peer is skipped with
a message and only flexauto's figures are printed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.geometry import SE3
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import CandidateArm, candidate_seed
from flexauto.synthesis.ik import IKSolver, fk_batch

ROOT = Path(__file__).resolve().parents[1]
DB = ROOT.parent / "shared" / "data" / "timor_improv" / "modules.json"
ASSEMBLIES = ("1,21,14,22,6,23,15,101", "1,21,4,21,5,23,7,12")
POS_TOL, ROT_TOL = 1e-4, 1e-3  # [m], [rad]: the check applied to both solvers


def fk_errors(arm: CandidateArm, q: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and rotation [rad] errors of arm solutions ``q (N, n)`` to ``T (N, 4, 4)``."""
    got = fk_batch(arm, arm.full_path(q))
    pos = np.linalg.norm(got[:, :3, 3] - T[:, :3, 3], axis=1)
    R = np.einsum("nji,njk->nik", got[:, :3, :3], T[:, :3, :3])
    ang = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0))
    return pos, ang


def run_flexauto(ik: IKSolver, T: np.ndarray, starts: int) -> tuple[np.ndarray, np.ndarray]:
    """Solutions (N, n) and wall time per solve [s] (N,)."""
    q = np.zeros((len(T), ik.arm.n))
    sec = np.zeros(len(T))
    targets = [SE3.from_matrix(t) for t in T]
    for k, target in enumerate(targets):
        t0 = time.perf_counter()
        r = ik.solve_seeded(target, starts=starts)
        sec[k] = time.perf_counter() - t0
        q[k] = r.q
    return q, sec


def breakdown_line(ik: IKSolver, T: np.ndarray, runs: int) -> str:
    """Where a first start's time goes: the seed look-up and the LM solve from it, timed apart
    (alternating in each run, as ``solve_seeded`` calls them), medians over the targets whose
    first start succeeds, by its number of LM trials (start + steps)."""
    targets = [SE3.from_matrix(t) for t in T]
    look, solve = np.zeros((runs, len(T))), np.zeros((runs, len(T)))
    trials, ok = np.zeros(len(T), dtype=int), np.zeros(len(T), dtype=bool)
    tool = ik.arm.q_open
    for run in range(runs):
        for k, target in enumerate(targets):
            t0 = time.perf_counter()
            q0 = ik.table.nearest_turned(target, 1)[0]
            t1 = time.perf_counter()
            r = ik.core.solve(target, q0, tool)
            t2 = time.perf_counter()
            look[run, k], solve[run, k] = t1 - t0, t2 - t1
            trials[k], ok[k] = r.iterations + 1, r.success
    lk, sv = np.median(look, axis=0) * 1e6, np.median(solve, axis=0) * 1e6  # [us] per target
    groups = [
        f"{n} trials ({int(np.sum(sel))}): {np.median(sv[sel]):.1f} us"
        for n in range(2, 9)
        if np.sum(sel := ok & (trials == n)) >= 10
    ]
    return (f"IK breakdown {ik.arm.assembly.sequence}: first start succeeds on {int(ok.sum())} "
            f"of {len(T)}; seed look-up median {np.median(lk):.1f} us; its LM solve median "
            f"{np.median(sv[ok]):.1f} us, by trials: {', '.join(groups)} | load "
            f"{os.getloadavg()[0]:.2f}")  # fmt: skip


# the IK core's modules, each after those it imports (before the split only kdtree and ik)
IK_MODULES = ("kdtree", "ik_step", "ik_residual", "ik_loop", "seed_turns", "seed_table", "ik")


def baseline_core(rev: str) -> types.ModuleType:
    """``flexauto/assembly/ik.py`` of git revision ``rev`` with the IK modules it imports of
    the same revision (:data:`IK_MODULES` that ``rev`` has), loaded beside today's: each is
    put under its own name while the next ones load, and today's are put back after."""
    saved = {name: sys.modules.get(f"flexauto.assembly.{name}") for name in IK_MODULES}
    mod = None
    try:
        for name in IK_MODULES:
            path = f"flexauto/assembly/{name}.py"
            got = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"],
                                 capture_output=True, text=True)  # fmt: skip
            if got.returncode != 0:
                if name == "ik":
                    raise RuntimeError(f"--baseline {rev}: no {path} there ({got.stderr.strip()})")
                continue  # not yet split off at rev
            mod = types.ModuleType(f"flexauto.assembly.{name}")
            sys.modules[mod.__name__] = mod  # what the next modules of rev import
            exec(compile(got.stdout, f"{rev}:{path}", "exec"), mod.__dict__)
    finally:
        for name, today in saved.items():
            if today is None:
                sys.modules.pop(f"flexauto.assembly.{name}", None)
            else:
                sys.modules[f"flexauto.assembly.{name}"] = today
    assert mod is not None
    return mod


def baseline_solver(mod: types.ModuleType, arm: CandidateArm, table: int) -> tuple:
    """The core and seed table of another revision for ``arm`` (built once, as today's)."""
    core = mod.PoseIK(arm.model, False, 80, q_tool=arm.q_open)
    seeds = mod.SeedTable(core, table, candidate_seed(arm.assembly.sequence))
    if hasattr(seeds, "nearest_turned"):
        seeds.nearest_turned(SE3.identity(), 1)  # built at a first use
    return core, seeds


def run_baseline(
    solver: tuple, arm: CandidateArm, T: np.ndarray, starts: int
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`run_flexauto` with the core of another revision (``IKSolver.solve_seeded``'s
    restarts: the nearest sample, then the next ``starts - 1``; turned onto the target where
    that revision's table turns them)."""
    core, seeds = solver
    nearest = getattr(seeds, "nearest_turned", seeds.nearest)
    q = np.zeros((len(T), arm.n))
    sec = np.zeros(len(T))
    tool = arm.q_open
    for k, target in enumerate([SE3.from_matrix(t) for t in T]):
        t0 = time.perf_counter()
        r = core.solve(target, nearest(target, 1)[0], tool)
        if not r.success:
            rest = core.solve_from(target, nearest(target, starts)[1:], tool)
            r = rest if rest.success or rest.position_error < r.position_error else r
        sec[k] = time.perf_counter() - t0
        q[k] = r.q
    return q, sec


def run_timor(
    python: str, seq: str, T: np.ndarray, q_check: np.ndarray, seed: int, **extra: np.ndarray
) -> dict:
    """Run ``peer_timor.py`` in timor's interpreter; ``extra`` arrays go into its input
    (``q_collide``: configurations whose self-collision timor checks and times)."""
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, modules_json=str(DB), sequence=np.array(seq.split(",")), targets=T,
                 q_check=q_check, seed=seed, **extra)  # fmt: skip
        proc = subprocess.run(
            [python, str(ROOT / "benchmarks" / "peer_timor.py"), str(src), str(dst)],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"timor peer failed: {proc.stderr.strip().splitlines()[-1:]}")
        with np.load(dst) as z:
            return {k: np.array(z[k]) for k in z.files}


def peer_python(arg: str | None) -> str | None:
    """The timor interpreter, or None (with the reason printed) when it is not usable."""
    python = arg or os.environ.get("FLEXAUTO_PEER_PYTHON")
    if not python:
        print("timor peer skipped: no --peer-python / $FLEXAUTO_PEER_PYTHON (an environment "
              "with timor-python==1.1.1; see this script's docstring)")  # fmt: skip
        return None
    probe = subprocess.run([python, "-c", "import importlib.util as u; "
                            "print(u.find_spec('timor') is not None)"],
                           capture_output=True, text=True)  # fmt: skip
    if probe.stdout.strip() != "True":
        print(f"timor peer skipped: {python} has no timor-python installed")
        return None
    return python


def fk_line(arm: CandidateArm, runs: int) -> str:
    """``RobotModel.tcp_pose`` against the bare pinocchio calls it needs, same configurations."""
    import pinocchio as pin

    robot = arm.robot
    m, d, fid = robot.model, robot.model.createData(), robot.tcp_frame
    Q = arm.full_path(np.random.default_rng(0).uniform(arm.lower, arm.upper, (2000, arm.n)))
    api, raw, frames = [], [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        for q in Q:
            robot.tcp_pose(q)
        t1 = time.perf_counter()
        for q in Q:
            pin.forwardKinematics(m, d, q)
            pin.updateFramePlacement(m, d, fid)
        t2 = time.perf_counter()
        for q in Q:
            pin.framesForwardKinematics(m, d, q)
            d.oMf[fid]
        t3 = time.perf_counter()
        api.append((t1 - t0) / len(Q))
        raw.append((t2 - t1) / len(Q))
        frames.append((t3 - t2) / len(Q))
    a, r, f = np.median(api) * 1e6, np.median(raw) * 1e6, np.median(frames) * 1e6
    return (f"FK tcp_pose {arm.assembly.sequence} (median of {runs} runs of 2000): {a:.2f} us | "
            f"raw pinocchio forwardKinematics + updateFramePlacement {r:.2f} us | ratio "
            f"{a / r:.2f}x (target <= 3x) | framesForwardKinematics + oMf {f:.2f} us "
            f"({a / f:.2f}x) | load {os.getloadavg()[0]:.2f}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--peer-python", default=None)
    ap.add_argument("--poses", type=int, default=200)
    ap.add_argument("--table", type=int, default=16384)
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--baseline", default=None, help="git revision whose IK core to time beside")
    args = ap.parse_args()
    python = peer_python(args.peer_python)
    base = baseline_core(args.baseline) if args.baseline else None
    library = ModuleLibrary.load(DB, repair=True)
    for seq in ASSEMBLIES:
        arm = CandidateArm.build(Assembly.from_string(seq, library))
        t0 = time.perf_counter()
        ik = IKSolver(arm, table_size=args.table, max_iter=80)
        ik.table.nearest_turned(SE3.identity(), 1)  # its turned table, built at a first use
        build = time.perf_counter() - t0
        rng = np.random.default_rng(args.seed)
        qs = rng.uniform(arm.lower, arm.upper, size=(args.poses, arm.n))
        T = fk_batch(arm, arm.full_path(qs))
        med, p90, succ, tmed, tp90, tsucc, bmed, bp90, bsucc = ([] for _ in range(9))
        bsolver = baseline_solver(base, arm, args.table) if base is not None else None
        for run in range(args.runs):
            # today's and the baseline's in turns first (the first after timor's process
            # meets cold caches)
            for which in ("today", "base") if run % 2 == 0 else ("base", "today"):
                if which == "today":
                    q, sec = run_flexauto(ik, T, args.starts)
                    pos, ang = fk_errors(arm, q, T)
                    med.append(np.median(sec))
                    p90.append(np.percentile(sec, 90))
                    succ.append(np.mean((pos < POS_TOL) & (ang < ROT_TOL)))
                elif bsolver is not None:
                    bq, bsec = run_baseline(bsolver, arm, T, args.starts)
                    bpos, bang = fk_errors(arm, bq, T)
                    bmed.append(np.median(bsec))
                    bp90.append(np.percentile(bsec, 90))
                    bsucc.append(np.mean((bpos < POS_TOL) & (bang < ROT_TOL)))
            if python is None:
                continue
            peer = run_timor(python, seq, T, arm.full(qs[0]), args.seed + run)
            agree = np.abs(peer["tcp_check"] - T[0]).max()
            if agree > 1e-9:
                raise RuntimeError(f"timor and flexauto models differ by {agree:.2e} at q_check")
            tpos, tang = fk_errors(arm, peer["q"], T)
            tmed.append(np.median(peer["seconds"]))
            tp90.append(np.percentile(peer["seconds"], 90))
            tsucc.append(np.mean((tpos < POS_TOL) & (tang < ROT_TOL)))
        load = os.getloadavg()
        line = (f"IK {seq} ({arm.n} DOF, {args.poses} targets, median of {args.runs} runs): "
                f"flexauto median {np.median(med) * 1e3:.3f} ms p90 {np.median(p90) * 1e3:.3f} ms "
                f"success {100 * np.median(succ):.1f} %")  # fmt: skip
        if tmed:
            line += (f" | timor jacobian_cpp median {np.median(tmed) * 1e3:.3f} ms p90 "
                     f"{np.median(tp90) * 1e3:.3f} ms success {100 * np.median(tsucc):.1f} % | "
                     f"ratio median {np.median(tmed) / np.median(med):.1f}x faster, "
                     f"p90 {np.median(tp90) / np.median(p90):.1f}x")  # fmt: skip
        if bmed:
            line += (f" | baseline {args.baseline} median {np.median(bmed) * 1e3:.3f} ms p90 "
                     f"{np.median(bp90) * 1e3:.3f} ms success {100 * np.median(bsucc):.1f} %, "
                     f"today {np.median(bmed) / np.median(med):.2f}x / "
                     f"{np.median(bp90) / np.median(p90):.2f}x faster")  # fmt: skip
        line += f" | table {args.table} built in {build * 1e3:.0f} ms | load {load[0]:.2f}"
        print(line, flush=True)
        print(breakdown_line(ik, T, args.runs), flush=True)
        print(fk_line(arm, args.runs), flush=True)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
