"""The MuJoCo digital twin as a :class:`Plant`.

Physics at the model's timestep (2 kHz), control at 500 Hz: each :meth:`advance` holds the
last torques for ``control_period / timestep`` physics steps (zero-order hold). Joint
damping, friction loss and armature in the model come from the module data, so the plant has
the friction the controller must compensate. Options add what a real robot does: encoder
quantisation (0.001 deg, as Schunk PowerBall drives report), measurement noise, one period
of measurement delay and external force pulses on the tool.
"""

from __future__ import annotations

import copy
import ctypes
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.arm import unloaded_tool
from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import JointState, Plant
from flexauto.backends.disturbance import ForcePulse
from flexauto.backends.mujoco_record import MujocoRecorder
from flexauto.errors import BackendError

__all__ = ["ENCODER_RESOLUTION", "MujocoPlant", "PlantOptions", "untimed"]

ENCODER_RESOLUTION = np.deg2rad(0.001)  # [rad] per tick
_new_state = tuple.__new__  # a JointState without its Python-level __new__ (twice a tick)
_divide, _rint, _multiply = np.divide, np.rint, np.multiply
_ndarray, _F64, _mj_step = np.ndarray, np.dtype(np.float64), mujoco.mj_step
_NO_ISLANDS = int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
# a clock that stands still: CPython's PyFloat_GetMin, a C function of no arguments that
# returns a constant (DBL_MIN) and touches no interpreter state (so it needs no GIL), as
# MuJoCo's mjcb_time callback (a C function pointer: no Python call per use)
_still = ctypes.cast(ctypes.pythonapi.PyFloat_GetMin, ctypes.c_void_p).value
assert _still  # (a function of the running interpreter: never a null pointer)
_STILL_CLOCK = ctypes.CFUNCTYPE(ctypes.c_double)(_still)


@contextmanager
def untimed() -> Iterator[None]:
    """MuJoCo's stage timers stopped while inside: without an ``mjcb_time`` callback
    mujoco 4 reads the system clock at the start and end of every stage of every step
    (``MjData.timer``), ~2.8 us of the door's ~44 us per control period (4 steps); with a
    callback that returns a constant every stage's duration adds 0 (the counts still add
    up). Nothing of the physics reads the timers: the states are the same bit for bit
    (``tests/test_backends_plant_fast_paths.py``). A callback installed by someone else is
    left as it is; on leaving, the callback is removed only if it is still this one.
    (``mjcb_time`` is global to the process: another thread's steps meanwhile run untimed.)
    """
    if mujoco.get_mjcb_time() is not None:
        yield
        return
    mujoco.set_mjcb_time(_STILL_CLOCK)
    try:
        yield
    finally:
        if mujoco.get_mjcb_time() is _STILL_CLOCK:
            mujoco.set_mjcb_time(None)


@dataclass(frozen=True)
class PlantOptions:
    """Realism options of the MuJoCo plant.

    Attributes:
        control_period: Control period [s] (500 Hz).
        quantization: Encoder resolution of revolute joints [rad] (0: exact).
        noise_q: Standard deviation of position noise [rad].
        noise_qd: Standard deviation of velocity noise [rad/s].
        delay: Measurement delay in control periods (0 or 1).
        payload_mass: Mass carried by the tool [kg], added at the centre of mass of the
            tool's root body.
        pulses: External force pulses on the tool.
        seed: Noise seed.
    """

    control_period: float = 0.002
    quantization: float = ENCODER_RESOLUTION
    noise_q: float = 0.0
    noise_qd: float = 0.0
    delay: int = 0
    payload_mass: float = 0.0
    pulses: tuple[ForcePulse, ...] = field(default_factory=tuple)
    seed: int = 0

    @classmethod
    def realistic(cls, pulses: tuple[ForcePulse, ...] = ()) -> PlantOptions:
        """Quantisation 0.001 deg, small noise (0.0005 deg, 0.002 rad/s), one period delay."""
        return cls(noise_q=np.deg2rad(0.0005), noise_qd=0.002, delay=1, pulses=tuple(pulses))


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a contiguous ascending run (a slice copies and views
    without numpy's fancy-indexing path), else unchanged.  # index: (k,) ints"""
    if index.size > 0 and bool(np.all(np.diff(index) == 1)):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def _substeps(control_period: float, timestep: float) -> int:
    """Physics steps per control period.

    Raises:
        BackendError: The period is not a whole multiple of the timestep.
    """
    ratio = control_period / timestep
    substeps = round(ratio)
    if substeps < 1 or abs(ratio - substeps) > 1e-6:
        raise BackendError(
            f"control period {control_period} s is not a multiple of the physics "
            f"timestep {timestep} s"
        )
    return substeps


class MujocoPlant(Plant):
    """The assembly in a compiled MuJoCo model (robot alone or placed in a scene).

    Args:
        model: Compiled model holding the assembly's joints (``m<k>_<joint>``) and ``tcp``.
        assembly: The assembly (joint order and the tool's bodies).
        options: Realism options.
        q0: Initial robot joint positions, model order (default: arm at zero, the tool
            unloaded as the arm model has it: the pen's slide extended, fingers open).  # (nv,)
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        assembly: Assembly,
        options: PlantOptions | None = None,
        q0: npt.ArrayLike | None = None,
    ) -> None:
        self.options = options or PlantOptions()
        one_island = model.ntree == 1 and not model.opt.disableflags & _NO_ISLANDS
        if self.options.payload_mass > 0 or one_island:  # a changed model: a private copy
            model = copy.deepcopy(model)
        if one_island:
            # one kinematic tree (the robot in a static scene) has at most one constraint
            # island: all its dofs. MuJoCo's island search and the island-indexed solve then
            # give the full solve's result; they cost 1.8 us of the door's 48 us per period
            # (tests/test_backends_plant_fast_paths.py: the same states bit for bit)
            model.opt.disableflags |= _NO_ISLANDS
        self.model = model
        self.data = mujoco.MjData(model)
        self.assembly = assembly
        self.joint_names = tuple(info.name for info in assembly.joints)
        self.control_period = self.options.control_period
        self.substeps = _substeps(self.control_period, model.opt.timestep)
        self._index_joints(model, assembly)
        self._index_bodies(model, assembly)
        o = self.options
        self._res_row = np.full(len(self._qadr), o.quantization)  # (nv,) the resolution per row
        # read() is _quantized(0) (what _measure calls for these options) without the checks
        self._exact_quantized = (
            o.quantization > 0 and o.noise_q == 0 and o.noise_qd == 0 and not o.delay
        )
        self._rng = np.random.default_rng(self.options.seed)
        self.task_start: float | None = None
        self._f6 = np.zeros(6)
        q_init = unloaded_tool(assembly) if q0 is None else np.asarray(q0, dtype=float)
        self.data.qpos[self._qadr] = q_init
        mujoco.mj_forward(model, self.data)
        # views into the MjData buffers (they stay valid: MjData never reallocates them)
        d = self.data
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        # the robot's rows of qpos, qvel and ctrl as views (None: not contiguous, indexed)
        self._q_rows = d.qpos[self._qsel] if isinstance(self._qsel, slice) else None
        self._qd_rows = d.qvel[self._dsel] if isinstance(self._dsel, slice) else None
        self._ctrl_rows = d.ctrl[self._ctrl_sel] if isinstance(self._ctrl_sel, slice) else None
        self._plain_advance = not (o.delay or o.pulses)  # advance is mj_step alone
        self._fast_read = self._exact_reader()
        self._tcp_xpos, self._tcp_xmat = d.site_xpos[self._tcp], d.site_xmat[self._tcp]  # (3,) (9,)
        self._pulse = d.xfrc_applied[self._tool_root, :3]  # (3,)
        if self._object >= 0:
            self._object_xpos, self._object_xquat = d.xpos[self._object], d.xquat[self._object]
        self._last = self._measure()

    def _index_joints(self, model: mujoco.MjModel, assembly: Assembly) -> None:
        """The robot joints' qpos/dof addresses, actuators and revolute rows in ``model``."""
        try:
            jids = [model.joint(n).id for n in self.joint_names]
        except KeyError as exc:
            raise BackendError(f"model lacks robot joint {exc}") from None
        self._qadr = np.array([model.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([model.jnt_dofadr[j] for j in jids])
        # the same addresses as slices where contiguous (the robot's joints usually are)
        self._qsel, self._dsel = _as_slice(self._qadr), _as_slice(self._dadr)
        names = [model.actuator(i).name for i in range(model.nu)]
        self._act = np.array([names.index(n) if n in names else -1 for n in self.joint_names])
        self._actuated = np.flatnonzero(self._act >= 0)  # model joints with an actuator
        self._ctrl_index = self._act[self._actuated]
        self._act_sel, self._ctrl_sel = _as_slice(self._actuated), _as_slice(self._ctrl_index)
        self._revolute = np.array([info.joint.kind == "revolute" for info in assembly.joints])
        self._rev_index = np.flatnonzero(self._revolute)  # the same rows as the mask, as indices
        self._rev_sel = _as_slice(self._rev_index)  # a slice where contiguous
        # (row, qpos address) of the joints that are not revolute (prismatic: not quantised)
        self._exact_rows = [(i, int(a)) for i, a in enumerate(self._qadr) if not self._revolute[i]]

    def _index_bodies(self, model: mujoco.MjModel, assembly: Assembly) -> None:
        """The tool's root body (the payload's mass added to it), the tool's and the robot's
        geoms, the ``tcp`` site and the task object (-1: none) in ``model``."""
        last = len(assembly.modules) - 1
        prefix = assembly.prefix(last)
        tool_bodies = {model.body(prefix + b.name).id for b in assembly.modules[last].bodies}
        self._tool_root = model.body(prefix + assembly.modules[last].root.name).id
        if self.options.payload_mass > 0:
            model.body_mass[self._tool_root] += self.options.payload_mass
            mujoco.mj_setConst(model, self.data)
        robot_bodies = {
            model.body(assembly.prefix(k) + b.name).id
            for k, m in enumerate(assembly.modules)
            for b in m.bodies
        }
        self._tool_geoms = np.isin(model.geom_bodyid, list(tool_bodies))
        self._robot_geoms = np.isin(model.geom_bodyid, list(robot_bodies))
        self._robot_list, self._tool_list = self._robot_geoms.tolist(), self._tool_geoms.tolist()
        self._tcp = model.site("tcp").id
        try:
            self._object = model.body("object").id
        except KeyError:
            self._object = -1

    @property
    def time(self) -> float:
        """Plant time [s]."""
        return float(self.data.time)

    def _measure(self) -> JointState:
        o = self.options
        if o.noise_q == 0 and o.quantization > 0:
            return self._quantized(o.noise_qd)
        q = self._qpos[self._qsel].copy()  # (nv,)
        qd = self._qvel[self._dsel].copy()
        if o.noise_q > 0:
            q += self._rng.normal(0.0, o.noise_q, q.shape)
        if o.noise_qd > 0:
            qd += self._rng.normal(0.0, o.noise_qd, qd.shape)
        if o.quantization > 0:
            r, res = self._rev_sel, o.quantization
            # np.rint is what np.round does for decimals=0; the same three ufuncs in place on
            # the revolute rows (a view where they are contiguous) give the same values
            if isinstance(r, slice):
                v = q[r]
                np.divide(v, res, out=v)
                np.rint(v, out=v)
                np.multiply(v, res, out=v)
            else:
                q[r] = np.rint(q[r] / res) * res
        return JointState(float(self.data.time), q, qd)

    def _quantized(self, noise_qd: float) -> JointState:
        """:meth:`_measure` without position noise: ``x / res`` of every row at once (the
        copy), ``rint`` and the scale in place, then the rows that are not revolute put back
        from ``qpos`` exactly: the same values as quantising the revolute rows alone. The
        resolution is divided and multiplied as a row of ``res`` (``_res_row``, the same IEEE
        quotient and product per element as the scalar, without numpy's scalar handling)."""
        qpos, res_row, rows, qd_rows = self._qpos, self._res_row, self._q_rows, self._qd_rows
        q = _divide(qpos[self._qsel] if rows is None else rows, res_row)  # (nv,)
        _rint(q, q)
        _multiply(q, res_row, q)
        for row, adr in self._exact_rows:
            q[row] = qpos[adr]
        qd = self._qvel[self._dsel].copy() if qd_rows is None else qd_rows.copy()
        if noise_qd > 0:
            qd += self._rng.normal(0.0, noise_qd, qd.shape)
        return _new_state(JointState, (self.data.time, q, qd))  # (MjData.time: a float)

    def _exact_reader(self) -> Callable[[], JointState] | None:
        """:meth:`_quantized` without velocity noise (what :meth:`read` is for the shipped
        twin: quantised, no noise, no delay) as a closure over the robot's rows of ``qpos`` and
        ``qvel`` (views), the same operations on the same operands; None where the options add
        noise or delay or the rows are not contiguous."""
        q_rows, qd_rows = self._q_rows, self._qd_rows
        if not self._exact_quantized or q_rows is None or qd_rows is None:
            return None
        qpos, res_row, exact, data = self._qpos, self._res_row, self._exact_rows, self.data

        def read() -> JointState:
            q = _divide(q_rows, res_row)  # (nv,)
            _rint(q, q)
            _multiply(q, res_row, q)
            for row, adr in exact:
                q[row] = qpos[adr]
            return _new_state(JointState, (data.time, q, qd_rows.copy()))

        return read

    def read(self) -> JointState:
        """Measured joint state (one period old when ``delay = 1``)."""
        fast = self._fast_read
        if fast is not None:  # (the shipped twin)
            return fast()
        if self._exact_quantized:
            return self._quantized(0.0)
        return self._last if self.options.delay else self._measure()

    def true_state(self) -> JointState:
        """The simulator's exact joint state (for logs and tests)."""
        q, qd = self._qpos[self._qsel].copy(), self._qvel[self._dsel].copy()
        return _new_state(JointState, (float(self.data.time), q, qd))

    def mark_task_start(self) -> None:
        """Task time 0 is now: force pulses are scheduled from here."""
        self.task_start = float(self.data.time)

    def apply(self, tau: npt.ArrayLike) -> None:
        """Set actuator controls from model-order torques (clipped by MuJoCo's ctrlrange)."""
        if tau.__class__ is not _ndarray or tau.dtype is not _F64:  # (asarray costs more)
            tau = np.asarray(tau, dtype=float)
        rows = self._ctrl_rows
        if rows is None:
            self._ctrl[self._ctrl_sel] = tau[self._act_sel]
        else:
            rows[...] = tau[self._act_sel]

    def running(self) -> AbstractContextManager[None]:
        """The control loop's context: MuJoCo's stage timers stopped (:func:`untimed`)."""
        return untimed()

    def advance(self) -> None:
        """Hold the controls for one control period of physics steps."""
        if self._plain_advance:  # (the shipped twin: no delay, no pulses)
            _mj_step(self.model, self.data, self.substeps)
            return
        if self.options.delay:
            self._last = self._measure()
        if self.options.pulses:  # (without pulses the applied force stays zero)
            force = np.zeros(3)
            if self.task_start is not None:
                t_task = self.data.time - self.task_start
                for pulse in self.options.pulses:
                    force = force + pulse.force_at(t_task)
            self._pulse[:] = force
        _mj_step(self.model, self.data, self.substeps)  # one call, the same C loop

    def external_force(self) -> np.ndarray:
        """The pulse force applied now [N], world axes.  # (3,)"""
        return self._pulse.copy()

    def contact_force(self) -> float:
        """Total normal contact force between the tool and anything outside the robot [N]."""
        return self._contacts()[0]

    def _contacts(self) -> tuple[float, int]:
        """Tool contact force [N] and the number of other contacts of robot geoms (arm
        against the scene or itself: collisions)."""
        d = self.data
        total, collisions = 0.0, 0
        if d.ncon == 0:
            return total, collisions
        robot, tool, f6 = self._robot_list, self._tool_list, self._f6
        # the contact arrays as plain lists (no per-contact objects; with a handful of
        # contacts a scalar loop beats numpy's per-call cost)
        for i, (g1, g2) in enumerate(d.contact.geom.tolist()):
            r1, r2 = robot[g1], robot[g2]
            if (tool[g1] and not r2) or (tool[g2] and not r1):
                mujoco.mj_contactForce(self.model, d, i, f6)
                total += float(f6[0])
            elif r1 or r2:
                collisions += 1
        return total, collisions

    def recorder(self, capacity: int) -> MujocoRecorder:
        """The log columns :meth:`true_state` and :meth:`observe` would fill, written
        straight from ``MjData`` each tick (:mod:`flexauto.backends.mujoco_record`)."""
        return MujocoRecorder(self, capacity)

    def observe(self) -> dict[str, np.ndarray]:
        """``tcp_position (3,)``, ``tcp_quaternion (4,)`` of the real tool, ``force ()`` on
        the environment [N], ``collisions ()`` (robot contacts other than the tool's),
        ``pulse (3,)`` [N] and ``object_pose (7,)`` when present."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self._tcp_xmat)
        force, collisions = self._contacts()
        out = {
            "tcp_position": self._tcp_xpos.copy(),
            "tcp_quaternion": quat,
            "force": np.array(force),
            "collisions": np.array(collisions),
            "pulse": self._pulse.copy(),
        }
        if self._object >= 0:
            out["object_pose"] = np.concatenate((self._object_xpos, self._object_xquat))
        return out

    def __repr__(self) -> str:
        return (
            f"MujocoPlant({self.assembly.sequence!r}, "
            f"physics={1 / self.model.opt.timestep:.0f} Hz, "
            f"control={1 / self.control_period:.0f} Hz, delay={self.options.delay})"
        )
