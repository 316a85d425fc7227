"""Where in time a run's tracking error comes from: per-phase RMS of a ``flexauto run`` folder.

Usage: ``python tools/tracking_phases.py RUN_DIR [--bin 0.25]`` (``RUN_DIR`` holds the
``log.npz`` and ``run.json`` that ``flexauto run`` writes).

The task is cut by the contact weight the run logged (``contact``): free motion before the
first contact, the fade in, full contact (the first 0.2 s apart), the fade out, free motion
after it and the hold at the end. For each part it prints the tcp position error (RMS and
max [mm]) and the ticks where a joint torque is at its limit. With ``--bin`` it also prints
the error, the contact weight and the contact force in bins of that many seconds of task
time. These are the figures the door's issue-9 analysis used: on the ranked timing the
error built up while the pen slid at speed, not at the contact onset.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _parts(log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Boolean masks (T,) of the parts of the task, in time order."""
    track = log["ref_index"] >= 0
    w = np.asarray(log["contact"])
    full = track & (w >= 0.999)
    idx = np.arange(len(w))
    if not full.any():
        return {"task (no contact)": track & (log["phase"] == 2), "hold": log["phase"] == 3}
    first, last = np.flatnonzero(full)[[0, -1]]
    fading = track & (w > 0.0) & ~full
    return {
        "free before contact": track & (w == 0.0) & (idx < first),
        "fade in": fading & (idx < first),
        "contact, first 0.2 s": full & (idx < first + 100),
        "contact, rest": full & (idx >= first + 100),
        "fade out": fading & (idx > last),
        "free after contact": track & (w == 0.0) & (idx > last) & (log["phase"] == 2),
        "hold": log["phase"] == 3,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--bin", type=float, default=0.0, help="also print bins of this many s")
    args = ap.parse_args()
    with np.load(args.run_dir / "log.npz") as z:
        log = {k: z[k] for k in z.files}
    metrics = json.loads((args.run_dir / "run.json").read_text())
    limit = np.asarray(metrics["torque"]["limit_nm"], dtype=float)
    active = limit > 0
    at_limit = (np.abs(log["tau"][:, active]) >= limit[active] * (1 - 1e-9)).any(axis=1)
    err = np.linalg.norm(log["tcp_position"] - log["ref_position"], axis=1) * 1e3  # [mm]
    track = log["ref_index"] >= 0
    t = log["t"] - log["t"][np.flatnonzero(track)[0]]
    print(f"{args.run_dir}: task {metrics['task_duration_s']:.3f} s")
    for name, mask in [("whole task", track), *_parts(log).items()]:
        if mask.any():
            rms = float(np.sqrt(np.mean(err[mask] ** 2)))
            print(
                f"  {name:22s} {mask.sum() * 0.002:6.3f} s  RMS {rms:.3f} mm  max "
                f"{err[mask].max():.3f} mm  torque at limit {int(at_limit[mask].sum())} ticks"
            )
    if args.bin > 0:
        print("  task time [s]   RMS / max [mm]   contact   force mean [min, max] [N]")
        for b0 in np.arange(0.0, float(t[track][-1]), args.bin):
            m = track & (t >= b0) & (t < b0 + args.bin)
            if m.any():
                f = log["force"][m]
                print(
                    f"  {b0:6.2f}  {np.sqrt(np.mean(err[m] ** 2)):.3f} / {err[m].max():.3f}  "
                    f"{log['contact'][m].mean():.2f}  {f.mean():5.1f} [{f.min():5.1f}, "
                    f"{f.max():5.1f}]"
                )


if __name__ == "__main__":
    main()
