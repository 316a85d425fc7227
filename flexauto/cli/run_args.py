"""``flexauto run``'s command-line options: robot, task, scene and backend; the plant's
disturbances, payload and model errors; the controller's gains, pressing force, settling and
timing; and the ranges the numbers are accepted in."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexauto.errors import ControlError
from flexauto.files import float_in_range

__all__ = [
    "BACKENDS",
    "add_controller_arguments",
    "add_plant_arguments",
    "add_task_arguments",
    "check_run_options",
    "parse_gain",
]

BACKENDS = ("sim", "mujoco", "can-twin", "can")


def parse_gain(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        number = float(value)
        if not abs(number) <= 1e9:  # NaN, inf and absurd values
            raise ValueError
        return name.strip(), number
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=VALUE with a finite VALUE (|VALUE| <= 1e9), e.g. k_v=40, got {text!r}"
        ) from None


def add_task_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s robot, task, scene, backend and output options."""
    p.add_argument("--robot", type=Path, required=True, help="robot folder (flexauto assemble)")
    p.add_argument("--task", type=Path, required=True, help="traj.npz (flexauto reproduce)")
    p.add_argument("--scene", help="scene name (door, pick_place) or folder; default: none")
    p.add_argument("--frames", type=Path, help="frames.json moving the scene (default: traj's)")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="sim",
        help="plant: sim (= mujoco, the MuJoCo twin; default), can-twin (the same twin behind "
        "simulated CiA 402 drives on a virtual CAN bus) or can (real drives, needs --hardware)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--rerun", action="store_true", help="also write run.rrd")


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s disturbances, payload, model errors and measurement realism."""
    p.add_argument(
        "--disturb",
        action="append",
        default=[],
        metavar="F@T[:D[:AXIS]]",
        help="force pulse on the tool: F [N] at task time T [s] for D [s] (default 0.1) along "
        "AXIS (x, y, z, -y, or ax,ay,az; default y); repeatable",
    )
    p.add_argument(
        "--payload-error",
        type=float,
        default=0.0,
        help="controller's end-effector mass error, e.g. 0.3 = 30 %% too heavy",
    )
    p.add_argument(
        "--payload",
        type=float,
        default=0.0,
        metavar="KG",
        help="mass the tool carries in the plant [kg] (the controller knows it, up to "
        "--payload-error)",
    )
    p.add_argument("--friction-error", type=float, default=0.0, help="controller's friction error")
    p.add_argument(
        "--realistic",
        action="store_true",
        help="measurement noise and one period of delay (quantisation is always on)",
    )


def add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s gains, pressing force, settling, timing and output verbosity."""
    p.add_argument(
        "--gain",
        type=parse_gain,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller gain (see flexauto.control.Gains); repeatable",
    )
    p.add_argument(
        "--press-force",
        type=float,
        metavar="N",
        help="pressing force of a spring-loaded tool [N] (default: the scene's task wrench)",
    )
    p.add_argument("--settle", type=float, default=0.5, help="hold after the task [s]")
    p.add_argument(
        "--timing",
        choices=("ranked", "task"),
        default="ranked",
        help="ranked (default): the time law and start configuration synthesis ranked the "
        "robot with (DIR/joint_trajectory.npz, when DIR is a synthesis' best/ and the task is "
        "the one it was ranked for); task: the trajectory's own timing",
    )
    p.add_argument("--quiet", action="store_true", help="print only the summary line")


def check_run_options(args: argparse.Namespace) -> None:
    """The numbers ``run`` takes, each within its accepted range (before anything runs)."""
    float_in_range(args.settle, "--settle", 0.0, 60.0, ControlError)
    float_in_range(args.payload, "--payload", 0.0, 100.0, ControlError)
    float_in_range(args.payload_error, "--payload-error", -1.0, 10.0, ControlError, open_low=True)
    float_in_range(args.friction_error, "--friction-error", -1.0, 10.0, ControlError,
                   open_low=True)  # fmt: skip
    if args.press_force is not None:
        float_in_range(args.press_force, "--press-force", 0.0, 1e4, ControlError)
    if getattr(args, "speed_scale", None) is not None:
        float_in_range(args.speed_scale, "--speed-scale", 0.0, 1.0, ControlError, open_low=True)
