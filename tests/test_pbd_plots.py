"""Figures (PNG) and rerun recordings of the task model and its reproduction."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexauto.demos import DemoSet
from flexauto.pbd import TaskModel
from flexauto.viz.pbd_plots import plot_model, plot_trajectory
from flexauto.viz.pbd_rerun import record

PP = Path(__file__).resolve().parents[1] / "scenes" / "pick_place"


@pytest.fixture(scope="module")
def model() -> TaskModel:
    return TaskModel.fit(DemoSet.from_folder(PP / "demos", samples=80), components=5)


def test_png_figures(model: TaskModel, tmp_path: Path) -> None:
    traj = model.reproduce(PP / "frames.json", samples=60)
    for path in (
        plot_model(model, tmp_path / "m.png"),
        plot_trajectory(model, traj, tmp_path / "t.png"),
    ):
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert not list(tmp_path.glob(".*.tmp"))


def test_rerun_recording(model: TaskModel, tmp_path: Path) -> None:
    import rerun.chunk

    traj = model.reproduce(PP / "frames.json", samples=30)
    path = record(tmp_path / "x.rrd", model, traj)
    schema = str(rerun.chunk.RrdReader(path).store().schema())
    for entity in ("/gmm/pick", "/gmm/place", "/world/reproduction", "/world/tube",
                   "/series/position/x", "/series/grip", "/demos/pick/pp_11"):  # fmt: skip
        assert f"Entity path: {entity}\n" in schema


def test_model_figure_from_a_saved_model_has_the_world_panel(model: TaskModel, tmp_path) -> None:
    loaded = TaskModel.load(model.save(tmp_path / "m.npz"))
    assert set(loaded.report["demo_frames"]) == set(model.demo_names)
    assert set(loaded.report["demo_frames"]["pp_11"]) == {"pick", "place"}
    import matplotlib.image

    png = plot_model(loaded, tmp_path / "m.png")
    img = matplotlib.image.imread(png)
    assert img.shape[1] > 1.4 * img.shape[0]  # three panels side by side (2 frames + world)
