"""Shared helpers for the CLI-layer tests: sample configs and edited copies of them."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


@pytest.fixture
def clay_copy(tmp_path: Path) -> Path:
    """A copy of configs/clay.yaml whose data paths point at the repo's sample data."""
    text = (ROOT / "configs" / "clay.yaml").read_text()
    text = text.replace("../sample_data/", f"{ROOT}/sample_data/")
    path = tmp_path / "clay.yaml"
    path.write_text(text)
    return path


def edited(path: Path, old: str, new: str) -> Path:
    """Replace ``old`` (which must occur) by ``new`` in the file, in place; return the path."""
    text = path.read_text()
    assert old in text, f"test setup: {old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))
    return path


def copy_data(tmp_path: Path, sample: str = "clay") -> Path:
    """Copy sample_data/<sample> into tmp_path and return the folder."""
    dst = tmp_path / sample
    shutil.copytree(ROOT / "sample_data" / sample, dst)
    return dst
