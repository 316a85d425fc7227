"""CAN backend speed and bus budget on the 6-DOF door task (``base,pb145,link350,pb145,
link350,pb115,pen``, ``tests/fixtures/control/door_traj.npz``, the generated controller).

1. The MuJoCo plant (the reference, measured in the same run).
2. The lock-step CAN twin with the shipped drive profiles: PowerBall (SCHUNK's DCF,
   interpolated position, mode 7) and Elmo Gold (Elmo's EDS, cyclic synchronous torque,
   mode 10); the target is >= 3x real time for the control loop.
3. The lock-step twin with the built-in dictionaries (``configs/can_twin.toml``).
4. The worst-case bus load of the shipped PowerBall configuration at 500 Hz and its limit.
5. Optionally (``--realtime``) the built-in twin with wall-clock SYNC: deadline misses.

Each figure is the median of ``--runs`` runs; "x real time" is simulated time over the time
of the control loop (set-up excluded), on the wall clock and on this process's CPU time (the
controller, the twin and the master all run in it: what one unshared core would take). The
host is shared: the load average is printed with every figure.

Usage: ``python benchmarks/bench_can.py [--runs 3] [--realtime]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import uuid
from pathlib import Path

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can import CanConfig, can_plant_factory
from flexauto.backends.can.busload import LOAD_LIMIT
from flexauto.backends.can.factory import twin_layout
from flexauto.backends.can.layout import best_mode, layout_busload
from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions
from flexauto.control import RunOptions, run_task

REPO = Path(__file__).resolve().parents[1]
TRAJ = REPO / "tests" / "fixtures" / "control" / "door_traj.npz"
DOOR = "base,pb145,link350,pb145,link350,pb115,pen"
TARGET = 3.0  # x real time, lock-step twin


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f} (1 min avg, {os.cpu_count()} CPUs)"


def _timed(inner):  # type: ignore[no-untyped-def]
    """A plant factory that also measures the loop's CPU time (first to last advance)."""
    clock: dict[str, float] = {}

    def make(world, a: Assembly, o: PlantOptions, q0):  # type: ignore[no-untyped-def]
        plant = (inner or MujocoPlant)(world, a, o, q0)
        advance = plant.advance

        def timed() -> None:
            clock.setdefault("t0", time.process_time())
            advance()
            clock["t1"] = time.process_time()

        plant.advance = timed
        return plant

    return make, clock


def _runs(assembly: Assembly, runs: int, config: str | None, **kw: object) -> dict[str, float]:
    """Medians: loop speed [x real time] on the wall clock and on this process's CPU time
    (controller + twin + master: what one unshared core would do), wall time with set-up
    [s], tracking RMS [mm]."""
    rtf, cpu, wall, rms = [], [], [], []
    for _ in range(runs):
        inner = None
        if config is not None:
            cfg = CanConfig.load(REPO / "configs" / config)
            channel = f"bench-{uuid.uuid4().hex[:6]}"
            inner = can_plant_factory(cfg.with_(channel=channel), **kw)  # type: ignore[arg-type]
        factory, clock = _timed(inner)
        t0 = time.perf_counter()
        result = run_task(assembly, TRAJ, scene="door", options=RunOptions(plant_factory=factory))
        m = result.metrics
        wall.append(time.perf_counter() - t0)
        rtf.append(m["timing"]["real_time_factor"])
        cpu.append(m["sim_time_s"] / (clock["t1"] - clock["t0"]))
        rms.append(m["tracking"]["position_error_mm"]["rms"])
    return {
        "rtf": statistics.median(rtf),
        "cpu": statistics.median(cpu),
        "wall": statistics.median(wall),
        "rms": statistics.median(rms),
        "sim": m["sim_time_s"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3, help="runs per figure (median)")
    ap.add_argument("--realtime", action="store_true", help="also the wall-clock SYNC run")
    args = ap.parse_args()
    assembly = Assembly.from_string(DOOR)

    pb = CanConfig.load(REPO / "configs" / "lwa4p_powerball.toml")
    nodes = twin_layout(assembly, pb)
    load = layout_busload(nodes, pb, best_mode(nodes))
    verdict = "within" if load.load <= LOAD_LIMIT else "OVER"
    print(
        f"bus load, configs/lwa4p_powerball.toml at {pb.rate:g} Hz: {100 * load.load:.1f} % of "
        f"{pb.bitrate // 1000} kbit/s ({load.bits_per_cycle} bit/cycle worst case) -- {verdict} "
        f"the {100 * LOAD_LIMIT:.0f} % limit; highest rate within it {load.max_rate():.0f} Hz"
    )

    print(f"[{_load()}] MuJoCo reference, {args.runs} runs ...", flush=True)
    ref = _runs(assembly, args.runs, None)
    print(
        f"MuJoCo plant: loop {ref['rtf']:.2f} x real time on the wall clock, {ref['cpu']:.2f} x "
        f"on CPU time (medians of {args.runs}), {ref['wall']:.1f} s wall with set-up for "
        f"{ref['sim']:.2f} s; tracking RMS {ref['rms']:.4f} mm; {_load()}"
    )
    for name, config in (
        ("PowerBall profile, mode 7 (ip)", "lwa4p_powerball.toml"),
        ("Elmo profile, mode 10 (cst)", "lwa4p_elmo.toml"),
        ("built-in dictionaries, mode 10", "can_twin.toml"),
    ):
        got = _runs(assembly, args.runs, config)
        wall_ok = "meets" if got["rtf"] >= TARGET else "MISSES"
        cpu_ok = "meets" if got["cpu"] >= TARGET else "MISSES"
        print(
            f"CAN twin lock-step, {name}: loop {got['rtf']:.2f} x real time on the wall clock "
            f"({wall_ok} the {TARGET:g}x target; MuJoCo {ref['rtf']:.2f} x, ratio "
            f"{got['rtf'] / ref['rtf']:.2f}), {got['cpu']:.2f} x on CPU time ({cpu_ok}; MuJoCo "
            f"{ref['cpu']:.2f} x, ratio {got['cpu'] / ref['cpu']:.2f}); medians of {args.runs}; "
            f"{got['wall']:.1f} s wall with set-up; tracking RMS {got['rms']:.4f} mm (MuJoCo "
            f"{ref['rms']:.4f}); {_load()}",
            flush=True,
        )
    if args.realtime:
        from flexauto.backends.can import CanFault, CanPlant

        plants: list[CanPlant] = []
        cfg = CanConfig.load(REPO / "configs" / "can_twin.toml")
        inner = can_plant_factory(cfg.with_(channel=f"bench-{uuid.uuid4().hex[:6]}"), realtime=True)

        def factory(world, a: Assembly, o: PlantOptions, q0):  # type: ignore[no-untyped-def]
            plant = inner(world, a, o, q0)
            plants.append(plant)  # type: ignore[arg-type]
            return plant

        try:
            run_task(assembly, TRAJ, scene="door", options=RunOptions(plant_factory=factory))
            fault = ""
        except CanFault as exc:
            fault = str(exc)
        st = plants[-1].cyclic.stats()
        cycles = int(st["cycles"])  # type: ignore[call-overload]
        misses = int(st["deadline_misses"])  # type: ignore[call-overload]
        jitter = st["sync_jitter_s"]
        print(
            f"CAN twin --realtime (built-in): {cycles} cycles, deadline missed in {misses} = "
            f"{100 * misses / max(cycles, 1):.2f} %; SYNC jitter p99 "
            f"{1000 * jitter['p99']:.3f} ms (max {1000 * jitter['max']:.3f}); "  # type: ignore[index]
            f"fault {fault!r}; {_load()}"
        )


if __name__ == "__main__":
    main()
