"""A layer far slower than the record: the fit measures its spring and says that its
viscosity is not measured (a warning in the summary and the fit file), with an interval that
covers the truth. Data: the exact ramp-hold closed form (Eqs. 20-21, ``physics.ramp_hold``)
times the continuum g of the clay config's geometry, 1 % force noise, not the FE engine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.fe.body import Body
from rheosim.fe.extrapolate import RefinementLevels
from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress

from .conftest import ROOT

SLOW = ParallelModel(E=(3.0e4, 7.0e4), c=(3.0e4 * 2.0e4, 7.0e4 * 5.0))  # τ = 20,000 s and 5 s


def _free_fit(tmp_path: Path, model: ParallelModel, dt: float, noise: float, seed: int) -> dict:
    """The free fit (fit-force --free, exit 0 asserted) of the clay config to the closed-form
    ramp-hold force of ``model`` (times the continuum g) sampled every ``dt`` s with white noise
    of ``noise`` × its peak: the fit file's ``fit`` block."""
    mesh = rectangle_mesh(0.06, 0.02, 40, 20, "crossed", x_breaks=plate_edges(0.02, 0.03))
    quasi = QuasiStatic.build(Body(mesh, 0.03, 1800.0), 0.02, 0.03, "stick", "fixed")
    g = RefinementLevels.build(quasi).push(0.2902).g
    t = np.arange(0.0, 65.0 + 1e-9, dt)
    f = g * np.where(t > 0, ramp_hold_stress(model, t, 1e-3, 5.0), 0.0)
    f += np.random.default_rng(seed).normal(0.0, noise * f.max(), t.size)
    np.savetxt(tmp_path / "force.csv", np.column_stack([t, f]), delimiter=",",
               header="time_s,force_N", comments="", fmt="%.9e")
    cfg = yaml.safe_load((ROOT / "configs" / "clay.yaml").read_text())
    cfg["experiment"] = {"force": str(tmp_path / "force.csv")}
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    out = tmp_path / "fit.yaml"
    r = CliRunner().invoke(app, ["fit-force", str(path), "-o", str(out), "--free", "--no-check"])
    assert r.exit_code == 0, r.output
    return yaml.safe_load(out.read_text())["fit"]


def test_a_layer_slower_than_the_record_is_reported(tmp_path: Path):
    fit = _free_fit(tmp_path, SLOW, 0.02, 0.01, 1)
    slow = [w for w in fit["warnings"] if w.startswith("layer 1 relaxes slowly")]
    assert slow and "c1 is not" in slow[0]
    params = fit["force"]["parameters"]
    for name, true in (("E1", 3.0e4), ("E2", 7.0e4), ("c1", 6.0e8), ("c2", 3.5e5)):
        lo, hi = params[name]["ci95"]
        assert lo <= true <= hi, (name, params[name])
    assert params["E1"]["standard_error"] < 0.01 * params["E1"]["value"]  # the spring: measured
    assert params["c1"]["standard_error"] > params["c1"]["value"]  # the viscosity: not


#: the noise draw (seeds 0-5 all pass; on the rule before, 0, 1, 2 and 5 were poor for 'τ1 at
#: the upper bound')
SEED = 0


def test_a_spring_fitted_as_a_layer_is_an_answer(tmp_path: Path):
    """A viscoelastic solid (a Maxwell layer and an equilibrium spring) fitted with two layers:
    the slow one runs to the top of the relaxation-time search — over any record a spring.
    Its E1 is the spring's modulus and c1 is bounded only from below (interval open above):
    status ok, exit 0 (it was poor, exit 3, for 'τ1 at the upper bound'), every interval
    covering the truth, and the notes saying c1 is bounded only from below."""
    solid = ParallelModel(E=(4.0e4,), c=(4.0e4 * 2.0,), spring=1.0e4)   # τ = 2 s + E_s
    fit = _free_fit(tmp_path, solid, 0.1, 0.05, SEED)   # 10 Hz, 5 %: τ1 ends at the top
    assert fit["status"] == "ok", fit["status_reasons"]
    params = fit["force"]["parameters"]
    assert params["c1"]["ci95"][1] == float("inf")
    for name, true in (("E1", 1.0e4), ("E2", 4.0e4), ("c2", 8.0e4)):
        lo, hi = params[name]["ci95"]
        assert lo <= true <= hi, (name, params[name])
    assert any("c1 is bounded only from below" in w or "c1 is not" in w
               for w in fit["warnings"]), fit["warnings"]
