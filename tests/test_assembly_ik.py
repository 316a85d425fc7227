"""The one IK core (flexauto/assembly/ik.py): every solution checked by forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import lapack

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.ik import (
    POSITION_TOL,
    ROT_WEIGHT,
    ROTATION_TOL,
    PoseIK,
    SeedTable,
    fk_batch,
)
from flexauto.geometry import SE3

SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.from_assembly(Assembly.from_string(SEQ))


@pytest.fixture(scope="module")
def solver(arm: ArmModel) -> tuple[PoseIK, SeedTable]:
    ik = PoseIK(arm, max_iter=80)
    return ik, SeedTable(ik, 4096, seed=3)


def _rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0)))


def test_fk_batch_equals_pinocchio(arm: ArmModel) -> None:
    rng = np.random.default_rng(0)
    Q = arm.full_path(rng.uniform(arm.arm_lower, arm.arm_upper, size=(20, arm.n)))
    T = fk_batch(arm.robot.model, arm.robot.tcp_frame, Q)
    for k in range(len(Q)):
        np.testing.assert_allclose(T[k], arm.robot.tcp_pose(Q[k]).as_matrix(), atol=1e-12)


def test_random_reachable_poses_are_solved_and_verified_by_fk(arm, solver) -> None:
    ik, table = solver
    rng = np.random.default_rng(7)
    qs = rng.uniform(arm.arm_lower, arm.arm_upper, size=(60, arm.n))
    ok = 0
    for q in qs:
        target = arm.tcp_pose(q)
        res = ik.solve_from(target, table.nearest(target, 16))
        pose = arm.tcp_pose(res.q)  # independent check: the arm model's FK
        pos = float(np.linalg.norm(pose.translation - target.translation))
        ang = _rotation_error(pose.rotation, target.rotation)
        if res.success:
            ok += 1
            assert pos <= POSITION_TOL and ang <= ROTATION_TOL
            assert res.position_error == pytest.approx(pos, abs=1e-9)
            assert res.rotation_error == pytest.approx(ang, abs=1e-6)
        assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)
    assert ok >= 59  # >= 98 % (the benchmark's 200 IMPROV targets: 100 %)


_away = st.floats(0.3, 1.5)  # keeps shoulder, elbow and wrist clear of their singularities


@settings(max_examples=25, deadline=None)
@given(st.tuples(st.floats(-2.0, 2.0), _away, _away, st.floats(-2.0, 2.0), _away,
                 st.floats(-2.0, 2.0)))  # fmt: skip
def test_a_near_start_converges_to_tight_tolerances(q_list: tuple[float, ...]) -> None:
    """Away from singularities LM converges quadratically: 1e-8 m and rad within 100 steps
    (about the floor of the residual's rounding; at a singular wrist convergence is only
    linear and may stop near 1e-7)."""
    arm = ArmModel.from_assembly(Assembly.from_string(SEQ))
    ik = PoseIK(arm, max_iter=100, give_up=False)
    q = np.array(q_list)
    target = arm.tcp_pose(q)
    res = ik.solve(target, q + 0.05, position_tol=1e-8, rotation_tol=1e-8)
    pose = arm.tcp_pose(res.q)
    assert res.success
    assert np.linalg.norm(pose.translation - target.translation) <= 1e-8
    assert _rotation_error(pose.rotation, target.rotation) <= 1e-7  # arccos' own resolution


def test_free_axis_constrains_position_and_tool_axis_only(arm) -> None:
    ik = PoseIK(arm, free_axis=True, max_iter=80)
    table = SeedTable(ik, 2048, seed=1)
    q = np.array([0.3, 1.0, 0.8, -0.4, 1.2, 0.3])
    T = arm.tcp_pose(q)
    spun = SE3(T.rotation @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
               T.translation)  # fmt: skip
    res = ik.solve_from(spun, table.nearest(spun, 8))
    pose = arm.tcp_pose(res.q)
    assert res.success
    assert np.linalg.norm(pose.translation - T.translation) <= POSITION_TOL
    z_err = np.arccos(np.clip(pose.rotation[:, 2] @ T.rotation[:, 2], -1.0, 1.0))
    assert z_err <= ROTATION_TOL


def test_limits_and_margin_hold_even_when_the_target_needs_more(arm) -> None:
    ik = PoseIK(arm, max_iter=60, margin=0.3)
    q = arm.arm_upper - 0.05  # reachable only beyond the margin
    res = ik.solve(arm.tcp_pose(q), np.zeros(arm.n))
    assert np.all(res.q >= arm.arm_lower + 0.3 - 1e-12)
    assert np.all(res.q <= arm.arm_upper - 0.3 + 1e-12)


def test_unreachable_target_fails_with_its_error(arm, solver) -> None:
    ik, table = solver
    far = SE3.from_translation([5.0, 0.0, 0.5])
    res = ik.solve_from(far, table.nearest(far, 4))
    assert not res.success and res.position_error > 3.0


def test_solve_from_needs_a_start(solver) -> None:
    ik, _ = solver
    with pytest.raises(ValueError, match="at least one start"):
        ik.solve_from(SE3.identity(), np.zeros((0, 6)))


def test_seed_table_returns_nearest_first(arm, solver) -> None:
    ik, table = solver
    q = table.q[17]
    target = ik.tcp(q)
    near = table.nearest(target, 3)
    np.testing.assert_array_equal(near[0], q)
    np.testing.assert_array_equal(table.nearest(target, 1)[0], q)
    assert len(table) == 4096 and "4096" in repr(table)


def test_tcp_pose_fast_path_equals_pinocchio_with_arrays_of_its_own(arm) -> None:
    import pinocchio as pin

    robot = arm.robot
    data = robot.model.createData()
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = arm.full(rng.uniform(arm.arm_lower, arm.arm_upper))
        pin.framesForwardKinematics(robot.model, data, q)
        want = data.oMf[robot.tcp_frame].homogeneous
        for T in (robot.tcp_pose(q), robot.tcp_pose(q, robot.data())):
            np.testing.assert_array_equal(T.as_matrix(), want)
            assert T.rotation.shape == (3, 3) and T.translation.shape == (3,)
    a, b = robot.tcp_pose(np.zeros(robot.model.nq)), robot.tcp_pose(np.ones(robot.model.nq))
    assert not np.shares_memory(a.rotation, b.rotation)  # no shared scratch arrays
    assert not np.array_equal(a.translation, b.translation)


def _reference_lm(arm: ArmModel, target: SE3, q0: np.ndarray, tool: np.ndarray, max_iter: int = 80):
    """The LM of flexauto/assembly/ik.py written plainly (no buffers, no fused products):
    residual ``W log6(M_d⁻¹ M)``, Jacobian ``W J_local`` (``W Jlog6 J_local`` for fewer than 6
    arm joints: ``Jlog6(e) e = e`` makes the Gauss-Newton steps of the two equal for a J of
    full row rank, see test_jlog6_leaves_the_gauss_newton_step_unchanged), damping
    ``μ ½|e|² + 1e-9`` (μ × 0.3 on an accepted step, × 6 on a rejected one, give up beyond
    1e6), joints that would leave their range held at the limit while the others are
    re-solved, and a start abandoned when still above 1e-6 after 8 steps. Returns (q,
    success, steps, held steps)."""
    import pinocchio as pin

    model, fid = arm.robot.model, arm.robot.tcp_frame
    data = model.createData()
    W = np.diag([1.0, 1.0, 1.0, ROT_WEIGHT, ROT_WEIGHT, ROT_WEIGHT])
    Md_inv = pin.SE3(target.rotation, target.translation).inverse()
    lo, hi = arm.arm_lower, arm.arm_upper

    def residual(qa: np.ndarray):
        q = tool.copy()
        q[arm.arm] = qa
        pin.framesForwardKinematics(model, data, q)
        dM = Md_inv * data.oMf[fid]
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, arm.arm]
        e = W @ pin.log6(dM).vector
        Jp = pin.Jlog6(dM) @ J if arm.n < 6 else J
        return e, W @ Jp, 0.5 * float(e @ e), dM

    def converged(e: np.ndarray, dM) -> bool:
        pos = float(np.linalg.norm(dM.translation))
        return pos <= POSITION_TOL and float(np.linalg.norm(e[3:])) / ROT_WEIGHT <= ROTATION_TOL

    qa = np.clip(q0, lo, hi)
    e, J, cost, dM = residual(qa)
    mu, held_steps = 1.0, 0
    for it in range(max_iter + 1):
        if converged(e, dM):
            return qa, True, it, held_steps
        if it == max_iter or (it >= 8 and cost > 1e-6):
            break
        lam = mu * cost + 1e-9
        step = qa - np.linalg.solve(J.T @ J + lam * np.eye(arm.n), J.T @ e)
        out = (step < lo) | (step > hi)
        if out.any():
            held_steps += 1
            move = np.clip(step, lo, hi) - qa
            Jf = J[:, ~out]
            rhs = Jf.T @ (e + J[:, out] @ move[out])
            step = qa + move
            step[~out] = qa[~out] - np.linalg.solve(Jf.T @ Jf + lam * np.eye(len(rhs)), rhs)
            step = np.clip(step, lo, hi)
        e2, J2, cost2, dM2 = residual(step)
        if cost2 < cost:
            qa, e, J, cost, dM = step, e2, J2, cost2, dM2
            mu = max(mu * 0.3, 1e-3)
        else:
            mu *= 6.0
            if mu > 1e6:
                break
    return qa, converged(e, dM), it, held_steps


@pytest.mark.parametrize(
    ("sequence", "press", "scaled"),
    [
        (SEQ, 0.0, True),
        (SEQ, 30.0, True),
        (SEQ, 0.0, False),
        ("improv:1,21,14,22,6,23,15,101", 0.0, True),
    ],
)
def test_tuned_loop_takes_the_steps_of_the_plain_reference(
    sequence: str, press: float, scaled: bool, improv
) -> None:
    """The tuned loops (fused normal equations, preallocated buffers, held joints from H, the
    arm vector passed to pinocchio as is when there is no tool joint) against the plain
    reference above: the same steps, so the same success and solution (and step count).
    The pen pressed by 30 N slides its tool joint 2 cm: tool values in the loop's model units.
    ``scaled``: the common case's own loop (``PoseIK._solve_pose``); off, the general loop
    with the weights applied each iteration."""
    if sequence.startswith("improv:"):
        arm = ArmModel.from_assembly(Assembly.from_string(sequence[7:], improv))
    else:
        arm = ArmModel.from_assembly(Assembly.from_string(sequence))
    tool = arm.tool_q(False, press)
    assert press == 0.0 or np.abs(tool).max() > 0.01
    ik = PoseIK(arm, max_iter=80, q_tool=tool, scale_lengths=scaled)
    assert ik._plain == scaled  # the loop under test
    table = SeedTable(ik, 2048, seed=5)
    rng = np.random.default_rng(8)
    held = successes = 0
    for q in rng.uniform(arm.arm_lower, arm.arm_upper, size=(30, arm.n)):
        target = ik.tcp(q)
        for start in table.nearest(target, 2):  # the nearest sample and the next one
            res = ik.solve(target, start)
            q_ref, ok_ref, steps_ref, held_ref = _reference_lm(arm, target, start, tool)
            assert res.success == ok_ref
            np.testing.assert_allclose(res.q, q_ref, rtol=0, atol=1e-9)
            if ok_ref:  # (a start stuck at a limit stops when μ passes 1e6: how many
                # rejected steps that takes hangs on rounding of costs equal to 1e-16)
                assert res.iterations == steps_ref
            held += held_ref
            successes += ok_ref
    assert held > 0  # the held-joint re-solve was exercised
    assert successes >= 20  # of 60 single starts (35 and 40 today)


@pytest.mark.parametrize("press", [0.0, 30.0])
def test_scaled_model_and_weighted_form_take_the_same_steps(arm: ArmModel, press: float) -> None:
    """The full-pose loop on the length-scaled model copy (the default) and on the model
    itself with the weights applied each iteration (an arm with a prismatic arm joint):
    the same successes, step counts and solutions; the tool slide pressed or not."""
    tool = arm.tool_q(False, press)
    scaled = PoseIK(arm, max_iter=80, q_tool=tool)
    weighted = PoseIK(arm, max_iter=80, q_tool=tool, scale_lengths=False)
    table = SeedTable(scaled, 2048, seed=9)
    rng = np.random.default_rng(10)
    for q in rng.uniform(arm.arm_lower, arm.arm_upper, size=(30, arm.n)):
        target = scaled.tcp(q)
        start = table.nearest(target, 1)[0]
        a, b = scaled.solve(target, start), weighted.solve(target, start)
        assert a.success == b.success
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
        if a.success:
            assert a.iterations == b.iterations
            assert a.position_error == pytest.approx(b.position_error, abs=1e-12)
            assert a.rotation_error == pytest.approx(b.rotation_error, abs=1e-9)


def test_seed_look_up_equals_scipy_ckdtree(arm, solver) -> None:
    """The table's pykdtree look-up (one thread) gives cKDTree's neighbours, in its order."""
    from scipy.spatial import cKDTree

    from flexauto.assembly.kdtree import NearestTree

    ik, table = solver
    feats = table._tree.data
    ref = cKDTree(feats)
    rng = np.random.default_rng(12)
    for q in rng.uniform(arm.arm_lower, arm.arm_upper, size=(50, arm.n)):
        T = ik.tcp(q)
        f = np.concatenate([T.translation, ROT_WEIGHT * T.rotation.ravel()])
        want1 = ref.query(f)[1]
        want16 = ref.query(f, k=16)[1]
        np.testing.assert_array_equal(table.nearest(T, 1)[0], table.q[want1])
        np.testing.assert_array_equal(table.nearest(T, 16), table.q[want16])
    tree = NearestTree(feats[:5])
    tree.point[:] = feats[3]
    assert tree.nearest() == 3 and len(tree) == 5 and "samples=5" in repr(tree)
    np.testing.assert_array_equal(np.sort(tree.nearest_k(9)), np.arange(5))  # k capped at N


def test_jlog6_leaves_the_gauss_newton_step_unchanged(arm: ArmModel) -> None:
    """Why the loop drops Jlog6 for 6 or more joints: ``Jlog6(e) e = e`` (``ad(e) e = 0``),
    so ``(Jlog6 J)⁺ e = J⁺ Jlog6⁻¹ e = J⁺ e`` for a J of full row rank, weighted or not; the
    damped steps differ only by O(λ)."""
    import pinocchio as pin

    model, fid = arm.robot.model, arm.robot.tcp_frame
    data = model.createData()
    rng = np.random.default_rng(11)
    W = np.diag([1.0, 1.0, 1.0, ROT_WEIGHT, ROT_WEIGHT, ROT_WEIGHT])
    for _ in range(20):
        q = arm.full(rng.uniform(arm.arm_lower, arm.arm_upper))
        T = arm.robot.tcp_pose(q)
        target = pin.SE3(T.rotation, T.translation)
        q2 = q.copy()
        q2[arm.arm] += rng.normal(0.0, 0.3, arm.n)
        pin.framesForwardKinematics(model, data, q2)
        dM = target.actInv(data.oMf[fid])
        e = pin.log6(dM).vector
        Jl = pin.Jlog6(dM)
        np.testing.assert_allclose(Jl @ e, e, atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q2, fid, pin.LOCAL)[:, arm.arm]
        exact = np.linalg.solve(W @ Jl @ J, W @ e)
        plain = np.linalg.solve(W @ J, W @ e)
        np.testing.assert_allclose(plain, exact, atol=1e-9 * (1 + np.abs(exact).max()))


@pytest.mark.parametrize("uniform", [True, False])
def test_held_fast_equals_the_masked_re_solve_bit_for_bit(uniform: bool) -> None:
    """JointRange.held_fast (held joints found on Python floats, the free block's mask looked
    up per set of held joints) returns the masked re-solve of held_step bit for bit, for 1 to
    4 held joints, one range for all joints or one each; next_trial holds exactly the trials
    that leave a range."""
    from flexauto.assembly.ik_step import JointRange, Linearisation

    rng = np.random.default_rng(21)
    n = 6
    lo = np.full(n, -2.9) if uniform else rng.uniform(-3.0, -1.0, n)
    hi = np.full(n, 2.9) if uniform else rng.uniform(1.0, 3.0, n)
    jr = JointRange(lo, hi)
    assert (jr._uniform is not None) == uniform
    L = Linearisation(n)
    held_seen, passed = set(), 0
    for _ in range(300):
        L.G[:] = rng.normal(0.0, 1.0, (6, n + 1))
        np.dot(L.Gt, L.G, out=L.H)
        L.diag += 10.0 ** rng.uniform(-6, 0)
        qa = rng.uniform(lo, hi)
        step = qa + rng.normal(0.0, 1.5, n)
        out = (step < lo) | (step > hi)
        if out.any():
            fast, ref = jr.held_fast(L, qa, step.tolist()), jr.held_step(L, qa, step)
            assert fast.tobytes() == ref.tobytes()
            assert np.all(fast >= lo) and np.all(fast <= hi)
            held_seen.add(int(out.sum()))
        _, dq, _ = lapack.dposv(L.A, L.b)
        trial = qa - dq
        got = jr.next_trial(L, qa)
        if ((trial < lo) | (trial > hi)).any():
            assert got.tobytes() == jr.held_step(L, qa, trial).tobytes()
        else:
            assert got.tobytes() == trial.tobytes()
            passed += 1
    assert {1, 2, 3, 4} <= held_seen and passed > 0


@pytest.mark.parametrize("free_axis", [False, True])
def test_a_pickled_solver_takes_the_same_steps(arm: ArmModel, free_axis: bool) -> None:
    """A PoseIK sent through pickle (a worker process) solves bit for bit as the original:
    its normal-equation buffers are views of one another, rebuilt on unpickling (copied
    apart, the loop would form H from a stale Gᵀ: no start gave the same solution)."""
    import pickle

    ik = PoseIK(arm, free_axis=free_axis, max_iter=80)
    copy = pickle.loads(pickle.dumps(ik))
    table = SeedTable(ik, 512, seed=3)
    rng = np.random.default_rng(14)
    solved = 0
    for q in rng.uniform(arm.arm_lower, arm.arm_upper, size=(15, arm.n)):
        target = ik.tcp(q)
        starts = table.nearest(target, 3)
        a, b = ik.solve_from(target, starts), copy.solve_from(target, starts)
        assert a.q.tobytes() == b.q.tobytes()
        assert (a.success, a.iterations) == (b.success, b.iterations)
        solved += a.success
    assert solved >= 8


def test_tool_axis_linearisation_of_a_one_joint_arm() -> None:
    """pinocchio returns a one-column frame Jacobian as a (6,) vector: the tool-axis
    linearisation takes it as (6, 1) (indexing its columns raised IndexError) and forms the
    normal equations ``GᵀG`` of ``G = [W J | W e]`` with the tool-axis row dropped."""
    import pinocchio as pin

    from flexauto.assembly.ik_residual import axis_linearise, axis_residual
    from flexauto.assembly.ik_step import Linearisation

    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    tcp = pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.1]))
    fid = model.addFrame(pin.Frame("tcp", j, 0, tcp, pin.FrameType.OP_FRAME))
    data, L = model.createData(), Linearisation(1)
    _, e, _ = axis_residual(model, data, fid, np.array([0.2]), [0.1, 0.1, 0.1], [0.0, 0.0, 1.0])
    axis_linearise(model, data, fid, slice(0, 1), L, e)
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL).reshape(6, 1)
    G = np.hstack(
        [J * np.array([[1.0], [1.0], [1.0], [ROT_WEIGHT], [ROT_WEIGHT], [0.0]]), e[:, None]]
    )
    np.testing.assert_allclose(L.H, G.T @ G, rtol=0, atol=1e-15)
