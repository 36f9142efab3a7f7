"""Generate the synthetic sample experiments in ``sample_data/`` with rheosim's FE engine.

The paper's experiments (Wang & Hirai, Fig. 5) are not public, so rheosim ships synthetic ones
made from the paper's own estimates:

* ``clay``   — commercial clay, Table I first clay set: two Maxwell layers E1 = 3.1753e4 Pa,
  E2 = 7.2168e4 Pa, c1 = 1.3291e7 Pa·s, c2 = 6.9737e5 Pa·s, γ = 0.2902.
* ``sweets`` — Japanese sweets, Table II dual-moduli model: E1 = 1.0553e4 Pa, E2 = 3.7340e4 Pa,
  c1 = 6.6093e6 Pa·s, c2 = 7.8618e4 Pa·s, α1 = 6.6027e6 Pa·s, α2 = 3.7403e4 Pa·s, γ = 0.3353.

Geometry and protocol come from ``configs/<material>.yaml`` (a 60 × 20 mm block, 30 mm thick,
a 20 mm stick plate at the centre, fixed floor, 1 mm/s for t_p = 5 s, t_h = 60 s, t_r = 200 s).
The experiment is simulated on a mesh twice as fine as the config's (120 × 40 against 60 × 20
cells) with dt = 0.01 s, so that a fit on the config's mesh does not meet its own
discretisation (no inverse crime): the plate-force factor g converges to first order in the cell
size, and the configs' g is about 1 % larger than the data's, so fitted moduli come out about
1 % low -- an honest, documented mesh bias (the README table gives both g).

Measurement model (deterministic seed per material):

* force: the simulated plate force sampled at 50 Hz, plus Gaussian sensor noise with
  σ = 0.5 % of the peak force;
* markers: 28 markers (7 columns × 4 rows) on the front face; their initial, held (end of
  holding) and final (end of the run) positions are interpolated with the element shape
  functions, plus Gaussian tracking noise σ = 20 µm on every coordinate.

Run ``.venv/bin/python scripts/make_sample_data.py`` from the repository root; it rewrites
``sample_data/{clay,sweets}/{force,markers}.csv`` and ``sample_data/README.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rheosim.config import load_config
from rheosim.data import write_force_csv, write_markers_csv
from rheosim.fe.mesh import interpolate
from rheosim.physics.models import ParallelModel
from rheosim.results import atomic_output
from rheosim.workflow import build_mesh, simulate_config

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
DATA_MESH = (120, 40)  # cells; the configs use 60 × 20
FINE = [f"geometry.mesh.nx={DATA_MESH[0]}", f"geometry.mesh.ny={DATA_MESH[1]}", "solver.dt=0.01",
        "solver.output_interval=1"]
FORCE_RATE = 50.0  # Hz
FORCE_NOISE = 0.005  # of the peak force
MARKER_NOISE = 20e-6  # m
MARKER_X = np.linspace(0.006, 0.054, 7)  # m
MARKER_Y = np.array([0.003, 0.008, 0.013, 0.018])  # m


def make(name: str) -> dict:
    """Simulate one sample and write its CSVs; return figures for the README."""
    spec = SAMPLES[name]
    loaded = load_config(ROOT / "configs" / f"{name}.yaml",
                         overrides=[*FINE, f"material.poisson={spec['poisson']}"])
    mesh = build_mesh(loaded)
    _, sim, _ = simulate_config(loaded, mesh, model=spec["model"])
    rng = np.random.default_rng(spec["seed"])
    stride = max(1, int(round(1.0 / (FORCE_RATE * loaded.config.solver.dt))))
    t, f = sim.time[::stride], sim.plate_force[::stride]
    peak = float(np.max(sim.plate_force))
    f_meas = f + rng.normal(0.0, FORCE_NOISE * peak, f.size)
    x0 = np.array([[x, y] for y in MARKER_Y for x in MARKER_X])
    held = x0 + interpolate(mesh, sim.held_shape - mesh.nodes, x0)
    final = x0 + interpolate(mesh, sim.final_shape - mesh.nodes, x0)
    noisy = [p + rng.normal(0.0, MARKER_NOISE, p.shape) for p in (x0, held, final)]
    out = ROOT / "sample_data" / name
    write_force_csv(out / "force.csv", t, f_meas)
    write_markers_csv(out / "markers.csv", *noisy)
    top = mesh.nodes[:, 1] >= mesh.nodes[:, 1].max() - 1e-12
    return {"name": name, "source": spec["source"], "seed": spec["seed"], "peak": peak,
            "n_force": t.size, "held_depth": float(0.02 - sim.held_shape[top, 1].min()),
            "final_depth": float(0.02 - sim.final_shape[top, 1].min()), "model": spec["model"],
            "poisson": spec["poisson"], "g_data": plate_force_factor(loaded, spec["poisson"]),
            "g_config": plate_force_factor(load_config(ROOT / "configs" / f"{name}.yaml"),
                                           spec["poisson"])}


def plate_force_factor(loaded, poisson: float) -> float:
    """g (m) of Eq. 31 on the mesh of a loaded config, at Poisson's ratio ``poisson``."""
    from rheosim.fe.quasistatic import QuasiStatic
    from rheosim.workflow import plate_center

    p = loaded.config.protocol
    quasi = QuasiStatic.build(build_mesh(loaded), loaded.config.geometry.thickness,
                              p.plate.width, plate_center(loaded), p.plate.contact, p.floor)
    return float(quasi.plate_force_factor(poisson))


README = """# Sample data (synthetic)

These are **synthetic** experiments, not measurements. They were generated by
`scripts/make_sample_data.py` (run `.venv/bin/python scripts/make_sample_data.py`; the noise is
seeded, so the files are reproducible) with rheosim's own FE engine from the parameters that
Wang & Hirai estimated for their two materials, so that rheosim's workflow can be run end to end.
The configs that use them are `configs/clay.yaml` and `configs/sweets.yaml`.

Setting (both): a 60 mm × 20 mm block, 30 mm thick; a 20 mm wide plate at the centre of the top
surface (stick contact), fixed floor; the plate pushes at 1 mm/s for t_p = 5 s, holds for
t_h = 60 s and is lifted; the block recovers for t_r = 200 s. Simulated on a **120 × 40** crossed
mesh with dt = 0.01 s, twice as fine as the configs' 60 × 20 mesh, so that a fit does not meet
its own discretisation. The plate-force factor g (force per unit E and push speed, Eq. 31)
converges to first order in the cell size (the stick plate's edges are stress singularities),
so the configs' mesh is stiffer than the data's mesh: fits on the configs' mesh give moduli
E_i, c_i that differ by about g_data / g_config − 1 (last column but one: about 1 % low) from
the values that made the data. That is the honest size of the demo's mesh bias.

Files per material:

* `force.csv` — `time_s,force_N`: plate force sampled at 50 Hz over the whole run, with Gaussian
  sensor noise σ = 0.5 % of the peak force.
* `markers.csv` — `x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m`: 28 markers (7 × 4 grid on
  the front face) in the initial shape, the held shape (end of holding) and the final shape (end
  of the run, t = 265 s), with Gaussian tracking noise σ = 20 µm on every coordinate.

| material | source | γ | E_i (Pa) | c_i (Pa·s) | α_i (Pa·s) | peak force (N) \
| held / final depth (mm) | g on 120 × 40 / 60 × 20 (m) | g_data / g_config − 1 | seed |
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
                    f"{1e3 * r['final_depth']:.3f} | {r['g_data']:.5f} / {r['g_config']:.5f} | "
                    f"{100 * (r['g_data'] / r['g_config'] - 1):+.2f} % | {r['seed']} |")
        print(f"{name}: peak {r['peak']:.3f} N, {r['n_force']} force samples, held depth "
              f"{1e3 * r['held_depth']:.3f} mm, final depth {1e3 * r['final_depth']:.3f} mm")
    with atomic_output(ROOT / "sample_data" / "README.md") as tmp:
        tmp.write_text(README + "\n".join(rows) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
