"""The safe file primitives (flexauto/files.py): every broken input is a FlexautoError naming it."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexauto.errors import DemoError, FlexautoError, ModuleError
from flexauto.files import (
    check_keys,
    float_array,
    float_in_range,
    increasing_time,
    int_in_range,
    json_text,
    load_npz,
    parse_json,
    read_json,
    read_text,
    read_toml,
    unit_quaternions,
)

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                HealthCheck.function_scoped_fixture])  # fmt: skip


def test_read_text_refuses_undecodable_bytes(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    p.write_bytes(b"t,x\n\xff\xfe1,2\n")
    with pytest.raises(DemoError, match=r"x\.csv: not UTF-8 text \(byte b'\\xff' at offset 4\)"):
        read_text(p, DemoError)


def test_read_text_missing_folder_nul_and_size(tmp_path: Path) -> None:
    with pytest.raises(DemoError, match="no such file"):
        read_text(tmp_path / "none.csv", DemoError)
    with pytest.raises(DemoError, match="is a folder"):
        read_text(tmp_path, DemoError)
    (tmp_path / "n.txt").write_bytes(b"a\x00b")
    with pytest.raises(DemoError, match="NUL character at offset 1"):
        read_text(tmp_path / "n.txt", DemoError)
    (tmp_path / "big.txt").write_text("x" * 100)
    with pytest.raises(DemoError, match="100 bytes, at most 10"):
        read_text(tmp_path / "big.txt", DemoError, max_bytes=10)
    (tmp_path / "bom.txt").write_bytes(b"\xef\xbb\xbfhello")
    assert read_text(tmp_path / "bom.txt", DemoError) == "hello"


def test_parse_json_limits() -> None:
    with pytest.raises(ModuleError, match=r"src: JSON nested 40 levels deep, at most 32"):
        parse_json("[" * 40 + "]" * 40, "src", ModuleError)
    with pytest.raises(ModuleError, match="src: JSON nested too deeply"):
        parse_json("[" * 100_000 + "]" * 100_000, "src", ModuleError)
    with pytest.raises(ModuleError, match="NaN is not a number JSON allows"):
        parse_json('{"a": NaN}', "src", ModuleError)
    assert np.isinf(parse_json('{"a": Infinity}', "src", ModuleError, allow_nan=True)["a"])
    with pytest.raises(ModuleError, match="duplicate key 'a'"):
        parse_json('{"a": 1, "a": 2}', "src", ModuleError)
    with pytest.raises(ModuleError, match="src: invalid JSON at line 1 column 2"):
        parse_json("{", "src", ModuleError)


def test_parse_json_depth_boundary() -> None:
    doc = parse_json("[" * 32 + "]" * 32, "src", ModuleError)
    depth = 0
    while isinstance(doc, list):
        depth, doc = depth + 1, (doc[0] if doc else None)
    assert depth == 32
    with pytest.raises(ModuleError, match="nested 33 levels deep, at most 32"):
        parse_json("[" * 33 + "]" * 33, "src", ModuleError)


def test_read_toml_and_keys(tmp_path: Path) -> None:
    p = tmp_path / "t.toml"
    p.write_text("[a]\nb = \n")
    with pytest.raises(ModuleError, match=r"t\.toml: not valid TOML"):
        read_toml(p, ModuleError)
    with pytest.raises(ModuleError, match=r"where: unknown key 'requird'; accepted keys: a, b"):
        check_keys({"a": 1, "requird": 2}, ("a", "b"), "where", ModuleError)


def _npz_bytes(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def test_load_npz_truncated_missing_object_and_huge(tmp_path: Path) -> None:
    good = _npz_bytes(t=np.arange(5.0))
    p = tmp_path / "a.npz"
    p.write_bytes(good[: len(good) // 2])
    with pytest.raises(DemoError, match=r"a\.npz: not a readable \.npz \(BadZipFile"):
        load_npz(p, DemoError)
    p.write_bytes(good)
    with pytest.raises(DemoError, match=r"missing array\(s\) \['q'\]; it has \['t'\]"):
        load_npz(p, DemoError, required=("t", "q"))
    np.savez(p, o=np.array([{"a": 1}], dtype=object))
    with pytest.raises(DemoError, match="holds Python objects"):
        load_npz(p, DemoError)
    # a header declaring 10^12 doubles (8 TB) is refused before anything is allocated
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (10**12,)})  # fmt: skip
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("t.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:] + b"\x00" * 64)
    with pytest.raises(DemoError, match="declares 8000000000000 bytes"):
        load_npz(p, DemoError)
    (tmp_path / "b.npz").write_bytes(good)
    assert np.array_equal(load_npz(tmp_path / "b.npz", DemoError)["t"], np.arange(5.0))


def test_array_checks() -> None:
    with pytest.raises(DemoError, match=r"w: shape \(2,\), expected \(3,\)"):
        float_array([1, 2], "w", DemoError, shape=(3,))
    with pytest.raises(DemoError, match=r"w: expected numbers of shape \(3,\), got dtype <U1"):
        float_array(["a", "b", "c"], "w", DemoError, shape=(3,))
    with pytest.raises(DemoError, match=r"w: value nan at index \(1,\) is not finite"):
        float_array([1, np.nan, 2], "w", DemoError, shape=(3,))
    with pytest.raises(DemoError, match=r"value 1e\+300 at index \(0,\) is out of range"):
        float_array([1e300], "w", DemoError, shape=(None,), max_abs=1e6)
    with pytest.raises(DemoError, match=r"q: quaternion \[0\.0, 0\.0, 0\.0, 0\.0\] has norm 0"):
        unit_quaternions([0, 0, 0, 0], "q", DemoError)
    with pytest.raises(DemoError, match="at step 1 has norm 2"):
        unit_quaternions([[1, 0, 0, 0], [2, 0, 0, 0]], "q", DemoError)
    assert np.allclose(unit_quaternions([2, 0, 0, 0], "q", DemoError, tol=None), [1, 0, 0, 0])
    with pytest.raises(DemoError, match=r"t: time 0\.0 at step 1 does not increase"):
        increasing_time([0, 0, 1], "t", DemoError)
    with pytest.raises(DemoError, match="not finite"):
        increasing_time([0, 1, np.inf], "t", DemoError)
    with pytest.raises(DemoError, match=r"--n = 0: out of range; accepted 1\.\.5"):
        int_in_range(0, "--n", 1, 5, DemoError)
    with pytest.raises(DemoError, match=r"expected an integer 1\.\.5"):
        int_in_range(True, "--n", 1, 5, DemoError)
    with pytest.raises(DemoError, match=r"--d = inf: out of range; accepted \(0, 10\]"):
        float_in_range(float("inf"), "--d", 0, 10, DemoError, open_low=True)
    with pytest.raises(DemoError, match=r"--d = 0: out of range"):
        float_in_range(0.0, "--d", 0, 10, DemoError, open_low=True)
    assert float_in_range(10, "--d", 0, 10, DemoError) == 10.0


@FAST
@given(data=st.binary(max_size=300))
def test_any_bytes_are_text_json_toml_or_a_named_error(tmp_path: Path, data: bytes) -> None:
    p = tmp_path / "f.bin"
    p.write_bytes(data)
    for reader in (read_text, read_json, read_toml, load_npz):
        try:
            reader(p, ModuleError)
        except FlexautoError as exc:
            assert isinstance(exc, ModuleError) and str(p) in str(exc)


@FAST
@given(cut=st.integers(0, 10_000), flip=st.integers(0, 10_000), byte=st.integers(0, 255))
def test_mutated_npz_loads_or_is_a_named_error(
    tmp_path: Path, cut: int, flip: int, byte: int
) -> None:
    good = bytearray(_npz_bytes(t=np.arange(20.0), q=np.ones((20, 4))))
    good[flip % len(good)] = byte
    p = tmp_path / "m.npz"
    p.write_bytes(bytes(good[: max(1, len(good) - cut % len(good))]))
    try:
        out = load_npz(p, ModuleError)
    except ModuleError as exc:
        assert str(p) in str(exc)
    else:
        assert all(isinstance(v, np.ndarray) for v in out.values())


@FAST
@given(doc=st.recursive(st.none() | st.booleans() | st.floats() | st.text(max_size=5),
                        lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c,
                                                                            max_size=3),
                        max_leaves=20))  # fmt: skip
def test_json_values_parse_or_name_the_source(doc: object) -> None:
    text = json.dumps(doc)
    try:
        parse_json(text, "src.json", ModuleError)
    except ModuleError as exc:
        assert str(exc).startswith("src.json: ")


def test_json_text_is_strict_json() -> None:
    # run.json / assembly.json / synthesis.json held Infinity and NaN (a drive without a
    # torque limit, a metric over no samples): not JSON to any strict reader, ours included
    doc = {"inf": float("inf"), "arr": np.array([1.5, np.nan, -np.inf]), "f32": np.float32(2),
           "i": np.int64(3), "b": np.bool_(True), "t": (1, "x", None),
           "nest": [{"n": np.nan}]}  # fmt: skip
    text = json_text(doc)
    back = parse_json(text, "src", ModuleError)  # refuses NaN/Infinity literals
    assert back == {"inf": None, "arr": [1.5, None, None], "f32": 2.0, "i": 3, "b": True,
                    "t": [1, "x", None], "nest": [{"n": None}]}  # fmt: skip
    assert json_text({"a": 1}, indent=None) == '{"a": 1}'
    with pytest.raises(TypeError):
        json_text({"p": Path("x")})
