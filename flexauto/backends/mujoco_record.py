"""The MuJoCo twin's side of the control loop's log, written straight from ``MjData``.

Each tick the loop logs the plant's true joint state and its observation
(:meth:`MujocoPlant.true_state`, :meth:`MujocoPlant.observe`): building them costs a
``JointState``, a dict, a quaternion conversion and five small arrays per tick, ~6 us of a
~80 us door tick. :class:`MujocoRecorder` writes the same values into preallocated columns
instead: the time into a list, and one gather (``row[:] = buffer[index]``, one numpy call)
of every other value from ``MjData``'s arrays (the robot's ``qpos`` and ``qvel`` rows, the
tool site's position and rotation matrix, the pulse's row of ``xfrc_applied`` when the
options schedule pulses, the object's ``xpos`` and ``xquat``) through one float64 view
that spans them; the contacts only when there are any (force and count are 0 without).
Without pulses nothing writes the applied force: its column is its constant value. The
rotation matrices become quaternions once, after the run, with the same ``mju_mat2Quat``
per row, so :meth:`arrays` gives what ``true_state`` and ``observe`` would have given, bit
for bit (``tests/test_backends_mujoco_record.py``).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:
    from flexauto.backends.mujoco_plant import MujocoPlant

__all__ = ["MujocoRecorder"]

_mat2quat = mujoco.mju_mat2Quat


def _spanning_view(arrays: list[np.ndarray]) -> tuple[np.ndarray, list[int]]:
    """One float64 view from the lowest to the highest address of ``arrays`` (C-contiguous
    float64 arrays of one ``MjData``, which never moves them) and each array's offset in it
    [elements]. Only elements of ``arrays`` are ever read through it."""
    start = min(a.ctypes.data for a in arrays)
    end = max(a.ctypes.data + a.nbytes for a in arrays)
    assert all(a.dtype == np.float64 and a.flags.c_contiguous for a in arrays)
    assert all((a.ctypes.data - start) % 8 == 0 for a in arrays)
    view = np.ctypeslib.as_array((ctypes.c_double * ((end - start) // 8)).from_address(start))
    return view, [(a.ctypes.data - start) // 8 for a in arrays]


class MujocoRecorder:
    """Preallocated log columns of one :class:`MujocoPlant` (``capacity`` rows); each
    :meth:`record` writes the plant's state now into the next row.

    Columns (K rows written): ``t (K,)``, ``q``, ``qd (K, nv)`` of the true state,
    ``force (K,)`` [N], ``collisions (K,)``, ``tcp_position (K, 3)`` [m],
    ``tcp_quaternion (K, 4)``, ``pulse (K, 3)`` [N] and, with a task object,
    ``object_pose (K, 7)``: the keys and values of ``observe``.
    """

    def __init__(self, plant: MujocoPlant, capacity: int) -> None:
        self.plant = plant
        self.capacity = capacity
        self.rows = 0
        d = plant.data
        # the gathered values: (MjData array, its elements) in the row's order
        parts = [(d.qpos, plant._qadr), (d.qvel, plant._dadr),
                 (d.site_xpos, 3 * plant._tcp + np.arange(3)),
                 (d.site_xmat, 9 * plant._tcp + np.arange(9))]  # fmt: skip
        if plant.options.pulses:
            parts.append((d.xfrc_applied, 6 * plant._tool_root + np.arange(3)))
        if plant._object >= 0:
            parts.append((d.xpos, 3 * plant._object + np.arange(3)))
            parts.append((d.xquat, 4 * plant._object + np.arange(4)))
        self._buffer, offsets = _spanning_view([a for a, _ in parts])
        self._index = np.concatenate([o + i for o, (_, i) in zip(offsets, parts, strict=True)])
        self._gathered = np.empty((capacity, self._index.size))  # (capacity, columns)
        self._times: list[float] = []
        # calloc'd: the rows of ticks without contacts stay 0 (what _contacts returns then)
        self._force, self._collisions = np.zeros(capacity), np.zeros(capacity, dtype=np.int64)
        self.record = self._recorder()

    def __repr__(self) -> str:
        return f"MujocoRecorder({self.rows} rows, capacity {self.capacity})"

    def _recorder(self) -> Callable[[], None]:
        """:meth:`record` as a closure over the columns and the ``MjData`` view."""
        d, contacts = self.plant.data, self.plant._contacts
        buffer, index, gathered = self._buffer, self._index, self._gathered
        force, collisions, time = self._force, self._collisions, self._times.append
        me = self

        def record() -> None:
            """The plant's state now into the next row."""
            n = me.rows
            gathered[n] = buffer[index]
            time(d.time)
            if d.ncon:
                force[n], collisions[n] = contacts()
            me.rows = n + 1

        return record

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns of the rows written (copies), keyed as ``observe`` plus ``t``, ``q``
        and ``qd``; the tool's rotation matrices converted to quaternions here."""
        n, plant = self.rows, self.plant
        nv = len(plant._qadr)
        rows = self._gathered[:n]
        columns = np.split(rows, np.cumsum([nv, nv, 3, 9]), axis=1)
        q, qd, position, matrix, rest = (c.copy() for c in columns)  # (n, k) each, contiguous
        quat = np.empty((n, 4))
        for row, mat in zip(quat, matrix, strict=True):
            _mat2quat(row, mat)
        pulses = bool(plant.options.pulses)
        out = {
            "t": np.array(self._times[:n], dtype=float),
            "q": q,
            "qd": qd,
            "force": self._force[:n].copy(),
            "collisions": self._collisions[:n].copy(),
            "tcp_position": position,
            "tcp_quaternion": quat,
            # without pulses nothing writes the applied force: each row is its value now
            "pulse": rest[:, :3].copy() if pulses else np.tile(plant._pulse, (n, 1)),
        }
        if plant._object >= 0:
            out["object_pose"] = rest[:, 3:].copy() if pulses else rest
        return out
