"""The MuJoCo twin's side of the control loop's log, written straight from ``MjData``.

Each tick the loop logs the plant's true joint state and its observation
(:meth:`MujocoPlant.true_state`, :meth:`MujocoPlant.observe`): building them costs a
``JointState``, a dict, a quaternion conversion and five small arrays per tick, ~6 us of a
~80 us door tick. :class:`MujocoRecorder` writes the same values into preallocated columns
instead: time, ``qpos`` and ``qvel`` in one ``mj_getState`` row, the tool site's position
and rotation matrix as rows, the contacts only when there are any (force and count are 0
without), the pulse only when the options schedule pulses (without, nothing writes it: the
column is its constant value), the object's position and quaternion as rows. The rotation
matrices become quaternions once, after the run, with the same ``mju_mat2Quat`` per row, so
:meth:`arrays` gives what ``true_state`` and ``observe`` would have given, bit for bit
(``tests/test_backends_mujoco_record.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, cast

import mujoco
import numpy as np

if TYPE_CHECKING:
    from flexauto.backends.mujoco_plant import MujocoPlant

__all__ = ["MujocoRecorder"]

_STATE = int(mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS
             | mujoco.mjtState.mjSTATE_QVEL)  # fmt: skip
_get_state, _mat2quat = mujoco.mj_getState, mujoco.mju_mat2Quat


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
        m = plant.model
        self._state = np.empty((capacity, 1 + m.nq + m.nv))  # (capacity, 1 + nq + nv)
        self._position = np.empty((capacity, 3))
        self._matrix = np.empty((capacity, 9))  # the tool site's rotation, row-major
        # calloc'd: the rows of ticks without contacts stay 0 (what _contacts returns then)
        self._force, self._collisions = np.zeros(capacity), np.zeros(capacity, dtype=np.int64)
        self._pulse = np.empty((capacity, 3)) if plant.options.pulses else None
        has_object = plant._object >= 0
        self._object_xpos = np.empty((capacity, 3)) if has_object else None
        self._object_xquat = np.empty((capacity, 4)) if has_object else None
        self.record = self._recorder()

    def __repr__(self) -> str:
        return f"MujocoRecorder({self.rows} rows, capacity {self.capacity})"

    def _recorder(self) -> Callable[[], None]:
        """:meth:`record` as a closure over the columns and the ``MjData`` rows (views)."""
        plant = self.plant
        m, d, contacts = plant.model, plant.data, plant._contacts
        state, position, matrix = self._state, self._position, self._matrix
        force, collisions, pulse = self._force, self._collisions, self._pulse
        xpos, xquat = self._object_xpos, cast(np.ndarray, self._object_xquat)  # (both or none)
        tcp_xpos, tcp_xmat, applied = plant._tcp_xpos, plant._tcp_xmat, plant._pulse
        if xpos is not None:
            object_xpos, object_xquat = plant._object_xpos, plant._object_xquat
        me = self

        def record() -> None:
            """The plant's state now into the next row."""
            n = me.rows
            _get_state(m, d, state[n], _STATE)
            position[n] = tcp_xpos
            matrix[n] = tcp_xmat
            if d.ncon:
                force[n], collisions[n] = contacts()
            if pulse is not None:
                pulse[n] = applied
            if xpos is not None:
                xpos[n] = object_xpos
                xquat[n] = object_xquat
            me.rows = n + 1

        return record

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns of the rows written (copies), keyed as ``observe`` plus ``t``, ``q``
        and ``qd``; the tool's rotation matrices converted to quaternions here."""
        n, plant = self.rows, self.plant
        state = self._state[:n]
        nq = plant.model.nq
        quat = np.empty((n, 4))
        for row, mat in zip(quat, self._matrix[:n], strict=True):
            _mat2quat(row, mat)
        pulse = self._pulse
        out = {
            "t": state[:, 0].copy(),
            "q": state[:, 1 + plant._qadr],
            "qd": state[:, 1 + nq + plant._dadr],
            "force": self._force[:n].copy(),
            "collisions": self._collisions[:n].copy(),
            "tcp_position": self._position[:n].copy(),
            "tcp_quaternion": quat,
            # without pulses nothing writes the applied force: each row is its value now
            "pulse": pulse[:n].copy() if pulse is not None else np.tile(plant._pulse, (n, 1)),
        }
        if self._object_xpos is not None and self._object_xquat is not None:
            out["object_pose"] = np.concatenate(
                (self._object_xpos[:n], self._object_xquat[:n]), axis=1
            )
        return out
