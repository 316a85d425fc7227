"""The one inverse-kinematics core: adaptive Levenberg–Marquardt on the tcp pose.

Used by synthesis (every pose of a task, warm-started along a path or from a table of
forward-kinematics samples) and by the controller's start-up planner (the IK branches of the
first reference pose). One :class:`PoseIK` per arm model; :meth:`PoseIK.solve` iterates damped
least squares on the weighted residual ``W log6(M_d⁻¹ M(q))`` (tcp axes, ``W = diag(1, 1, 1,
w, w, w)``, ``w`` m/rad) with the damping adapted to the error (Sugihara's rule
``λ = μ · ½ eᵀW²e + λ₀``; ``μ`` shrinks on an accepted step and grows on a rejected one). A step
that would leave a joint range holds that joint at its limit and re-solves for the others.
For an arm of 6 or more joints the Jacobian is the tcp's LOCAL one, ``J``, not the exact
``Jlog6(e) J`` of the residual: ``Jlog6(e) e = e`` (``ad(e) e = 0``), so for a ``J`` of full
row rank ``(W Jlog6 J)⁺ W e = J⁺ Jlog6⁻¹ e = J⁺ e = (W J)⁺ W e`` — the Gauss–Newton step is the
same, the damped one differs by O(λ), and a ``Jlog6`` and a matrix product per step are
saved. Below 6 joints the two least-squares problems differ (their minima too): there the
loop keeps ``Jlog6 J``.
:class:`SeedTable` gives starts: the table samples nearest to a target (a k-d tree over
position and scaled orientation, :mod:`flexauto.assembly.kdtree`).

With ``free_axis`` (an axially symmetric tool) only the tcp position and the direction of the
tcp z axis are constrained: the orientation residual is ``z × z_d`` scaled to the angle and
the Jacobian's angular z row (rotation about the tool axis) is dropped.

Speed (a Python loop whose cost is the number of library calls): a trial point costs two
pinocchio calls (the kinematics with the joint Jacobians in one pass, the tcp placement), the
pose error and ``log6``; only an accepted point that has not yet converged also takes its
LOCAL Jacobian, and one matrix product ``H = GᵀG`` of ``G = [W J | W e]`` gives the normal
equations and their right-hand side at once; LAPACK's ``dposv`` solves (a
rejected or the final, converged point forms no normal equations). The full-pose loop runs on
a copy of the model with its lengths divided by ``w``, whose plain residual is the weighted
one (divided by ``w``): no weighting per iteration. Buffers are preallocated and the limit
test runs on Python floats. That common case (the full pose, 6 or more arm joints, no
prismatic arm joint) runs in a loop of its own, without the branches of the others (the
tool axis, ``Jlog6``, per-iteration weights): the same steps. ``tests/test_assembly_ik.py``
checks both loops step for step against a plain reference implementation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg import lapack

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.kdtree import NearestTree
from flexauto.geometry import SE3

__all__ = ["POSITION_TOL", "ROTATION_TOL", "IKResult", "PoseIK", "SeedTable", "fk_batch"]

POSITION_TOL = 1e-4  # [m], 0.1 mm
ROTATION_TOL = float(np.deg2rad(0.1))  # [rad], 0.1 deg
ROT_WEIGHT = 0.3  # [m/rad]: orientation error counts like this length in the residual
_STALL_ITER = 8  # after this many iterations ...
_STALL_COST = 1e-6  # ... a start whose ½|e|² is still above this (about 1.4 mm) is given up
_LOCAL = pin.LOCAL
_fk, _joint_jacobians, _place, _frame_jacobian = (
    pin.forwardKinematics,
    pin.computeJointJacobians,
    pin.updateFramePlacement,
    pin.getFrameJacobian,
)
_log6, _jlog6, _dot, _dposv, _subtract = pin.log6, pin.Jlog6, np.dot, lapack.dposv, np.subtract


class IKResult(NamedTuple):
    """One IK solve.

    Attributes:
        q: Arm joint positions [rad] (best found, also on failure).  # (n,)
        success: Whether both tolerances were met.
        position_error: Remaining tcp position error [m].
        rotation_error: Remaining orientation (or tool-axis) error [rad].
        iterations: LM iterations used.
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


class _Lin:
    """One linearisation in preallocated buffers: ``G = [W J | W e]`` and ``H = Gᵀ G``.

    ``H`` holds the normal equations ``A = JᵀW²J`` (its top-left block), ``b = JᵀW²e`` (its
    last column) and ``eᵀW²e`` (its corner): one matrix product for the three.
    """

    __slots__ = ("A", "G", "GJ", "Ge", "Gt", "GtJ", "H", "aux", "b", "diag")

    def __init__(self, n: int) -> None:
        self.Gt = np.zeros((n + 1, 6))  # Gᵀ in C order (np.dot writes its row blocks)  # (n+1, 6)
        self.G = self.Gt.T  # (6, n+1)
        self.GtJ = self.Gt[:n]  # (W J)ᵀ  # (n, 6)
        self.GJ = self.G[:, :n]  # W J  # (6, n)
        self.Ge = self.Gt[n]  # W e  # (6,)
        self.H = np.zeros((n + 1, n + 1))  # (n+1, n+1)
        self.A = self.H[:n, :n]
        self.b = self.H[:n, n]
        self.diag = self.H.ravel()[: n * (n + 2) : n + 2]  # A's diagonal (a view)  # (n,)
        self.aux: object = None  # the pose error (full pose) or the tool-axis angle


def _scaled_errors(e: np.ndarray, aux: pin.SE3) -> tuple[float, float]:
    """Position [m] and rotation [rad] errors on the length-scaled model: the residual ``e``
    (its rotation as it is) and the pose error ``aux`` (its lengths divided by ``w``)."""
    _, _, _, w0, w1, w2 = e.tolist()
    t0, t1, t2 = aux.translation.tolist()
    return math.sqrt(t0 * t0 + t1 * t1 + t2 * t2) * ROT_WEIGHT, math.sqrt(
        w0 * w0 + w1 * w1 + w2 * w2
    )


def _homogeneous(M: pin.SE3) -> np.ndarray:
    return np.array(M.homogeneous)


def fk_batch(robot_model: pin.Model, tcp_frame: int, q: npt.ArrayLike) -> np.ndarray:
    """Tcp poses for many full joint vectors, as homogeneous matrices (vectorised numpy).

    Args:
        robot_model: A pinocchio model of revolute-z / prismatic-z joints.
        tcp_frame: Frame id of the tcp.
        q: Joint positions, model order.  # (N, nq)

    Returns:
        Tcp poses in the world.  # (N, 4, 4)
    """
    model = robot_model
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    N = Q.shape[0]
    frames: list[np.ndarray] = [np.broadcast_to(np.eye(4), (N, 4, 4))]
    for j in range(1, model.njoints):
        T = frames[model.parents[j]] @ _homogeneous(model.jointPlacements[j])
        x = Q[:, model.idx_qs[j]]
        M = np.zeros((N, 4, 4))
        M[:, 3, 3] = 1.0
        if model.joints[j].shortname() == "JointModelRZ":
            c, s = np.cos(x), np.sin(x)
            M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1], M[:, 2, 2] = c, -s, s, c, 1.0
        else:  # JointModelPZ
            M[:, 0, 0] = M[:, 1, 1] = M[:, 2, 2] = 1.0
            M[:, 2, 3] = x
        frames.append(T @ M)
    f = model.frames[tcp_frame]
    return frames[f.parentJoint] @ _homogeneous(f.placement)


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
        self.lower = arm.arm_lower + np.asarray(margin, dtype=float)  # (n,)
        self.upper = arm.arm_upper - np.asarray(margin, dtype=float)  # (n,)
        self.q_tool = np.array(arm.q_open if q_tool is None else q_tool, dtype=float)
        self._model = arm.robot.model
        self._data = self._model.createData()
        self._fid = arm.robot.tcp_frame
        self._scaled_model(arm, scale_lengths)
        a = arm.arm
        contiguous = a.size > 0 and bool(np.all(np.diff(a) == 1))
        # a slice (a view, no copy) when the arm joints come first, as they do before a tool
        self._cols: slice | np.ndarray = slice(int(a[0]), int(a[-1]) + 1) if contiguous else a
        self._all_cols = contiguous and int(a[0]) == 0 and a.size == self._model.nv
        # no tool joints: the arm vector is the full joint vector, passed to pinocchio as is
        self._direct = self._all_cols and self._model.nq == a.size
        self._tool_cols = not self._direct
        self._qt = self.q_tool * self._q_scale  # (nq,) work vector, the full pose's model units
        self._lower_l, self._upper_l = self.lower.tolist(), self.upper.tolist()
        # one range for all joints (as on the IMPROV arms): the limit test is a min and a max
        uniform = len(set(self._lower_l)) == 1 and len(set(self._upper_l)) == 1
        self._uniform = (self._lower_l[0], self._upper_l[0]) if uniform else None
        self._held_masks: dict[int, tuple[np.ndarray, np.ndarray, tuple[int, ...]]] = {}
        w = np.array([1.0, 1.0, 1.0, ROT_WEIGHT, ROT_WEIGHT, ROT_WEIGHT])  # (6,)
        self._wrow = None if self._len_scale != 1.0 else w  # the weights the model lacks
        self._lin = _Lin(arm.n)  # the accepted point's normal equations
        # Jlog6(e) e = e: with 6 or more arm joints (J of full row rank) the Gauss-Newton
        # step of J_local is that of Jlog6 J_local; below 6 the least-squares metrics differ
        self._jlog = arm.n < 6
        # the common case, in a loop of its own: full pose, scaled model, LOCAL J
        self._plain = not (self.free_axis or self._jlog or self._wrow is not None)
        L, cs = self._lin, self._cost_scale
        # what every _solve_pose unpacks, in one tuple (a fifth of a microsecond less a solve)
        self._pose_state = (
            (self._kin_model, self._kin_data, self._fid, self._lower_l, self._upper_l),
            (self._qt, self._cols, self._direct, None if self._all_cols else self._cols),
            (L, L.GJ, L.Ge, L.Gt, L.G, L.H, L.diag),
            (cs, _STALL_COST * cs, 1e-9 * cs, self._stall_iter),
        )

    def _scaled_model(self, arm: ArmModel, scale: bool) -> None:
        """The model the full-pose loop runs on: every length divided by ``w``.

        Its residual ``log6(M_d⁻¹ M)`` is then ``W e / w`` (log6's linear part scales with the
        lengths, its angular part does not) and its Jacobian ``W J / w``: the LM step is the
        weighted one (the damping's constant and the thresholds on ``½|e|²`` divided by
        ``w²``) without weighting each linearisation. A prismatic arm joint would change the
        step's metric: such an arm (and the tool-axis residual) keeps the weighted form.
        """
        model = self._model
        kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]  # model order
        prismatic = np.array([k == "JointModelPZ" for k in kinds])  # (nq,) one DOF each
        if not scale or self.free_axis or prismatic[arm.arm].any():
            self._kin_model, self._kin_data = model, self._data
            self._len_scale, self._q_scale = 1.0, np.ones(model.nq)
        else:
            s = 1.0 / ROT_WEIGHT
            scaled = pin.Model(model)
            for i in range(scaled.njoints):
                P = scaled.jointPlacements[i]
                scaled.jointPlacements[i] = pin.SE3(P.rotation, P.translation * s)
            for i in range(len(scaled.frames)):
                f = scaled.frames[i]
                f.placement = pin.SE3(f.placement.rotation, f.placement.translation * s)
                scaled.frames[i] = f
            self._kin_model, self._kin_data = scaled, scaled.createData()
            self._len_scale, self._q_scale = s, np.where(prismatic, s, 1.0)  # (a tool's slide)
        self._cost_scale = self._len_scale**2  # ½|e|² in the loop's units per weighted one
        self._tool_scaled = bool((self._q_scale != 1.0).any())

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return self.arm.n

    def tcp(self, q_arm: npt.ArrayLike, q_tool: npt.ArrayLike | None = None) -> SE3:
        """Tcp pose at arm positions ``q_arm`` [rad] (tool at ``q_tool``, default the solver's)."""
        q = np.array(self.q_tool if q_tool is None else q_tool, dtype=float)
        q[self.arm.arm] = np.asarray(q_arm, dtype=float)
        return self.arm.robot.tcp_pose(q, self._data)

    def _residual_axis(self, q: np.ndarray) -> tuple[float, np.ndarray, float]:
        """Place the tcp at ``q``: ``(½ eᵀW²e, W e, θ)``. The tool-axis residual in tcp axes,
        ``[Rᵀ(p − p_d); −w θ (e_z × z_d')/|e_z × z_d'|; 0]`` with ``z_d' = Rᵀ z_d`` (its z
        component is 0) and ``θ`` the angle between the tcp z axis and ``z_d``.  # (6,)"""
        m, d = self._model, self._data
        _fk(m, d, q)
        (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2), _ = _place(
            m, d, self._fid
        ).homogeneous.tolist()
        d0, d1, d2 = p0 - self._p_d[0], p1 - self._p_d[1], p2 - self._p_d[2]
        z0, z1, z2 = self._z_d
        y0 = r00 * z0 + r10 * z1 + r20 * z2  # z_d in tcp axes
        y1 = r01 * z0 + r11 * z1 + r21 * z2
        y2 = r02 * z0 + r12 * z1 + r22 * z2
        s = math.sqrt(y0 * y0 + y1 * y1)  # |e_z × z_d'|
        ang = math.atan2(s, y2)
        if s > 1e-12:
            k = -ROT_WEIGHT * ang / s
            e3, e4 = -y1 * k, y0 * k
        else:  # aligned (0) or opposite (π: any axis normal to z will do)
            e3, e4 = (0.0, 0.0) if y2 > 0 else (-ROT_WEIGHT * np.pi, 0.0)
        e0 = r00 * d0 + r10 * d1 + r20 * d2
        e1 = r01 * d0 + r11 * d1 + r21 * d2
        e2 = r02 * d0 + r12 * d1 + r22 * d2
        cost = 0.5 * (e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4)
        return cost, np.array((e0, e1, e2, e3, e4, 0.0)), ang

    def _linearise_axis(self, L: _Lin, e: np.ndarray) -> None:
        """The normal equations into ``L`` at the configuration just placed (by
        :meth:`_residual_axis`, whose residual is ``e``): the LOCAL Jacobian whose angular z
        row (rotation about the tool axis) is dropped."""
        m, d = self._model, self._data
        _joint_jacobians(m, d)  # (the placement of the residual: no second kinematics pass)
        GJ = L.GJ
        GJ[:] = _frame_jacobian(m, d, self._fid, _LOCAL)[:, self._cols]
        GJ[5] = 0.0
        GJ[3:5] *= ROT_WEIGHT
        L.Ge[:] = e
        _dot(L.Gt, L.G, out=L.H)

    def _errors(self, e: np.ndarray, aux: object) -> tuple[float, float]:
        """Position [m] and rotation [rad] errors of the residual ``e`` (in the loop's units)
        and ``aux``: the pose error (full pose) or the tool-axis angle."""
        if self._wrow is None and not self.free_axis:  # the scaled model
            return _scaled_errors(e, aux)  # type: ignore[arg-type]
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
        Md, q = self._begin(target, q0, q_tool)
        if self._plain:
            return self._solve_pose(Md, q, max_iter, position_tol, rotation_tol)
        free_axis, jlog = self.free_axis, self._jlog
        m, d, fid, wrow = self._kin_model, self._kin_data, self._fid, self._wrow
        lo_l, hi_l, cols, direct = self._lower_l, self._upper_l, self._cols, self._direct
        jcols = None if self._all_cols else cols
        qt = self._qt  # the full joint vector, the model's units  # (nq,)
        L = self._lin
        GtJ, Ge, Gt, G, H, diag = L.GtJ, L.Ge, L.Gt, L.G, L.H, L.diag
        # below this cost both tolerances may hold: only then are the errors computed
        cs = self._cost_scale
        near = 0.5 * (position_tol * position_tol + (ROT_WEIGHT * rotation_tol) ** 2) * 4.0 * cs
        stall_cost, lam0 = _STALL_COST * cs, 1e-9 * cs
        mu, lam_in, cost = 1.0, 0.0, math.inf  # lam_in: the damping now on A's diagonal
        limit = self.max_iter if max_iter is None else max_iter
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
                cost2, e2, aux2 = self._residual_axis(qt)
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
                    self._linearise_axis(L, e)
                else:  # J' = J_local, or Jlog6 J_local for an arm of fewer than 6 joints
                    J = _frame_jacobian(m, d, fid, _LOCAL)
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
            q = self._next_trial(L, qa, lam, lo_l, hi_l)
        pos, ang = self._errors(e, aux)
        ok = pos <= position_tol and ang <= rotation_tol
        return IKResult(qa, ok, pos, ang, it)

    def _solve_pose(
        self,
        Md: pin.SE3,
        q: np.ndarray,
        max_iter: int | None,
        position_tol: float,
        rotation_tol: float,
    ) -> IKResult:
        """:meth:`solve`'s loop for ``_plain`` (full pose, scaled model, >= 6 arm joints): the
        general loop's steps bit for bit, without its other cases' branches (1.06-1.10x; both
        loops are tested against the reference). ``Md``: target in model units; ``q`` (n,)."""
        (m, d, fid, lo_l, hi_l), (qt, cols, direct, jcols), lin, tune = self._pose_state
        L, GJ, Ge, Gt, G, H, diag = lin
        cs, stall_cost, lam0, stall_iter = tune
        near = 0.5 * (position_tol * position_tol + (ROT_WEIGHT * rotation_tol) ** 2) * 4.0 * cs
        mu, cost = 1.0, math.inf
        limit = self.max_iter if max_iter is None else max_iter
        it, lam = 0, 0.0  # lam: the damping now on A's diagonal
        qa, e, aux = q, q, None  # the accepted point, its residual and pose error
        while True:
            if direct:
                _joint_jacobians(m, d, q)
            else:
                qt[cols] = q
                _joint_jacobians(m, d, qt)
            aux2 = Md.actInv(_place(m, d, fid))  # M_d⁻¹ M
            e2 = _log6(aux2).vector
            cost2 = 0.5 * float(e2.dot(e2))  # (a Python float: cheaper arithmetic below)
            if cost2 < cost:  # accepted: converged, given up, or its normal equations formed
                cost, qa, e, aux = cost2, q, e2, aux2
                if it:
                    mu *= 0.3
                    if mu < 1e-3:
                        mu = 1e-3
                if it >= limit:
                    break
                if cost < near:
                    pos, ang = _scaled_errors(e, aux)
                    if pos <= position_tol and ang <= rotation_tol:
                        return IKResult(qa, True, pos, ang, it)
                if it >= stall_iter and cost > stall_cost:
                    break
                it += 1
                lam = mu * cost + lam0
                J = _frame_jacobian(m, d, fid, _LOCAL)
                GJ[:] = J if jcols is None else J[:, jcols]
                Ge[:] = e
                _dot(Gt, G, out=H)  # H = GᵀG, G = [J | e]: A, b and eᵀe at once
                diag += lam
            else:  # rejected: the accepted point's normal equations with more damping
                mu *= 6.0
                if mu > 1e6 or it >= limit:
                    break
                if it >= stall_iter and cost > stall_cost:
                    break
                it += 1
                lam2 = mu * cost + lam0
                diag += lam2 - lam
                lam = lam2
            q = self._next_trial(L, qa, lam, lo_l, hi_l)
        pos, ang = _scaled_errors(e, aux)
        return IKResult(qa, pos <= position_tol and ang <= rotation_tol, pos, ang, it)

    def _next_trial(
        self, L: _Lin, qa: np.ndarray, lam: float, lo_l: list[float], hi_l: list[float]
    ) -> np.ndarray:
        """Both loops' next trial from the accepted ``qa`` (n,): the damped normal equations
        ``L.A dq = L.b`` solved (``dq``'s buffer is new each call, so it holds the trial), and
        held at the limits ``lo_l`` / ``hi_l`` where it leaves one or the solve fails."""
        _, dq, info = _dposv(L.A, L.b)
        q = _subtract(qa, dq, out=dq)
        if info != 0:
            return self._held_step(L, qa, q, lam)
        ql = q.tolist()  # finite: the factorisation succeeded
        lim = self._uniform
        if lim is not None:
            if min(ql) < lim[0] or max(ql) > lim[1]:  # a limit left
                return self._held_fast(L, qa, ql)
            return q
        # equal lengths: zip's strict keyword alone costs a twentieth of a step
        for x, lo, hi in zip(ql, lo_l, hi_l):  # noqa: B905
            if x < lo or x > hi:  # a limit left
                return self._held_fast(L, qa, ql)
        return q

    def _begin(
        self, target: SE3, q0: npt.ArrayLike, q_tool: npt.ArrayLike | None
    ) -> tuple[pin.SE3, np.ndarray]:
        """The start of a solve: the target in the kinematic model's units, the tool joints
        set in the joint buffer, and ``q0`` clipped into the limits.  # (n,)"""
        R, p = target.rotation, target.translation
        if self.free_axis:
            self._p_d = p.tolist()
            self._z_d = R[:, 2].tolist()
        if self._tool_cols:
            tool = self.q_tool if q_tool is None else q_tool
            if self._tool_scaled:
                tool = np.multiply(tool, self._q_scale)
            self._qt[:] = tool
        q = np.maximum(q0, self.lower)  # (a new float array whatever q0 is)
        return pin.SE3(R, p * self._len_scale), np.minimum(q, self.upper, out=q)

    def _held_step(self, L: _Lin, qa: np.ndarray, step: np.ndarray, lam: float) -> np.ndarray:
        """Re-solve with the joints that would leave their range held at the limit.

        From the damped normal equations in ``L`` (damping ``lam`` on their diagonal): the
        free joints' block, their right-hand side plus the coupling to the held joints' move;
        the held rows and columns are replaced by the identity (their solved move is 0).
        """
        lo, hi = self.lower, self.upper
        held = np.minimum(np.maximum(step, lo), hi)
        free = held == step  # (n,) the joints the step keeps inside their range
        h = held - qa  # (n,) the held joints' move
        h[free] = 0.0
        A = L.A * np.multiply.outer(free, free)  # (n, n)
        A.ravel()[:: self.n + 1] += ~free
        rhs = (L.b + L.A @ h) * free  # (n,)
        _, dq, info = lapack.dposv(A, rhs)
        if info != 0:
            dq = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return np.minimum(np.maximum(qa - dq + h, lo), hi)

    def _held_fast(self, L: _Lin, qa: np.ndarray, step: list[float]) -> np.ndarray:
        """:meth:`_held_step` for a finite ``step`` (the factorisation succeeded), bit for bit:
        the held joints and their moves found on Python floats, the mask of the free joints'
        block looked up per set of held joints (the same products, the held diagonal 1)."""
        lo_l, hi_l = self._lower_l, self._upper_l
        hl = [0.0] * len(step)  # the held joints' move, 0 for the free ones
        key = 0
        for i, (x, a) in enumerate(zip(step, qa.tolist())):  # noqa: B905
            if x < lo_l[i]:
                hl[i], key = lo_l[i] - a, key | 1 << i
            elif x > hi_l[i]:
                hl[i], key = hi_l[i] - a, key | 1 << i
        masks = self._held_masks.get(key)
        if masks is None:
            free = np.array([0.0 if key >> i & 1 else 1.0 for i in range(len(step))])
            held = tuple(i for i in range(len(step)) if key >> i & 1)
            masks = self._held_masks[key] = (np.multiply.outer(free, free), free, held)
        mask, free, held = masks
        A = L.A * mask  # (n, n)
        for j in held:
            A[j, j] = 1.0
        h = np.array(hl)  # (n,)
        rhs = (L.b + L.A @ h) * free  # (n,)
        _, dq, info = _dposv(A, rhs)
        if info != 0:
            dq = np.linalg.lstsq(A, rhs, rcond=None)[0]
        q = qa - dq
        q += h
        np.maximum(q, self.lower, out=q)
        return np.minimum(q, self.upper, out=q)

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
        for q0 in np.atleast_2d(np.asarray(starts, dtype=float)):
            res = self.solve(target, q0, q_tool, None, position_tol, rotation_tol)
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


class SeedTable:
    """Forward-kinematics samples of an arm, searchable by tcp pose.

    Args:
        ik: The solver whose arm (limits, tool values) is sampled.
        size: Number of uniform random samples within the limits.
        seed: Random seed.
    """

    def __init__(self, ik: PoseIK, size: int, seed: int) -> None:
        self.free_axis = ik.free_axis
        rng = np.random.default_rng(seed)
        qa = rng.uniform(ik.lower, ik.upper, size=(size, ik.n))  # (size, n)
        Q = np.repeat(ik.q_tool[None, :], size, axis=0)
        Q[:, ik.arm.arm] = qa
        T = fk_batch(ik.arm.robot.model, ik.arm.robot.tcp_frame, Q)
        self.q = qa
        self._tree = NearestTree(self._features(T[:, :3, :3], T[:, :3, 3]))
        self._feat = self._tree.point  # the query's features are written here
        self._feat_p, self._feat_r = self._feat[:3], self._feat[3:]  # (views made once)
        self._feat_R = None if self.free_axis else self._feat_r.reshape(3, 3)  # (3, 3) view

    def _features(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        if self.free_axis:
            return np.hstack([p, ROT_WEIGHT * R[..., :, 2]])
        return np.hstack([p, ROT_WEIGHT * R.reshape(-1, 9)])

    def nearest(self, target: SE3, k: int) -> np.ndarray:
        """Arm positions of the ``k`` samples nearest to ``target``, nearest first.  # (k, n)"""
        self._feat_p[:] = target.translation
        if self._feat_R is None:
            np.multiply(target.rotation[:, 2], ROT_WEIGHT, out=self._feat_r)
        else:
            np.multiply(target.rotation, ROT_WEIGHT, out=self._feat_R)
        if k == 1:
            i = self._tree.nearest()
            return self.q[i : i + 1]
        return self.q[self._tree.nearest_k(k)]

    def __len__(self) -> int:
        return len(self.q)

    def __repr__(self) -> str:
        return f"SeedTable(samples={len(self.q)}, free_axis={self.free_axis})"
