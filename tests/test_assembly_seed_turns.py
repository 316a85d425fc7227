"""IK starts turned about the first and last arm joints (flexauto/assembly/seed_turns.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL, PoseIK, SeedTable, fk_batch
from flexauto.assembly.seed_turns import LOOK, TurnedTable, _turn
from flexauto.geometry import SE3, rot_x, rot_z
from flexauto.modules.library import ModuleLibrary

SEQ = "base,pb145,link350,pb145,link350,pb115,pen"
BASE = SE3(rot_z(0.7) @ rot_x(0.4), [0.3, -0.2, 0.5])  # a tilted, moved base


@pytest.fixture(scope="module", params=[None, BASE], ids=["world", "tilted-base"])
def arm(request: pytest.FixtureRequest) -> ArmModel:
    return ArmModel.from_assembly(Assembly.from_string(SEQ), base_pose=request.param)


def _poses(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    return fk_batch(arm.robot.model, arm.robot.tcp_frame, arm.full_path(q))  # (N, 4, 4)


def _turned_table(ik: PoseIK, size: int = 2048, seed: int = 3) -> tuple[SeedTable, TurnedTable]:
    table = SeedTable(ik, size, seed)
    table.nearest_turned(ik.tcp(np.zeros(ik.n)), 1)  # builds the turned table
    turned = table._turned
    assert isinstance(turned, TurnedTable)
    return table, turned


@pytest.fixture(scope="module")
def turned(arm: ArmModel) -> tuple[PoseIK, SeedTable, TurnedTable]:
    ik = PoseIK(arm, max_iter=80)
    return (ik, *_turned_table(ik))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_canonical_features_are_the_same_for_the_whole_turned_family(
    turned: tuple[PoseIK, SeedTable, TurnedTable], seed: int, a: float, b: float
) -> None:
    """Turning the first joint by ``a`` and the last by ``b`` changes the tcp pose but not
    its canonical features; the angles move by ``a`` and ``-b`` (mod 2π)."""
    ik, _, tt = turned
    q = np.random.default_rng(seed).uniform(ik.lower, ik.upper, size=(1, ik.n))
    q2 = q.copy()
    q2[0, 0] += a
    q2[0, -1] += b
    f1, phi1, psi1 = tt.features(_poses(ik.arm, q))
    f2, phi2, psi2 = tt.features(_poses(ik.arm, q2))
    assert np.abs(_poses(ik.arm, q) - _poses(ik.arm, q2)).max() > 1e-3 or abs(a) + abs(b) < 0.1
    np.testing.assert_allclose(f2, f1, atol=1e-9)
    wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    np.testing.assert_allclose(wrap(phi2 - phi1 - a), 0.0, atol=1e-9)
    np.testing.assert_allclose(wrap(psi2 - psi1 + b), 0.0, atol=1e-9)


def test_one_targets_features_equal_the_batch_ones(turned) -> None:
    """The look-up's per-target features (Python floats) are the batch features."""
    ik, table, tt = turned
    assert repr(tt) == "TurnedTable(samples=2048, wrist=True)" and len(tt) == 2048
    q = np.random.default_rng(1).uniform(ik.lower, ik.upper, size=(30, ik.n))
    T = _poses(ik.arm, q)
    feat, _, _ = tt.features(T)
    for k in range(len(T)):
        table.nearest_turned(SE3.from_matrix(T[k]), 1)
        np.testing.assert_allclose(tt._feat, feat[k], atol=1e-12)


def _fits(ik: PoseIK, q: np.ndarray, d0: float, dn: float) -> bool:
    """Whether sample ``q`` (n,) turned by ``d0`` / ``dn`` can have both joints in range."""
    ok = []
    for x, d, lo, hi in (
        (q[0], d0, ik.lower[0], ik.upper[0]),
        (q[-1], dn, ik.lower[-1], ik.upper[-1]),
    ):
        y = x + (d + np.pi) % (2 * np.pi) - np.pi
        ok.append(any(lo <= y + m * 2 * np.pi <= hi for m in (-1, 0, 1)))
    return all(ok)


@pytest.mark.parametrize("k", [1, 5, 16])
def test_starts_are_the_nearest_canonical_samples_turned_onto_the_target(turned, k) -> None:
    """The starts are the nearest samples by canonical features (brute force), each turned
    into the target's family (same features): first the nearest whose turned joints fit their
    ranges among the LOOK nearest, then the others nearest first; the first start of k is the
    one start of k = 1. Where no joint was clipped the start's own tcp pose is as far from the
    target as the canonical forms (the pen lies on the last axis: exact)."""
    ik, table, tt = turned
    feat, phis, psis = tt.features(_poses(ik.arm, table.q))
    rng = np.random.default_rng(2)
    checked = gaps = 0
    for q in rng.uniform(ik.lower, ik.upper, size=(40, ik.n)):
        target = ik.tcp(q)
        starts = table.nearest_turned(target, k)
        np.testing.assert_array_equal(starts[0], table.nearest_turned(target, 1)[0])
        f_t, phi, psi = tt.features(target.as_matrix()[None])
        d = np.linalg.norm(feat - f_t, axis=1)
        near = list(np.argsort(d)[: max(k, LOOK)])
        fits = [_fits(ik, table.q[j], phi[0] - phis[j], psis[j] - psi[0]) for j in near]
        first = next((r for r in range(LOOK) if fits[r]), 0)
        gaps += first > 0
        want = [near[first], *(j for r, j in enumerate(near) if r != first)][:k]
        f_s, _, _ = tt.features(_poses(ik.arm, starts))
        np.testing.assert_allclose(f_s, feat[want], atol=1e-9)
        inside = np.all((starts >= ik.lower) & (starts <= ik.upper), axis=1)
        assert inside[0] == fits[first]
        for start, dist in zip(starts[inside], d[want][inside], strict=True):
            M = ik.tcp(start)
            pose = np.hstack([M.translation, 0.3 * M.rotation.ravel()])
            goal = np.hstack([target.translation, 0.3 * target.rotation.ravel()])
            assert np.linalg.norm(pose - goal) == pytest.approx(dist, abs=1e-9)
            checked += 1
    assert checked >= 30 * k and gaps >= 1  # (some nearest samples do land in a gap)


def test_turned_starts_solve_more_first_tries_than_plain_ones(turned) -> None:
    """Every target is solved (checked by FK) from the turned starts, and the nearest turned
    start alone solves more targets than the nearest plain sample does."""
    ik, table, _ = turned
    rng = np.random.default_rng(5)
    first_turned = first_plain = 0
    for q in rng.uniform(ik.lower, ik.upper, size=(60, ik.n)):
        target = ik.tcp(q)
        res = ik.solve_from(target, table.nearest_turned(target, 16))
        M = ik.tcp(res.q)
        assert res.success
        assert np.linalg.norm(M.translation - target.translation) <= POSITION_TOL
        cos = (np.trace(M.rotation.T @ target.rotation) - 1) / 2
        assert np.arccos(np.clip(cos, -1, 1)) <= ROTATION_TOL * 1.0001
        first_turned += ik.solve(target, table.nearest_turned(target, 1)[0]).success
        first_plain += ik.solve(target, table.nearest(target, 1)[0]).success
    assert first_turned > first_plain + 3


def test_tool_axis_table_turns_too(arm: ArmModel) -> None:
    """With a free tool axis the features hold the tcp z axis; the turned starts solve."""
    ik = PoseIK(arm, free_axis=True, max_iter=80)
    table, tt = _turned_table(ik, 1024)
    assert tt.features(_poses(arm, table.q[:3]))[0].shape == (3, 5)  # r, z, the z axis
    rng = np.random.default_rng(6)
    for q in rng.uniform(ik.lower, ik.upper, size=(20, ik.n)):
        target = ik.tcp(q)
        res = ik.solve_from(target, table.nearest_turned(target, 8))
        M = ik.tcp(res.q)
        assert res.success and np.linalg.norm(M.translation - target.translation) <= 1e-4
        assert M.rotation[:, 2] @ target.rotation[:, 2] >= np.cos(ROTATION_TOL * 1.0001)


def test_a_first_joint_that_is_not_revolute_on_the_world_gives_the_plain_samples(
    tmp_path,
) -> None:
    """A prismatic first joint (the kit of tests/module_dbs.py): no turn about it, the plain
    nearest samples."""
    from tests.module_dbs import primitive_modules, write_db

    lib = ModuleLibrary.from_timor_json(write_db(tmp_path / "modules.json", primitive_modules()))
    arm = ArmModel.from_assembly(Assembly.from_string("plinth,slide,knee,swivel,knee,nib", lib))
    ik = PoseIK(arm)
    assert not TurnedTable.usable(ik)
    table = SeedTable(ik, 256, seed=1)
    target = ik.tcp(0.5 * (ik.lower + ik.upper))
    np.testing.assert_array_equal(table.nearest_turned(target, 4), table.nearest(target, 4))
    assert table._turned is None


def test_a_turned_joint_comes_back_into_its_range_by_a_full_turn() -> None:
    lo, hi = -2.9671, 2.9671  # the IMPROV joints' ±170°
    assert _turn(2.5, 0.3, lo, hi) == pytest.approx(2.8)
    assert _turn(2.5, 1.0, lo, hi) == pytest.approx(3.5 - 2 * np.pi)  # past hi: a full turn
    assert _turn(-2.5, -0.6, lo, hi) == pytest.approx(-3.1)  # in the gap: left for the clip
    assert _turn(0.0, 5.0, lo, hi) == pytest.approx(5.0 - 2 * np.pi)  # the shorter way
    assert _turn(5.0, 1.0, 0.0, 2 * np.pi + 1.0) == pytest.approx(6.0)  # a wider range
