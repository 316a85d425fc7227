"""Synthesis over a real module database: the IMPROV kit (``--modules improv_kit``).

1. Enumeration: complete candidates the rules alone allow (memoised count) against those the
   pruned tree search passes to the expensive stages, for the door (pen) and pick-and-place
   (gripper) tasks over the full kit (target: >= 10x fewer with pruning). With the flat
   bounds only (DOF, reach) the count is exact (memoised); with every cut (rest collision,
   wrist reach, tcp collision too) the walk depends on the module order and the whole kit
   takes hours to walk, so the fraction that survives is measured on ``--samples`` candidates
   drawn uniformly from the rule-allowed ones, each judged by the search's own cuts (95 %
   Wilson interval), with and without the tcp-collision cut (the same samples). On the
   reduced inventory of 4. the count with every cut is exact (walked).
2. Tree walk throughput with every cut: nodes/s and candidates settled/s over ``--walk``
   seconds on the full kit, and the plain rules enumerator (candidates/s) beside it.
3. Door over the full kit "end to end" within ``--budget`` seconds on ``--workers`` cores:
   the pruned stream through the expensive stages (``evaluate_group_timed`` on consecutive
   twins, as the pipeline runs them), stopped at the budget: nodes per second, cuts, time per
   stage, candidates settled, and the projected time for the whole kit (target 120 s).
4. Door over a reduced IMPROV inventory (base, PB21-PB23, L1, L2, L4, L3, pen; no two joints
   or two links in a row): ``synthesize`` end to end, median of ``--runs``.
5. Why the door's survivors survive (``--survivors N``): up to N of the sampled door
   candidates that pass every cut go through the expensive stages (``evaluate_timed``, one
   process): outcomes per stage, collisions split by the arm's DOF and by waypoint 0 / later,
   kinematic misses at waypoint 0 / later, CPU per stage and the projected CPU for the
   whole kit; which modules are *friction twins* (module data equal but for names and joint
   friction: ``flexauto.synthesis.twins``; they share the IK seed, so the kinematic, static
   and collision stages give them one outcome) and what sharing those stages saves (the
   shared stages' time divided by the class size, the rest unchanged: what one worker that
   gets a whole class achieves, as the pipeline's workers do: it sends consecutive twins to
   one worker together); and two lower bounds of the task time
   against the durations found: the tcp's path over the largest tcp speed the joint velocity
   limits allow (before IK), and the velocity-only bound of each feasible candidate's own
   IK path (after IK).
6. The whole door walk with every cut, estimated without walking it (``--probes N``): N
   random descents of the pruned tree (Knuth's estimator: each node on the path has all its
   children judged by the walk's own cuts), averaged: the nodes the walk would visit, the
   complete candidates it would stream (the uniform samples of 1. estimate the same number:
   a check) and its time judging nodes, with standard errors; with the CPU of 5. this gives
   the whole run's duration on 2 cores (the walk is serial in the parent process). The
   ``--budget`` run of 3. projects from the first subtrees of a depth-first walk, which are
   not typical.
7. The ceiling of pose-wise cuts (``--oracle TRIES``, default 64: about 30 s; 0 skips it):
   the door survivors of 1. that have, at every waypoint, a configuration reaching the pose
   free of collision within the static torque limits (multi-start IK); no sound cut that
   judges the poses one at a time can remove those, so the ratio of 1. cannot pass
   ``samples / that number`` by such cuts. Then the survivors' branches: how many have a
   free one only after a colliding first one (before 5494576 the stages kept the first and
   eliminated them; the kinematic stage now keeps a branch the collision stage passes).

Run: ``python benchmarks/bench_synthesis_db.py [--budget 120] [--workers 2] [--runs 3]
[--walk 10] [--samples 2000] [--survivors 300] [--probes 20000] [--oracle 64]``.
"""

from __future__ import annotations

import argparse
import heapq
import math
import os
import re
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import iter_assemblies
from flexauto.geometry import SE3
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination
from flexauto.synthesis.collision import CollisionStage, SceneModel, find_collision
from flexauto.synthesis.executor import LocalExecutor
from flexauto.synthesis.expensive import CONTEXT_STAGES, evaluate_group_timed
from flexauto.synthesis.ik import IKSolver
from flexauto.synthesis.kinematic import KinematicStaticStage, static_torques, track_path
from flexauto.synthesis.pipeline import EvalContext, evaluate_timed, synthesize
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir
from flexauto.synthesis.timing import enforced_limits
from flexauto.synthesis.twins import TwinClasses, library_twins, twin_key, twin_seed
from flexauto.synthesis.wrist import WristPoses

FIX = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "control"
DOOR = (FIX / "door_traj.npz", scenes_dir() / "door" / "task.toml")
PICK = (FIX / "pp_shipped.npz", scenes_dir() / "pick_place" / "task.toml")


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


def _sample(search: PrunedSearch, rng: np.random.Generator) -> list[int]:
    """One complete candidate drawn uniformly from the rule-allowed ones (type indices)."""
    remaining = list(search.counts)
    start = [k for k, ok in enumerate(search.first) if ok]
    weights = [search._completions(tuple(c - (k == s) for k, c in enumerate(search.counts)),
                                   s, 1) for s in start]  # fmt: skip
    s = start[rng.choice(len(start), p=np.array(weights) / sum(weights))]
    remaining[s] -= 1
    seq = [s]
    while True:
        prev, depth = seq[-1], len(seq)
        options, weights = [], []
        for j, left in enumerate(remaining):
            if left and search._allowed(prev, j, depth):
                rest = tuple(c - (k == j) for k, c in enumerate(remaining))
                if search._is_complete(prev, j):
                    options.append((j, True))
                    weights.append(1)
                below = search._completions(rest, j, depth + 1)
                if below:
                    options.append((j, False))
                    weights.append(below)
        j, stop = options[rng.choice(len(options), p=np.array(weights) / sum(weights))]
        remaining[j] -= 1
        seq.append(j)
        if stop:
            return seq


def _judge(search: PrunedSearch, seq: list[int]) -> str:
    """The first of the search's cuts that eliminates the complete candidate ``seq``."""
    dof = sum(search.dof[k] for k in seq)
    reach = search.length_first[seq[0]] + sum(search.length[k] for k in seq[1:])
    cut = search._bound(dof, reach, search._none)
    if cut:
        return cut
    assert search.rest is not None
    frame, joints, why = search.base_pose, 0, ""
    for pos, k in enumerate(seq):  # one copy of each type in the kit
        search.rest.place(k, 0, pos, frame, joints)
        why = why or (search.rest.collision(k, 0) if pos else "")
        frame, joints = frame @ search.rest.info[k].through, joints + search.rest.info[k].joints
    for k in seq:
        search.rest.park(k, 0)
    if why:
        return "rest collision"
    return search._leaf_cut(seq, dof, reach)[0]  # then wrist reach, tcp collision, as the walk


def _wilson(k: int, n: int) -> tuple[float, float]:
    z = 1.96
    p = k / n
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return mid - half, mid + half


def enumeration(samples: int, runs: int) -> list[tuple[str, ...]]:
    """Print the enumeration figures; return the door's sampled survivors (names)."""
    kept: list[tuple[str, ...]] = []
    for name, files, ee in (("door", DOOR, "pen"), ("pick_place", PICK, "gripper")):
        task = SynthesisTask.from_files(*files)
        kit = ModuleSet.load("improv_kit", ee=ee)
        walls = []
        for _ in range(runs):
            t = time.perf_counter()
            flat = PrunedSearch(kit, task)
            rules, bounded = flat.stats.total, flat.count_complete()
            walls.append(time.perf_counter() - t)
        print(f"enumeration {name} over improv_kit: rules alone {rules:,} complete candidates | "
              f"DOF + reach bounds {bounded:,} (exact) | ratio {rules / bounded:.2f}x | "
              f"counted in {np.median(walls):.2f} s median of {runs} | {_load()}")  # fmt: skip
        search = PrunedSearch(kit, task, rest=True, wrist=True, tcp=True)
        rng = np.random.default_rng(14)
        t = time.perf_counter()
        verdicts: dict[str, int] = {}
        for _ in range(samples):
            seq = _sample(search, rng)
            why = _judge(search, seq) or "survives"
            verdicts[why] = verdicts.get(why, 0) + 1
            if why == "survives" and name == "door":
                kept.append(tuple(search.names[k] for k in seq))
        dt = time.perf_counter() - t
        k = verdicts.get("survives", 0)
        before = k + verdicts.get("tcp collision", 0)  # survivors of the earlier cuts
        lo, hi = _wilson(k, samples)
        blo, bhi = _wilson(before, samples)
        assert search.tcp is not None
        print(f"  every cut (DOF, reach, rest collision, wrist reach, tcp collision), {samples:,} "
              f"uniform samples: " + ", ".join(f"{v} {n:,}" for v, n in sorted(verdicts.items()))
              + f" | surviving {k / samples:.3f} (95 % {lo:.3f}-{hi:.3f}), about "
              f"{rules * k / samples:,.0f} complete candidates | ratio {samples / max(k, 1):.1f}x "
              f"fewer (95 % {1 / hi:.1f}-{1 / max(lo, 1e-12):.1f}x; target >= 10x) | without "
              f"the tcp-collision cut {samples / max(before, 1):.1f}x (95 % {1 / bhi:.1f}-"
              f"{1 / max(blo, 1e-12):.1f}x) | {1e3 * dt / samples:.2f} ms per sample, "
              f"{search.tcp.checks:,} tcp-group checks | {_load()}")  # fmt: skip
    return kept


def _step(reason: str) -> str:
    m = re.search(r"\(step (\d+)\)", reason)
    return "-" if m is None else ("waypoint 0" if m.group(1) == "0" else "later")


def survivors(kept: list[tuple[str, ...]], samples: int) -> tuple[float, float]:
    """Why the sampled door survivors survive the cuts and where they fail after them.

    Returns:
        The whole kit's expensive stages in CPU hours: as they run, and with kinematic+static
        and collision shared between friction twins (an estimate).
    """
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    lib = kit.library
    search = PrunedSearch(kit, task)
    ctx = EvalContext(task, str(lib.root), bool(lib.repairs))
    groups: dict[tuple[object, ...], list[str]] = {}
    for name in search.names:
        groups.setdefault(twin_key(lib[name]), []).append(name)
    twins = [g for g in groups.values() if len(g) > 1]
    dof_of = dict(zip(search.names, search.dof, strict=True))
    outcomes: dict[tuple[str, ...], int] = {}
    cpu: dict[str, float] = {}
    feasible: list[tuple[str, float, float]] = []
    share = 0.0  # sum over survivors of 1 / (its twins, itself included)
    t = time.perf_counter()
    for names in kept:
        res, spent = evaluate_timed(ctx, names)
        for stage, sec in spent.items():
            cpu[stage] = cpu.get(stage, 0.0) + sec
        size = 1
        for g in twins:
            size *= math.perm(len(g), sum(n in g for n in names))
        share += 1.0 / size
        if isinstance(res, Elimination):
            kind = res.reason.split(":")[0].split(" (")[0]
            kind = re.sub(r"[-\d.]+", "#", kind)
            kind = re.sub(r"m#_\w+", "<body>", kind)
            dof = sum(dof_of[n] for n in names)
            key: tuple[str, ...] = (res.stage, _step(res.reason), f"{dof} DOF", kind[:48])
        else:
            assert res.trajectory is not None
            duration = float(res.trajectory["t"][-1])
            feasible.append((",".join(names), duration, _velocity_bound(res, lib, task)))
            key = ("feasible",)
        outcomes[key] = outcomes.get(key, 0) + 1
    wall = time.perf_counter() - t
    n = max(len(kept), 1)
    print(f"door survivors of every cut ({len(kept)} of {samples:,} samples) through the "
          f"expensive stages in one process, {wall:.1f} s | {_load()}")  # fmt: skip
    for key, k in sorted(outcomes.items(), key=lambda x: -x[1]):
        print(f"  {k:>4} {' | '.join(key)}")
    per = {s: sec / n for s, sec in cpu.items()}
    total = sum(per.values())
    surv_kit = PrunedSearch(kit, task).stats.total * len(kept) / samples
    each = ", ".join(f"{s} {1e3 * v:.1f} ms" for s, v in per.items())
    print(f"  wall per survivor (one process): {each}"
          + f" | {1e3 * total:.1f} ms; about {surv_kit:,.0f} survivors in the whole kit: "
          f"{surv_kit * total / 3600:,.1f} h of CPU (half that on 2 cores); 120 s on 2 cores "
          f"leaves {240 / surv_kit * 1e6:.0f} us of CPU per survivor")  # fmt: skip
    shared = sum(per.get(s, 0.0) for s in CONTEXT_STAGES)
    twin_total = shared * share / n + (total - shared)
    print(
        f"  friction twins (module data equal but names and joint friction): "
        f"{', '.join('/'.join(g) for g in twins) or 'none'}; survivors per twin class "
        f"{n / max(share, 1e-12):.2f} on average: {' and '.join(CONTEXT_STAGES)} once per "
        f"class gives {1e3 * twin_total:.1f} ms per survivor "
        f"({total / twin_total:.2f}x), {surv_kit * twin_total / 3600:,.1f} h of CPU"
    )
    wp = WristPoses.of(task)
    path = float(np.linalg.norm(np.diff(wp.position, axis=0), axis=1).sum())
    z = wp.rotation[:, :, 2]
    turn = float(np.arccos(np.clip(np.einsum("ij,ij->i", z[1:], z[:-1]), -1, 1)).sum())
    pre = 0.0
    for names in kept:
        arm = CandidateArm.for_task(Assembly.from_names(names, lib), task)
        v = enforced_limits(arm)[0]
        reach = search.length_first[search.names.index(names[0])] + sum(
            search.length[search.names.index(m)] for m in names[1:]
        )  # no joint axis is farther from the tcp than the chain is long
        pre = max(pre, path / (float(v.sum()) * reach), turn / float(v.sum()))
    best = min((d for _, d, _ in feasible), default=float("nan"))
    print(f"  time lower bounds: before IK (tcp path {path:.3f} m, tool axis turns "
          f"{np.degrees(turn):.1f} deg, over the largest tcp speeds the velocity limits allow) "
          f"at most {pre:.3f} s over these survivors, against the fastest found here "
          f"{best:.3f} s ({pre / best:.0%})")  # fmt: skip
    for seq, dur, low in sorted(feasible, key=lambda x: x[1]):
        print(
            f"    feasible {seq}: {dur:.3f} s; velocity-only bound of its own IK path "
            f"{low:.3f} s ({low / dur:.0%})"
        )
    return surv_kit * total / 3600, surv_kit * twin_total / 3600


def pose_oracle(kept: list[tuple[str, ...]], samples: int, tries: int) -> None:
    """The ceiling of every sound cut that judges the task's poses one at a time.

    The cuts of :mod:`flexauto.synthesis.search` (reach, wrist reach, tcp collision) and the
    ones proposed beside them (static torque lower bounds, orientation rank, collisions that
    hold for every joint value) all show that at some waypoint *no* configuration reaches the
    pose free of collision within the static torque limits. A survivor that has such a
    configuration at every waypoint can be removed by none of them, whatever its own IK branch
    does later (most survivors fail because the one branch the kinematic stage follows collides
    or loses the path). For each survivor and waypoint this tries multi-start IK (the last
    waypoint's free configuration, the ``tries`` nearest seed-table samples and ``tries``
    uniform draws inside the joint limits) until a reaching configuration passes the collision
    rules and the static torques; the survivors where every waypoint has one bound the ratio
    any pose-wise cut can reach from above (finding fewer only for want of IK starts).
    """
    task = SynthesisTask.from_files(*DOOR)
    lib = ModuleSet.load("improv_kit", ee="pen").library
    t = time.perf_counter()
    free, stuck = 0, {"unreached": 0, "collides": 0, "static": 0}
    solve: list[float] = []
    for names in kept:
        asm = Assembly.from_names(names, lib)
        arm = CandidateArm.for_task(asm, task)
        ik = IKSolver(arm, task.free_tool_axis, table_size=4096, seed=1)
        sm = SceneModel.build(asm, task.scene_xml, task.base_pose, task.collision_bodies,
                              task.frames, collision_only=True)  # fmt: skip
        data, pdata = mujoco.MjData(sm.model), arm.robot.model.createData()
        rng = np.random.default_rng(1)
        lo = arm.robot.model.lowerPositionLimit[arm.arm]
        hi = arm.robot.model.upperPositionLimit[arm.arm]
        last: list[np.ndarray] = []
        first = task.pose(int(task.waypoint_indices[0]))
        t0 = time.perf_counter()  # the kinematic stage's first solve, as it runs it
        ik.solve(first, ik.seeds(first, 1)[0], max_iter=100, precision=0.01)
        solve.append(time.perf_counter() - t0)
        for step in (int(s) for s in task.waypoint_indices):
            target, why = task.pose(step), "unreached"
            starts = [*last, *ik.seeds(target, tries), *rng.uniform(lo, hi, (tries, lo.size))]
            last = []
            for q0 in starts:
                res = ik.solve(target, q0, max_iter=200)
                if not res.success:
                    continue
                q = arm.full_path(res.q[None], np.zeros(1, dtype=bool))[0]
                if find_collision(sm, q, data):
                    why = "collides" if why == "unreached" else why
                    continue
                if np.any(np.abs(static_torques(arm, task, q, step, pdata)) > arm.peak_torque):
                    why = "static"
                    continue
                last = [res.q]
                break
            if not last:
                stuck[why] += 1
                break
        free += bool(last)
    n = max(len(kept), 1)
    lo, hi = _wilson(free, samples)
    print(f"pose-wise ceiling: {free} of {len(kept)} door survivors have, at every one of the "
          f"{len(task.waypoint_indices)} waypoints, a configuration that reaches the pose free "
          f"of collision within the static torque limits ({tries} table + {tries} random IK "
          f"starts per waypoint); of the rest, the first waypoint without one: "
          + ", ".join(f"{k} {v}" for k, v in stuck.items())
          + f" | no sound cut that judges poses one at a time removes those {free}: at best "
          f"{samples / max(free, 1):.1f}x fewer (95 % {1 / hi:.1f}-{1 / max(lo, 1e-12):.1f}x; "
          f"today's cuts {samples / n:.1f}x; target >= "
          f"10x) | {time.perf_counter() - t:.0f} s | {_load()}")  # fmt: skip
    total = PrunedSearch(ModuleSet.load("improv_kit", ee="pen"), task).stats.total
    left, each = total * free / samples, float(np.median(solve))
    print(f"  so the whole kit leaves about {left:,.0f} candidates no pose-wise cut removes; "
          f"one IK solve each (the kinematic stage's first, {1e3 * each:.2f} ms median) is "
          f"{left * each:,.0f} s of CPU, {left * each / 2:,.0f} s on 2 cores (target 120 s "
          f"end to end) | {_load()}")  # fmt: skip


def other_branches(kept: list[tuple[str, ...]]) -> None:
    """The door survivors' branches: of the kinematic stage's starts, the complete ones within
    the static torques, each through the collision stage. Before 5494576 the stages kept the
    first and eliminated the survivor when it collided; a free later one is now kept."""
    task = SynthesisTask.from_files(*DOOR)
    lib = ModuleSet.load("improv_kit", ee="pen").library
    stage, collision = KinematicStaticStage(), CollisionStage()
    closed = np.zeros(task.n_steps, dtype=bool) if task.grip is None else task.grip > 0.5
    where = np.searchsorted(task.waypoint_indices, task.sample_indices)
    first = task.pose(int(task.waypoint_indices[0]))
    t = time.perf_counter()
    tally: dict[str, int] = {}
    for names in kept:
        arm = CandidateArm.for_task(Assembly.from_names(names, lib), task)
        ik = IKSolver(arm, task.free_tool_axis, stage.table_size, seed=twin_seed(names, lib))
        data = arm.robot.model.createData()
        verdicts = []  # collision verdicts of the complete, static-ok branches, in start order
        for q0 in ik.seeds(first, stage.starts):
            branch = track_path(ik, task, q0, stage.max_jump)
            if not branch.complete:
                continue
            q_path = arm.full_path(branch.q, closed[task.waypoint_indices])
            tau = [static_torques(arm, task, q_path[k], int(step), data)
                   for k, step in zip(where, task.sample_indices, strict=True)]  # fmt: skip
            if np.any(np.abs(tau) > arm.peak_torque):
                continue
            cand = Candidate(names, q_samples=q_path[where], q_path=q_path)
            verdicts.append(not collision.check(cand, task, lib))
        key = "every branch collides" if verdicts else "no branch"
        if any(verdicts):
            key = "kept branch free" if verdicts[0] else "another branch free"
        tally[key] = tally.get(key, 0) + 1
    print(f"door survivors' branches ({stage.starts} starts, complete and within the static "
          f"torques, each through the collision stage): "
          + ", ".join(f"{k} {v}" for k, v in sorted(tally.items()))
          + f" | 'another branch free': feasible through collision since 5494576, eliminated "
          f"before | {time.perf_counter() - t:.0f} s | "
          f"{_load()}")  # fmt: skip


class _NoRest:
    """Stands in for a search's rest scene when it has none (placing does nothing)."""

    def __init__(self, n: int) -> None:
        info = type("Info", (), {"through": SE3.identity(), "joints": 0})()
        self.info = [info] * n

    def place(self, *_: object) -> None:
        pass

    def park(self, *_: object) -> None:
        pass


def _probe(search: PrunedSearch, rng: np.random.Generator) -> tuple[float, float, float]:
    """One random descent of the pruned tree (Knuth's estimator, every child of a node on the
    path judged as the walk judges it): unbiased estimates of the nodes the whole walk visits,
    the complete candidates it streams and the seconds it spends judging nodes."""
    rest = search.rest if search.rest is not None else _NoRest(len(search.names))
    remaining = list(search.counts)
    starts = [k for k, ok in enumerate(search.first) if ok and remaining[k]]
    weight = float(len(starts))
    nodes, streamed, seconds = weight, 0.0, 0.0
    s = starts[rng.integers(len(starts))]
    remaining[s] -= 1
    seq, dof, reach = [s], search.dof[s], search.length_first[s]
    rest.place(s, 0, 0, search.base_pose, 0)
    entry, joints = search.base_pose, 0
    placed = [(s, 0)]
    while search.extendable[seq[-1]]:
        prev, depth = seq[-1], len(seq)
        entry, joints = entry @ rest.info[prev].through, joints + rest.info[prev].joints
        go, here_n, t0 = [], 0, time.perf_counter()
        for j, left in enumerate(remaining):
            if not left or search.twins.skip(j, remaining) or not search._allowed(prev, j, depth):
                continue  # (a twin left to an earlier one is not visited: the walk's rule)
            copy = search.counts[j] - left
            remaining[j] -= 1
            seq.append(j)
            rest.place(j, copy, depth, entry, joints)
            rem, d, r = tuple(remaining), dof + search.dof[j], reach + search.length[j]
            cut = search._node_cut(seq, rem, d, r, copy)[0]
            if not cut and search._is_complete(prev, j):
                leaf = search._leaf_cut(seq, d, r)[0]
                here_n += 0 if leaf else search._weight(seq)  # streamed with its twins
                cut = "" if leaf and search.extendable[j] else leaf
            if not cut and search.extendable[j]:
                go.append(j)
            rest.park(j, copy)
            seq.pop()
            remaining[j] += 1
        seconds += weight * (time.perf_counter() - t0)
        nodes += weight * sum(
            1 for j, left in enumerate(remaining)
            if left and not search.twins.skip(j, remaining) and search._allowed(prev, j, depth)
        )  # fmt: skip
        streamed += weight * here_n
        if not go:
            break
        j = go[rng.integers(len(go))]
        weight *= len(go)
        copy = search.counts[j] - remaining[j]
        remaining[j] -= 1
        rest.place(j, copy, depth, entry, joints)
        placed.append((j, copy))
        seq.append(j)
        dof, reach = dof + search.dof[j], reach + search.length[j]
    for k, copy in placed:
        rest.park(k, copy)
    return nodes, streamed, seconds


def whole_walk(probes: int) -> float:
    """The whole door walk with every cut, estimated from random descents (not walked), as
    it runs (each twin branch walked once) and without merging twins, probes alternating.

    Returns:
        The estimated time of the walk as it runs, judging nodes [h] (one process).
    """
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    merged = PrunedSearch(kit, task, rest=True, wrist=True, tcp=True)
    whole = PrunedSearch(kit, task, rest=True, wrist=True, tcp=True)
    whole.twins = TwinClasses([], [])
    rng = np.random.default_rng(14)
    t = time.perf_counter()
    est = np.array([[_probe(s, rng) for s in (merged, whole)] for _ in range(probes)])
    wall = time.perf_counter() - t  # est: (probes, 2, 3)
    mean = est.mean(axis=0)
    err = est.std(axis=0, ddof=1) / np.sqrt(probes)
    for k, how in enumerate(("as it runs (a twin branch walked once)", "without merging twins")):
        print(
            f"whole door walk over improv_kit with every cut, {how}, estimated from {probes} "
            f"random descents: {mean[k, 0]:,.0f} nodes visited (+- {err[k, 0]:,.0f}), "
            f"{mean[k, 1]:,.0f} complete candidates streamed (+- {err[k, 1]:,.0f}; the "
            f"uniform samples above estimate the same number), {mean[k, 2] / 3600:.1f} h "
            f"judging nodes (+- {err[k, 2] / 3600:.1f} h; one process, the walk is serial)"
        )
    print(f"  ratio {mean[1, 2] / mean[0, 2]:.2f}x less walk time, {mean[1, 0] / mean[0, 0]:.2f}x "
          f"fewer nodes visited | {wall:.1f} s | {_load()}")  # fmt: skip
    return float(mean[0, 2] / 3600)


def walk(seconds: float) -> None:
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    t, m = time.perf_counter(), 0
    for m, _ in enumerate(iter_assemblies(kit), 1):
        if m % 1024 == 0 and time.perf_counter() - t > seconds:
            break
    flat = m / (time.perf_counter() - t)
    for tcp, merge in ((True, True), (True, False), (False, True)):
        search = PrunedSearch(kit, task, rest=True, wrist=True, tcp=tcp)
        if not merge:
            search.twins = TwinClasses([], [])
        t = time.perf_counter()
        for _ in search.stream():
            if time.perf_counter() - t > seconds:
                break
        wall = time.perf_counter() - t
        st = search.stats
        settled = st.done
        hours = st.total / max(settled, 1) * wall / 3600
        which = ("every cut" if tcp else "every cut but tcp collision") + (
            "" if merge else ", twins not merged"
        )
        print(f"tree walk with {which}: {st.visited / wall:,.0f} nodes visited/s "
              f"({st.explored / wall:,.0f} settled with their twins), {settled / wall:,.0f} "
              f"candidates settled/s ({st.complete:,} streamed, cuts "
              + ", ".join(f"{k} {v:,}" for k, v in st.cuts.items())
              + f"); the whole kit ({st.total:,}) at that rate: {hours:.1f} h "
              f"(walk order: the first subtrees are not typical) | reference rules enumerator "
              f"{flat:,.0f} candidates/s | {_load()}")  # fmt: skip


def full_kit(budget: float, workers: int) -> None:
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    search = PrunedSearch(kit, task, rest=True, wrist=True, tcp=True)
    ctx = EvalContext(task, str(kit.library.root), bool(kit.library.repairs))
    times: dict[str, list[float]] = {}
    outcomes: dict[str, int] = {}
    t0 = time.perf_counter()
    stop = False

    twins = library_twins(kit.library)

    def groups() -> Iterator[tuple[tuple[str, ...], ...]]:
        """Consecutive twins together, as the pipeline sends them (run_state.groups)."""
        group: list[tuple[str, ...]] = []
        for names in search.stream():
            if stop:
                break
            if group and twins.sequence(names) != twins.sequence(group[0]):
                yield tuple(group)
                group = []
            group.append(names)
        if group:
            yield tuple(group)

    done = 0
    top: list[float] = []  # the 10 best durations so far, negated (a max-heap)
    skip = [0, 0.0]  # feasible candidates the dominance bound would skip, their seconds
    for results in LocalExecutor(workers).map(evaluate_group_timed, ctx, groups()):
        for res, spent in results:
            done += 1
            key = getattr(res, "stage", "feasible")
            outcomes[key] = outcomes.get(key, 0) + 1
            if isinstance(res, Candidate):
                low = _velocity_bound(res, kit.library, task)
                if len(top) == 10 and low > -top[0]:
                    skip[0] += 1
                    skip[1] += spent.get("time scaling", 0.0) + spent.get("dynamics", 0.0)
                else:
                    heapq.heappush(top, -float(res.metrics["duration"]))
                    if len(top) > 10:
                        heapq.heappop(top)
            for s, sec in spent.items():
                times.setdefault(s, [0, 0.0])
                times[s][0] += 1
                times[s][1] += sec
        if time.perf_counter() - t0 > budget:
            stop = True
    wall = time.perf_counter() - t0
    st = search.stats
    settled = done + sum(st.eliminated.values())
    projected = wall * st.total / max(settled, 1)
    print(f"door over improv_kit, {workers} workers, stopped at {wall:.1f} s: visited "
          f"{st.visited:,} nodes ({st.visited / wall:,.0f}/s; {st.explored:,} with their twins), "
          f"{done:,} complete candidates evaluated ({done / wall:.2f}/s; kinematic+static and "
          f"collision shared by twins in a worker are not timed below), settled {settled:,} of "
          f"{st.total:,}")  # fmt: skip
    print("  cuts: " + ", ".join(f"{k} {v:,}" for k, v in st.cuts.items()))
    print("  outcomes: " + ", ".join(f"{k} {v:,}" for k, v in sorted(outcomes.items())))
    for s, (n, sec) in times.items():
        print(f"  {s:>18}: {int(n):>6,} x, {sec:8.2f} s, {1e3 * sec / n:9.2f} ms each")
    spent = sum(sec for _, sec in times.values())
    print(f"  dominance after IK (the velocity-only bound of a candidate's IK path above the "
          f"10th best duration so far: time scaling and dynamics could be skipped with the top "
          f"10 exact): {skip[0]} of {outcomes.get('feasible', 0)} feasible candidates, "
          f"{skip[1]:.1f} s of the {spent:.1f} s the stages took (time-scaling failures not "
          f"counted: {outcomes.get('time scaling', 0)})")  # fmt: skip
    print(f"door over improv_kit end to end: projected {projected / 3600:.1f} h for the whole "
          f"kit | target 120 s | ratio {projected / 120:.0f}x | {_load()}")  # fmt: skip


def _velocity_bound(cand: Candidate, library: ModuleLibrary, task: SynthesisTask) -> float:
    """A lower bound of the time scaling's duration from the candidate's IK path [s]: the
    trajectory passes the waypoints in order within the enforced velocity limits, so the gap
    between two waypoints takes at least its largest joint change over that joint's limit."""
    assert cand.q_path is not None
    arm = CandidateArm.for_task(Assembly.from_names(cand.names, library), task)
    step = np.abs(np.diff(cand.q_path[:, arm.arm], axis=0)) / enforced_limits(arm)[0]
    return float(step.max(axis=1).sum())


def reduced(runs: int, workers: int) -> None:
    db = Path(__file__).resolve().parents[2] / "shared" / "data" / "timor_improv" / "modules.json"
    with tempfile.TemporaryDirectory() as tmp:
        inv = Path(tmp) / "improv_reduced.toml"
        mods = ["PB21", "PB22", "PB23", "L1", "L4", "L2", "L3"]
        inv.write_text(
            f'library = "{db}"\nrepair_inertia = true\nend_effectors = ["pen"]\n'
            '[tools]\nmount = "eef"\nsize = 1\n'  # the pen fits the size-1 flanges
            "[modules]\nbase = 1\n" + "".join(f"{m} = 1\n" for m in mods) + "[rules]\n"
            'before_eef = ["link"]\nno_adjacent = [["joint", "joint"], ["link", "link"]]\n'
        )
        kit = ModuleSet.load(inv, ee="pen")
        task = SynthesisTask.from_files(*DOOR)
        walls: list[float] = []
        res = None
        per_stage: dict[str, tuple[int, list[float]]] = {}
        for _ in range(runs):
            t = time.perf_counter()
            res = synthesize(task, kit, executor=LocalExecutor(workers))
            walls.append(time.perf_counter() - t)
            for stage, (n, sec) in res.stage_times.items():
                per_stage.setdefault(stage, (n, []))[1].append(sec)
        assert res is not None
        for stage, (n, secs) in per_stage.items():
            med = float(np.median(secs))
            each = f"{1e3 * med / n:.2f} ms each" if n else "-"
            print(f"  {stage:>18}: {n:>6,} x, {med:8.2f} s median of {runs}, {each}")
        st = res.search
        bounded = PrunedSearch(kit, task).count_complete()
        wall = float(np.median(walls))
        print(f"door over reduced IMPROV: {st.total} rule candidates, {bounded} after DOF + "
              f"reach, {st.complete} after every cut (exact, walked) | ratio "
              f"{st.total / max(st.complete, 1):.1f}x fewer | cuts "
              + ", ".join(f"{k} {v:,}" for k, v in st.eliminated.items())
              + f" | best {res.best}: {wall:.2f} s median of {runs} | target 120 s | "
              f"ratio {wall / 120:.2f} | {_load()}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--budget", type=float, default=120.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--walk", type=float, default=10.0)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--skip-full", action="store_true")
    ap.add_argument("--survivors", type=int, default=300)
    ap.add_argument("--probes", type=int, default=20000)
    ap.add_argument("--oracle", type=int, default=64, help="IK starts per waypoint (0: skip)")
    args = ap.parse_args()
    kept = enumeration(args.samples, args.runs)
    if args.oracle > 0:
        pose_oracle(kept[: args.survivors], args.samples, args.oracle)
        other_branches(kept[: args.survivors])
    if args.survivors > 0 and args.probes > 0:
        stages, twinned = survivors(kept[: args.survivors], args.samples)
        tree = whole_walk(args.probes)
        # the walk runs in the parent, the stages in the workers: on 2 cores the wall is at
        # least the walk and at least half of all the CPU
        low, twin_low = max(tree, (tree + stages) / 2), max(tree, (tree + twinned) / 2)
        ratio = f"{low * 3600 / 120:,.0f}x ({twin_low * 3600 / 120:,.0f}x)"
        print(
            f"door over the whole improv_kit, from the samples and descents above: walk "
            f"{tree:.1f} h + expensive stages {stages:.1f} h of CPU: at least {low:.1f} h on "
            f"2 cores (with twins sharing stages: at least {twin_low:.1f} h) | target 120 s "
            f"| ratio {ratio} | {_load()}"
        )
    walk(args.walk)
    reduced(args.runs, args.workers)
    if not args.skip_full:
        full_kit(args.budget, args.workers)


if __name__ == "__main__":
    main()
