"""The reproduced-scene cache: a hit gives the very arrays a fresh reproduction gives; any
change of an input is a new key; a damaged entry is recomputed; ``off`` disables it."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from flexauto.synthesis import SynthesisTask, scene_cache
from flexauto.synthesis.task import scenes_dir


def _same_task(a: SynthesisTask, b: SynthesisTask) -> None:
    for name in ("t", "position", "quaternion"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.grip is None) == (b.grip is None)
    if a.grip is not None:
        assert np.array_equal(a.grip, b.grip)
    assert a.source == b.source


def test_a_hit_equals_a_fresh_reproduction(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    fresh = SynthesisTask.from_scene("door")
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path / "cache"))
    cold = SynthesisTask.from_scene("door")
    stored = list((tmp_path / "cache").glob("scene-*.npz"))
    assert len(stored) == 1
    warm = SynthesisTask.from_scene("door")
    _same_task(fresh, cold)
    _same_task(fresh, warm)


def test_a_damaged_entry_is_recomputed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    first = SynthesisTask.from_scene("door")
    (entry,) = tmp_path.glob("scene-*.npz")
    entry.write_bytes(b"not an npz")
    key = entry.name[len("scene-") : -len(".npz")]
    assert scene_cache.load(key) is None
    again = SynthesisTask.from_scene("door")
    _same_task(first, again)
    assert scene_cache.load(key) is not None  # rewritten


def test_inputs_change_the_key(tmp_path: Path) -> None:
    folder = tmp_path / "door"
    shutil.copytree(scenes_dir() / "door" / "demos", folder / "demos")
    shutil.copy(scenes_dir() / "door" / "frames.json", folder / "frames.json")
    key = scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=200")
    assert key == scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=200")
    assert key != scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=100")
    demo = sorted((folder / "demos").iterdir())[0]
    demo.write_bytes(demo.read_bytes() + b"\n")
    assert key != scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=200")


def test_off_disables_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    assert scene_cache.cache_dir() is None
    value = scene_cache.Reproduced(np.zeros(2), np.zeros((2, 3)), np.ones((2, 4)), None, 1)
    scene_cache.store("k", value)  # nothing written, nothing raised
    assert scene_cache.load("k") is None
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    scene_cache.store("k", value)
    got = scene_cache.load("k")
    assert got is not None and got.n_demos == 1 and got.grip is None
    assert np.array_equal(got.quaternion, value.quaternion)


def test_learns_warnings_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    notes = ("frame place moved relative to frame pick in only 3 of 6 directions", "EM capped")
    value = scene_cache.Reproduced(np.zeros(2), np.zeros((2, 3)), np.ones((2, 4)), None, 9, notes)
    scene_cache.store("k", value)
    got = scene_cache.load("k")
    assert got is not None and got.notes == notes
    scene_cache.store("bare", value._replace(notes=()))
    bare = scene_cache.load("bare")
    assert bare is not None and bare.notes == ()


# -- the task models `flexauto demo` learns (pipeline.learning.learn_scene(cache=True)) --------


def _saved(model, path: Path) -> dict[str, np.ndarray]:  # type: ignore[no-untyped-def]
    with np.load(model.save(path), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def test_a_cached_model_equals_a_fresh_fit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from flexauto.pbd.model import TaskModel
    from flexauto.pipeline.learning import learn_scene

    demos_dir = scenes_dir() / "door" / "demos"
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    _, fresh = learn_scene(demos_dir, cache=True)
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path / "cache"))
    _, uncached = learn_scene(demos_dir)  # cache=False: nothing stored
    assert not (tmp_path / "cache").exists()
    _, cold = learn_scene(demos_dir, cache=True)
    assert len(list((tmp_path / "cache").glob("model-*.npz"))) == 1

    def no_fit(*args: object, **kwargs: object) -> None:
        raise AssertionError("a hit must not fit")

    monkeypatch.setattr(TaskModel, "fit", no_fit)
    demos, warm = learn_scene(demos_dir, cache=True)
    assert len(demos) == 3
    want = _saved(fresh, tmp_path / "fresh.npz")
    for model in (uncached, cold, warm):
        got = _saved(model, tmp_path / "m.npz")
        assert set(got) == set(want)
        for k, v in want.items():
            assert np.array_equal(got[k], v), k  # meta (notes, report) as JSON text too
    assert warm.notes == fresh.notes and warm.report == fresh.report
    frames = scenes_dir() / "door" / "frames.json"
    a, b = fresh.reproduce(frames), warm.reproduce(frames)
    for name in ("t", "position", "quaternion", "covariance"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_a_damaged_model_entry_is_learned_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from flexauto.pipeline.learning import learn_scene

    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    demos_dir = scenes_dir() / "door" / "demos"
    _, first = learn_scene(demos_dir, cache=True)
    (entry,) = tmp_path.glob("model-*.npz")
    entry.write_bytes(b"not an npz")
    _, again = learn_scene(demos_dir, cache=True)
    assert np.array_equal(again.gmm.means, first.gmm.means)
    assert entry.read_bytes()[:2] == b"PK"  # rewritten as an npz


def test_model_key_follows_the_demonstrations_and_settings(tmp_path: Path) -> None:
    folder = tmp_path / "demos"
    shutil.copytree(scenes_dir() / "door" / "demos", folder)
    key = scene_cache.model_key(folder, "a")
    assert key == scene_cache.model_key(folder, "a")
    assert key != scene_cache.model_key(folder, "b")
    assert key != scene_cache.scene_key(folder, folder, "a")  # not a reproduction's key
    demo = sorted(folder.iterdir())[0]
    demo.write_bytes(demo.read_bytes() + b"\n")
    assert key != scene_cache.model_key(folder, "a")


def _package_copy(dest: Path) -> Path:
    """The code the keys read (flexauto/pbd, demos, ... ) copied to ``dest``."""
    src = Path(scene_cache.__file__).resolve().parent.parent
    for name in (*scene_cache._CODE, "pipeline/learning.py", "synthesis/task.py"):
        if (src / name).is_dir():
            shutil.copytree(src / name, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(src / name, dest / name)
    return dest


@pytest.mark.parametrize(
    ("edited", "changes_scene", "changes_model"),
    [
        ("pbd/context.py", True, True),  # the frame conditioning of every learned model
        ("synthesis/task.py", True, False),  # the reproduction's call
        ("pipeline/learning.py", False, True),  # the pipelines' fit and check
    ],
)
def test_the_code_is_in_the_keys(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    edited: str,
    changes_scene: bool,
    changes_model: bool,
) -> None:
    demos = scenes_dir() / "door" / "demos"
    frames = scenes_dir() / "door" / "frames.json"
    keys = []
    for name in ("same", "edited"):
        package = _package_copy(tmp_path / name)
        if name == "edited":
            (package / edited).write_text((package / edited).read_text() + "\n# edited\n")
        monkeypatch.setattr(scene_cache, "_PACKAGE", package)
        keys.append((scene_cache.scene_key(demos, frames, "s"), scene_cache.model_key(demos, "s")))
    (scene_a, model_a), (scene_b, model_b) = keys
    assert (scene_a != scene_b) == changes_scene
    assert (model_a != model_b) == changes_model


def test_the_code_is_read_once_per_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a file edited while a run goes on must not key the old code's result under its new bytes
    package = _package_copy(tmp_path / "flexauto")
    monkeypatch.setattr(scene_cache, "_PACKAGE", package)
    demos = scenes_dir() / "door" / "demos"
    key = scene_cache.model_key(demos, "s")
    (package / "pbd" / "context.py").write_text("# edited while the process runs\n")
    assert scene_cache.model_key(demos, "s") == key
