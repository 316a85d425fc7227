"""The shipped data is found in a checkout, under an install prefix, or via $FLEXAUTO_DATA."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from flexauto import paths


def test_checkout_folders(repo_root: Path) -> None:
    for name in ("modules_xml", "scenes", "configs"):
        assert paths.data_dir(name) == repo_root / name


def test_env_override_and_prefix(
    repo_root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shutil.copytree(repo_root / "configs", tmp_path / "data" / "configs")
    monkeypatch.setenv("FLEXAUTO_DATA", str(tmp_path / "data"))
    assert paths.data_dir("configs") == tmp_path / "data" / "configs"
    monkeypatch.delenv("FLEXAUTO_DATA")
    monkeypatch.setattr(paths, "_CHECKOUT", tmp_path / "nowhere")
    share = tmp_path / "prefix" / "share" / "flexauto" / "scenes"
    share.mkdir(parents=True)
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "prefix"))
    assert paths.data_dir("scenes") == share
