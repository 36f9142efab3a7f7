"""Mesh convergence of the finite-strain engine on configs/tpa_large.yaml's cylinder.

The config's law at its own constants (two Maxwell branches, Mooney–Rivlin w = 0.35, γ = 0.45,
two 35 % bites under a stick platen) on n × n crossed meshes of the r–z section and on meshes
whose cells are not square; prints each mesh's peak plate force, F = F0 + C n^−p fitted on
the square meshes from n = 20 on (the continuum's F0 and the order p), and every mesh's
distance from F0. Measured 2026-12-18 (rtol 2e-4): F0 = 9.660 N, p = 0.97; 10 / 20 / 30 / 40 /
60: +4.09 / 2.75 / 1.85 / 1.41 / 0.94 %; 40 × 20 +4.27 %, 20 × 40 +3.38 %, 80 × 40 +2.66 %.
About 4 min; not part of ``make bench``. Run:

    .venv/bin/python benchmarks/bench_finite_mesh.py [n ...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SQUARE = (10, 20, 30, 40, 60)
OBLONG = ((40, 20), (20, 40), (80, 40))


def peak_force(nx: int, ny: int, rtol: float = 2e-4) -> tuple[float, float]:
    """(peak plate force N, wall s) of configs/tpa_large.yaml's law on an nx × ny mesh."""
    from rheosim.commands.protocol import build_protocol
    from rheosim.commands.strain import finite_laws
    from rheosim.fe.body import Body
    from rheosim.fe.finite import simulate_finite
    from rheosim.fe.mesh import rectangle_mesh
    from rheosim.fe.solver import OutputOptions, SolverOptions
    from rheosim.io.config import load_config, material_model

    loaded = load_config(ROOT / "configs" / "tpa_large.yaml")
    cfg = loaded.config
    g = cfg.geometry
    body = Body(rectangle_mesh(g.extent, g.height, nx, ny, "crossed"), g.thickness,
                cfg.material.density, g.section)
    laws = finite_laws(cfg.material, material_model(cfg.material), cfg.material.poisson)
    t0 = time.perf_counter()
    sim = simulate_finite(body, laws, build_protocol(loaded), SolverOptions(rtol=rtol),
                          OutputOptions(every=10**9))
    return float(sim.plate_force.max()), time.perf_counter() - t0


def main() -> None:
    from scipy.optimize import least_squares

    square = tuple(int(a) for a in sys.argv[1:]) or SQUARE
    peaks = {}
    for n in square:
        peaks[(n, n)] = peak_force(n, n)
        print(f"  {n} x {n}: peak {peaks[(n, n)][0]:.4f} N ({peaks[(n, n)][1]:.1f} s)", flush=True)
    for nx, ny in OBLONG if not sys.argv[1:] else ():
        peaks[(nx, ny)] = peak_force(nx, ny)
        print(f"  {nx} x {ny}: peak {peaks[(nx, ny)][0]:.4f} N ({peaks[(nx, ny)][1]:.1f} s)",
              flush=True)
    n = np.array([k for k in square if k >= 20], dtype=float)
    f = np.array([peaks[(int(k), int(k))][0] for k in n])
    if n.size < 3:
        return
    fit = least_squares(lambda q: q[0] + q[1] * n ** -q[2] - f, [f[-1], 1.0, 1.0])
    f0, _, p = fit.x
    print(f"continuum peak F0 = {f0:.4f} N, order p = {p:.2f} (n >= 20, residuals "
          f"<= {np.abs(fit.fun).max():.1e} N)")
    for (nx, ny), (peak, _) in peaks.items():
        print(f"  {nx} x {ny}: {100 * (peak / f0 - 1):+.2f} % from the continuum")


if __name__ == "__main__":
    main()
