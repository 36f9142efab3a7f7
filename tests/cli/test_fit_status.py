"""The honest outcome of a fit through the CLI: a fit that fails its checks is written with
``fit.status: poor`` and its reasons, prints them and exits 3; ``--accept-poor`` makes that 0;
a good fit has ``fit.status: ok``. Cases: too few layers for a TPA (force RMSE ≫ noise), one
marker, duplicated marker rows, a force record cut to the first part of the test."""

from __future__ import annotations

from pathlib import Path

import yaml
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import ROOT, edited

runner = CliRunner()
FAST = ["--set", "fit.mesh=as-given", "--no-check", "-q"]


def _tpa(tmp_path: Path) -> Path:
    text = (ROOT / "configs" / "tpa.yaml").read_text()
    path = tmp_path / "tpa.yaml"
    path.write_text(text.replace("../sample_data/", f"{ROOT}/sample_data/"))
    return path


def test_too_few_layers_exit_3_and_accept_poor(tmp_path: Path) -> None:
    cfg, out = _tpa(tmp_path), tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "--layers", "1", *FAST])
    assert r.exit_code == 3, r.output
    fit = yaml.safe_load(out.read_text())["fit"]
    assert fit["status"] == "poor" and any("RMSE" in s for s in fit["status_reasons"])
    assert "fit status: poor" in r.stderr
    # -q keeps stderr clear of the summary and warnings, but not of why the fit is poor
    reasons = [ln for ln in r.stderr.splitlines() if ln.startswith("warning: ")]
    assert any("RMSE" in ln for ln in reasons), r.stderr
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "--layers", "1",
                            "--accept-poor", *FAST])
    assert r.exit_code == 0, r.output
    assert yaml.safe_load(out.read_text())["fit"]["status"] == "poor"


def test_a_good_schedule_fit_is_ok(tmp_path: Path) -> None:
    cfg, out = _tpa(tmp_path), tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), *FAST])
    assert r.exit_code == 0, r.output
    fit = yaml.safe_load(out.read_text())["fit"]
    assert fit["status"] == "ok" and fit["status_reasons"] == []
    assert fit["force"]["stop_reason"] in ("gradient", "cost", "no descent", "step")
    assert fit["force"]["scaled_gradient"] < 1e-3


def _markers(clay_copy: Path, tmp_path: Path, rows) -> Path:
    lines = (ROOT / "sample_data" / "clay" / "markers.csv").read_text().splitlines()
    (tmp_path / "m.csv").write_text("\n".join([lines[0], *[lines[1 + k] for k in rows]]) + "\n")
    if str(tmp_path / "m.csv") in clay_copy.read_text():
        return clay_copy
    return edited(clay_copy, f"{ROOT}/sample_data/clay/markers.csv", str(tmp_path / "m.csv"))


def test_one_marker_and_duplicated_markers_are_poor(clay_copy: Path, tmp_path: Path) -> None:
    cfg = _markers(clay_copy, tmp_path, [0])
    out = tmp_path / "shape.yaml"
    r = runner.invoke(app, ["fit-shape", str(cfg), "-o", str(out), "-q",
                            "--set", "fit.mesh=as-given"])
    assert r.exit_code == 3, r.output
    reasons = yaml.safe_load(out.read_text())["fit"]["status_reasons"]
    assert any("at least 3" in s for s in reasons)
    n = len((ROOT / "sample_data" / "clay" / "markers.csv").read_text().splitlines()) - 1
    cfg = _markers(clay_copy, tmp_path, [*range(n), 0, 1])
    r = runner.invoke(app, ["fit-shape", str(cfg), "-o", str(out), "-q",
                            "--set", "fit.mesh=as-given"])
    assert r.exit_code == 3, r.output
    assert any("duplicated" in s for s in yaml.safe_load(out.read_text())["fit"]["status_reasons"])


def test_a_record_cut_short_is_poor(clay_copy: Path, tmp_path: Path) -> None:
    lines = (ROOT / "sample_data" / "clay" / "force.csv").read_text().splitlines()
    head = [ln for ln in lines[1:] if ln and not ln.startswith("#")]
    keep = [ln for ln in head if float(ln.split(",")[0]) <= 10.0]
    (tmp_path / "f.csv").write_text("\n".join([lines[0], *keep]) + "\n")
    cfg = edited(clay_copy, f"{ROOT}/sample_data/clay/force.csv", str(tmp_path / "f.csv"))
    out = tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "--free", *FAST])
    assert r.exit_code == 3, r.output
    reasons = yaml.safe_load(out.read_text())["fit"]["status_reasons"]
    assert any("record ends" in s for s in reasons), reasons


def test_compare_layers_on_a_schedule(tmp_path: Path) -> None:
    """--compare-layers on a TPA: n = 1..4 on the same route with AIC/BIC; the sample's two
    layers (its truth) win by BIC."""
    cfg, out = _tpa(tmp_path), tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "--compare-layers",
                            "--accept-poor", *FAST])
    assert r.exit_code == 0, r.output
    sel = yaml.safe_load(out.read_text())["fit"]["layer_selection"]
    assert [f["layers"] for f in sel["fits"]] == [1, 2, 3, 4]
    assert sel["best_by_bic"] == 2
