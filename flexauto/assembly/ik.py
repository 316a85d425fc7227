"""The one inverse-kinematics core: adaptive Levenberg–Marquardt on the tcp pose.

Used by synthesis (every pose of a task, warm-started along a path or from a table of
forward-kinematics samples) and by the controller's start-up planner (the IK branches of the
first reference pose). One :class:`PoseIK` per arm model; :meth:`PoseIK.solve` iterates damped
least squares on the weighted residual ``W log6(M_d⁻¹ M(q))`` (tcp axes, ``W = diag(1, 1, 1,
w, w, w)``, ``w`` m/rad; :mod:`flexauto.assembly.ik_residual`) with the damping adapted to the
error (Sugihara's rule ``λ = μ · ½ eᵀW²e + λ₀``; ``μ`` shrinks on an accepted step and grows on
a rejected one). A step that would leave a joint range holds that joint at its limit and
re-solves for the others (:mod:`flexauto.assembly.ik_step`).
For an arm of 6 or more joints the Jacobian is the tcp's LOCAL one, ``J``, not the exact
``Jlog6(e) J`` of the residual: ``Jlog6(e) e = e`` (``ad(e) e = 0``), so for a ``J`` of full
row rank ``(W Jlog6 J)⁺ W e = J⁺ Jlog6⁻¹ e = J⁺ e = (W J)⁺ W e`` — the Gauss–Newton step is the
same, the damped one differs by O(λ), and a ``Jlog6`` and a matrix product per step are
saved. Below 6 joints the two least-squares problems differ (their minima too): there the
loop keeps ``Jlog6 J``. :class:`SeedTable` gives starts (:mod:`flexauto.assembly.seed_table`).

With ``free_axis`` (an axially symmetric tool) only the tcp position and the direction of the
tcp z axis are constrained (the tool-axis residual).

Speed (a Python loop whose cost is the number of library calls): the common case (the full
pose, 6 or more arm joints, no prismatic arm joint) runs in a loop of its own on a model with
its lengths divided by ``w`` (:mod:`flexauto.assembly.ik_loop`); this module's loop takes the
others (the tool axis, ``Jlog6``, per-iteration weights), the same steps.
``tests/test_assembly_ik.py`` checks both loops step for step against a plain reference
implementation.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.ik_loop import PoseLoop, solve_pose
from flexauto.assembly.ik_residual import (
    POSITION_TOL,
    ROT_WEIGHT,
    ROTATION_TOL,
    IKResult,
    axis_linearise,
    axis_residual,
    kinematic_model,
    scaled_errors,
)
from flexauto.assembly.ik_step import JointRange, Linearisation
from flexauto.assembly.seed_table import SeedTable, fk_batch
from flexauto.geometry import SE3

__all__ = [
    "POSITION_TOL",
    "ROTATION_TOL",
    "ROT_WEIGHT",
    "IKResult",
    "PoseIK",
    "SeedTable",
    "fk_batch",
]

_STALL_ITER = 8  # after this many iterations ...
_STALL_COST = 1e-6  # ... a start whose ½|e|² is still above this (about 1.4 mm) is given up
_LOCAL = pin.LOCAL
_joint_jacobians, _place, _frame_jacobian = (
    pin.computeJointJacobians,
    pin.updateFramePlacement,
    pin.getFrameJacobian,
)
_log6, _jlog6, _dot = pin.log6, pin.Jlog6, np.dot


class PoseIK:
    """Adaptive-LM IK of the tcp of one arm model on its arm joints.

    Args:
        arm: The arm model (its pinocchio model placed at the base pose).
        free_axis: Leave rotation about the tcp z axis free.
        max_iter: LM iterations per solve (default of :meth:`solve`).
        margin: Kept from each position limit [rad] or [m], one for all joints or one each
            (the CLIK's margin).  # (n,)
        give_up: Abandon a start still about 1.4 mm away after 8 iterations (for multi-start
            use, where the next start is cheaper; off: use all ``max_iter``).
        q_tool: Tool joint values the tcp is computed with (default: the arm model's
            unloaded tool, ``arm.q_open``).  # (nq,)
        scale_lengths: Run the full-pose loop on a copy of the model with its lengths
            divided by ``w`` (no weighting per iteration, the same steps); off, or for an arm
            with a prismatic arm joint, the model itself with the weights applied each time.
    """

    def __init__(
        self,
        arm: ArmModel,
        free_axis: bool = False,
        max_iter: int = 40,
        margin: float | npt.ArrayLike = 0.0,
        q_tool: npt.ArrayLike | None = None,
        give_up: bool = True,
        scale_lengths: bool = True,
    ) -> None:
        self.arm = arm
        self.free_axis = bool(free_axis)
        self.max_iter = int(max_iter)
        self._stall_iter = _STALL_ITER if give_up else 1 << 30
        self._range = JointRange(
            arm.arm_lower + np.asarray(margin, dtype=float),
            arm.arm_upper - np.asarray(margin, dtype=float),
        )
        self.lower, self.upper = self._range.lower, self._range.upper  # (n,)
        self.q_tool = np.array(arm.q_open if q_tool is None else q_tool, dtype=float)
        self._model = arm.robot.model
        self._data = self._model.createData()
        self._fid = arm.robot.tcp_frame
        kin = kinematic_model(self._model, self._data, arm.arm, scale_lengths and not free_axis)
        self._kin_model, self._kin_data, self._len_scale, self._q_scale = kin
        self._cost_scale = self._len_scale**2  # ½|e|² in the loop's units per weighted one
        self._tool_scaled = bool((self._q_scale != 1.0).any())
        a = arm.arm
        contiguous = a.size > 0 and bool(np.all(np.diff(a) == 1))
        # a slice (a view, no copy) when the arm joints come first, as they do before a tool
        self._cols: slice | np.ndarray = slice(int(a[0]), int(a[-1]) + 1) if contiguous else a
        self._all_cols = contiguous and int(a[0]) == 0 and a.size == self._model.nv
        # no tool joints: the arm vector is the full joint vector, passed to pinocchio as is
        self._direct = self._all_cols and self._model.nq == a.size
        self._tool_cols = not self._direct
        self._qt = self.q_tool * self._q_scale  # (nq,) work vector, the full pose's model units
        w = np.array([1.0, 1.0, 1.0, ROT_WEIGHT, ROT_WEIGHT, ROT_WEIGHT])  # (6,)
        self._wrow = None if self._len_scale != 1.0 else w  # the weights the model lacks
        self._lin = Linearisation(arm.n)  # the accepted point's normal equations
        # Jlog6(e) e = e: with 6 or more arm joints (J of full row rank) the Gauss-Newton
        # step of J_local is that of Jlog6 J_local; below 6 the least-squares metrics differ
        self._jlog = arm.n < 6
        # the common case, in a loop of its own: full pose, scaled model, LOCAL J
        self._plain = not (self.free_axis or self._jlog or self._wrow is not None)
        cs = self._cost_scale
        self._loop = PoseLoop(
            self._kin_model, self._kin_data, self._fid, self._range.next_trial, self._qt,
            self._cols, self._direct, None if self._all_cols else self._cols, self._lin, cs,
            _STALL_COST * cs, 1e-9 * cs, self._stall_iter,
        )  # fmt: skip

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return self.arm.n

    def tcp(self, q_arm: npt.ArrayLike, q_tool: npt.ArrayLike | None = None) -> SE3:
        """Tcp pose at arm positions ``q_arm`` [rad] (tool at ``q_tool``, default the solver's)."""
        q = np.array(self.q_tool if q_tool is None else q_tool, dtype=float)
        q[self.arm.arm] = np.asarray(q_arm, dtype=float)
        return self.arm.robot.tcp_pose(q, self._data)

    def _errors(self, e: np.ndarray, aux: object) -> tuple[float, float]:
        """Position [m] and rotation [rad] errors of the residual ``e`` (in the loop's units)
        and ``aux``: the pose error (full pose) or the tool-axis angle."""
        if self._wrow is None and not self.free_axis:  # the scaled model
            return scaled_errors(e, aux)
        e0, e1, e2, w0, w1, w2 = e.tolist()
        if self.free_axis:
            return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), aux  # type: ignore[return-value]
        t0, t1, t2 = aux.translation.tolist()  # type: ignore[attr-defined]
        rot = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) / ROT_WEIGHT
        return math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), rot

    def solve(
        self,
        target: SE3,
        q0: npt.ArrayLike,
        q_tool: npt.ArrayLike | None = None,
        max_iter: int | None = None,
        position_tol: float = POSITION_TOL,
        rotation_tol: float = ROTATION_TOL,
    ) -> IKResult:
        """Solve for ``target`` from the arm start ``q0``.

        Args:
            target: Desired tcp pose in the world.
            q0: Start [rad] (clipped into the limits).  # (n,)
            q_tool: Tool joint values for this solve (default: the solver's).  # (nq,)
            max_iter: Iteration limit (default: the solver's).
            position_tol: Position tolerance [m].
            rotation_tol: Orientation (or tool-axis) tolerance [rad].
        """
        Md = self._target(target, q_tool)
        q = np.maximum(q0, self.lower)  # (a new float array whatever q0 is)
        np.minimum(q, self.upper, out=q)
        limit = self.max_iter if max_iter is None else max_iter
        if self._plain:
            return solve_pose(self._loop, Md, q, limit, position_tol, rotation_tol)
        return self._solve_general(Md, q, limit, position_tol, rotation_tol)

    def _solve_general(
        self, Md: pin.SE3, q: np.ndarray, limit: int, position_tol: float, rotation_tol: float
    ) -> IKResult:
        """:meth:`solve`'s loop for every case but the common one (:func:`solve_pose`): the
        tool axis, ``Jlog6`` below 6 arm joints, the weights applied per iteration. ``Md``: the
        target in model units; ``q``: the clipped start (n,)."""
        free_axis, jlog = self.free_axis, self._jlog
        m, d, fid, wrow = self._kin_model, self._kin_data, self._fid, self._wrow
        cols, direct, next_trial = self._cols, self._direct, self._range.next_trial
        jcols = None if self._all_cols else cols
        qt = self._qt  # the full joint vector, the model's units  # (nq,)
        L = self._lin
        GtJ, Ge, Gt, G, H, diag = L.GtJ, L.Ge, L.Gt, L.G, L.H, L.diag
        # below this cost both tolerances may hold: only then are the errors computed
        cs = self._cost_scale
        near = 0.5 * (position_tol * position_tol + (ROT_WEIGHT * rotation_tol) ** 2) * 4.0 * cs
        stall_cost, lam0 = _STALL_COST * cs, 1e-9 * cs
        mu, lam_in, cost = 1.0, 0.0, math.inf  # lam_in: the damping now on A's diagonal
        stall_iter = self._stall_iter
        it, fresh = 0, False  # fresh: the accepted point is placed, its G not yet formed
        qa, e, aux = q, q, None  # the accepted point, its residual and pose error (or angle)
        aux2: object
        while True:
            # the trial q: place the tcp and take the residual (the start is always taken)
            if direct:
                qt = q
            else:
                qt[cols] = q
            if free_axis:
                cost2, e2, aux2 = axis_residual(m, d, fid, qt, self._p_d, self._z_d)
            else:  # e = log6(M_d⁻¹ M(q)) in tcp axes; the joint Jacobians in the same pass
                # (inline: a method call and its attribute look-ups cost a tenth of a step)
                _joint_jacobians(m, d, qt)
                aux2 = Md.actInv(_place(m, d, fid))  # M_d⁻¹ M
                e2 = _log6(aux2).vector
                if wrow is not None:
                    e2 *= wrow
                cost2 = 0.5 * e2.dot(e2)
            if cost2 < cost:
                cost, qa, e, aux, fresh = cost2, q, e2, aux2, True
                if it:
                    mu = max(mu * 0.3, 1e-3)
            else:  # rejected: the point needs no normal equations
                mu *= 6.0
                if mu > 1e6:
                    break
            if it >= limit:
                break
            if fresh and cost < near:
                pos, ang = self._errors(e, aux)
                if pos <= position_tol and ang <= rotation_tol:
                    return IKResult(qa, True, pos, ang, it)
            if it >= stall_iter and cost > stall_cost:
                break  # still far away after many steps: a poor start, let the next one try
            it += 1
            lam = mu * cost + lam0
            if fresh:  # G = [W J' | W e], H = GᵀG at the accepted point, still in the data
                if free_axis:
                    axis_linearise(m, d, fid, cols, L, e)
                else:  # J' = J_local, or Jlog6 J_local for an arm of fewer than 6 joints
                    J = _frame_jacobian(m, d, fid, _LOCAL).reshape(6, -1)  # (6,) if nv = 1
                    Jt = J.T if jcols is None else J[:, jcols].T
                    if jlog:
                        _dot(Jt, _jlog6(aux).T, out=GtJ)  # (Jlog6 J)ᵀ
                    else:
                        GtJ[:] = Jt
                    if wrow is not None:
                        GtJ *= wrow
                    Ge[:] = e
                    _dot(Gt, G, out=H)
                fresh, lam_in = False, 0.0
            diag += lam - lam_in
            lam_in = lam
            q = next_trial(L, qa)
        pos, ang = self._errors(e, aux)
        ok = pos <= position_tol and ang <= rotation_tol
        return IKResult(qa, ok, pos, ang, it)

    def _target(self, target: SE3, q_tool: npt.ArrayLike | None) -> pin.SE3:
        """The start of a solve: the target in the kinematic model's units (returned), the
        tool joints set in the joint buffer (and the tool axis noted for its residual)."""
        R, p = target.rotation, target.translation
        if self.free_axis:
            self._p_d = p.tolist()
            self._z_d = R[:, 2].tolist()
        if self._tool_cols:
            tool = self.q_tool if q_tool is None else q_tool
            if self._tool_scaled:
                tool = np.multiply(tool, self._q_scale)
            self._qt[:] = tool
        return pin.SE3(R, p * self._len_scale)

    def solve_from(
        self,
        target: SE3,
        starts: npt.ArrayLike,
        q_tool: npt.ArrayLike | None = None,
        position_tol: float = POSITION_TOL,
        rotation_tol: float = ROTATION_TOL,
    ) -> IKResult:
        """Solve from each start in turn until one succeeds.

        Args:
            target: Desired tcp pose.
            starts: Arm starts [rad], tried in order.  # (k, n)

        Returns:
            The first successful result, else the one with the smallest position error.
        """
        best: IKResult | None = None
        Md = self._target(target, q_tool)  # once for all starts (as each solve would)
        for q0 in np.atleast_2d(np.asarray(starts, dtype=float)):
            q = np.maximum(q0, self.lower)
            np.minimum(q, self.upper, out=q)
            if self._plain:
                res = solve_pose(self._loop, Md, q, self.max_iter, position_tol, rotation_tol)
            else:
                res = self._solve_general(Md, q, self.max_iter, position_tol, rotation_tol)
            if res.success:
                return res
            if best is None or res.position_error < best.position_error:
                best = res
        if best is None:
            raise ValueError("solve_from needs at least one start")
        return best

    def __repr__(self) -> str:
        return (
            f"PoseIK({self.arm.assembly.sequence!r}, n={self.n}, free_axis={self.free_axis}, "
            f"max_iter={self.max_iter})"
        )
