"""The plant interface every backend implements (MuJoCo, CAN twin, CAN hardware).

A plant is stepped by the controller's clock: read the joint state, apply torques, advance
one control period. Joint vectors are in model order (``Assembly.joints``), so a
:class:`~flexauto.control.Controller` runs on any plant unchanged.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from contextlib import AbstractContextManager, nullcontext
from types import TracebackType
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

__all__ = ["JointState", "Plant", "Recorder"]


class JointState(NamedTuple):
    """What the encoders report.

    Attributes:
        t: Plant time [s].
        q: Joint positions, model order [rad], [m].  # (nv,)
        qd: Joint velocities [rad/s], [m/s].  # (nv,)
    """

    t: float
    q: np.ndarray
    qd: np.ndarray


class Recorder(Protocol):
    """What :meth:`Plant.recorder` returns: :meth:`record` writes the plant's true state and
    observation now into the next of ``capacity`` rows; :meth:`arrays` gives the rows
    written, keyed ``t``, ``q``, ``qd`` and as :meth:`Plant.observe` keys them."""

    rows: int

    def record(self) -> None: ...

    def arrays(self) -> dict[str, np.ndarray]: ...


class Plant(ABC):
    """A robot that takes joint torques at a fixed control period.

    Subclasses set :attr:`control_period` [s] and :attr:`joint_names` (model order).
    """

    control_period: float = 0.002
    joint_names: tuple[str, ...] = ()

    @abstractmethod
    def read(self) -> JointState:
        """The measured joint state (after quantisation, noise, delay of the backend)."""

    @abstractmethod
    def apply(self, tau: npt.ArrayLike) -> None:
        """Command torques / forces for every model joint [N m], [N] (passive ones ignored),
        held until the next :meth:`apply` (zero-order hold).  # (nv,)"""

    @abstractmethod
    def advance(self) -> None:
        """Advance one control period."""

    def true_state(self) -> JointState:
        """The exact joint state for logs (a simulation knows it; hardware: the reading)."""
        return self.read()

    def mark_task_start(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Called at the first tracking tick (task time 0, e.g. for scheduled disturbances)."""

    def observe(self) -> dict[str, np.ndarray]:
        """Signals only a simulation can measure (contact force, object pose); default none."""
        return {}

    def recorder(self, capacity: int) -> Recorder | None:
        """Log columns the plant writes itself each tick instead of the loop logging
        :meth:`true_state` and :meth:`observe` (the same values; a simulation writes them
        faster from its own buffers); None (the default): the loop logs those two."""
        return None

    def running(self) -> AbstractContextManager[None]:
        """The context a control loop runs in (entered once around the loop's ticks): a
        plant may switch off there what the loop does not need; by default nothing."""
        return nullcontext()

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release the plant (drives to a safe state, files flushed). Idempotent."""

    def __enter__(self) -> Plant:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
