"""What the validating readers and the staged outputs cost (issue 12).

Prints, for the shipped door trajectory and a door task model, the median time of the
validating reader beside a bare ``np.load`` of the same file (the reference) and their ratio,
and for a robot folder the median time of ``assemble`` through ``StagedOutput`` beside writing
it directly; the machine's load average is printed on every line.

    python3 benchmarks/bench_readers.py
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.export import write_robot_dir
from flexauto.cli.outputs import StagedOutput
from flexauto.demos.demoset import DemoSet
from flexauto.modules.library import ModuleLibrary
from flexauto.paths import data_dir
from flexauto.pbd.model import TaskModel
from flexauto.pbd.model_file import read_model
from flexauto.pbd.traj_file import read_traj

ROOT = Path(__file__).resolve().parents[1]
TRAJ = ROOT / "tests" / "fixtures" / "control" / "door_traj.npz"


def median_s(fn: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bare_load(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def line(what: str, ours: float, ref: float, ref_name: str) -> None:
    load = os.getloadavg()[0]
    print(f"{what:28s} {1e3 * ours:8.2f} ms  {ref_name} {1e3 * ref:8.2f} ms  "
          f"ratio {ours / ref:5.2f}  (load {load:.2f}, median)")  # fmt: skip


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        line("read_traj (door, 200 steps)", median_s(lambda: read_traj(TRAJ), 50),
             median_s(lambda: bare_load(TRAJ), 50), "np.load")  # fmt: skip
        model = work / "model.npz"
        demos = DemoSet.from_folder(data_dir("scenes") / "door" / "demos")
        TaskModel.fit(demos, components=3).save(model)
        line("read_model (door, K=3)", median_s(lambda: read_model(model), 50),
             median_s(lambda: bare_load(model), 50), "np.load")  # fmt: skip
        library = ModuleLibrary.from_folder()
        assembly = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", library)

        def direct() -> None:
            out = work / "direct"
            shutil.rmtree(out, ignore_errors=True)
            write_robot_dir(assembly, library, out)

        def staged() -> None:
            out = work / "staged"
            shutil.rmtree(out, ignore_errors=True)
            with StagedOutput.folder(out) as stage:
                write_robot_dir(assembly, library, stage.path)

        line("assemble via StagedOutput", median_s(staged, 7), median_s(direct, 7), "direct")


if __name__ == "__main__":
    main()
