"""material.strain: finite from the command line (issue 20): simulate, fit-force, report,
export, and the modes that refuse finite strain.

The fit is checked on data the finite-strain engine made with known constants on the config's
own mesh (a small cylinder, one 30 % bite held 2 s, the plate then lifted 0.5 mm clear of the
top), written as a texture analyser exports it (Stable Micro Systems Exponent: a title line,
``Force (g)``, distance from the probe's start, 1 s of approach with a load-cell offset) and
read as written — by the ``{file: ...}`` step too —, with ``fit.mesh: as-given``: the fit's
constants are the mesh's (mesh_scale 1, no move to the continuum), so they must be the truth
within 3 SE, from a start (the small-strain fit) that is not the truth. (The move to the
continuum, ``fit.mesh: continuum``, is checked against an exact continuum fit in
tests/fit/test_finite_fit.py and on configs/tpa_large.yaml by make demo.) Small mesh and short
record, so the file runs in about two minutes.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from .conftest import CYLINDER_3X3, engine_record, invoke

CONFIG = CYLINDER_3X3 + """\
material:
  strain: finite
  stiffening: {law: mooney-rivlin, w: 0.3}
  density: 1050.0
  poisson: 0.45
  branches:
    - {type: maxwell, E: 3.0e4, c: 6.0e4}
    - {type: maxwell, E: 6.0e4, c: 1.8e4}
protocol:
  plate: {radius: 0.025, contact: stick}
  floor: fixed
  steps:
    - {file: export.txt}
solver:
  rtol: 1.0e-4
  output_interval: 0.5
experiment:
  force: export.txt
fit:
  layers: 2
  mode: free
  mesh: as-given
"""
TRUTH = {"E1": 3.0e4, "c1": 6.0e4, "E2": 6.0e4, "c2": 1.8e4, "w": 0.3}  # τ = 2 s, 0.3 s


GF = 9.80665e-3  # N per gram-force
#: the sampling interval, s: 200 Hz, as texture analysers record (the contact found from the
#: force is then within a sample, 5 µm of travel; at 25 Hz the 40 µm moved w by 0.4)
DT = 0.005
#: the plate's path from first touch (s, m, + down): 30 % in 3 s, held 2 s, 0.5 mm clear
PATH = ((0.0, 0.0), (3.0, 0.003), (5.0, 0.003), (8.5, -0.0005), (9.0, -0.0005))


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> Path:
    """The config and its export: the engine's force with 0.5 % noise at 200 Hz, after 1 s
    of approach at 1 mm/s with a 0.04 N load-cell offset, in grams."""
    d = tmp_path_factory.mktemp("finite")
    cfg_path = d / "large.yaml"
    cfg_path.write_text(CONFIG)
    (d / "path.csv").write_text("time_s,displacement_mm\n" + "\n".join(
        f"{t},{1e3 * x}" for t, x in PATH) + "\n")
    protocol, sim = engine_record(cfg_path, ("protocol.steps=[{file: path.csv}]",))
    t = np.arange(0.0, protocol.total_time + 1e-9, DT)
    f = sim.force_at(t)
    rng = np.random.default_rng(7)
    f = f + rng.normal(0.0, 0.005 * f.max(), t.size)
    approach = np.arange(-1.0, 0.0, DT)            # s before first touch
    time = np.concatenate([approach, t]) + 1.0
    dist = np.concatenate([approach, 1e3 * protocol.plate_displacement(t)]) + 1.0  # mm
    force = np.concatenate([rng.normal(0.0, 0.005 * f.max(), approach.size), f]) + 0.04
    rows = "\r\n".join(f"{c / GF:.4f}\t{b:.5f}\t{a:.3f}"
                        for a, b, c in zip(time, dist, force, strict=True))
    (d / "export.txt").write_text("Gel cylinder TPA, 30 %\r\nForce (g)\tDistance (mm)\t"
                                  "Time (sec)\r\n" + rows + "\r\n", newline="")
    return cfg_path


def test_fit_simulate_report_and_refusals(case: Path, tmp_path: Path) -> None:
    """One test, so that one worker runs the fit (a module fixture would run on each)."""
    fitted = case.parent / "fit.yaml"
    code, err = invoke(["fit-force", case, "-o", fitted, "-q"])
    assert code == 0, err
    doc = yaml.safe_load(fitted.read_text())
    fit, material = doc["fit"], doc["material"]
    start = fit["provenance"]["data_import"]["experiment.force"]["start"]
    assert start["contact_time_s"] == pytest.approx(1.0, abs=0.05)  # the approach cut
    assert fit["strain"] == "finite" and fit["route"] == "fe-in-the-loop"
    assert fit["force"]["sensitivities"] == "direct differentiation"
    assert material["strain"] == "finite" and material["stiffening"]["law"] == "mooney-rivlin"
    assert fit["force"]["mesh_scale"] == 1.0 and "mesh_check" not in fit  # as-given
    for name, truth in TRUTH.items():
        p = fit["force"]["parameters"][name]
        got, se = p["value"], p["standard_error"]
        assert abs(got - truth) <= 3 * se + 1e-3 * truth, (name, got, se, truth)
        assert p["ci95"][0] < got < p["ci95"][1]
    cmp = fit["model_comparison"]
    assert cmp["finite"]["aic"] < cmp["small"]["aic"] - 10  # 30 %: the finite model is needed
    assert cmp["finite"]["force_rmse_N"] < cmp["small"]["force_rmse_N"]

    res = tmp_path / "r.h5"
    code, err = invoke(["simulate", case, "-o", res, "--material", fitted, "-q"])
    assert code == 0, err
    with h5py.File(res) as f:
        assert f["model"].attrs["strain"] == "finite"
        assert f["model"].attrs["stiffening_law"] == "mooney-rivlin"
    code, err = invoke(["report", res, fitted, "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Finite strain: every Maxwell branch" in md
    assert "Small and finite strain on the same" in md
    # the finite-strain fields (tests/cli/test_export_finite.py checks them)
    code, err = invoke(["export", res, "-o", tmp_path / "fields", "-q"])
    assert code == 0, err
    assert (tmp_path / "fields" / "fields.xdmf").exists()


def test_small_strain_modes_are_refused_at_finite_strain(case: Path, tmp_path: Path) -> None:
    code, err = invoke(["fit-force", case, "-o", tmp_path / "d.yaml", "--viscosity-sum", "1e5",
                        "-q"])
    assert code == 2 and "small-strain relations" in err, err
    assert not (tmp_path / "d.yaml").exists()
