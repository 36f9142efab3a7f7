"""The paper's whole workflow through the CLI on both sample experiments (CliRunner).

The sample data are data without mesh error (scripts/make_sample_data.py: continuum g and
push field from a 96 × 32 mesh family extrapolated to zero cell size) from the paper's
parameters, with 0.5 % force noise and 20 µm noise on 37 outline markers. The fits run on the
configs' 40 × 20 mesh with the default ``fit.mesh: continuum``, so the truth must lie within the
reported uncertainty (statistical SE and mesh uncertainty), with no mesh bias left to allow
for. The run is shared by the tests of one sample (module fixture).
"""

from __future__ import annotations

import re

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.io.config import load_config

from .conftest import ROOT

runner = CliRunner()
TRUTH = {  # the parameters that made the sample data (paper Table I clay set 1, Table II)
    "clay": {"poisson": 0.2902, "E": [3.1753e4, 7.2168e4], "c": [1.3291e7, 6.9737e5]},
    "sweets": {"poisson": 0.3353, "E": [1.0553e4, 3.7340e4], "c+alpha": [1.3212e7, 1.16021e5]},
}


def _ok(args: list[str]) -> str:
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 0, r.output
    return r.stdout


@pytest.fixture(scope="module", params=["clay", "sweets"])
def workflow(request, tmp_path_factory):
    name = request.param
    out = tmp_path_factory.mktemp(name)
    cfg = ROOT / "configs" / f"{name}.yaml"
    summaries = {"fit-shape": _ok(["fit-shape", cfg, "-o", out / "shape.yaml"])}
    _ok(["fit-force", cfg, "-o", out / "free.yaml", "--shape-fit", out / "shape.yaml", "--free",
         "--compare-layers", "-q"])
    summaries["fit-force"] = _ok(["fit-force", cfg, "-o", out / "sum.yaml", "--shape-fit",
                                  out / "shape.yaml"])
    _ok(["fit-force", cfg, "-o", out / "dual.yaml", "--shape-fit", out / "shape.yaml",
         "--dual-moduli", "-q"])
    _ok(["simulate", cfg, "-o", out / "results.h5", "--material", out / "dual.yaml", "--plots",
         out / "plots", "-q"])
    r = runner.invoke(app, [str(a) for a in ["report", out / "results.h5", out / "shape.yaml",
                                             out / "free.yaml", out / "sum.yaml",
                                             out / "dual.yaml", "-o", out / "report"]])
    assert r.exit_code == 0, r.output
    fits = {k: yaml.safe_load((out / f"{k}.yaml").read_text()) for k in
            ("shape", "free", "sum", "dual")}
    summaries["report"] = r.stdout
    return name, out, fits, summaries


def test_summaries_use_the_one_number_format(workflow) -> None:
    """Issue 19 §5: the command summaries write numbers as the report does (value to the digit
    of its SE, powers of ten as ×10ⁿ, lengths with an SI prefix): no computer e-notation
    (``1.3922e+07``) and no bare metres below a millimetre (``9.1589e-04 m``)."""
    _, _, _, summaries = workflow
    for command, text in summaries.items():
        assert not re.search(r"\d[eE][+-]?\d", text), (command, text)
    shape = summaries["fit-shape"]
    assert re.search(r"\)×10[⁰¹²³⁴⁵⁶⁷⁸⁹]+ Pa·s", shape), shape  # Σc: (value ± SE)×10ⁿ
    assert " µm / " in shape, shape  # the RMS marker errors, tens of µm


def test_shape_fit_recovers_poisson_and_viscosity_sum(workflow) -> None:
    name, _, fits, _ = workflow
    fit = fits["shape"]["fit"]
    s = fit["shape"]
    # γ of the continuum: within 0.005 (the target) and 3 combined SEs (SE ~0.001)
    err = abs(fit["poisson"] - TRUTH[name]["poisson"])
    assert err < 0.005 and err < 3 * np.hypot(s["poisson_se"], s["poisson_mesh_se"])
    assert fits["shape"]["material"]["poisson"] == fit["poisson"]
    assert s["n_markers"] == 37 and 8 <= s["n_projected"] <= 30  # outline markers, noisy
    assert s["held_rms"] < 3 * 20e-6 * np.sqrt(2)  # ~ the 20 µm tracking noise
    assert s["marker_noise"] == pytest.approx(20e-6, rel=0.35)


def test_free_force_fit_returns_table_one_set_one(workflow) -> None:
    name, _, fits, _ = workflow
    f = fits["free"]["fit"]["force"]
    truth = TRUTH[name]
    c_true = truth.get("c", truth.get("c+alpha"))
    # no mesh bias is left: every E_i and c_i within 3 combined SEs (statistical and mesh) of
    # the truth, and within max(1 %, 3 SE) as the target says
    mesh_rel = f["mesh_rel_se"]
    assert 0 < mesh_rel < 0.005
    for k, values in (("E", truth["E"]), ("c", c_true)):
        for i, v_true in enumerate(values, start=1):
            p = f["parameters"][f"{k}{i}"]
            rel, rel_se = abs(p["value"] / v_true - 1), p["standard_error"] / p["value"]
            assert rel < 3 * np.hypot(rel_se, mesh_rel), (k, i, rel)
            assert rel < max(0.01, 3 * rel_se)
    assert f["n_reached_best"] >= f["n_starts"] // 2
    assert fits["free"]["fit"]["layer_selection"]["best_bic"] == 2  # the data hold two layers
    # the fit file's material block is a valid config material, and is the fitted model
    m = fits["free"]["material"]
    assert [b["E"] for b in m["branches"]] == f["E"]


def test_paper_contradiction_and_dual_moduli_resolution(workflow) -> None:
    """§V: honouring Σc costs force accuracy; the dual-moduli model gets force and shape."""
    name, _, fits, _ = workflow
    free, fixed, dual = (fits[k]["fit"]["selfcheck"] for k in ("free", "sum", "dual"))
    assert dual["fe_force_rmse_relative"] < 0.02  # issue 4: ≤ 2 % of the peak
    assert abs(dual["fe_residual_depth_error"]) < 0.05  # issue 4: ≤ 5 % of the residual depth
    if name == "sweets":  # the linear model cannot do both for sweets (Fig. 8)
        assert abs(free["fe_residual_depth_error"]) > 0.5
        assert fixed["fe_force_rmse"] > 5 * free["fe_force_rmse"]
    else:  # clay's two Σc values are close (Table I): both linear fits do reasonably
        assert abs(free["fe_residual_depth_error"]) < 0.1


def test_simulate_with_fitted_material_writes_documented_layout(workflow) -> None:
    _, out, fits, _ = workflow
    with h5py.File(out / "results.h5") as f:
        for name in ("mesh/nodes", "mesh/triangles", "time", "plate_force", "displacement",
                     "shapes/initial", "shapes/held", "shapes/final", "experiment/force",
                     "experiment/markers/final"):
            assert "units" in f[name].attrs
        n_nodes = f["mesh/nodes"].shape[0]
        assert f["displacement"].shape[1:] == (n_nodes, 2)
        assert f["displacement"].dtype == np.float64
        assert "material" in f.attrs["config"]
        np.testing.assert_allclose(f["model/alpha"][()], fits["dual"]["fit"]["dual"]["alpha"])
        # the re-run of the fitted model reproduces the measured force to ~ the 0.5 % noise
        t, fe = f["time"][()], f["plate_force"][()]
        et, ef = f["experiment/time"][()], f["experiment/force"][()]
        rmse = np.sqrt(np.mean((np.interp(et, t, fe) - ef) ** 2))
        assert rmse < 0.01 * ef.max()
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["force.png", "mesh.png",
                                                                 "shapes.png"]


def test_report_has_paper_tables_and_errors(workflow) -> None:
    _, out, fits, summaries = workflow
    md = (out / "report" / "report.md").read_text()
    for part in ("## Table I", "## Table II", "e(θ) (N²)", "c₁+…+cₙ (", "α_i ",
                 "## FE re-simulation", "Model selection", "force.png"):
        assert part in md, part
    gamma = f"{fits['free']['fit']['poisson']:.4f}"
    assert gamma in md
    for png in ("force.png", "shapes.png", "mesh.png"):
        assert (out / "report" / png).stat().st_size > 10_000
    assert "force RMSE" in summaries["report"]  # the summary table


def test_fit_file_material_block_is_usable_in_a_config(workflow) -> None:
    name, out, fits, _ = workflow
    loaded = load_config(ROOT / "configs" / f"{name}.yaml", material=out / "dual.yaml")
    assert [b.alpha for b in loaded.config.material.branches] == fits["dual"]["fit"]["dual"][
        "alpha"]
