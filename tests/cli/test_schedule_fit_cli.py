"""``rheosim fit-force`` on schedules through the CLI: the route each fit takes and parameter
recovery from noisy FE data (a texture analyser's CSV: time, distance, force).

The data are made by the dynamic FE model on the same small mesh the fit uses (``fit.mesh:
as-given``, so that mesh error is not part of these checks: the continuum scaling has its own
tests), sampled at 20 Hz, with Gaussian noise: force σ = 0.5 % of the peak, distance σ = 1 µm.
Recovery is asserted within 3.5 standard errors (a 4-parameter check at 3.5σ fails by chance
with probability ~2e-3) and the route by its name. Meshes are 12 × 6 so every fit takes
seconds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.commands.common import build_mesh
from rheosim.commands.protocol import build_protocol
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.io.config import load_config, material_model

runner = CliRunner()
TRUTH = {"E": (2.0e4, 5.0e4), "c": (2.0e5, 2.5e4)}

CONFIG = """
geometry: {{width: 0.06, height: 0.02, thickness: 0.03, mesh: {{nx: 12, ny: 6}}}}
material:
  density: 1100.0
  poisson: 0.35
  branches:
    - {{type: maxwell, E: {E1}, c: {c1}}}
    - {{type: maxwell, E: {E2}, c: {c2}}}
protocol:
  plate: {{width: 0.02, contact: stick}}
  floor: fixed
  steps:
{steps}
solver: {{rtol: 1.0e-5, output_interval: 1.0}}
experiment: {{force: data.csv}}
fit: {{layers: 2, mode: free, mesh: as-given}}
"""


def _experiment(tmp_path: Path, steps: str, seed: int) -> Path:
    cfg = tmp_path / "test.yaml"
    cfg.write_text(CONFIG.format(E1=TRUTH["E"][0], c1=TRUTH["c"][0], E2=TRUTH["E"][1],
                                 c2=TRUTH["c"][1], steps=steps))
    (tmp_path / "data.csv").write_text("time_s,distance_mm,force_N\n0,0,0\n")  # placeholder
    loaded = load_config(cfg)
    c = loaded.config
    protocol = build_protocol(loaded)
    sim = simulate(Body(build_mesh(loaded, protocol), c.geometry.thickness, c.material.density),
                   material_model(c.material), c.material.poisson, protocol,
                   SolverOptions(rtol=1e-7), OutputOptions(every=10**9))
    t = np.arange(0.0, protocol.total_time + 1e-9, 0.05)
    rng = np.random.default_rng(seed)
    force = sim.force_at(t)
    scale = max(float(np.max(force)), 1.0 if protocol.is_displacement_controlled else 0.0)
    force = force + rng.normal(0.0, 0.005 * scale, t.size)
    d = np.nan_to_num(np.interp(t, sim.time, sim.plate_position)) + rng.normal(0, 1e-6, t.size)
    rows = "".join(f"{a:.3f},{1e3 * b:.6f},{f:.6f}\n" for a, b, f in zip(t, d, force,
                                                                        strict=True))
    (tmp_path / "data.csv").write_text("time_s,distance_mm,force_N\n" + rows)
    return cfg


def _fit(cfg: Path, tmp_path: Path) -> dict:
    out = tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    return yaml.safe_load(out.read_text())


def _check_recovery(fit: dict, names=("E1", "E2", "c1", "c2")) -> None:
    truth = dict(zip(("E1", "E2", "c1", "c2"), (*TRUTH["E"], *TRUTH["c"]), strict=True))
    params = fit["fit"]["force"]["parameters"]
    for name in names:
        p = params[name]
        assert abs(p["value"] - truth[name]) <= 3.5 * p["standard_error"], (name, p)


def test_relaxation_at_two_depths_takes_the_analytic_route(tmp_path: Path) -> None:
    steps = ("    - {move: 0.002, speed: 1.0e-3}\n    - {hold: 10.0}\n"
             "    - {move: 0.002, speed: 1.0e-3}\n    - {hold: 10.0}\n")
    fit = _fit(_experiment(tmp_path, steps, seed=1), tmp_path)
    assert fit["fit"]["route"] == "analytic"
    assert "never lifts off" in fit["fit"]["why_route"]
    # the FE re-simulation of the fitted model (as-given: same mesh) reproduces the data
    check = fit["fit"]["selfcheck"]
    assert check["fe_force_rmse_relative"] < 0.01 and abs(check["given_mesh_stiffness"]) < 1e-12
    _check_recovery(fit)
    assert fit["material"]["poisson"] == 0.35


def test_two_cycle_compression_takes_the_contact_route_and_recovers_the_model(tmp_path: Path
                                                                           ) -> None:
    steps = ("    - {move: 0.004, speed: 1.0e-3}\n    - {move: -0.004, speed: 1.0e-3}\n"
             "    - {hold: 3.0}\n    - {move: 0.004, speed: 1.0e-3}\n"
             "    - {move: -0.004, speed: 1.0e-3}\n")
    fit = _fit(_experiment(tmp_path, steps, seed=2), tmp_path)
    f = fit["fit"]
    assert f["route"] == "1d-contact" and "lifts off" in f["why_route"]
    assert f["selfcheck"]["moduli_scale"] == pytest.approx(1.0)  # as-given: g is the mesh's
    assert f["status"] == "ok" and f["force"]["converged"]
    _check_recovery(fit)


def test_creep_fits_the_plate_position(tmp_path: Path) -> None:
    steps = "    - {force: 1.0, time: 30.0}\n    - {release: 5.0}\n"
    fit = _fit(_experiment(tmp_path, steps, seed=3), tmp_path)
    f = fit["fit"]
    assert f["route"] == "1d-contact" and "force-controlled" in f["why_route"]
    assert "position_m" in f["force"]["rmse"]
    _check_recovery(fit, names=("E1", "E2", "c2"))  # τ1 = 10 s is within the 30 s creep


def test_schedule_fit_errors(tmp_path: Path) -> None:
    steps = "    - {force: 1.0, time: 5.0}\n"
    cfg = _experiment(tmp_path, steps, seed=4)
    (tmp_path / "data.csv").write_text("time_s,force_N\n" + "".join(
        f"{0.1 * k:.1f},1.0\n" for k in range(50)))
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(tmp_path / "f.yaml")])
    assert r.exit_code == 2 and "distance_mm" in r.stderr and "creep" in r.stderr
    r = runner.invoke(app, ["fit-force", str(cfg), "-o", str(tmp_path / "f.yaml"),
                            "--dual-moduli", "--shape-fit", str(tmp_path / "none.yaml")])
    assert r.exit_code == 2 and not (tmp_path / "f.yaml").exists()


def test_push_then_creep_then_unload(tmp_path: Path) -> None:
    """A mixed schedule: a 2 mm push (force observed), a 30 s creep at 1.5 N (position
    observed), a 4 mm move up (force, lift-off): the 1D-contact fit, warm-started also by the
    analytic fit to the push (whose τ₁ ≈ 2000 s from the 2 s push once stalled the FE loop far
    from the truth; the multi-start over the whole τ range does not depend on it)."""
    steps = ("    - {move: 0.002, speed: 1.0e-3}\n    - {force: 1.5, time: 30.0}\n"
             "    - {move: -0.004, speed: 1.0e-3}\n")
    fit = _fit(_experiment(tmp_path, steps, seed=7), tmp_path)
    assert fit["fit"]["route"] == "1d-contact"
    _check_recovery(fit)
