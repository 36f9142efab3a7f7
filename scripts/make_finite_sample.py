"""Generate the synthetic large-strain TPA in ``sample_data/tpa_large/``.

A soft food cylinder (radius 10 mm, height 10 mm) under a 50 mm stick platen, fixed floor,
two compressions of 3.5 mm (35 %) at 1 mm/s, 5 s apart: the config's finite-strain model
(two Maxwell branches with Mooney–Rivlin springs, w = 0.35, γ = 0.45) run by the
finite-strain FE engine on a 3 × finer crossed mesh (30 × 30 across the radius and height)
with tight error control (rtol 1e-6). Unlike the small-strain samples the data are not brought
to the continuum (there is no exact mesh scaling at finite strain): they carry the fine mesh's
own error, which the fit's continuum extrapolation does not know of. Measured at the config's
constants (this script's model with rtol 2e-4 on n × n crossed meshes, peak force): 10.056 /
9.926 / 9.839 / 9.796 / 9.751 N for n = 10 / 20 / 30 / 40 / 60, first order in 1/n from 20 on
(F = F0 + C n^−p fitted on 20-60: F0 = 9.660 N, p = 0.97, residuals ≤ 6e-4 N); so the data's
30 × 30 mesh is 1.85 % stiff at the peak against the continuum, 45 % of the 10 × 10 config
mesh's 4.1 % (not the 1/9 a second-order error would give) — the fit's continuum constants
differ from the ones that made the data by about that much.

Measurement model, as a texture analyser exports it (``time_s,distance_mm,force_N``, 50 Hz):
force noise σ = 0.5 % of the peak force, distance noise σ = 2 µm; seeded, so the file is
reproducible.

Run ``.venv/bin/python scripts/make_finite_sample.py`` from the repository root (a few
minutes); it rewrites ``sample_data/tpa_large/`` (CSV and README.md).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rheosim.commands.protocol import build_protocol
from rheosim.commands.strain import finite_laws
from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.io.config import load_config, material_model
from rheosim.io.results import atomic_output

ROOT = Path(__file__).resolve().parents[1]
NAME, SEED = "tpa_large", 20261219
FINE = 3  # the data mesh is this many times finer than the config's
RATE = 50.0  # Hz
FORCE_NOISE = 0.005  # of the peak force
DISTANCE_NOISE = 2e-6  # m


def make() -> dict:
    loaded = load_config(ROOT / "configs" / f"{NAME}.yaml")
    cfg = loaded.config
    protocol = build_protocol(loaded)
    g, m = cfg.geometry, cfg.geometry.mesh
    mesh = rectangle_mesh(g.extent, g.height, FINE * m.nx, FINE * m.ny, m.pattern)
    body = Body(mesh, g.thickness, cfg.material.density, g.section)
    model = material_model(cfg.material)
    t0 = time.perf_counter()
    sim = simulate_finite(body, finite_laws(cfg.material, model, cfg.material.poisson),
                          protocol, SolverOptions(rtol=1e-6), OutputOptions(every=10**9))
    wall = time.perf_counter() - t0
    t = np.arange(0.0, protocol.total_time + 0.5 / RATE, 1.0 / RATE)
    t = t[t <= protocol.total_time]
    force = sim.force_at(t)
    rng = np.random.default_rng(SEED)
    peak = float(force.max())
    f_meas = force + rng.normal(0.0, FORCE_NOISE * peak, t.size)
    d_meas = protocol.plate_displacement(t) + rng.normal(0.0, DISTANCE_NOISE, t.size)
    folder = ROOT / "sample_data" / NAME
    folder.mkdir(parents=True, exist_ok=True)
    rows = "\n".join(f"{a:.3f},{1e3 * b:.5f},{c:.5f}" for a, b, c in zip(t, d_meas, f_meas,
                                                                            strict=True))
    with atomic_output(folder / f"{NAME}.csv") as tmp:
        Path(tmp).write_text("time_s,distance_mm,force_N\n" + rows + "\n")
    readme = f"""# {NAME}: a synthetic large-strain texture profile analysis

Made by `scripts/make_finite_sample.py` from `configs/{NAME}.yaml` (its docstring has the
whole recipe): the config's finite-strain model (two Maxwell branches E = {list(model.E)} Pa,
c = {list(model.c)} Pa·s, Mooney–Rivlin springs w = {cfg.material.stiffening.w}, γ =
{cfg.material.poisson}) on a {FINE * m.nx} × {FINE * m.ny} crossed mesh of the r–z section
({sim.counts.accepted} steps, {wall:.0f} s), sampled at {RATE:g} Hz with force noise
{100 * FORCE_NOISE:g} % of the peak ({peak:.4g} N) and distance noise {DISTANCE_NOISE * 1e6:g} µm.

`{NAME}.csv`: `time_s, distance_mm, force_N` as a texture analyser exports them.
"""
    with atomic_output(folder / "README.md") as tmp:
        Path(tmp).write_text(readme)
    return {"peak_N": peak, "steps": sim.counts.accepted, "wall_s": wall}


if __name__ == "__main__":
    print(make())
