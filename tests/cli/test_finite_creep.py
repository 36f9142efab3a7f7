"""A creep test at large strain fitted with ``material.strain: finite`` (issue 20 §4 for the
tests labs run: a plate force held, the plate then taken away).

The record is the finite-strain engine's own (``simulate_finite`` at rtol 1e-6 on the config's
mesh, ``fit.mesh: as-given``, so the fit's constants are the mesh's and must be the truth): a
soft cylinder under a 3 N platen sinks by ~25 % of its height over 4 s, in rheosim's CSV with
2 µm of distance noise and 0.5 % force noise at 200 Hz. Its observable is the plate position
(direct-differentiation sensitivities of force-controlled steps,
tests/fe/finite/test_sensitivity.py). The fit starts at the small-strain fit's constants (the
1D creep route), which at this strain are not the truth; every constant must come back within
3 SE (+0.1 % for the forward model's own time error), and the model comparison must see that
the finite model is needed. One force level leaves w traded against the moduli along a valley
(SE of w ~0.2): this noise draw puts the minimum ~2 SE along it for every constant together
(one 2σ event in the valley's direction, not five; draws 4 and 5 land within 1.1 SE), so the
test asks for the issue's 3 SE, not each 95 % interval.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from .conftest import CYLINDER_3X3, engine_record, invoke

CONFIG = CYLINDER_3X3 + """\
material:
  strain: finite
  stiffening: {law: mooney-rivlin, w: 0.3}
  density: 1000.0
  poisson: 0.4
  branches:
    - {type: maxwell, E: 3.0e4, c: 6.0e4}
    - {type: maxwell, E: 6.0e4, c: 1.8e4}
protocol:
  plate: {radius: 0.02, contact: stick}
  floor: fixed
  steps:
    - {force: 3.0, time: 4.0}
    - {release: 1.0}
solver: {rtol: 1.0e-4, output_interval: 0.5}
experiment:
  force: creep.csv
fit:
  layers: 2
  mode: free
  mesh: as-given
"""
TRUTH = {"E1": 3.0e4, "c1": 6.0e4, "E2": 6.0e4, "c2": 1.8e4, "w": 0.3}  # τ = 2 s, 0.3 s
DT = 0.005  # s: 200 Hz


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("finite_creep")
    cfg_path = d / "creep.yaml"
    cfg_path.write_text(CONFIG)
    (d / "creep.csv").write_text("time_s,distance_mm,force_N\n0,0,0\n1,0,0\n")  # replaced
    protocol, sim = engine_record(cfg_path, ())
    t = np.arange(0.0, protocol.total_time + 1e-9, DT)
    pos = np.interp(t, sim.time, np.nan_to_num(sim.plate_position))  # 0 once the plate is off
    force = np.where((t > 0.0) & (t <= 4.0), 3.0, 0.0)  # at rest at t = 0, as recorded
    rng = np.random.default_rng(3)
    pos = pos + rng.normal(0.0, 2e-6, t.size)
    force = force + rng.normal(0.0, 0.015, t.size)
    rows = "\n".join(f"{a:.3f},{1e3 * b:.6f},{c:.5f}" for a, b, c in zip(t, pos, force,
                                                                       strict=True))
    (d / "creep.csv").write_text("time_s,distance_mm,force_N\n" + rows + "\n")
    height = 0.01  # m, the config's
    assert 0.2 * height < float(np.nanmax(sim.plate_position)) < 0.4 * height
    return cfg_path


def test_finite_creep_fit_recovers_the_constants(case: Path) -> None:
    fitted = case.parent / "fit.yaml"
    code, err = invoke(["fit-force", case, "-o", fitted, "-q"])
    assert code == 0, err
    fit = yaml.safe_load(fitted.read_text())["fit"]
    assert fit["strain"] == "finite" and fit["status"] == "ok", fit.get("status_reasons")
    for name, truth in TRUTH.items():
        p = fit["force"]["parameters"][name]
        got, se = p["value"], p["standard_error"]
        assert abs(got - truth) <= 3 * se + 1e-3 * truth, (name, got, se, truth)
        assert p["ci95"][0] < got < p["ci95"][1]
    cmp = fit["model_comparison"]
    assert "position_rmse_m" in cmp["finite"]
    assert cmp["finite"]["aic"] < cmp["small"]["aic"] - 10  # 25 %: the finite model is needed
    assert cmp["finite"]["position_rmse_m"] < 2e-6 * 1.2  # at the noise


def test_finite_creep_followed_by_a_move_is_refused_in_one_line(case: Path, tmp_path) -> None:
    """A move that starts where the creep left the plate has no sensitivities (its start
    depends on the constants): one line, exit 2, nothing written."""
    out = tmp_path / "fit.yaml"
    code, err = invoke(["fit-force", case, "-o", out, "--set",
                        "protocol.steps=[{force: 3.0, time: 4.0}, {move: -0.001, speed: 0.001}]"])
    assert code == 2 and "force-controlled" in err and "\n" not in err, err
    assert not out.exists()
