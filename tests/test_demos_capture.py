"""``flexauto import-demos``: C3D and Motive CSV recordings into demonstration folders."""

from __future__ import annotations

import argparse
import io
import warnings
from pathlib import Path

import c3d
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from flexauto.cli import pbd_cmds
from flexauto.demos import DemoSet, read_csv, read_frames_json
from flexauto.demos.capture import Layout, fit_rigid, import_recording, read_c3d
from flexauto.errors import DemoError
from flexauto.geometry import SE3

TOOL = {"T1": [0.0, 0.0, 0.12], "T2": [0.05, 0.0, 0.10], "T3": [0.0, 0.04, 0.10],
        "T4": [-0.03, -0.02, 0.08]}  # fmt: skip
BOX = {"B1": [0.0, 0.0, 0.0], "B2": [0.1, 0.0, 0.0], "B3": [0.0, 0.08, 0.0]}
RATE = 100.0


def _layout(tmp: Path, extra: str = "") -> Path:
    lines = ["[tool.markers]", *(f"{k} = {v}" for k, v in TOOL.items()), "[frames.box.markers]"]
    lines += [f"{k} = {v}" for k, v in BOX.items()]
    path = tmp / "layout.toml"
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def _motion(n: int = 150) -> tuple[np.ndarray, list[SE3], SE3]:
    t = np.arange(n) / RATE
    u = t / t[-1]
    rot = Rotation.from_euler("xyz", np.column_stack([0.3 * u, -0.2 * u, 1.0 * u]))
    pos = np.column_stack([0.4 + 0.2 * u, -0.1 + 0.3 * u**2, 0.3 - 0.1 * u])
    tool = [SE3(R, p) for R, p in zip(rot.as_matrix(), pos, strict=True)]
    box = SE3(Rotation.from_euler("z", 0.7).as_matrix(), [0.5, 0.2, 0.05])
    return t, tool, box


def _write_c3d(path: Path, units: str = "mm", occlude=None, swap=None, drop: str = "") -> None:
    """A C3D file of the tool moving and the box standing, written with the c3d package."""
    _, tool, box = _motion()
    scale = {"mm": 1e3, "m": 1.0, "cm": 1e2}[units]
    labels = [k for k in (*TOOL, *BOX) if k != drop]
    w = c3d.Writer(point_rate=RATE, point_units=f"{units:<4}")
    w.set_point_labels(labels)
    for k, pose in enumerate(tool):
        pts = np.zeros((len(labels), 5))
        for i, lab in enumerate(labels):
            body, model = (pose, TOOL[lab]) if lab in TOOL else (box, BOX[lab])
            pts[i, :3] = body.apply(np.asarray(model, dtype=float)) * scale
        if occlude and occlude[1] <= k < occlude[2]:
            pts[labels.index(occlude[0]), 3] = -1.0
        if swap and swap[2] <= k < swap[3]:
            i, j = labels.index(swap[0]), labels.index(swap[1])
            pts[[i, j], :3] = pts[[j, i], :3]
        w.add_frames([(pts, np.zeros((0, 0)))])
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        w.write(buf)
    path.write_bytes(buf.getvalue())


def _pose_errors(cols: dict, tool: list[SE3]) -> tuple[float, float]:
    pos = np.column_stack([cols["x"], cols["y"], cols["z"]])
    q = np.column_stack([cols[c] for c in ("qw", "qx", "qy", "qz")])
    dp = max(np.linalg.norm(pos[k] - p.translation) for k, p in enumerate(tool))
    da = max(np.degrees(2 * np.arccos(min(1.0, abs(float(q[k] @ p.quaternion)))))
             for k, p in enumerate(tool))  # fmt: skip
    return 1e3 * dp, da


@pytest.mark.parametrize("units", ["mm", "m", "cm"])
def test_c3d_round_trip(tmp_path: Path, units: str) -> None:
    rec = tmp_path / "take_1.c3d"
    _write_c3d(rec, units)
    assert read_c3d(rec).t[1] == pytest.approx(1 / RATE)
    cols, frames, repairs = import_recording(rec, Layout.load(_layout(tmp_path)))
    _, tool, box = _motion()
    dp, da = _pose_errors(cols, tool)
    assert dp < 0.1 and da < 0.1 and repairs == []
    assert np.linalg.norm(frames["box"].translation - box.translation) < 1e-4
    assert abs(float(frames["box"].quaternion @ box.quaternion)) > np.cos(np.deg2rad(0.05))


def test_short_occlusion_interpolated_long_one_refused(tmp_path: Path) -> None:
    layout = Layout.load(_layout(tmp_path))
    _, tool, _ = _motion()
    _write_c3d(tmp_path / "a.c3d", occlude=("T2", 40, 45))  # 50 ms: interpolated
    dp, da = _pose_errors(import_recording(tmp_path / "a.c3d", layout)[0], tool)
    assert dp < 0.5 and da < 0.3  # interpolating a marker along a curved path: sub-mm
    _write_c3d(tmp_path / "b.c3d", occlude=("T3", 40, 80))  # 0.41 s
    with pytest.raises(DemoError, match=r"b\.c3d: marker 'T3' occluded t = 0\.400\.\.0\.790 s"):
        import_recording(tmp_path / "b.c3d", layout)
    _write_c3d(tmp_path / "c.c3d", occlude=("T1", 0, 3))
    with pytest.raises(
        DemoError, match=r"'T1' occluded t = 0\.000\.\.0\.020 s \(at the start of the recording\)"
    ):
        import_recording(tmp_path / "c.c3d", layout)


def test_swapped_markers_repaired_and_reported(tmp_path: Path) -> None:
    _write_c3d(tmp_path / "s.c3d", swap=("T2", "T3", 60, 70))
    cols, _, repairs = import_recording(tmp_path / "s.c3d", Layout.load(_layout(tmp_path)))
    _, tool, _ = _motion()
    dp, da = _pose_errors(cols, tool)
    assert dp < 0.1 and da < 0.1
    assert len(repairs) == 1 and "'T2' and 'T3' of tool were swapped in 10 sample(s)" in repairs[0]
    assert "t = 0.600..0.690 s" in repairs[0]


def test_missing_marker_and_bad_fit(tmp_path: Path) -> None:
    layout = Layout.load(_layout(tmp_path))
    _write_c3d(tmp_path / "m.c3d", drop="B2")
    with pytest.raises(DemoError, match=r"m\.c3d: marker 'B2' of frame box is not in the file"):
        import_recording(tmp_path / "m.c3d", layout)
    _write_c3d(tmp_path / "r.c3d")
    bent = dict(TOOL, T4=[-0.03, -0.02, 0.09])  # the layout says 1 cm elsewhere
    lay2 = Layout({k: np.asarray(v, float) for k, v in bent.items()}, layout.frames)
    with pytest.raises(DemoError, match=r"tool fit residual .* at t = 0\.000 s .* worst marker"):
        import_recording(tmp_path / "r.c3d", lay2)


def test_layout_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[tool.markers]\nT1 = [0, 0]\n")
    with pytest.raises(DemoError, match=r"\[tool\].markers T1 = \[0, 0\]: expected \[x, y, z\]"):
        Layout.load(bad)
    bad.write_text("[tool.markers]\nT1 = [0, 0, 0]\nT2 = [1, 0, 0]\n")
    with pytest.raises(DemoError, match="has 2 marker"):
        Layout.load(bad)
    bad.write_text("[tool.markers]\nT1 = [0, 0, 0]\nT2 = [1, 0, 0]\nT3 = [0, 1, 0]\n")
    with pytest.raises(DemoError, match=r"no \[frames.<name>.markers\]"):
        Layout.load(bad)
    with pytest.raises(DemoError, match="max_gap = -1"):
        Layout.load(_layout(tmp_path, "[limits]\nmax_gap = -1\n"))
    with pytest.raises(DemoError, match="unknown key 'toool'"):
        bad.write_text("[toool]\n")
        Layout.load(bad)
    with pytest.raises(DemoError, match=r"unknown recording type '\.trc'"):
        import_recording(tmp_path / "x.trc", Layout.load(_layout(tmp_path)))


@pytest.mark.parametrize(
    ("markers", "said"),
    [
        # NaN was an internal error (LinAlgError: SVD did not converge) at the first fit
        ("T1 = [nan, 0.0, 0.12]", r"T1 = \[nan, 0.0, 0.12\]: expected finite \[x, y, z\]"),
        # a layout in millimetres was a 122 km fit residual at t = 0
        ("T1 = [0.0, 0.0, 120.0]", r"within 10 m of the body's origin \(millimetres\?\)"),
        # markers on one line (or one point) fit no rotation: was a residual at t = 0
        ("T1 = [0.0, 0.0, 0.0]\nT2 = [0.1, 0.0, 0.0]\nT3 = [0.2, 0.0, 0.0]",
         r"\[tool\].markers \['T1', 'T2', 'T3'\] lie on one line or coincide"),
        ("T1 = [0.0, 0.0, 0.0]\nT2 = [0.0, 0.0, 0.0]\nT3 = [0.0, 0.0, 0.0]", "lie on one line"),
    ],
)  # fmt: skip
def test_layout_marker_values(tmp_path: Path, markers: str, said: str) -> None:
    box = "".join(f"{k} = {v}\n" for k, v in BOX.items())
    bad = tmp_path / "bad.toml"
    bad.write_text(f"[tool.markers]\n{markers}\n[frames.box.markers]\n{box}")
    with pytest.raises(DemoError, match=said) as err:
        Layout.load(bad)
    assert str(err.value).startswith(f"{bad}: [tool].markers "), err.value


def _write_motive(path: Path, units: str = "Millimeters", gap: tuple[int, int] | None = None):
    t, tool, box = _motion()
    s = {"Millimeters": 1e3, "Meters": 1.0}[units]
    meta = f"Capture Frame Rate,100.0,Rotation Type,Quaternion,Length Units,{units}"
    head = [f"Format Version,1.23,Take Name,{path.stem},{meta}", ""]
    bodies = [("tool", 1), ("box", 2)]
    head.append(",Type," + ",".join("Rigid Body" for _ in bodies for _ in range(8)))
    head.append(",Name," + ",".join(n for n, _ in bodies for _ in range(8)))
    head.append(",ID," + ",".join(str(i) for _, i in bodies for _ in range(8)))
    head.append(
        ",,"
        + ",".join(["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]) * 1
        + ","
        + ",".join(["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"])
    )
    axes = ",".join([*"XYZWXYZ", ""])
    head.append(f"Frame,Time (Seconds),{axes},{axes}")
    rows = []
    for k, pose in enumerate(tool):
        cells = [str(k), f"{t[k]:.6f}"]
        for body in (pose, box):
            x, y, z, w = Rotation.from_matrix(body.rotation).as_quat()
            p = body.translation * s
            vals = [x, y, z, w, *p, 0.0001]
            occluded = gap is not None and body is pose and gap[0] <= k < gap[1]
            cells += ["" if occluded else f"{v:.6f}" for v in vals]
        rows.append(",".join(cells))
    path.write_text("\n".join(head + rows) + "\n")


def test_motive_csv_round_trip_and_gap(tmp_path: Path) -> None:
    layout = Layout.load(_layout(tmp_path))
    _, tool, box = _motion()
    _write_motive(tmp_path / "m1.csv", gap=(50, 54))
    cols, frames, _ = import_recording(tmp_path / "m1.csv", layout)
    dp, da = _pose_errors(cols, tool)
    assert dp < 0.1 and da < 0.1
    assert np.linalg.norm(frames["box"].translation - box.translation) < 1e-4
    _write_motive(tmp_path / "m2.csv", gap=(50, 90))
    with pytest.raises(DemoError, match=r"m2\.csv: marker 'tool' occluded t = 0\.500\.\.0\.890"):
        import_recording(tmp_path / "m2.csv", layout)
    other = Layout(layout.tool, {"table": layout.frames["box"]})
    with pytest.raises(DemoError, match=r"rigid body 'table' of the layout not exported"):
        import_recording(tmp_path / "m1.csv", other)


def test_fit_rigid_exact() -> None:
    rng = np.random.default_rng(0)
    model = rng.normal(size=(5, 3))
    pose = SE3(Rotation.random(random_state=1).as_matrix(), [0.1, 0.2, 0.3])
    est, r = fit_rigid(model, pose.apply(model))
    assert r < 1e-12 and est.is_close(pose, 1e-9)


def test_import_demos_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recs = []
    for i in range(3):
        recs.append(tmp_path / f"take_{i}.c3d")
        _write_c3d(recs[-1], swap=("T2", "T3", 10, 12) if i == 1 else None)
    _write_motive(tmp_path / "motive.csv")
    recs.append(tmp_path / "motive.csv")
    parser = argparse.ArgumentParser(prog="flexauto")
    pbd_cmds.register(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "demos"
    args = parser.parse_args(["import-demos", *map(str, recs), "--layout",
                              str(_layout(tmp_path)), "--out", str(out)])  # fmt: skip
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "take_1.c3d: 150 samples over 1.49 s" in text and "repaired: take_1.c3d" in text
    header, data = read_csv(out / "take_0.csv")
    assert header == ["t", "x", "y", "z", "qw", "qx", "qy", "qz"] and data.shape == (150, 8)
    assert set(read_frames_json(out / "motive.frames.json")) == {"box"}
    assert len(DemoSet.from_folder(out)) == 4


@pytest.mark.parametrize("keep", [0, 100, 512, 600, 1024])
def test_c3d_cut_short_in_its_header_is_a_named_error(tmp_path: Path, keep: int) -> None:
    # an empty or short file was an internal error (struct.error from the c3d package)
    good = tmp_path / "good.c3d"
    _write_c3d(good)
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(good.read_bytes()[:keep])
    with pytest.raises(DemoError, match=r"cut\.c3d: not a readable C3D file"):
        read_c3d(cut)


def test_c3d_truncated_frames_are_refused(tmp_path: Path) -> None:
    # half the frame data read as a shorter recording (66 of 150 frames), silently
    good = tmp_path / "good.c3d"
    _write_c3d(good)
    data = good.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DemoError, match=r"cut\.c3d: truncated: \d+ frames of the 150 its header"):
        read_c3d(cut)
    assert read_c3d(good).t.shape == (150,)


def _motive_lines(tmp_path: Path) -> list[str]:
    _write_motive(tmp_path / "m.csv")
    return (tmp_path / "m.csv").read_text().splitlines()


@pytest.mark.parametrize("case", ["time", "zero_quat", "inf", "one_row", "short_header"])
def test_motive_csv_defects_are_named_errors(tmp_path: Path, case: str) -> None:
    # each was an internal error (exit 1) from scipy's Slerp / Rotation or an IndexError
    layout = Layout.load(_layout(tmp_path))
    lines = _motive_lines(tmp_path)
    first = 7  # index of the first data row (file row 8)
    cells = lines[first + 3].split(",")
    if case == "time":  # Slerp: "Times must be in strictly increasing order"
        cells[1] = lines[first + 2].split(",")[1]
        needle = r"Time \(Seconds\): time .* at step 3 does not increase"
    elif case == "zero_quat":  # Rotation: "Found zero norm quaternions"
        cells[2:6] = ["0"] * 4
        needle = r"row 11: tool Rotation \[0\.0, 0\.0, 0\.0, 0\.0\] has norm 0; expected a unit"
    elif case == "inf":
        cells[6] = "inf"
        needle = r"row 11: tool Position X = 'inf': expected a finite number"
    elif case == "one_row":  # Slerp: "must be a sequence of at least 2 rotations"
        lines = lines[: first + 1]
        needle = r"Time \(Seconds\): 1 time steps, at least 2 are needed"
    else:  # the Rotation/Position row cut after the tool's columns
        lines[5] = ",".join(lines[5].split(",")[:10])
        needle = r"header column \d+ of rigid body 'box' has no group / axis cell"
    if case in ("time", "zero_quat", "inf"):
        lines[first + 3] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(DemoError, match=needle):
        import_recording(bad, layout)
