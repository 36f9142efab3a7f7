"""fit-force options and modes, report inputs: CliRunner, fast settings (coarse FE step)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.commands.numbers import value

from .conftest import ROOT

runner = CliRunner()
CLAY = str(ROOT / "configs" / "clay.yaml")
FAST = ["--set", "solver.dt=0.25", "--set", "fit.starts=4", "-q"]


@pytest.fixture(scope="module")
def shape_fit(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fit") / "shape.yaml"
    r = runner.invoke(app, ["fit-shape", CLAY, "-o", str(out), *FAST])
    assert r.exit_code == 0, r.output
    return out


def _error(args: list[str]) -> str:
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 2, r.output
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.output
    return r.stderr


@pytest.mark.parametrize(
    ("extra", "part"),
    [
        (["--shape-fit", "SHAPE", "--viscosity-sum", "1e7"], "exclude each other"),
        (["--free", "--dual-moduli"], "at most one of"),
        (["--dual-moduli"], "needs the residual shape: give --shape-fit"),
        (["--viscosity-sum", "-5"], "expected a positive Σc"),
        (["--layers", "0"], "expected 1..6 Maxwell layers"),
        (["--shape-fit", "CONFIG"], "expected one of: fit, material"),
    ],
    ids=["shape+sum", "free+dual", "dual without shape", "negative sum", "zero layers",
         "config as shape fit"],
)
def test_fit_force_bad_options(extra, part, shape_fit: Path, tmp_path: Path) -> None:
    extra = [str(shape_fit) if a == "SHAPE" else CLAY if a == "CONFIG" else a for a in extra]
    out = tmp_path / "f.yaml"
    err = _error(["fit-force", CLAY, "-o", out, *extra, *FAST])
    assert part in err
    assert not out.exists()


def test_fit_force_with_given_viscosity_sum_and_layers(tmp_path: Path) -> None:
    out = tmp_path / "f.yaml"
    r = runner.invoke(app, ["fit-force", CLAY, "-o", str(out), "--viscosity-sum", "1.2e7",
                            "--layers", "3", *FAST])
    assert r.exit_code == 3, r.output   # three layers for two-layer data: undetermined, poor
    fit = yaml.safe_load(out.read_text())
    assert fit["fit"]["status"] == "poor"
    assert any("do not determine" in s for s in fit["fit"]["status_reasons"])
    assert fit["fit"]["mode"] == "viscosity-sum" and fit["fit"]["poisson_source"] == "config"
    c = [b["c"] for b in fit["material"]["branches"]]
    assert len(c) == 3 and sum(c) == pytest.approx(1.2e7, rel=1e-9)  # Σc is held exactly


def test_joint_mode_from_the_config(shape_fit: Path, tmp_path: Path) -> None:
    out = tmp_path / "j.yaml"
    """fit.mode: joint with fit.weights: λ = shape / (force + shape); both errors reported."""
    args = ["fit-force", CLAY, "-o", str(out), "--set", "fit.mode=joint", "--set",
            "fit.weights.shape=3", *FAST]
    assert "needs the residual shape" in _error(args)
    r = runner.invoke(app, [*args, "--shape-fit", str(shape_fit)])
    assert r.exit_code == 0, r.output
    fit = yaml.safe_load(out.read_text())["fit"]
    assert fit["mode"] == "joint" and fit["joint"]["weight"] == pytest.approx(0.75)
    assert {"force_rmse_N", "residual_depth_error"} <= set(fit["joint"])


def test_joint_mode_shows_the_joint_fit(shape_fit: Path, tmp_path: Path) -> None:
    """Summary and report show the joint fit (the model written), with its own SEs, not the
    free starting fit's (issue 8, §3)."""
    from rheosim.commands.fit_force import ForceRequest, run_fit_force
    from rheosim.commands.report import _force_statistics
    from rheosim.io.fitfiles import read_fit_file

    out = tmp_path / "j.yaml"
    summary = run_fit_force(CLAY, out, shape_fit, ForceRequest(selfcheck=False),
                            overrides=["fit.mode=joint", "fit.weights.shape=3",
                                       "solver.dt=0.25", "fit.starts=4"])
    doc = yaml.safe_load(out.read_text())
    joint, free = doc["fit"]["joint"]["parameters"], doc["fit"]["force"]["parameters"]
    assert [b["E"] for b in doc["material"]["branches"]] == [joint["E1"]["value"],
                                                             joint["E2"]["value"]]
    # the joint fit moved away from the free start, and has its own, finite SEs
    assert abs(joint["c1"]["value"] / free["c1"]["value"] - 1) > 1e-3
    assert all(0 < p["standard_error"] < 0.5 * p["value"] for p in joint.values())
    assert joint["c1"]["standard_error"] != pytest.approx(free["c1"]["standard_error"], rel=1e-3)
    rows = dict(summary.rows)
    assert rows["c1"].startswith(value(joint["c1"]["value"], joint["c1"]["standard_error"]))
    assert rows["e(θ) (Eq. 33)"] == f"{doc['fit']['joint']['force_cost_N2']:.4g} N²"
    assert rows["free starting fit: e(θ)"] == f"{doc['fit']['force']['cost_N2']:.4g} N²"
    md = _force_statistics(out, doc["fit"], read_fit_file(out))  # typed: its estimates
    assert "joint Jacobian" in md
    # the report's one format (rheosim.commands.numbers): value ± SE of the joint fit
    assert value(joint["c1"]["value"], joint["c1"]["standard_error"]) in md


def test_report_without_fits_and_bad_inputs(tmp_path: Path) -> None:
    res = tmp_path / "r.h5"
    r = runner.invoke(app, ["simulate", CLAY, "-o", str(res), *FAST])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["report", str(res), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Simulation against the experiment" in md and "Table I" not in md
    err = _error(["report", tmp_path / "none.h5", "-o", tmp_path / "rep2"])
    assert "results file not found" in err and not (tmp_path / "rep2").exists()
    err = _error(["report", res, CLAY, "-o", tmp_path / "rep3"])
    assert "clay.yaml" in err and not (tmp_path / "rep3").exists()


def test_force_only_self_check_without_markers(tmp_path: Path) -> None:
    """Without markers the FE re-simulation compares the force only (up to release)."""
    out = tmp_path / "f.yaml"
    r = runner.invoke(app, ["fit-force", CLAY, "-o", str(out), "--set", "experiment.markers=null",
                            *FAST])
    assert r.exit_code == 0, r.output
    check = yaml.safe_load(out.read_text())["fit"]["selfcheck"]
    assert set(check) == {"fe_force_rmse", "fe_force_cost", "fe_force_rmse_relative"}
    # the fitted model re-simulated on the FE mesh (dt = 0.25 s) stays near the 0.5 % noise
    assert check["fe_force_rmse_relative"] < 0.02
    r = runner.invoke(app, ["fit-shape", CLAY, "-o", str(tmp_path / "s.yaml"), "--set",
                            "experiment.markers=null", *FAST])
    assert r.exit_code == 2 and "experiment.markers is required" in r.stderr


def test_no_check_and_compare_layers_flags(tmp_path: Path) -> None:
    """--no-check skips the FE re-simulation and says so (fit file, summary, report);
    --compare-layers (off by default) adds the AIC/BIC comparison of n = 1..4 free fits."""
    out = tmp_path / "f.yaml"
    fast = [a for a in FAST if a != "-q"]
    r = runner.invoke(app, ["fit-force", CLAY, "-o", str(out), "--no-check", *fast])
    assert r.exit_code == 0, r.output
    assert "skipped (--no-check)" in r.stdout
    fit = yaml.safe_load(out.read_text())["fit"]
    assert fit["selfcheck"] is None and "not re-simulated" in fit["selfcheck_skipped"]
    assert "layer_selection" not in fit  # opt-in
    res = tmp_path / "r.h5"
    assert runner.invoke(app, ["simulate", CLAY, "-o", str(res), *FAST]).exit_code == 0
    r = runner.invoke(app, ["report", str(res), str(out), "-o", str(tmp_path / "rep"), "-q"])
    assert r.exit_code == 0, r.output
    assert "skipped (--no-check)" in (tmp_path / "rep" / "report.md").read_text()
    out2 = tmp_path / "g.yaml"
    r = runner.invoke(app, ["fit-force", CLAY, "-o", str(out2), "--compare-layers", *FAST])
    assert r.exit_code == 0, r.output
    fit2 = yaml.safe_load(out2.read_text())["fit"]
    assert fit2["layer_selection"]["n_layers"] == [1, 2, 3, 4]
    assert fit2["layer_selection"]["best_bic"] == 2  # the sample data hold two layers
    assert set(fit2["selfcheck"]) >= {"fe_force_rmse", "fe_held_rms"}  # check on by default
    help_text = runner.invoke(app, ["fit-force", "--help"]).stdout
    assert "--no-check" in help_text and "--compare-layers" in help_text


def test_outline_markers_outside_the_body_through_the_cli(tmp_path) -> None:
    """Issue 8: noisy outline markers are projected (fit file and summary say how many and how
    far); one 0.2 mm outside (10 σ of the 20 µm noise) is refused after the fit with its row,
    distance and the noise-derived tolerance; one 1 mm outside already when the data are read."""
    from .conftest import copy_data, edited

    data = copy_data(tmp_path)
    cfg = tmp_path / "clay.yaml"
    cfg.write_text((ROOT / "configs" / "clay.yaml").read_text()
                   .replace("../sample_data/clay/", f"{data}/"))
    fast = ["--set", "geometry.mesh.nx=12", "--set", "geometry.mesh.ny=4", "--set",
            "fit.starts=4"]
    out = tmp_path / "shape.yaml"
    r = runner.invoke(app, ["fit-shape", str(cfg), "-o", str(out), *fast],
                      env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    shape = yaml.safe_load(out.read_text())["fit"]["shape"]
    assert shape["n_projected"] > 5 and 0 < shape["max_projection_distance"] < 1e-4
    assert shape["marker_tolerance"] == pytest.approx(5 * shape["marker_noise"])
    assert "projected onto the outline" in r.stdout
    lines = (data / "markers.csv").read_text().splitlines()
    x0, y0, *rest = lines[3].split(",")  # row 3 of the file: the 3rd top-surface marker
    for lift, where in ((2e-4, "projection tolerance"), (2e-3, "0.05 of the body")):
        bad = [*lines[:3], ",".join([x0, f"{0.02 + lift:.7e}", *rest]), *lines[4:]]
        (data / "markers.csv").write_text("\n".join(bad) + "\n")
        out.unlink(missing_ok=True)
        r = runner.invoke(app, ["fit-shape", str(cfg), "-o", str(out), *fast])
        assert r.exit_code == 2, r.output
        err = r.stderr.strip()
        assert err.count("\n") == 0 and "markers.csv:4: columns x0,y0" in err, err
        assert f"{lift:.3g} m outside the body" in err and where in err, err
        assert "experiment.marker_tolerance" in err and not out.exists()
    edited(cfg, "final_time: 265.0", "final_time: 265.0\n  marker_tolerance: 3.0e-3")
    r = runner.invoke(app, ["fit-shape", str(cfg), "-o", str(out), *fast])
    # an explicit tolerance admits it, with a warning; the marker 2 mm off then spoils the
    # final shape (residuals 10 × the noise): the fit is written and called poor (exit 3)
    assert r.exit_code == 3, r.output
    assert "projected" in " ".join(yaml.safe_load(out.read_text())["fit"]["warnings"])
