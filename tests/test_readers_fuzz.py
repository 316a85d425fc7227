"""One property per reader: a mutated valid file is read, or refused with a FlexautoError that
names the file -- never another exception (bytes, types, shapes, NaN/inf, nesting, size)."""

from __future__ import annotations

import io
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.robot_dir import assembly_summary, load_robot
from flexauto.backends.can.config import CanConfig
from flexauto.control.time_law import TimeLaw
from flexauto.demos.demoset import DemoSet
from flexauto.demos.io import read_csv, read_frames_json
from flexauto.errors import FlexautoError
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.mjcf_fragment import load_fragment
from flexauto.modules.sets import ModuleSet
from flexauto.modules.timor import read_timor_json
from flexauto.paths import data_dir
from flexauto.pbd.model import TaskModel
from flexauto.pbd.model_file import read_model
from flexauto.pbd.traj_file import read_traj
from flexauto.task_toml import read_task_toml

FUZZ = settings(max_examples=25, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])  # fmt: skip
SCENES = data_dir("scenes")
MODULES = data_dir("modules_xml")
PAPER = "base,pb145,link350,pb145,link350,pb115,pen"

# Values a careless or hostile file may hold where a number, name or table is expected.
BAD_VALUES: list[Any] = [None, True, -1, 0, 1e300, -1e300, "x", "", [], {}, [0, 0, 0, 0],
                         [[1.0]], {"a": {"b": [1]}}, 1_000_000_000, 2.5, [None] * 3,
                         [1e300] * 3, "é"]  # fmt: skip
TOML_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e300", "1000000000", '"x"', "[]",
               "[0, 0, 0, 0]", "{}", "true", "[[1]]", '"../../etc/passwd"',
               "{ a = 1 }"]  # fmt: skip


def expect_named(read: Callable[[], object], *names: str) -> None:
    """``read()`` succeeds, or raises a FlexautoError whose message names one of ``names``."""
    try:
        read()
    except FlexautoError as exc:
        assert any(n in str(exc) for n in names), f"{exc!s} does not name {names}"


# --- mutations -----------------------------------------------------------------------------

byte_edits = st.tuples(st.sampled_from(["flip", "cut", "insert"]), st.integers(0, 10**6),
                       st.binary(min_size=1, max_size=8))  # fmt: skip


def mutate_bytes(data: bytes, edit: tuple[str, int, bytes]) -> bytes:
    kind, at, blob = edit
    at %= max(1, len(data))
    if kind == "flip":
        return data[:at] + bytes([blob[0]]) + data[at + 1 :]
    if kind == "cut":
        return data[:at]
    return data[:at] + blob + data[at:]


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):
            out += _paths(v, (*prefix, i))
    return out


def replace_at(doc: Any, path: tuple[Any, ...], value: Any) -> Any:
    if not path:
        return value
    doc = json.loads(json.dumps(doc))
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


json_edits = st.tuples(st.integers(0, 10**6), st.sampled_from([*BAD_VALUES, "DEEP"]))


def mutate_json(doc: Any, edit: tuple[int, Any]) -> str:
    paths = _paths(doc)
    where, value = edit
    if value == "DEEP":
        return (
            json.dumps(replace_at(doc, paths[where % len(paths)], 0))[:-1].replace(
                "0", "[" * 5000 + "]" * 5000, 1
            )
            + json.dumps(doc)[-1:]
        )
    return json.dumps(replace_at(doc, paths[where % len(paths)], value))


toml_edits = st.tuples(st.integers(0, 10**6), st.sampled_from([*TOML_VALUES, "KEY", "TABLE"]))


def mutate_toml(text: str, edit: tuple[int, str]) -> str:
    lines = text.splitlines()
    assign = [i for i, ln in enumerate(lines) if re.match(r"\s*[A-Za-z_][\w.]*\s*=", ln)]
    at, value = edit
    i = assign[at % len(assign)]
    key, _, _ = lines[i].partition("=")
    if value == "KEY":  # a typo in a key
        lines[i] = f"{key.strip()}s = 1"
    elif value == "TABLE":
        lines.insert(0, "[robott]\nx = 1")
    else:
        lines[i] = f"{key.rstrip()} = {value}"
    return "\n".join(lines) + "\n"


npz_edits = st.tuples(st.integers(0, 100),
                      st.sampled_from(["nan", "inf", "zero", "reverse", "slice", "text", "scalar",
                                       "big", "bool", "drop"]))  # fmt: skip


def mutate_arrays(arrays: dict[str, np.ndarray], edit: tuple[int, str]) -> dict[str, np.ndarray]:
    out = dict(arrays)
    names = sorted(out)
    key, kind = names[edit[0] % len(names)], edit[1]
    a = np.array(out[key])
    numeric = a.dtype.kind in "iuf" and a.size
    if kind == "drop":
        del out[key]
    elif kind == "text":
        out[key] = np.array("[" * 50 + "]" * 50) if a.dtype.kind == "U" else np.full(a.shape, "x")
    elif kind == "scalar":
        out[key] = np.array(5)
    elif kind == "slice" and a.ndim:
        out[key] = a[..., : max(1, a.shape[-1] - 1)] if a.shape[-1] > 1 else a[:0]
    elif kind == "bool":
        out[key] = np.ones(a.shape, dtype=bool)
    elif numeric:
        b = a.astype(float)
        flat = b.reshape(-1)
        if kind == "nan":
            flat[len(flat) // 2] = np.nan
        elif kind == "inf":
            flat[-1] = np.inf
        elif kind == "zero":
            b[...] = 0.0
        elif kind == "reverse":
            b = b[::-1].copy()
        elif kind == "big":
            b *= 1e300
        out[key] = b
    return out


def savez_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


# --- valid inputs --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def model_arrays(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    path = tmp_path_factory.mktemp("model") / "model.npz"
    TaskModel.fit(DemoSet.from_folder(SCENES / "door" / "demos"), components=3).save(path)
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


TRAJ = _arrays(Path(__file__).parent / "fixtures" / "control" / "door_traj.npz")
JOINT = {"t": np.linspace(0, 2, 50), "task_time": np.linspace(0, 8, 50),
         "task_span": np.array([0.0, 8.0]), "q": np.zeros((50, 7)),
         "sample_time": np.linspace(0, 8, 5), "sample_position": np.zeros((5, 3))}  # fmt: skip


# --- one property per reader ---------------------------------------------------------------


@FUZZ
@given(edit=byte_edits)
def test_demo_csv(tmp_path: Path, edit: tuple[str, int, bytes]) -> None:
    src = sorted((SCENES / "door" / "demos").glob("*.csv"))[0].read_bytes()
    p = tmp_path / "d.csv"
    p.write_bytes(mutate_bytes(src, edit))
    expect_named(lambda: read_csv(p), str(p))


@FUZZ
@given(edit=json_edits, raw=byte_edits, use_bytes=st.booleans())
def test_frames_json(tmp_path: Path, edit: tuple[int, Any], raw: Any, use_bytes: bool) -> None:
    src = (SCENES / "door" / "frames.json").read_text()
    p = tmp_path / "frames.json"
    text = mutate_json(json.loads(src), edit)
    p.write_bytes(mutate_bytes(src.encode(), raw) if use_bytes else text.encode())
    expect_named(lambda: read_frames_json(p), str(p))


@FUZZ
@given(edit=npz_edits, raw=byte_edits, use_bytes=st.booleans())
def test_model_npz(
    tmp_path: Path, model_arrays: dict[str, np.ndarray], edit: Any, raw: Any, use_bytes: bool
) -> None:
    data = savez_bytes(mutate_arrays(model_arrays, edit))
    p = tmp_path / "model.npz"
    p.write_bytes(mutate_bytes(data, raw) if use_bytes else data)
    expect_named(lambda: TaskModel.load(p), str(p))
    expect_named(lambda: read_model(p), str(p))


@FUZZ
@given(edit=npz_edits, meta=json_edits)
def test_model_meta(
    tmp_path: Path, model_arrays: dict[str, np.ndarray], edit: Any, meta: tuple[int, Any]
) -> None:
    arrays = dict(model_arrays)
    arrays["meta"] = np.array(mutate_json(json.loads(str(arrays["meta"])), meta))
    p = tmp_path / "model.npz"
    p.write_bytes(savez_bytes(arrays))
    expect_named(lambda: TaskModel.load(p), str(p))


@FUZZ
@given(edit=npz_edits, raw=byte_edits, use_bytes=st.booleans(), frames=json_edits)
def test_traj_npz(tmp_path: Path, edit: Any, raw: Any, use_bytes: bool, frames: Any) -> None:
    arrays = mutate_arrays(TRAJ, edit)
    if edit[1] == "drop" and "frames_json" in arrays:
        arrays["frames_json"] = np.array(mutate_json(json.loads(str(TRAJ["frames_json"])), frames))
    data = savez_bytes(arrays)
    p = tmp_path / "traj.npz"
    p.write_bytes(mutate_bytes(data, raw) if use_bytes else data)
    expect_named(lambda: read_traj(p), str(p))


@FUZZ
@given(edit=npz_edits, raw=byte_edits, use_bytes=st.booleans())
def test_joint_trajectory_npz(tmp_path: Path, edit: Any, raw: Any, use_bytes: bool) -> None:
    data = savez_bytes(mutate_arrays(JOINT, edit))
    p = tmp_path / "joint_trajectory.npz"
    p.write_bytes(mutate_bytes(data, raw) if use_bytes else data)
    expect_named(lambda: TimeLaw.from_joint_trajectory(p), str(p))


@FUZZ
@given(edit=json_edits, raw=byte_edits, use_bytes=st.booleans())
def test_assembly_json(
    tmp_path: Path, library: ModuleLibrary, edit: Any, raw: Any, use_bytes: bool
) -> None:
    doc = assembly_summary(Assembly.from_string(PAPER, library), library)
    src = json.dumps(doc)
    p = tmp_path / "assembly.json"
    p.write_bytes(mutate_bytes(src.encode(), raw) if use_bytes else mutate_json(doc, edit).encode())
    expect_named(lambda: load_robot(tmp_path), str(p))


@FUZZ
@given(edit=toml_edits, raw=byte_edits, use_bytes=st.booleans())
def test_task_toml(tmp_path: Path, edit: Any, raw: Any, use_bytes: bool) -> None:
    src = (SCENES / "pick_place" / "task.toml").read_text()
    p = tmp_path / "task.toml"
    p.write_bytes(mutate_bytes(src.encode(), raw) if use_bytes else mutate_toml(src, edit).encode())
    expect_named(lambda: read_task_toml(p), str(p))


@FUZZ
@given(edit=toml_edits, raw=byte_edits, use_bytes=st.booleans())
def test_can_toml(tmp_path: Path, edit: Any, raw: Any, use_bytes: bool) -> None:
    src = (data_dir("configs") / "can_twin.toml").read_text()
    p = tmp_path / "can.toml"
    p.write_bytes(mutate_bytes(src.encode(), raw) if use_bytes else mutate_toml(src, edit).encode())
    expect_named(lambda: CanConfig.load(p), str(p))


@FUZZ
@given(edit=toml_edits, raw=byte_edits, use_bytes=st.booleans())
def test_module_set_toml(
    tmp_path: Path, library: ModuleLibrary, edit: Any, raw: Any, use_bytes: bool
) -> None:
    src = (MODULES / "sets" / "lwa4p_paper.toml").read_text()
    p = tmp_path / "set.toml"
    p.write_bytes(mutate_bytes(src.encode(), raw) if use_bytes else mutate_toml(src, edit).encode())
    expect_named(lambda: ModuleSet.load(p, library), str(p))


@pytest.fixture(scope="module")
def fragments(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fragments") / "modules_xml"
    shutil.copytree(MODULES, root)
    return root


@FUZZ
@given(raw=byte_edits, which=st.sampled_from(["xml", "toml"]), edit=toml_edits)
def test_mjcf_fragment(fragments: Path, raw: Any, which: str, edit: Any) -> None:
    xml, sidecar = fragments / "pb145.xml", fragments / "pb145.toml"
    good = {
        xml: (MODULES / "pb145.xml").read_bytes(),
        sidecar: (MODULES / "pb145.toml").read_bytes(),
    }
    try:
        if which == "xml":
            xml.write_bytes(mutate_bytes(good[xml], raw))
        else:
            sidecar.write_text(mutate_toml(good[sidecar].decode(), edit))
        expect_named(lambda: load_fragment(xml, fragments), str(xml), str(sidecar))
    finally:
        for p, data in good.items():
            p.write_bytes(data)


@pytest.fixture(scope="module")
def timor_copy(improv_db: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("timor")
    shutil.copytree(improv_db.parent / "STLfiles", root / "STLfiles")
    return root / "modules.json"


@settings(FUZZ, max_examples=15)
@given(edit=json_edits, raw=byte_edits, use_bytes=st.booleans())
def test_timor_modules_json(timor_copy: Path, improv_db: Path, edit: Any, raw: Any,
                            use_bytes: bool) -> None:  # fmt: skip
    src = improv_db.read_text()
    doc = json.loads(src)
    mod = doc["modules"][edit[0] % len(doc["modules"])]
    doc["modules"] = [mutate_json_obj(mod, edit)]
    timor_copy.write_bytes(
        mutate_bytes(src.encode(), raw) if use_bytes else json.dumps(doc).encode()
    )
    expect_named(lambda: read_timor_json(timor_copy), str(timor_copy))


def mutate_json_obj(doc: Any, edit: tuple[int, Any]) -> Any:
    value = edit[1]
    paths = _paths(doc)
    return replace_at(doc, paths[(edit[0] // 7) % len(paths)], 0 if value == "DEEP" else value)
