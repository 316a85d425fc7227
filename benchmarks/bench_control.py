"""Controller tick against its library floor, and the closed loop's real-time factor (issue 13).

    python benchmarks/bench_control.py [--runs 5]

The door task (pen, contact feedforward) on base,pb145,link350,pb145,link350,pb115,pen with
the MuJoCo plant, headless. Per run:

- **tick**: the controller's ``step`` while tracking, median and p99 [us];
- **floor**: the library calls the law needs, called bare from Python on the same recorded
  states in a hot loop (the target's reference), in bursts during the run: after each 64
  tracking ticks, over their 64 states (so at the load of the same moment; the bursts' time
  is left out of the run's wall and CPU time), and in other runs also inside the loop right
  after each tick (the same cache conditions as the tick): forward
  kinematics with velocities, joint Jacobians, the tcp placement, Jacobian and classical
  acceleration, one LAPACK SVD of the 6x6 task Jacobian, CRBA, the Coriolis matrix,
  gravity, and the tcp Jacobian at the measured joints for the contact feedforward, each
  called bare: the SVD gets the Jacobian's arm columns as a view (LAPACK's wrapper copies
  them into its own Fortran buffer), no copy or index of ours in the timed span;
- **closed loop**: simulated time / wall time of the whole loop (start-up IK, point-to-point,
  tracking), controller + plant, in its own run right after each of the runs above, nothing
  timed per tick (those runs' own figure, with their per-tick clocks and records, is printed
  beside it); MuJoCo's stage timers stopped as ``run_loop`` stops them (``plant.running()``);
- **run_task**: ``run_task``'s own ``run.json`` timing: the logged loop's real-time factor
  (start-up, task and settling; wall and loop-thread CPU) beside this benchmark's unlogged
  loop, the whole call's (set-up, start-up planning and press calibration before the loop,
  the collision rules on every measured configuration after it), and the controller's and
  the plant's (MuJoCo's physics steps) median time per tick;
- **plant alone**: MuJoCo's physics steps replaying one run's controls, nothing else: per
  tick with the pen free and in contact, and the ceiling of the closed loop with this plant
  and the controller at its library floor.

Prints one line per figure with the median over the runs, the reference measured in the same
run, the ratio and the load average (1-minute, at the start and at the end). Targets: tick
median <= 3x floor, p99 <= 2x median, closed loop >= 25x real time. On a shared, loaded host
the wall-clock p99 mostly measures waiting for a core; the thread-CPU p99 is printed beside it,
and where the slow ticks fall: the garbage collections started inside a tick, and the slow
ticks' start times modulo 4 ms (a 250 Hz kernel timer: on this VM they bunch in one phase).
The p99's reference: a fixed pure-Python workload sized to the tick's thread-CPU median,
timed in the same loop after each tick (the inline runs): its own p99 / median is what the
host alone does to a fixed ~40 us of work there.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from collections import deque
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesdd

from flexauto.assembly.assembly import Assembly
from flexauto.backends import MujocoPlant, PlantOptions, SceneSetup, build_world, plan_contact
from flexauto.backends.collision import CollisionCheck
from flexauto.control import Controller, ControlModel, Gains, RunOptions, TaskReference, run_task
from flexauto.control.planner import plan_start
from flexauto.control.reference import load_traj

ROOT = Path(__file__).resolve().parents[1]
TRAJ = ROOT / "tests" / "fixtures" / "control" / "door_traj.npz"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


def door_setup() -> tuple[Controller, MujocoPlant]:
    """The door controller and plant as ``run_task`` builds them (planned start; the plant on
    the world compiled without the modules' visual geoms, as ``run_task``'s)."""
    assembly = Assembly.from_string(SEQ)
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene)
    data = load_traj(TRAJ)
    contact = plan_contact(world, data["position"], data["quaternion"], 0.01)
    t = data["t"] * 1.5  # re-timed as run_task does for this arm (speed margin)
    ref = TaskReference.from_arrays(t, contact.position, data["quaternion"], 0.002,
                                    {"contact": contact.weight})  # fmt: skip
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    plan = plan_start(arm, ref, np.zeros(arm.n), Gains(), scene.wrench,
                      CollisionCheck(world, assembly))  # fmt: skip
    ctl = Controller(arm, ref, Gains(), scene.wrench, ik_seed=plan.seed)
    return ctl, MujocoPlant(build_world(assembly, scene, visual=False), assembly, PlantOptions())


def busy(n: int) -> float:
    """A fixed pure-Python workload: ``n`` float additions (no allocation, no library)."""
    s = 0.0
    for i in range(n):
        s += i * 0.5
    return s


def busy_size(target: float) -> int:
    """The ``busy`` size whose thread-CPU median is about ``target`` [s] (hot loop)."""
    times = []
    for _ in range(200):
        u0 = time.thread_time()
        busy(1000)
        times.append(time.thread_time() - u0)
    return max(1, round(1000 * target / float(np.median(times))))


def closed_loop(
    plain: bool = False,
    inline_floor: bool = False,
    floor_every: int = 0,
    work: int = 0,
) -> dict[str, object]:
    """One door run: tick times while tracking, plant and wall time; with
    ``plain`` also the tick of the plain transcription of the law (tests/reference_law.py)
    stepped on the same measurements; with ``inline_floor`` also the library floor timed on
    each tracking tick's state right after the tick, inside the loop (so under the same cache
    conditions as the tick, MuJoCo's steps in between; this run's wall time then includes it);
    with ``floor_every`` also the library floor in a hot loop over each ``floor_every``
    tracking ticks' states right after them (so at the same moment's load as those ticks;
    these bursts' time is taken out of the run's wall and CPU time). With ``inline_floor``
    a fixed workload (``busy(work)``) is timed after the floor too: the reference for the
    tick's spread (what the host does to any fixed work in the same loop).

    The per-tick records go into arrays allocated before the loop and only the last
    ``floor_every`` states are kept (as ``run_loop`` logs into preallocated columns): a
    record that grew by every tick's arrays would make the run's memory grow, and the
    ticks' own arrays then come from fresh memory instead of the free lists."""
    ctl, plant = door_setup()
    law = None
    if plain:
        sys.path.insert(0, str(ROOT / "tests"))
        from reference_law import ReferenceController

        law = ReferenceController(ctl.arm, ctl.reference, ctl.gains, ctl.wrench_tcp, ctl.ik_seed)
    bare = Floor(ctl) if inline_floor or floor_every else None
    cap = len(ctl.reference) + 1  # tracking ticks at most
    ticks, cpu, starts, gcs = np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap, int)
    pressing = np.empty(cap, bool)  # the tick fed the contact wrench forward (its branch)
    wrench_rows, last = ctl._wrench_rows, ctl._last
    plain_ticks, inline, fixed = np.empty(cap), np.empty(cap), np.empty(cap)  # fixed: busy(work)
    states: deque[tuple[np.ndarray, ...]] = deque(maxlen=max(floor_every, 1))
    hot = np.empty((cap, 2))  # the floor's bursts: (wall, thread CPU) per state
    n_hot = 0
    left_out = [0.0, 0.0]  # the bursts' wall and process CPU time [s]
    collections = [0]  # garbage collections started so far (a callback counts them)

    def count(phase: str, _: dict) -> None:
        collections[0] += phase == "start"

    gc.callbacks.append(count)
    n = 0  # tracking ticks
    with plant.running():  # as run_loop steps it: MuJoCo's stage timers stopped
        wall0, cpu0 = time.perf_counter(), time.process_time()
        while True:
            s = plant.read()
            n_gc = collections[0]
            # the wall span holds the step alone (thread_time is a ~0.5-0.7 us syscall here,
            # perf_counter a vDSO read): each clock read outside the other's span
            u0 = time.thread_time()
            c0 = time.perf_counter()
            cmd = ctl.step(s.q, s.qd)
            c1 = time.perf_counter()
            u1 = time.thread_time()
            if law is not None:
                c2 = time.perf_counter()
                law.step(np.array(s.q), np.array(s.qd))
                if cmd.phase == 2:
                    plain_ticks[n] = time.perf_counter() - c2
            if cmd.phase == 2:
                ticks[n], cpu[n], starts[n] = c1 - c0, u1 - u0, c0 - wall0
                gcs[n] = collections[0] - n_gc
                pressing[n] = wrench_rows[min(cmd.ref_index, last)] is not None
                states.append((np.array(s.q), np.array(s.qd), cmd.q_d, cmd.qd_d))
                if bare is not None and inline_floor:
                    inline[n] = bare(*states[-1])[0]
                    w0 = time.thread_time()
                    busy(work)
                    fixed[n] = time.thread_time() - w0
                n += 1
                if bare is not None and floor_every and n % floor_every == 0:
                    b0, p0 = time.perf_counter(), time.process_time()
                    for state in states:
                        hot[n_hot] = bare(*state)
                        n_hot += 1
                    left_out[0] += time.perf_counter() - b0
                    left_out[1] += time.process_time() - p0
            plant.apply(cmd.tau)
            plant.advance()
            if cmd.ref_index >= len(ctl.reference) - 1:
                break
        wall = time.perf_counter() - wall0 - left_out[0]
        cpu_all = time.process_time() - cpu0 - left_out[1]
    gc.callbacks.remove(count)
    return {"ticks": ticks[:n], "cpu": cpu[:n], "starts": starts[:n], "gc": gcs[:n],
            "pressing": pressing[:n],
            "hot_floor": hot[:n_hot], "plain": plain_ticks[:n] if law else plain_ticks[:0],
            "inline_floor": inline[:n] if inline_floor else inline[:0],
            "fixed": fixed[:n] if inline_floor else fixed[:0],
            "sim": plant.time, "wall": wall, "cpu_all": cpu_all, "ctl": ctl}  # fmt: skip


def plain_loop() -> dict[str, float]:
    """One door run of the loop alone (read, step, apply, advance under ``plant.running()``:
    what ``run_loop`` does without its log), nothing timed per tick: simulated time over the
    loop's wall and thread CPU time."""
    ctl, plant = door_setup()
    read, step, apply, advance = plant.read, ctl.step, plant.apply, plant.advance
    last = len(ctl.reference) - 1
    with plant.running():
        wall0, cpu0 = time.perf_counter(), time.thread_time()
        while True:
            s = read()
            cmd = step(s.q, s.qd)
            apply(cmd.tau)
            advance()
            if cmd.ref_index >= last:
                break
        wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
    return {"rtf": plant.time / wall, "rtf_cpu": plant.time / cpu}


class Floor:
    """The bare library calls of the law on one state: ``(wall, thread CPU)`` time [s]."""

    def __init__(self, ctl: Controller) -> None:
        arm = self.arm = ctl.arm
        self.m, self.fid, self.idx = arm.model, arm.robot.tcp_frame, arm.arm
        contiguous = bool(np.all(np.diff(self.idx) == 1))
        self.cols = slice(int(self.idx[0]), int(self.idx[-1]) + 1) if contiguous else self.idx
        self.d1, self.d2, self.d3 = (self.m.createData() for _ in range(3))
        self.zero = np.zeros(arm.nv)
        self.qc, self.vc = arm.q_tool_nominal.copy(), np.zeros(arm.nv)

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, q_d: np.ndarray, qd_d: np.ndarray
    ) -> tuple[float, float]:
        m, fid, cols, lwa = self.m, self.fid, self.cols, pin.LOCAL_WORLD_ALIGNED
        d1, d2, d3, qc, vc = self.d1, self.d2, self.d3, self.qc, self.vc
        qc[self.idx], vc[self.idx] = q_d, qd_d
        u0 = time.thread_time()  # (a syscall: outside the wall span, as for the tick)
        t0 = time.perf_counter()
        pin.forwardKinematics(m, d1, qc, vc, self.zero)
        pin.computeJointJacobians(m, d1)
        pin.updateFramePlacement(m, d1, fid)
        J = pin.getFrameJacobian(m, d1, fid, lwa)
        pin.getFrameClassicalAcceleration(m, d1, fid, lwa)
        dgesdd(J[:, cols], full_matrices=0)
        pin.crba(m, d2, q)
        pin.computeCoriolisMatrix(m, d2, q, qd)
        pin.computeGeneralizedGravity(m, d2, q)
        pin.computeFrameJacobian(m, d3, q, fid, lwa)
        t1 = time.perf_counter()
        return t1 - t0, time.thread_time() - u0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    med, p99, flo, rtf, logged, cmed, cflo, crtf, cp99 = [], [], [], [], [], [], [], [], []
    alone: list[dict[str, float]] = []  # plain_loop() per run
    spikes = []  # per run: thread CPU per tick, tick start times, collections inside each
    plain = closed_loop(plain=True)["plain"]
    assert isinstance(plain, np.ndarray)
    for _ in range(args.runs):
        r = closed_loop(floor_every=64)
        ticks, cpu = r["ticks"], r["cpu"]
        assert isinstance(ticks, np.ndarray) and isinstance(cpu, np.ndarray)
        med.append(np.median(ticks))
        cmed.append(np.median(cpu))
        p99.append(np.percentile(ticks, 99))
        cp99.append(np.percentile(cpu, 99))
        spikes.append((cpu, r["starts"], r["gc"], r["pressing"]))
        hot = r["hot_floor"]  # (ticks, 2): wall, thread CPU [s]
        assert isinstance(hot, np.ndarray)
        flo.append(np.median(hot[:, 0]))
        cflo.append(np.median(hot[:, 1]))
        rtf.append(float(r["sim"]) / float(r["wall"]))  # type: ignore[arg-type]
        crtf.append(float(r["sim"]) / float(r["cpu_all"]))  # type: ignore[arg-type]
        alone.append(plain_loop())  # the loop without the per-tick timing, right after
    imed, iflo, fixed = [], [], []  # fixed: per run, (p99 / median, median) of busy(work)
    work = busy_size(float(np.median(cmed)))
    for _ in range(args.runs):
        r = closed_loop(inline_floor=True, work=work)
        imed.append(np.median(r["ticks"]))  # type: ignore[call-overload]
        iflo.append(np.median(r["inline_floor"]))  # type: ignore[call-overload]
        fx = r["fixed"]
        assert isinstance(fx, np.ndarray)
        fixed.append((np.percentile(fx, 99) / np.median(fx), np.median(fx)))
    runs = []  # run_task's run.json timing per run
    for _ in range(args.runs):
        res = run_task(Assembly.from_string(SEQ), TRAJ, scene="door", options=RunOptions())
        runs.append(res.metrics["timing"])
        logged.append(res.metrics["timing"]["real_time_factor"])
    load = f"load {load0:.2f}-{os.getloadavg()[0]:.2f}"
    tick, p, f = np.median(med) * 1e6, np.median(p99) * 1e6, np.median(flo) * 1e6
    n = args.runs
    per_run = " ".join(f"{a / b:.2f}" for a, b in zip(med, flo, strict=True))
    print(
        f"controller tick (door, tracking, median of {n} runs): median {tick:.1f} us | "
        f"library floor (hot loop, in bursts during the run) {f:.1f} us | ratio {tick / f:.2f}x "
        f"(target <= 3x; per run {per_run}) "
        f"| {load}"
    )
    it, fi = np.median(imed) * 1e6, np.median(iflo) * 1e6
    per_run = " ".join(f"{a / b:.2f}" for a, b in zip(imed, iflo, strict=True))
    print(
        f"controller tick (other {n} runs) median {it:.1f} us | library floor timed inside the "
        f"loop after each tick {fi:.1f} us | ratio {it / fi:.2f}x (per run {per_run}) | {load}"
    )
    ct, cf = np.median(cmed) * 1e6, np.median(cflo) * 1e6
    print(f"controller tick, thread CPU time (excludes waiting for a core): median {ct:.1f} us "
          f"| library floor {cf:.1f} us | ratio {ct / cf:.2f}x | {load}")  # fmt: skip
    pl = np.median(plain) * 1e6
    print(f"controller tick {tick:.1f} us | the plain transcription of the same law "
          f"(tests/reference_law.py, one run) {pl:.1f} us | {pl / tick:.2f}x faster | "
          f"{load}")  # fmt: skip
    print(f"controller tick p99 {p:.1f} us | median {tick:.1f} us | ratio {p / tick:.2f}x "
          f"(target <= 2x) | {load}")  # fmt: skip
    cp = np.median(cp99) * 1e6
    print(f"controller tick p99, thread CPU time {cp:.1f} us | median {ct:.1f} us | ratio "
          f"{cp / ct:.2f}x | {load}")  # fmt: skip
    fr, fm = np.median([f[0] for f in fixed]), np.median([f[1] for f in fixed]) * 1e6
    print(f"controller tick p99 / median, thread CPU {cp / ct:.2f}x | reference: a fixed "
          f"pure-Python workload ({fm:.1f} us median) timed in the same loop after each "
          f"tick, other {n} runs: p99 / median {fr:.2f}x (per run "
          f"{' '.join(f'{f[0]:.2f}' for f in fixed)}): the host's share | {load}")  # fmt: skip
    print_spikes(spikes, load)
    print_p99_by_size(float(np.median(cmed)), load)
    rep = tick_replay(max(args.runs, 3))
    print(f"controller tick p99 / median, the same {max(args.runs, 3)} times replayed tracking "
          f"ticks (median {rep['median_us']:.1f} us, MuJoCo steps between): each replay "
          f"{rep['each']:.2f}x | each tick's fastest replay {rep['fastest']:.2f}x: the ticks' own "
          f"spread; the rest is the host | {load}")  # fmt: skip
    lrtf = float(np.median([a["rtf"] for a in alone]))
    print(f"closed loop door (controller + MuJoCo plant, whole run: read, step, apply, advance, "
          f"nothing timed per tick; {n} runs, each right after one below): {lrtf:.1f}x real "
          f"time | reference 1x | target >= 25x | on the loop thread's CPU time "
          f"{np.median([a['rtf_cpu'] for a in alone]):.1f}x | {load}")  # fmt: skip
    print(f"closed loop door, the runs above with each tick timed (2 perf_counter + 2 "
          f"thread_time calls and a few records per tick; floor bursts left out): "
          f"{np.median(rtf):.1f}x real time | on process CPU time {np.median(crtf):.1f}x "
          f"| {load}")  # fmt: skip
    print_run_task(runs, lrtf, load)
    alone = plant_alone(args.runs)
    ceiling = 2000.0 / (alone["us"] + f)
    print(f"MuJoCo plant alone (door, the run's controls replayed, {alone['substeps']} physics "
          f"steps per tick in one mj_step call): median {alone['us']:.1f} us per tick (pen "
          f"free {alone['free_us']:.1f} us, in contact {alone['contact_us']:.1f} us), "
          f"{alone['rtf']:.1f}x real time | the 25x budget 80.0 us | plant + the controller's "
          f"library floor {alone['us'] + f:.1f} us: at most {ceiling:.1f}x closed loop | "
          f"load {load0:.2f}-{os.getloadavg()[0]:.2f}")  # fmt: skip


def plant_alone(runs: int) -> dict[str, float]:
    """MuJoCo's share of a tick: one door run's controls (recorded per tick) replayed on a
    fresh ``MjData`` from the same initial state, ``mj_step(m, d, substeps)`` per tick and
    nothing else, ``runs`` times. Per-tick median [us] over all ticks, the ticks with the pen
    in contact and those without, and the physics-only real-time factor (medians over the
    replays)."""
    ctl, plant = door_setup()
    m, d, spec = plant.model, plant.data, mujoco.mjtState.mjSTATE_INTEGRATION
    start = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, start, spec)
    controls = []
    while True:
        s = plant.read()
        cmd = ctl.step(s.q, s.qd)
        plant.apply(cmd.tau)
        controls.append(d.ctrl.copy())
        plant.advance()
        if cmd.ref_index >= len(ctl.reference) - 1:
            break
    med, free, touch, rtf = [], [], [], []
    with plant.running():  # MuJoCo's stage timers stopped, as the loop steps the plant
        for _ in range(runs):
            data = mujoco.MjData(m)
            mujoco.mj_setState(m, data, start, spec)
            mujoco.mj_forward(m, data)
            times, contact = np.empty(len(controls)), np.empty(len(controls), dtype=bool)
            wall0 = time.perf_counter()
            for k, u in enumerate(controls):
                data.ctrl[:] = u
                c0 = time.perf_counter()
                mujoco.mj_step(m, data, plant.substeps)
                times[k] = time.perf_counter() - c0
                contact[k] = data.ncon > 0
            rtf.append(len(controls) * plant.control_period / (time.perf_counter() - wall0))
            med.append(np.median(times))
            free.append(np.median(times[~contact]) if (~contact).any() else np.nan)
            touch.append(np.median(times[contact]) if contact.any() else np.nan)
    return {"us": float(np.median(med)) * 1e6, "free_us": float(np.median(free)) * 1e6,
            "contact_us": float(np.median(touch)) * 1e6, "rtf": float(np.median(rtf)),
            "substeps": plant.substeps}  # fmt: skip


def tick_replay(replays: int) -> dict[str, float]:
    """The tick's own spread: one door run's fused tracking ticks recorded (their inputs),
    then replayed ``replays`` times in the same order, MuJoCo's steps of a replayed plant in
    between as in the loop. Each replay's p99 / median (what the host and the caches do to
    the same work), and the p99 / median of each tick's fastest replay (what the ticks'
    inputs do: contact or not, which branches run; the host's waits mostly drop out)."""
    ctl, plant = door_setup()
    fused, inputs = ctl._fused, []
    assert fused is not None

    def recorded(*args):
        inputs.append(args)
        return fused(*args)

    ctl._fused = recorded
    while True:
        s = plant.read()
        cmd = ctl.step(s.q, s.qd)
        plant.apply(cmd.tau)
        plant.advance()
        if cmd.ref_index >= len(ctl.reference) - 1:
            break
    m, d = plant.model, mujoco.MjData(plant.model)
    mujoco.mj_forward(m, d)
    times = np.empty((replays, len(inputs)))
    clock, step = time.perf_counter, mujoco.mj_step
    with plant.running():
        for r in range(replays):
            for i, args in enumerate(inputs):
                step(m, d, plant.substeps)
                c0 = clock()
                fused(*args)
                times[r, i] = clock() - c0
    each = [float(np.percentile(t, 99) / np.median(t)) for t in times]
    fastest = times.min(axis=0)
    return {"each": float(np.median(each)), "fastest": float(np.percentile(fastest, 99)
            / np.median(fastest)), "median_us": float(np.median(times)) * 1e6}  # fmt: skip


def print_spikes(runs: list[tuple], load: str) -> None:
    """Where the slow ticks come from: the share of tracking ticks over 2x the run's thread-CPU
    median, the garbage collections that started inside a tick, and how the slow ticks' start
    times bunch modulo 4 ms (one period of a 250 Hz kernel timer): the share in each run's
    densest 1 ms of the period (2 of 8 bins, cyclic; 25 % if they were spread evenly); and
    the median and p99 / median of the tick's two branches (contact feedforward or not)."""
    n_slow, n, n_gc, dense = 0, 0, 0, 0
    for cpu, starts, gcs, _ in runs:
        slow = cpu > 2.0 * np.median(cpu)
        hist = np.histogram((starts[slow] * 1e3) % 4.0, bins=8, range=(0.0, 4.0))[0]
        dense += int((hist + np.roll(hist, -1)).max())
        n_slow, n, n_gc = n_slow + int(slow.sum()), n + cpu.size, n_gc + int(gcs.sum())
    print(f"controller tick spikes: {n_slow} of {n} ticks ({100 * n_slow / n:.1f} %) over 2x the "
          f"thread-CPU median; {100 * dense / max(n_slow, 1):.0f} % of them start in their run's "
          f"densest 1 ms of the 4 ms kernel-timer period (25 % if spread evenly); garbage "
          f"collections started inside a tick: {n_gc} | {load}")  # fmt: skip
    # the tick's two branches: with the contact wrench fed forward (the tcp Jacobian at the
    # measured joints and J^T w: more work) and without; each one's own spread
    parts = []
    for name, want in (("with the contact feedforward", True), ("without", False)):
        rows = [cpu[press == want] for cpu, _, _, press in runs]
        rows = [r for r in rows if r.size]
        if rows:
            med = float(np.median([np.median(r) for r in rows])) * 1e6
            ratio = float(np.median([np.percentile(r, 99) / np.median(r) for r in rows]))
            parts.append(f"{name} {sum(r.size for r in rows)} ticks, median {med:.1f} us, "
                         f"p99 / median {ratio:.2f}x")  # fmt: skip
    print(f"controller tick branches, thread CPU: {'; '.join(parts)} | {load}")


def print_p99_by_size(tick: float, load: str, ticks: int = 4000) -> None:
    """Whether the tail tracks the duration: the fixed pure-Python workload at 0.5x, 0.75x,
    1x, 1.5x and 2x the tick's thread-CPU median ``tick`` [s], each size timed (wall, as the
    tick's p99) after 4 MuJoCo steps of the door model, the sizes taking turns ``ticks``
    times. A host event of a fixed rate (a 250 Hz kernel timer) hits a fraction of the
    pieces that grows with their duration (1 % at 40 us for 250 Hz): their p99 / median
    then falls as the work gets shorter."""
    _, plant = door_setup()
    m, d = plant.model, mujoco.MjData(plant.model)
    mujoco.mj_forward(m, d)
    factors = (0.5, 0.75, 1.0, 1.5, 2.0)
    sizes = [busy_size(f * tick) for f in factors]
    times = np.empty((len(sizes), ticks))
    clock = time.perf_counter
    with plant.running():
        for i in range(ticks):
            for j, n in enumerate(sizes):
                mujoco.mj_step(m, d, plant.substeps)
                c0 = clock()
                busy(n)
                times[j, i] = clock() - c0
    parts = []
    for f, t in zip(factors, times, strict=True):
        med = float(np.median(t))
        parts.append(f"{f:g}x: median {med * 1e6:.1f} us, p99 / median "
                     f"{np.percentile(t, 99) / med:.2f}x, {100 * np.mean(t > 2 * med):.2f} % "
                     f"over 2x")  # fmt: skip
    print(f"p99 / median of the fixed workload by its size (x the tick's thread-CPU median "
          f"{tick * 1e6:.1f} us; wall, after MuJoCo steps): {'; '.join(parts)} "
          f"| {load}")  # fmt: skip


def print_run_task(runs: list[dict[str, float]], bench_rtf: float, load: str) -> None:
    """``run_task``'s own figures (its ``run.json`` ``timing``, median over the runs): the
    logged loop (start-up, task and settling) beside this benchmark's unlogged loop, the
    whole call (set-up and planning before the loop, the collision rules and forward
    kinematics of the log after it), and where a 2 ms tick goes."""

    def med(key: str) -> float:
        return float(np.median([r[key] for r in runs]))

    rtf, tick, plant = med("real_time_factor"), med("tick_us_median"), med("plant_us_median")
    per_tick = 2000.0 / rtf  # [us] wall per control period of the loop
    print(f"run_task door, logged loop (start-up, task, settling): {rtf:.1f}x real time "
          f"({med('real_time_factor_cpu'):.1f}x on the loop thread's CPU time) | this "
          f"benchmark's loop without logging {bench_rtf:.1f}x | ratio {rtf / bench_rtf:.2f} "
          f"| target >= 25x | {load}")  # fmt: skip
    print(f"run_task door, whole call: {med('run_real_time_factor'):.1f}x real time "
          f"({med('run_s'):.2f} s: set-up and start-up planning {med('setup_s'):.2f} s, "
          f"loop {med('loop_s'):.2f} s, checks after the loop {med('checks_s'):.2f} s) "
          f"| {load}")  # fmt: skip
    print(f"run_task door, per 2 ms tick: controller {tick:.1f} us + plant (MuJoCo's steps) "
          f"{plant:.1f} us = {tick + plant:.1f} us (medians); wall per tick {per_tick:.1f} us "
          f"(mean: also reads, logging, waiting for a core) | budget for 25x 80.0 us "
          f"| {load}")  # fmt: skip


if __name__ == "__main__":
    main()
