"""Generate the synthetic sample experiments in ``sample_data/``: data without any mesh error.

The paper's experiments (Wang & Hirai, Fig. 5) are not public, so rheosim ships synthetic ones
made from the paper's own estimates:

* ``clay``   — commercial clay, Table I first clay set: two Maxwell layers E1 = 3.1753e4 Pa,
  E2 = 7.2168e4 Pa, c1 = 1.3291e7 Pa·s, c2 = 6.9737e5 Pa·s, γ = 0.2902.
* ``sweets`` — Japanese sweets, Table II dual-moduli model: E1 = 1.0553e4 Pa, E2 = 3.7340e4 Pa,
  c1 = 6.6093e6 Pa·s, c2 = 7.8618e4 Pa·s, α1 = 6.6027e6 Pa·s, α2 = 3.7403e4 Pa·s, γ = 0.3353.

Geometry and protocol come from ``configs/<material>.yaml`` (a 60 × 20 mm block, 30 mm thick,
a 20 mm stick plate at the centre, fixed floor, 1 mm/s for t_p = 5 s, t_h = 60 s, t_r = 200 s).

The data are those of the continuum, not of any mesh, so that a fit meets neither its own
discretisation nor another mesh's: the plate-force factor g and the unit push field v̂ at the
markers are solved on a 96 × 32 crossed mesh and its two uniform refinements (~197,000 dofs)
and Richardson-extrapolated to zero cell size (``rheosim.fe.extrapolate``; the configs' mesh is
2.4 × coarser than the coarsest of these). Quasi-statically (``rheosim.fe.quasistatic``) the
plate force is g times the 1D stress at strain rate V (Eqs. 31-32, dual moduli through the
loading viscosities), the held displacement V t_p·v̂ and the final one ε(T + τ)·v̂ with ε the
model's exact stress-free recovery curve (``physics.ramp_hold.recovery_strain``).

Measurement model (deterministic seed per material):

* force: sampled at 50 Hz over the whole run (0 after release: the plate is lifted), plus
  Gaussian sensor noise with σ = 0.5 % of the peak force;
* markers: 37 markers on the outline (25 on the top surface, 6 on each side face); their
  initial, held (end of holding) and final (end of the run) positions with Gaussian tracking
  noise σ = 20 µm on every coordinate — so about half of them lie slightly outside the body,
  as photographed boundary markers do.

Run ``.venv/bin/python scripts/make_sample_data.py`` from the repository root (about 2 minutes);
it rewrites ``sample_data/{clay,sweets}/{force,markers}.csv`` and ``sample_data/README.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rheosim.commands.common import build_mesh
from rheosim.fe.body import Body
from rheosim.fe.extrapolate import RefinementLevels
from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.io.config import load_config, plate_center
from rheosim.io.data import write_force_csv, write_markers_csv
from rheosim.io.results import atomic_output
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress, recovery_strain

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = {
    "clay": dict(
        model=ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5)),
        poisson=0.2902, seed=20260101, source="Table I, commercial clay, first parameter set",
    ),
    "sweets": dict(
        model=ParallelModel(E=(1.0553e4, 3.7340e4), c=(6.6093e6, 7.8618e4),
                            alpha=(6.6027e6, 3.7403e4)),
        poisson=0.3353, seed=20260102, source="Table II, Japanese sweets, dual-moduli model",
    ),
}
REFERENCE_MESH = (96, 32)  # cells of the reference family's coarsest level
FORCE_RATE = 50.0  # Hz
FORCE_NOISE = 0.005  # of the peak force
MARKER_NOISE = 20e-6  # m


def boundary_markers(width: float, height: float) -> np.ndarray:
    """Marker positions on the outline (m): 25 on the top surface, 6 on each side face."""
    top = np.column_stack([np.linspace(0.04 * width, 0.96 * width, 25), np.full(25, height)])
    ys = np.linspace(0.1 * height, 0.9 * height, 6)
    return np.vstack([top, np.column_stack([np.zeros(6), ys]),
                      np.column_stack([np.full(6, width), ys])])


def make(name: str) -> dict:
    """Compute one sample's continuum fields, write its CSVs; return figures for the README."""
    spec = SAMPLES[name]
    model, gamma = spec["model"], spec["poisson"]
    loaded = load_config(ROOT / "configs" / f"{name}.yaml")
    cfg, p = loaded.config, loaded.config.protocol
    W, H = cfg.geometry.width, cfg.geometry.height
    centre = plate_center(loaded)
    fine = rectangle_mesh(W, H, *REFERENCE_MESH, "crossed",
                          x_breaks=plate_edges(p.plate.width, centre))
    quasi = QuasiStatic.build(Body(fine, cfg.geometry.thickness, 1000.0), p.plate.width, centre,
                              p.plate.contact, p.floor)
    x0 = boundary_markers(W, H)
    cp = RefinementLevels.build(quasi).push(gamma, x0)
    rng = np.random.default_rng(spec["seed"])
    release = p.push_time + p.hold_time
    t = np.arange(int(round(p.end_time * FORCE_RATE)) + 1) / FORCE_RATE
    loaded_part = t <= release * (1 + 1e-12)
    f = np.zeros_like(t)
    f[loaded_part] = cp.g * ramp_hold_stress(model, t[loaded_part], p.speed, p.push_time)
    peak = float(f.max())
    f_meas = f + rng.normal(0.0, FORCE_NOISE * peak, f.size)
    tau = (cfg.experiment.final_time or p.end_time) - release
    held = x0 + p.speed * p.push_time * cp.field
    final = x0 + float(recovery_strain(model, p.speed, p.push_time, p.hold_time, tau)) * cp.field
    noisy = [q + rng.normal(0.0, MARKER_NOISE, q.shape) for q in (x0, held, final)]
    out = ROOT / "sample_data" / name
    write_force_csv(out / "force.csv", t, f_meas)
    write_markers_csv(out / "markers.csv", *noisy)
    body = Body(build_mesh(loaded), cfg.geometry.thickness, 1000.0)
    g_config = QuasiStatic.build(body, p.plate.width,
                                 centre, p.plate.contact, p.floor).plate_force_factor(gamma)
    top = np.abs(x0[:, 0] - centre) < 0.5 * p.plate.width
    return {"name": name, "source": spec["source"], "seed": spec["seed"], "peak": peak,
            "n_force": t.size, "held_depth": -float(held[top, 1].min() - H),
            "final_depth": -float(final[top, 1].min() - H), "model": model, "poisson": gamma,
            "g": cp.g, "g_uncertainty": cp.g_uncertainty, "g_config": float(g_config),
            "config_mesh": f"{cfg.geometry.mesh.nx} × {cfg.geometry.mesh.ny}"}


README = """# Sample data (synthetic)

These are **synthetic** experiments, not measurements. They were generated by
`scripts/make_sample_data.py` (run `.venv/bin/python scripts/make_sample_data.py`; the noise is
seeded, so the files are reproducible) from the parameters that Wang & Hirai estimated for
their two materials, so that rheosim's workflow can be run end to end. The configs that use
them are `configs/clay.yaml` and `configs/sweets.yaml`.

Setting (both): a 60 mm × 20 mm block, 30 mm thick; a 20 mm wide plate at the centre of the top
surface (stick contact), fixed floor; the plate pushes at 1 mm/s for t_p = 5 s, holds for
t_h = 60 s and is lifted; the block recovers for t_r = 200 s.

**Data without mesh error.** The plate-force factor g (force per unit E and push speed,
Eqs. 31-32) and the push field at the markers are those of the continuum: solved on a 96 × 32
crossed mesh and its two uniform refinements (up to ~197,000 dofs) and extrapolated to zero cell
size. A fit on the configs' mesh (default `fit.mesh: continuum`) should therefore return the
parameters below within its reported intervals; with `fit.mesh: as-given` it returns the
constants of the FE model on the configs' mesh, which differ by g_continuum / g_config − 1
(last column but one: the configs' mesh is stiffer).

Files per material:

* `force.csv` — `time_s,force_N`: plate force sampled at 50 Hz over the whole run (zero after
  release, when the plate is lifted), with Gaussian sensor noise σ = 0.5 % of the peak force.
* `markers.csv` — `x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m`: 37 markers on the outline
  (25 on the top surface, 6 on each side face) in the initial shape, the held shape (end of
  holding) and the final shape (end of the run, t = 265 s), with Gaussian tracking noise
  σ = 20 µm on every coordinate: about half of them lie slightly outside the body, as
  photographed boundary markers do, and fit-shape projects them onto the outline.

| material | source | γ | E_i (Pa) | c_i (Pa·s) | α_i (Pa·s) | peak force (N) \
| held / final depth (mm) | g continuum / config mesh (m) | g_continuum / g_config − 1 | seed |
|---|---|---|---|---|---|---|---|---|---|---|
"""


def main() -> int:
    rows = []
    for name in SAMPLES:
        r = make(name)
        m = r["model"]
        fmt = lambda v: ", ".join(f"{x:.4e}" for x in v)  # noqa: E731
        rows.append(f"| {name} | {r['source']} | {r['poisson']} | {fmt(m.E)} | {fmt(m.c)} | "
                    f"{fmt(m.alpha)} | {r['peak']:.3f} | {1e3 * r['held_depth']:.3f} / "
                    f"{1e3 * r['final_depth']:.3f} | {r['g']:.5f} / {r['g_config']:.5f} "
                    f"({r['config_mesh']}) | {100 * (r['g'] / r['g_config'] - 1):+.2f} % | "
                    f"{r['seed']} |")
        print(f"{name}: peak {r['peak']:.3f} N, {r['n_force']} force samples, held depth "
              f"{1e3 * r['held_depth']:.3f} mm, final depth {1e3 * r['final_depth']:.3f} mm, "
              f"g {r['g']:.6g} ± {r['g_uncertainty']:.1e} m")
    with atomic_output(ROOT / "sample_data" / "README.md") as tmp:
        tmp.write_text(README + "\n".join(rows) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
