"""``flexauto demo``: demonstrations -> task model -> best robot -> generated controller in
the MuJoCo twin, on the shipped scenes, headless, with progress and a summary."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from flexauto.cli.outputs import StagedOutput

__all__ = ["register"]


def _demo(args: argparse.Namespace) -> int:
    from flexauto.synthesis.executor import check_workers

    check_workers(args.workers)  # before anything runs or is written
    with StagedOutput.folder(args.out) as staged:  # --out is as it was unless the demo ends
        return _demo_into(args, staged)


def _demo_into(args: argparse.Namespace, staged: StagedOutput) -> int:
    from flexauto.assembly.enumerate import raw_orderings
    from flexauto.assembly.robot_dir import write_atomic
    from flexauto.cli.demo_report import demo_report
    from flexauto.files import json_text
    from flexauto.modules.sets import ModuleSet
    from flexauto.pipeline.chain import run_chain

    out: Path = staged.path
    scenes = ["door", "pick_place"] if args.scene == "all" else [args.scene]
    t0 = time.perf_counter()
    paper = ModuleSet.load("lwa4p_paper")
    print(
        f"flexauto demo: module set lwa4p_paper ({raw_orderings(paper):,} raw orderings), "
        f"scenes {', '.join(scenes)} -> {args.out}/"
    )
    outcomes = []
    for i, scene in enumerate(scenes, 1):
        print(f"[{i}/{len(scenes)}] {scene}: learn -> reproduce -> synthesize -> run")
        outcomes.append(run_chain(scene, out / scene, workers=args.workers))
    seconds = time.perf_counter() - t0
    summary: dict[str, Any] = {"seconds": seconds, "scenes": [o.as_dict() for o in outcomes]}
    write_atomic(out / "summary.json", json_text(summary))
    write_atomic(out / "report.md", demo_report(outcomes, seconds, out))
    print(f"done in {seconds:.1f} s: {args.out / 'report.md'}, {args.out / 'summary.json'}")
    return 0 if all(o.best is not None for o in outcomes) else 3


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo``."""
    p = sub.add_parser(
        "demo",
        help="learn -> reproduce -> synthesize -> run on the shipped scenes, with a summary",
    )
    p.add_argument("--scene", default="all", choices=["door", "pick_place", "all"])
    p.add_argument("--out", type=Path, default=Path("flexauto-demo"), help="output folder")
    p.add_argument("--workers", type=int, default=None, help="synthesis processes (default: cores)")
    p.set_defaults(func=_demo)
