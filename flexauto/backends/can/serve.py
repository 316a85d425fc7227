"""Serving the CAN twin for any master (``flexauto twin``): real time, any python-can bus.

The twin's nodes are what the config's drive profiles (EDS/DCF) describe; a MuJoCo plant of
the robot (no scene) moves behind them on the twin's own clock. Before a master enables the
drives they hold on their brakes; every node sends its boot-up message and then its
heartbeat (the config's ``heartbeat_ms``) whether or not SYNC runs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import can
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.factory import declared_library, twin_layout
from flexauto.backends.can.twin import CanTwin
from flexauto.errors import BackendError

__all__ = ["open_bus", "serve_twin"]


def open_bus(config: CanConfig) -> can.BusABC:
    """The python-can bus of ``config`` (own frames not echoed).

    Raises:
        BackendError: The interface cannot be opened.
    """
    kw: dict[str, int] = {}
    if config.interface not in ("virtual", "udp_multicast"):
        kw["bitrate"] = config.bitrate
    try:
        return can.Bus(
            interface=config.interface,
            channel=config.channel,
            receive_own_messages=False,
            **kw,  # type: ignore[arg-type]
        )
    except Exception as exc:  # python-can raises CanError, OSError, ImportError, ValueError
        raise BackendError(
            f"cannot open CAN interface {config.interface}:{config.channel} (config "
            f"{config.source}): {type(exc).__name__}: {exc}"
        ) from None


@contextlib.contextmanager
def serve_twin(
    config: CanConfig, *, robot: Path | None = None, sequence: str | None = None
) -> Iterator[CanTwin]:
    """Serve the twin of ``robot`` (a robot folder) or ``sequence`` until the block ends.

    Raises:
        BackendError: Neither or both of robot / sequence, a bad config, a bus that cannot
            be opened.
    """
    from flexauto.assembly.mjcf import build_mjmodel
    from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions

    if (robot is None) == (sequence is None):
        raise BackendError("flexauto twin needs exactly one of --robot DIR and --sequence S")
    if robot is not None:
        from flexauto.assembly.robot_dir import load_robot

        assembly, _ = load_robot(robot)
    else:
        assert sequence is not None  # in the config's module set ([assembly] modules)
        assembly = Assembly.from_string(sequence, declared_library(config))
    nodes = twin_layout(assembly, config)
    q0 = np.zeros(len(assembly.joints))
    for i, info in enumerate(assembly.joints):
        if info.joint.passive:
            q0[i] = info.joint.upper
    options = PlantOptions(control_period=config.period)
    plant = MujocoPlant(build_mjmodel(assembly), assembly, options, q0)
    bus = open_bus(config)
    try:
        twin = CanTwin(nodes, plant, config, bus=bus)
    except BaseException:
        bus.shutdown()
        plant.close()
        raise
    try:
        twin.serve()
        yield twin
    finally:
        twin.close()
