"""``flexauto --help`` and ``import flexauto``: wall time (median of 10) and what they load.

Prints one line per command: the median wall time of 10 runs, the machine's load average
beside it, the reference (a bare ``python -c pass`` measured in the same run) and the ratio,
and how many modules the command imported (heavy ones named). Target: ``flexauto --help``
<= 0.3 s.

    python benchmarks/bench_cli.py
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

RUNS = 10
TARGET_HELP = 0.3  # [s]
HEAVY = ("mujoco", "pinocchio", "matplotlib", "toppra", "rerun", "canopen", "scipy", "trimesh")


def _median_wall(cmd: list[str]) -> float:
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # warm-up
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _loaded(args: list[str]) -> tuple[int, list[str]]:
    run = subprocess.run(
        [sys.executable, "-X", "importtime", *args], capture_output=True, text=True, check=True
    )
    mods = [
        line.rsplit("|", 1)[1].strip()
        for line in run.stderr.splitlines()
        if line.startswith("import time:") and "|" in line
    ][1:]  # the first line is the column header
    tops = {m.split(".")[0] for m in mods}
    return len(mods), [h for h in HEAVY if h in tops]


def main() -> None:
    reference = _median_wall([sys.executable, "-c", "pass"])
    # the console script of this interpreter (a version manager's shim on PATH, e.g. pyenv's
    # bash wrapper, would add its own start-up time); PATH's ``flexauto`` is timed as well
    script = Path(sys.executable).parent / "flexauto"
    on_path = shutil.which("flexauto")
    cases = [
        ("import flexauto", [sys.executable, "-c", "import flexauto"], ["-c", "import flexauto"]),
        (
            "python -m flexauto.cli --help",
            [sys.executable, "-m", "flexauto.cli", "--help"],
            ["-m", "flexauto.cli", "--help"],
        ),
    ]
    if script.is_file():
        cases.append(("flexauto --help", [str(script), "--help"], ["-m", "flexauto.cli", "--help"]))
    if on_path is not None and Path(on_path) != script:
        cases.append((f"{on_path} --help", [on_path, "--help"], ["-m", "flexauto.cli", "--help"]))
    for label, cmd, args in cases:
        wall = _median_wall(cmd)
        n, heavy = _loaded(args)
        load = os.getloadavg()[0]
        target = f" (target <= {TARGET_HELP} s)" if label == "flexauto --help" else ""
        print(
            f"{label:32s} median {wall:.3f} s of {RUNS}{target}  load {load:.2f}  "
            f"reference python -c pass {reference:.3f} s  ratio {wall / reference:.1f}x  "
            f"{n} modules, heavy: {heavy or 'none'}"
        )


if __name__ == "__main__":
    main()
