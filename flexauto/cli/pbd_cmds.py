"""``flexauto learn`` and ``flexauto reproduce``: the trajectory generator on the command line."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from flexauto.cli.outputs import StagedOutput
from flexauto.cli.pbd_outputs import (
    check_units,
    print_context,
    print_heldout,
    reproduce_outputs,
    task_events,
)
from flexauto.demos.demoset import DemoSet, parse_trim
from flexauto.demos.io import read_frames_json
from flexauto.errors import DemoError, PbdError
from flexauto.files import float_in_range, int_in_range
from flexauto.pbd.model import DEFAULT_CANDIDATES, TaskModel

__all__ = ["MAX_DURATION", "MAX_SAMPLES", "register"]

MAX_SAMPLES = 100_000  # most time steps `reproduce` writes
MAX_DURATION = 1e5  # longest task duration `reproduce` accepts [s]


def _components(text: str) -> int | str:
    if text == "auto":
        return "auto"
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a positive integer or 'auto', got {text!r}"
        ) from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer or 'auto', got {text!r}")
    return k


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``learn``, ``import-demos`` and ``reproduce`` subcommands."""
    _add_learn(sub)
    _add_import_demos(sub)
    _add_reproduce(sub)


def _add_learn(sub: argparse._SubParsersAction) -> None:
    """Add ``flexauto learn``."""
    p = sub.add_parser(
        "learn",
        help="learn a task model (Riemannian TP-GMM) from a folder of demonstrations",
        description="Learn a task model from DEMOS_DIR (<name>.csv + <name>.frames.json pairs). "
        "Writes the model (.npz) and a figure next to it (<out>.png).",
    )
    p.add_argument("demos_dir", type=Path, help="folder of demonstrations")
    p.add_argument("--out", type=Path, default=Path("model.npz"), help="model file (.npz)")
    p.add_argument(
        "--components",
        type=_components,
        default="auto",
        help="number of Gaussians, or 'auto' (default): the count of "
        f"{', '.join(map(str, DEFAULT_CANDIDATES))} that best reproduces held-out "
        "demonstrations, extended past the largest while it keeps improving (and said when "
        "the search ends at its limit)",
    )
    p.add_argument(
        "--trim",
        action="append",
        metavar="NAME=T0:T1",
        help="keep only T0..T1 [s] of demonstration NAME instead of the automatic motion "
        "threshold (repeatable)",
    )
    p.add_argument("--resample", type=int, default=200, help="points per demonstration")
    p.add_argument(
        "--motion-threshold",
        type=float,
        default=0.05,
        help="automatic trimming: speed threshold as a fraction of the peak (default 0.05)",
    )
    p.add_argument("--rerun", type=Path, metavar="FILE.rrd", help="also write a rerun recording")
    p.add_argument(
        "--estimator",
        choices=("shrink", "plain"),
        default="shrink",
        help="local covariances: 'shrink' (default) shrinks them by the number of "
        "demonstrations toward their diagonal plus the sensor noise, so directions the "
        "demonstrations did not explore are not taken as invariances; 'plain': EM as in pbdlib",
    )
    p.add_argument(
        "--no-context",
        action="store_true",
        help="standard TP-GMM: do not condition each frame's local mean on where the other "
        "frames are (the default conditions it, flexauto/pbd/context.py)",
    )
    p.add_argument(
        "--no-validate",
        action="store_true",
        help="skip the leave-one-demonstration-out check (per-demonstration errors)",
    )
    p.set_defaults(func=_learn)


def _add_import_demos(sub: argparse._SubParsersAction) -> None:
    """Add ``flexauto import-demos``."""
    c = sub.add_parser(
        "import-demos",
        help="read motion-capture recordings (C3D, OptiTrack Motive CSV) into demonstrations",
        description="Fit the rigid bodies of LAYOUT (tool markers -> tcp, task-object markers "
        "-> task frames at the first valid sample) in every RECORDING and write "
        "<name>.csv + <name>.frames.json per recording into DEMOS_DIR.",
    )
    c.add_argument("recordings", type=Path, nargs="+", metavar="RECORDING",
                   help=".c3d file or Motive .csv rigid-body export")  # fmt: skip
    c.add_argument("--layout", type=Path, required=True, help="layout.toml (markers per body)")
    c.add_argument("--out", type=Path, required=True, metavar="DEMOS_DIR", help="output folder")
    c.set_defaults(func=_import_demos)


def _add_reproduce(sub: argparse._SubParsersAction) -> None:
    """Add ``flexauto reproduce``."""
    r = sub.add_parser(
        "reproduce",
        help="generate the task trajectory for new frame poses",
        description="Reproduce a learned task for the frame poses in FRAMES (frames.json "
        "format). Writes traj.npz (t, position, quaternion, covariance, extras) and <out>.png.",
    )
    r.add_argument("model", type=Path, help="model file written by `flexauto learn`")
    r.add_argument("--frames", type=Path, required=True, help="frames.json of the new situation")
    r.add_argument("--out", type=Path, default=Path("traj.npz"), help="trajectory file (.npz)")
    r.add_argument("--samples", type=int, default=200, help="time steps (default 200)")
    r.add_argument(
        "--duration", type=float, help="duration [s] (default: mean demonstrated duration)"
    )
    r.add_argument(
        "--task-config", type=Path, metavar="TOML",
        help="task.toml whose [[task.events]] the trajectory honours: the tcp stands at each "
        "event's pose (in its frame) while the grip changes there",
    )  # fmt: skip
    r.add_argument("--rerun", type=Path, metavar="FILE.rrd", help="also write a rerun recording")
    r.set_defaults(func=_reproduce)


def _learn(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    int_in_range(args.resample, "--resample", 2, MAX_SAMPLES, PbdError)
    float_in_range(args.motion_threshold, "--motion-threshold", 0.0, 1.0, PbdError,
                   open_low=True)  # fmt: skip
    rrd = {str(args.rerun): "--rerun"} if args.rerun else {}
    with StagedOutput.files(args.out, args.rerun, options=rrd) as stage:
        _learn_into(args, stage)
    print(f"done in {time.perf_counter() - t0:.2f} s")
    return 0


def _learn_into(args: argparse.Namespace, stage: StagedOutput) -> None:
    from flexauto.viz.pbd_plots import plot_model

    demos = DemoSet.from_folder(
        args.demos_dir,
        trim=parse_trim(args.trim),
        samples=args.resample,
        rel_threshold=args.motion_threshold,
    )
    print(f"loaded {len(demos)} demonstrations from {args.demos_dir} "
          f"(frames {list(demos.frame_names)}, extras {list(demos.extra_names)})")  # fmt: skip
    for d in demos.demos:
        how = "motion threshold" if d.auto_trimmed else "--trim"
        print(f"  {d.name}: kept {d.bounds[0]:.2f}..{d.bounds[1]:.2f} s ({how})")
    print(f"fitting (components={args.components}) ...", flush=True)

    def progress(k: int, score: float) -> None:
        print(f"  K={k:>2}: held-out error {1e3 * score:.2f} mm (path + start/end, "
              "demonstrations left out)", flush=True)  # fmt: skip

    from flexauto.pbd.estimator import CovarianceEstimator

    est = CovarianceEstimator.full() if args.estimator == "plain" else CovarianceEstimator()
    model = TaskModel.fit(
        demos, components=args.components, progress=progress, estimator=est,
        context=not args.no_context,
    )  # fmt: skip
    g = model.gmm
    print(f"components: {model.n_components}  log-likelihood: {g.log_likelihood:.6g}  "
          f"BIC ({g.n_demos} demonstrations): {g.bic:.6g}  EM iterations: {g.n_iter}"
          f"{'' if g.converged else ' (cap reached)'}")  # fmt: skip
    if not args.no_validate and len(demos) >= 2:
        model = model.validate(demos)
        print_heldout(model)
    for note in model.notes:
        print(f"warning: {note}")
    print_context(model)
    imp = model.importance()
    pos, rot = model.spread()
    print("importance per component and frame (1 = motion fixed in that frame; "
          "position / rotation spread):")  # fmt: skip
    head = "  comp  time  " + "".join(f"{n:>28}" for n in model.frame_names)
    print(head)
    order = np.argsort(g.means[0, :, 0])
    for k in order:
        cells = "".join(
            f"{imp[k, j]:>10.2f} {1e3 * pos[k, j]:>7.1f} mm {np.degrees(rot[k, j]):>5.1f} deg"
            for j in range(len(model.frame_names))
        )
        print(f"  {k:>4}  {g.means[0, k, 0]:.2f}  {cells}")
    out, png = Path(args.out), Path(args.out).with_suffix(".png")
    model.save(stage.file(out))
    plot_model(model, stage.file(png))
    print(f"wrote {out} and {png}")
    if args.rerun:
        from flexauto.viz.pbd_rerun import record

        record(stage.file(args.rerun), model)
        print(f"wrote {args.rerun}")


def _import_demos(args: argparse.Namespace) -> int:
    with StagedOutput.folder(args.out) as staged:  # --out is as it was unless all are read
        return _import_demos_into(args, staged.path)


def _import_demos_into(args: argparse.Namespace, out: Path) -> int:
    from flexauto.demos.capture import Layout, import_recording
    from flexauto.demos.io import write_csv, write_frames_json

    layout = Layout.load(args.layout)
    stems = [p.stem for p in args.recordings]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise DemoError(f"recordings {dup} would write the same demonstration name twice")
    done = []
    for path in args.recordings:  # read everything before writing anything
        cols, frames, repairs = import_recording(path, layout)
        done.append((path, cols, frames, repairs))
    for path, cols, frames, repairs in done:
        write_csv(out / f"{path.stem}.csv", cols)
        write_frames_json(out / f"{path.stem}.frames.json", frames)
        t = cols["t"]
        print(f"{path}: {t.size} samples over {t[-1]:.2f} s, frames {list(frames)} -> "
              f"{args.out / path.stem}.csv")  # fmt: skip
        for line in repairs:
            print(f"  repaired: {line}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from flexauto.viz.pbd_plots import plot_trajectory

    int_in_range(args.samples, "--samples", 2, MAX_SAMPLES, PbdError)
    if args.duration is not None:
        float_in_range(args.duration, "--duration", 0.0, MAX_DURATION, PbdError, open_low=True)
    rrd = {str(args.rerun): "--rerun"} if args.rerun else {}
    with StagedOutput.files(args.out, args.rerun, options=rrd) as stage:
        model = TaskModel.load(args.model)
        poses = read_frames_json(args.frames)
        missing = [n for n in model.frame_names if n not in poses]
        unknown = [n for n in poses if n not in model.frame_names]
        if missing or unknown:
            raise PbdError(
                f"{args.frames}: frames do not match the model {args.model}: missing {missing}, "
                f"unknown {unknown}; the model needs exactly {list(model.frame_names)}"
            )
        check_units(args.frames, poses, model)
        events = task_events(args.task_config)
        traj = model.reproduce(poses, samples=args.samples, duration=args.duration, events=events)
        reproduce_outputs(args, stage, model, traj, plot_trajectory)
    return 0
