"""A TPA exported in grams-force: the report gives adhesiveness in g·s beside N·s (instrument
software and published tables use g·s), the same figure scaled by 1000/9.80665, its SE too."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import ROOT

GF = 9.80665e-3  # N per gram-force


def _report(tmp_path: Path, export: Path, name: str) -> str:
    text = (ROOT / "configs" / "tpa.yaml").read_text()
    text = text.replace("../sample_data/tpa/tpa.csv", str(export))
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(text)
    runner = CliRunner()
    res = tmp_path / f"{name}.h5"
    r = runner.invoke(app, ["simulate", str(cfg), "-o", str(res), "-q"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["report", str(res), "-o", str(tmp_path / f"rep_{name}"), "-q"])
    assert r.exit_code == 0, r.output
    return (tmp_path / f"rep_{name}" / "report.md").read_text()


def _cell(report: str, label: str) -> str:
    row = next(line for line in report.splitlines() if line.startswith(f"| {label} |"))
    return row.split("|")[3].strip()


def test_adhesiveness_in_g_s_for_a_grams_export(tmp_path: Path):
    data = np.loadtxt(ROOT / "sample_data" / "tpa" / "tpa.csv", delimiter=",", skiprows=1)
    t, d_mm, f = data.T
    f = f - 0.3 * np.exp(-0.5 * ((t - 8.5) / 0.4) ** 2)  # adhesion: the gel pulls on the way up
    newtons = tmp_path / "tpa_n.csv"
    newtons.write_text("time_s,distance_mm,force_N\n" + "\n".join(
        f"{ti:.3f},{di:.5f},{fi:.6f}" for ti, di, fi in zip(t, d_mm, f, strict=True)))
    grams = tmp_path / "tpa_g.csv"
    grams.write_text("Force (g),Distance (mm),Time (sec)\n" + "\n".join(
        f"{fi / GF:.6f},{di:.5f},{ti:.3f}" for ti, di, fi in zip(t, d_mm, f, strict=True)))
    in_g = _report(tmp_path, grams, "grams")
    in_n = _report(tmp_path, newtons, "newtons")
    assert "adhesiveness (the export's unit)" in in_g and "g·s" in in_g
    assert "adhesiveness (the export's unit)" not in in_n
    n_s, g_s = _cell(in_g, "adhesiveness"), _cell(in_g, "adhesiveness (the export's unit)")
    assert _cell(in_n, "adhesiveness") == n_s  # the same record, read in another unit

    def number(cell: str) -> float:
        return float(re.match(r"[-\d.]+", cell).group())

    assert "within noise" not in n_s  # ~0.31 N·s of adhesion, 28 SE above the noise
    assert number(g_s) / number(n_s) == pytest.approx(1 / GF, rel=0.01)
