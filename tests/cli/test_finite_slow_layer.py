"""A layer far slower than the record at finite strain, through ``fit-force``: the fit says
that c1 is bounded only from below — a warning, a bound note and c1's 95 % interval open
above — and still measures the layer's spring (E1 within 3 SE). The statistics (the spring
limit's likelihood ratio against an independent minimiser; the delta-method interval that
excluded the truth) are checked on a closed-form forward model in tests/fit/test_finite_fit.py;
this file checks the CLI's wiring on the engine's own record (3 × 3 cylinder, fit.mesh
as-given: the fit's constants are the mesh's, so the truth is the config's), τ1 = 10⁴ s against
a 5 s record, 0.5 % noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from .conftest import CYLINDER_3X3, engine_record, invoke

CONFIG = CYLINDER_3X3 + """\
material:
  strain: finite
  density: 1050.0
  poisson: 0.45
  branches:
    - {type: maxwell, E: 3.0e4, c: 3.0e8}
    - {type: maxwell, E: 6.0e4, c: 1.8e4}
protocol:
  plate: {radius: 0.025, contact: stick}
  floor: fixed
  steps:
    - {move: 0.003, speed: 1.0e-3}
    - {hold: 2.0}
solver:
  rtol: 1.0e-4
  output_interval: 0.5
experiment:
  force: record.csv
fit:
  layers: 2
  mode: free
  mesh: as-given
"""


def test_a_slow_layer_is_bounded_only_from_below(tmp_path: Path) -> None:
    cfg = tmp_path / "slow.yaml"
    cfg.write_text(CONFIG)
    protocol, sim = engine_record(cfg)
    t = np.arange(0.0, protocol.total_time + 1e-9, 0.01)
    f = sim.force_at(t)
    f = f + np.random.default_rng(5).normal(0.0, 0.005 * f.max(), t.size)
    d = 1e3 * protocol.plate_displacement(t)
    (tmp_path / "record.csv").write_text("time_s,distance_mm,force_N\n" + "\n".join(
        f"{a:.3f},{b:.6f},{c:.7e}" for a, b, c in zip(t, d, f, strict=True)) + "\n")
    out = tmp_path / "fit.yaml"
    code, err = invoke(["fit-force", cfg, "-o", out, "-q"])
    assert code in (0, 3), err
    fit = yaml.safe_load(out.read_text())["fit"]
    params = fit["force"]["parameters"]
    assert params["c1"]["ci95"][1] == float("inf")
    assert params["c1"]["ci95"][0] <= 3.0e8
    assert any(n.startswith("c1 is bounded only from below: with layer 1 a spring")
               for n in fit["force"]["bound_notes"])
    slow = [w for w in fit["warnings"] if w.startswith("layer 1 relaxes slowly")]
    assert slow and "bound it only from below" in slow[0]
    e1 = params["E1"]
    assert abs(e1["value"] - 3.0e4) <= 3 * e1["standard_error"] + 1e-3 * 3.0e4, e1
    for name, truth in (("E2", 6.0e4), ("c2", 1.8e4)):
        lo, hi = params[name]["ci95"]
        assert lo <= truth <= hi, (name, params[name])
