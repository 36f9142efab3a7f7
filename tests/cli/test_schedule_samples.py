"""Parameter recovery through ``rheosim fit-force`` from the sample texture-analyser files:
a two-cycle TPA curve and a creep curve made by the FE model on a 3 × finer mesh and brought
to the continuum (``scripts/make_schedule_samples.py``: no mesh error of their own), 50 Hz,
force noise 0.5 %, distance noise 2 µm, fitted with the continuum g of the configs' 40 × 20
mesh on the exact 1D contact model (the plate lifts off; the creep step is force-controlled),
then re-simulated once with the FE model.

Asserted: the route, the truth inside every reported 95 % interval (standard errors and the
mesh uncertainty of g), and within 1 % (TPA: a 0.5 %-noise curve of 1,251 samples fixes the
moduli to ~0.3 %; g's extrapolation carries the rest) or 0.5 % (creep). A few s each.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import ROOT

runner = CliRunner()
TRUTH = {"tpa": {"E1": 2.0e4, "E2": 5.0e4, "c1": 2.0e5, "c2": 2.5e4},
         "creep": {"E1": 8.0e3, "E2": 2.0e4, "c1": 4.0e6, "c2": 2.0e4}}
WHY = {"tpa": "lifts off", "creep": "force-controlled"}
TOLERANCE = {"tpa": 0.01, "creep": 0.005}


@pytest.mark.parametrize("sample", ["tpa", "creep"])
def test_contact_fit_recovers_the_sample_constants(sample: str, tmp_path: Path) -> None:
    out = tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(ROOT / "configs" / f"{sample}.yaml"), "-o",
                            str(out), "-q"])
    assert r.exit_code == 0, r.output
    fit = yaml.safe_load(out.read_text())["fit"]
    assert fit["route"] == "1d-contact" and WHY[sample] in fit["why_route"]
    assert fit["status"] == "ok" and fit["status_reasons"] == []
    assert fit["force"]["converged"] and fit["force"]["n_starts_reaching_best"] >= 2
    for name, truth in TRUTH[sample].items():
        p = fit["force"]["parameters"][name]
        lo, hi = p["ci95"]
        assert lo <= truth <= hi, (name, p)
        assert p["value"] == pytest.approx(truth, rel=TOLERANCE[sample]), name
