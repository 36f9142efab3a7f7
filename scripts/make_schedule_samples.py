"""Generate the synthetic texture-analyser experiments in ``sample_data/{tpa,creep}/``.

* ``tpa``   — texture profile analysis of a soft gel (``configs/tpa.yaml``): two compressions
  of 5 mm at 1 mm/s with 5 s between them; the gel lets go of the plate on the upstrokes and
  is met again, partly recovered, by the second compression.
* ``cylinder_tpa`` — the same test on a gel cylinder (radius 10 mm, height 20 mm) under a
  platen wider than it, stick contact, fixed floor (``configs/cylinder_tpa.yaml``,
  axisymmetric): the data mesh is 60 × 120 across the radius and height, the continuum g from
  a 15 × 30 mesh and its two refinements.
* ``creep`` — a dough under a constant 2 N plate force for 120 s (``configs/creep.yaml``),
  then the plate taken away.

Each is the FE model of its config (geometry, material, schedule, stick plate 20 mm wide, fixed
floor) run on a 3 × finer crossed mesh (120 × 60, ~14,600 nodes) with tight error control
(rtol 1e-7), then brought to the continuum: with one Poisson's ratio for every layer the plate
force of a displacement-controlled schedule is g times a 1D response and the plate position of
a force-controlled one is a 1D response over g, so the fine mesh's force is scaled by
g_continuum/g_fine (TPA) and its plate position by g_fine/g_continuum (creep); g_continuum is
Richardson-extrapolated from a 60 × 30 crossed mesh and its two uniform refinements
(``rheosim.fe.extrapolate``, ~116,000 dofs). The data thus carry no mesh error of their own.

Measurement model, as a texture analyser exports it (``time_s,distance_mm,force_N``, 50 Hz):
force noise σ = 0.5 % of the peak force (TPA) or of the set force (creep), distance noise
σ = 2 µm; seeded, so the files are reproducible.

Run ``.venv/bin/python scripts/make_schedule_samples.py`` from the repository root (about a
minute); it rewrites ``sample_data/{tpa,creep,cylinder_tpa}/`` (CSV and README.md); name
samples as arguments to make only those.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rheosim.commands.protocol import build_protocol
from rheosim.fe.extrapolate import RefinementLevels
from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.io.config import load_config, material_model
from rheosim.io.results import atomic_output

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = {"tpa": 20261216, "creep": 20261217, "cylinder_tpa": 20261218}
FINE = 3  # the data mesh is this many times finer than the config's
REFERENCE_MESH = (60, 30)  # coarsest level of the continuum g (refined twice: 240 × 120)
RATE = 50.0  # Hz
FORCE_NOISE = 0.005  # of the peak (TPA) or set (creep) force
DISTANCE_NOISE = 2e-6  # m


def make(name: str) -> dict:
    loaded = load_config(ROOT / "configs" / f"{name}.yaml")
    cfg = loaded.config
    protocol = build_protocol(loaded)
    g_, m_ = cfg.geometry, cfg.geometry.mesh
    # a platen wider than the body covers its whole top: its edges are the body's
    edges = [min(max(e, 0.0), g_.extent)
             for e in plate_edges(protocol.plate_width, protocol.plate_center)]
    mesh = rectangle_mesh(g_.extent, g_.height, FINE * m_.nx, FINE * m_.ny, "crossed",
                          x_breaks=edges)
    model, gamma = material_model(cfg.material), cfg.material.poisson
    body = Body(mesh, g_.thickness, cfg.material.density, g_.section)
    sim = simulate(body, model, gamma, protocol, SolverOptions(rtol=1e-7),
                   OutputOptions(every=10**9))
    quasi = QuasiStatic.for_protocol(body, protocol)
    g_fine = float(quasi.plate_force_factor(gamma))
    reference = REFERENCE_MESH if not g_.axisymmetric else (REFERENCE_MESH[1] // 2,
                                                            REFERENCE_MESH[1])
    base = rectangle_mesh(g_.extent, g_.height, *reference, "crossed", x_breaks=edges)
    quasi_base = QuasiStatic.for_protocol(body.with_mesh(base), protocol)
    g_cont = RefinementLevels.build(quasi_base).push(gamma).g
    t = np.arange(int(round(protocol.total_time * RATE)) + 1) / RATE
    force = sim.force_at(t)
    position = np.interp(t, sim.time, sim.plate_position)
    creep = not protocol.is_displacement_controlled
    if creep:
        position = np.where(np.isfinite(position), position * g_fine / g_cont, np.nan)
        scale = max(p.plate_force for p in protocol.phases if p.kind == "force")
    else:
        force = force * g_cont / g_fine
        scale = float(force.max())
    rng = np.random.default_rng(SAMPLES[name])
    force_meas = force + rng.normal(0.0, FORCE_NOISE * scale, t.size)
    # after a release the analyser reports its own travel; here: the plate back at 0, noise
    distance = np.nan_to_num(position, nan=0.0) + rng.normal(0.0, DISTANCE_NOISE, t.size)
    out = ROOT / "sample_data" / name
    out.mkdir(parents=True, exist_ok=True)
    with atomic_output(out / f"{name}.csv") as tmp:
        lines = ["time_s,distance_mm,force_N"] + [
            f"{a:.3f},{1e3 * b:.5f},{c:.5f}" for a, b, c in zip(t, distance, force_meas,
                                                              strict=True)]
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return {"name": name, "n": t.size, "peak": float(force.max()),
            "depth": float(np.nanmax(position)), "g_fine": g_fine, "g": g_cont,
            "model": model, "poisson": gamma, "mesh": f"{FINE * m_.nx} × {FINE * m_.ny}",
            "nodes": mesh.n_nodes, "noise": FORCE_NOISE * scale, "seed": SAMPLES[name]}


def readme(r: dict) -> str:
    m = r["model"]
    what = {"tpa": "two-cycle texture profile analysis (configs/tpa.yaml)",
            "creep": "creep under a constant plate force, then removal (configs/creep.yaml)",
            "cylinder_tpa": "two-cycle texture profile analysis of a gel cylinder under a wide "
                            "platen, axisymmetric (configs/cylinder_tpa.yaml)"}[r["name"]]
    return f"""# Sample data: {r['name']} (synthetic)

A **synthetic** {what}, generated by `scripts/make_schedule_samples.py` (seed {r['seed']}): the
config's FE model on a {r['mesh']} crossed mesh ({r['nodes']} nodes), brought to the continuum
(g_continuum / g_mesh = {r['g'] / r['g_fine']:.6f}), sampled at 50 Hz with Gaussian noise (force
σ = {r['noise']:.4g} N, distance σ = 2 µm).

* `{r['name']}.csv` — `time_s,distance_mm,force_N`, as a texture analyser exports it: the plate's
  travel from first touch (positive down) and the plate force (positive in compression).

| γ | E_i (Pa) | c_i (Pa·s) | peak force (N) | deepest plate position (mm) | g continuum (m) |
|---|---|---|---|---|---|
| {r['poisson']} | {', '.join(f'{v:.4e}' for v in m.E)} | {', '.join(f'{v:.4e}' for v in m.c)} \
| {r['peak']:.4f} | {1e3 * r['depth']:.4f} | {r['g']:.6f} |
"""


def main() -> int:
    names = sys.argv[1:] or list(SAMPLES)
    for name in names:
        r = make(name)
        with atomic_output(ROOT / "sample_data" / name / "README.md") as tmp:
            tmp.write_text(readme(r), encoding="utf-8")
        print(f"{name}: {r['n']} samples, peak {r['peak']:.4f} N, deepest "
              f"{1e3 * r['depth']:.4f} mm, g {r['g']:.6g} m (fine mesh {r['g_fine']:.6g} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
