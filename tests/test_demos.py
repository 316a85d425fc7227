"""Demonstration I/O, validation (every rejected input), sign continuity, trimming, rescaling."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flexauto.demos import (
    DemoSet,
    HumanVariation,
    demonstrate,
    motion_bounds,
    parse_trim,
    read_csv,
    read_frames_json,
    sign_continuous,
    write_csv,
    write_frames_json,
)
from flexauto.errors import DemoError
from flexauto.geometry import SE3

HEADER = "t,x,y,z,qw,qx,qy,qz"


def _motion(s: np.ndarray) -> dict[str, np.ndarray]:
    pos = np.column_stack([0.5 + 0.1 * s, 0.2 * s, 0.3 + 0.0 * s])
    q = np.column_stack([np.cos(0.5 * s), np.zeros_like(s), np.zeros_like(s), np.sin(0.5 * s)])
    return {"position": pos, "quaternion": q, "grip": (s > 0.5).astype(float)}


def _write_demo(folder: Path, name: str, seed: int, frames: dict[str, SE3] | None = None) -> None:
    cols = demonstrate(_motion, 3.0, np.random.default_rng(seed))
    write_csv(folder / f"{name}.csv", cols)
    write_frames_json(
        folder / f"{name}.frames.json", frames or {"obj": SE3.from_translation([0.5, 0, 0])}
    )


def _csv(path: Path, rows: list[str], header: str = HEADER) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _rows(n: int = 25) -> list[str]:
    return [f"{0.01 * i:.2f},0.5,0,0.3,1,0,0,0" for i in range(n)]


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    for k in range(3):
        _write_demo(tmp_path, f"d{k}", seed=k)
    return tmp_path


def test_roundtrip_and_set(folder: Path) -> None:
    ds = DemoSet.from_folder(folder, samples=150)
    assert len(ds) == 3 and ds.frame_names == ("obj",) and ds.extra_names == ("grip",)
    for d in ds.demos:
        assert d.s[0] == 0.0 and d.s[-1] == 1.0 and d.s.size == 150
        assert np.allclose(np.linalg.norm(d.quaternion, axis=1), 1.0, atol=1e-12)
        assert d.auto_trimmed
        # the idle time (0.5..1.5 s each side) is cut: 3 s +- 20 % of motion plus 0.4 s margin
        assert 2.2 < d.duration < 4.2
    assert "3 demonstrations" in repr(ds) and "grip" in repr(ds.demos[0])


def test_missing_required_column(tmp_path: Path) -> None:
    p = _csv(tmp_path / "a.csv", [r.rsplit(",", 1)[0] for r in _rows()], HEADER.rsplit(",", 1)[0])
    with pytest.raises(DemoError, match=r"a\.csv: missing required column\(s\) \['qz'\]"):
        read_csv(p)


def test_duplicate_column(tmp_path: Path) -> None:
    p = _csv(tmp_path / "a.csv", [r + ",1" for r in _rows()], HEADER + ",x")
    with pytest.raises(DemoError, match=r"a\.csv: duplicate .*\['x'\]"):
        read_csv(p)


def test_extra_columns_must_agree(folder: Path) -> None:
    header, data = read_csv(folder / "d1.csv")
    write_csv(folder / "d1.csv", {h: data[:, i] for i, h in enumerate(header) if h != "grip"})
    with pytest.raises(DemoError, match=r"d1\.csv: extra columns \[\] differ from \['grip'\]"):
        DemoSet.from_folder(folder)


def test_row_length(tmp_path: Path) -> None:
    rows = _rows()
    rows[4] = "0.04,0.5,0,0.3,1,0,0"
    with pytest.raises(DemoError, match=r"a\.csv: row 6 has 7 values"):
        read_csv(_csv(tmp_path / "a.csv", rows))


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_nan_inf(tmp_path: Path, bad: str) -> None:
    rows = _rows()
    rows[6] = f"0.06,0.5,{bad},0.3,1,0,0,0"
    with pytest.raises(DemoError, match=rf"a\.csv: row 8, column 'y': value {bad}"):
        read_csv(_csv(tmp_path / "a.csv", rows))


def test_not_a_number(tmp_path: Path) -> None:
    rows = _rows()
    rows[2] = "0.02,abc,0,0.3,1,0,0,0"
    with pytest.raises(DemoError, match=r"row 4, column 'x': not a number: 'abc'"):
        read_csv(_csv(tmp_path / "a.csv", rows))


@pytest.mark.parametrize("t", ["0.09", "0.10"])
def test_time_not_increasing(tmp_path: Path, t: str) -> None:
    rows = _rows()
    rows[11] = f"{t},0.5,0,0.3,1,0,0,0"  # row 13 of the file; previous time 0.10
    with pytest.raises(DemoError, match=rf"a\.csv: row 13: time {float(t)!r} does not increase"):
        read_csv(_csv(tmp_path / "a.csv", rows))


def test_too_few_samples(tmp_path: Path) -> None:
    with pytest.raises(DemoError, match=r"a\.csv: 19 samples, at least 20"):
        read_csv(_csv(tmp_path / "a.csv", _rows(19)))


def test_quaternion_norm(tmp_path: Path) -> None:
    rows = _rows()
    rows[3] = "0.03,0.5,0,0.3,1.002,0,0,0"
    with pytest.raises(DemoError, match=r"a\.csv: row 5: quaternion norm 1.002 is off"):
        read_csv(_csv(tmp_path / "a.csv", rows))
    rows[3] = "0.03,0.5,0,0.3,1.0005,0,0,0"  # small deviation: renormalised
    header, data = read_csv(_csv(tmp_path / "b.csv", rows))
    assert data[3, header.index("qw")] == 1.0


def test_frame_names_differ(folder: Path) -> None:
    write_frames_json(folder / "d2.frames.json", {"other": SE3.identity()})
    with pytest.raises(DemoError, match=r"d2\.frames\.json: frame names \['other'\] differ"):
        DemoSet.from_folder(folder)


def test_bad_resampling_options(folder: Path) -> None:
    with pytest.raises(DemoError, match="samples=5: resample to at least 10"):
        DemoSet.from_folder(folder, samples=5)
    with pytest.raises(DemoError, match=r"motion threshold 1\.5: must be between 0 and 1"):
        DemoSet.from_folder(folder, rel_threshold=1.5)


def test_empty_folder_and_not_a_folder(tmp_path: Path) -> None:
    with pytest.raises(DemoError, match=r"empty, no <name>\.csv"):
        DemoSet.from_folder(tmp_path)
    with pytest.raises(DemoError, match=r"nope: not a folder"):
        DemoSet.from_folder(tmp_path / "nope")


def test_frames_file_without_csv(folder: Path) -> None:
    (folder / "d1.csv").unlink()
    with pytest.raises(DemoError, match=r"frames file\(s\) \['d1\.frames\.json'\] without a"):
        DemoSet.from_folder(folder)


def test_missing_frames_file(folder: Path) -> None:
    (folder / "d1.frames.json").unlink()
    with pytest.raises(DemoError, match=r"d1\.csv: no frames file d1\.frames\.json"):
        DemoSet.from_folder(folder)


@pytest.mark.parametrize(
    ("doc", "msg"),
    [
        ("{", r"invalid JSON at line 1"),
        ('{"frames": {}}', r"expected \{\"frames\""),
        ('{"frames": {"a": {"position": [0, 0], "quaternion": [1, 0, 0, 0]}}}', "'position'"),
        ('{"frames": {"a": {"position": [0, 0, 0], "quaternion": [2, 0, 0, 0]}}}', "norm 2"),
    ],
)
def test_bad_frames_json(tmp_path: Path, doc: str, msg: str) -> None:
    p = tmp_path / "f.frames.json"
    p.write_text(doc)
    with pytest.raises(DemoError, match=msg):
        read_frames_json(p)


def test_trim_option(folder: Path) -> None:
    assert parse_trim(["d0=1.5:3.25"]) == {"d0": (1.5, 3.25)}
    with pytest.raises(DemoError, match=r"--trim 'd0:1:2': expected NAME=T0:T1"):
        parse_trim(["d0:1:2"])
    with pytest.raises(DemoError, match=r"--trim names unknown demonstration\(s\) \['zz'\]"):
        DemoSet.from_folder(folder, trim={"zz": (0.0, 1.0)})
    _, data = read_csv(folder / "d0.csv")
    t0 = float(data[0, 0])
    ds = DemoSet.from_folder(folder, trim={"d0": (t0 + 0.5, t0 + 2.5)})
    d = ds.demos[0]
    assert not d.auto_trimmed and d.bounds == (t0 + 0.5, t0 + 2.5)
    assert abs(d.position[0, 0] - np.interp(t0 + 0.5, data[:, 0], data[:, 1])) < 1e-12
    with pytest.raises(DemoError, match=r"d0\.csv: trim bounds .* must satisfy"):
        DemoSet.from_folder(folder, trim={"d0": (t0 - 1.0, t0 + 2.0)})


def test_sign_continuity_within_and_across(folder: Path) -> None:
    q = np.array([[1, 0, 0, 0], [-0.99, -0.1, 0, 0], [0.98, 0.2, 0, 0]], dtype=float)
    out = sign_continuous(q)
    assert np.all(np.sum(out[1:] * out[:-1], axis=1) > 0) and out[0, 0] == 1.0
    header, data = read_csv(folder / "d1.csv")
    write_csv(folder / "d1.csv", {h: data[:, i] for i, h in enumerate(header)})
    ref = DemoSet.from_folder(folder)
    qi = [header.index(c) for c in ("qw", "qx", "qy", "qz")]
    data[:, qi] *= -1.0  # the whole demonstration in the other hemisphere
    write_csv(folder / "d1.csv", {h: data[:, i] for i, h in enumerate(header)})
    flipped = DemoSet.from_folder(folder)
    for a, b in zip(ref.demos, flipped.demos, strict=True):
        assert np.array_equal(a.quaternion, b.quaternion)


def test_motion_threshold_finds_motion() -> None:
    rng = np.random.default_rng(3)
    var = HumanVariation(idle=(1.0, 1.0), speed=0.0)
    cols = demonstrate(_motion, 2.0, rng, var)
    t = cols["t"]
    pos = np.column_stack([cols["x"], cols["y"], cols["z"]])
    q = sign_continuous(np.column_stack([cols[c] for c in ("qw", "qx", "qy", "qz")]))
    t0, t1 = motion_bounds(t, pos, q, margin=0.0)
    # the motion runs from t[0] + 1 s to t[0] + 3 s (linear in phase: starts at full speed)
    assert abs(t0 - (t[0] + 1.0)) < 0.15 and abs(t1 - (t[0] + 3.0)) < 0.15


def test_quaternion_helpers() -> None:
    from flexauto.geometry import left_matrix, qmatrix, qmul, quat_to_matrix

    rng = np.random.default_rng(5)
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = rng.normal(size=(6, 4))
    assert np.allclose(qmatrix(q), np.stack([quat_to_matrix(x) for x in q]), atol=1e-12)
    assert np.allclose(np.einsum("nij,nj->ni", left_matrix(q), p), qmul(q, p), atol=1e-12)
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    assert np.allclose(qmatrix(qmul(q, u)), qmatrix(q) @ qmatrix(u), atol=1e-12)


def test_synthetic_demonstrator_statistics() -> None:
    rng = np.random.default_rng(0)
    cols = demonstrate(_motion, 3.0, rng)
    t = cols["t"]
    assert np.allclose(np.diff(t), 0.01)  # 100 Hz
    assert 3.0 * 0.8 + 1.0 <= t[-1] - t[0] <= 3.0 * 1.2 + 3.0
    q = np.column_stack([cols[c] for c in ("qw", "qx", "qy", "qz")])
    assert np.all(q[:, 0] >= 0) and np.allclose(np.linalg.norm(q, axis=1), 1)
    s = np.clip(np.linspace(-0.2, 1.2, 10), 0, 1)
    assert set(np.unique(cols["grip"])) <= {0.0, 1.0} and _motion(s)["grip"].max() == 1.0
    json.dumps({k: v.tolist() for k, v in cols.items()})  # plain numbers


def test_a_demonstration_that_never_moves_is_refused(folder: Path) -> None:
    """A recording of the tool at rest (a zero-length demonstration) was kept whole by the
    motion threshold and learnt as a task."""
    rows = [r + ",0" for r in _rows(300)]
    (folder / "d1.csv").write_text("\n".join([HEADER + ",grip", *rows]) + "\n")
    with pytest.raises(DemoError, match=r"d1\.csv: the tool never moves in 0\.\.2\.99 s \(0 mm"):
        DemoSet.from_folder(folder)


def test_a_trim_that_keeps_no_motion_is_refused(folder: Path) -> None:
    """--trim keeping only the idle start of a recording passed (a point learnt as a task)."""
    t0 = float(read_csv(folder / "d1.csv")[1][0, 0])
    with pytest.raises(DemoError, match=r"d1\.csv: the tool never moves in "):
        DemoSet.from_folder(folder, trim={"d1": (t0, t0 + 0.2)})


def test_positions_in_millimetres_are_refused(folder: Path) -> None:
    """Positions written in millimetres (frames in metres) were learnt, 450 m from the task."""
    header, data = read_csv(folder / "d2.csv")
    for axis in "xyz":
        data[:, header.index(axis)] *= 1000.0
    write_csv(folder / "d2.csv", dict(zip(header, data.T, strict=True)))
    with pytest.raises(DemoError, match=r"d2\.csv: the tool is \d{3}\.?\d* m \(median\) from the"):
        DemoSet.from_folder(folder)
