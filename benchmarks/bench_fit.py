"""Benchmarks of the fits (printed, never asserted). Targets on the 2-core machine (issue 4):
fit-force, two layers, 5,000 samples, with multi-start: ≤ 50 ms; fit-shape (γ and Σc) on a
40×20 mesh: ≤ 1 s. Run alone with ``python benchmarks/bench_fit.py``.
"""

from __future__ import annotations

import time

import numpy as np

from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic, residual_scale
from rheosim.fit.force import fit_force, surrogate_force
from rheosim.fit.markers import MarkerData, marker_operator
from rheosim.fit.shape import fit_shape
from rheosim.physics.models import ParallelModel

V, T_P, T_H = 1e-3, 5.0, 60.0
SWEETS = ParallelModel(E=(1.0553e4, 3.7340e4), c=(1.3212e7, 1.1602e5))  # Table I, sweets set 1


def bench_force(repeats: int = 15) -> None:
    """Free and Σc-fixed modes at 8 and 16 starts (the configs use 16)."""
    t = np.linspace(0.0, T_P + T_H, 5001)[1:]
    g = 0.05
    f = surrogate_force(SWEETS, t, g, V, T_P)
    y = f + 0.005 * f.max() * np.random.default_rng(0).standard_normal(t.size)
    fixed = 0.8 * SWEETS.viscosity_sum  # binding, as the paper's Σc from the shape
    fit_force(t, y, g, V, T_P, T_H)  # warm-up (imports, caches)
    for label, vs in (("free", None), ("Σc fixed", fixed)):
        for n_starts in (8, 16):
            times, cpu, fit = [], [], None
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                fit = fit_force(t, y, g, V, T_P, T_H, viscosity_sum=vs, n_starts=n_starts)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            # CPU time too: on a shared, loaded machine the wall time says more about the load.
            print(f"fit-force  {label:8s} 2 layers, {t.size} samples, {n_starts:2d} starts: "
                  f"median {1e3 * np.median(times):.1f} ms, min {1e3 * np.min(times):.1f} ms, "
                  f"CPU median {1e3 * np.median(cpu):.1f} ms "
                  f"(target <= 50 ms); {fit.n_evaluations} evaluations, "
                  f"{fit.n_reached_best}/{fit.n_starts} starts reached the best")


def bench_shape(nx: int = 40, ny: int = 20, repeats: int = 3) -> None:
    mesh = rectangle_mesh(0.06, 0.02, nx, ny, pattern="crossed", x_breaks=(0.02, 0.04))
    gamma = 0.33
    ref = QuasiStatic.build(mesh, 0.03, 0.02, 0.03)
    x = np.linspace(0.0013, 0.0587, 13)
    X, Y = np.meshgrid(x, np.linspace(0.0011, 0.0193, 5))
    pts = np.column_stack([X.ravel(), Y.ravel()])
    vhat = marker_operator(mesh, pts) @ ref.push_velocity(gamma, 1.0)
    model = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
    rng = np.random.default_rng(1)
    e = [20e-6 * rng.standard_normal(pts.shape) for _ in range(3)]
    md = MarkerData(pts + e[0], pts + V * T_P * vhat + e[1],
                    pts + residual_scale(model, V, T_P, T_H) * vhat + e[2])
    tt = np.linspace(0.0, T_P + T_H, 1301)
    f = surrogate_force(model, tt, ref.plate_force_factor(gamma), V, T_P)
    builds, fits, fit = [], [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        quasi = QuasiStatic.build(mesh, 0.03, 0.02, 0.03)  # fresh: no cached solves
        t1 = time.perf_counter()
        fit = fit_shape(quasi, md, tt, f, V, T_P, T_H)
        t2 = time.perf_counter()
        builds.append(t1 - t0)
        fits.append(t2 - t1)
    print(f"fit-shape  {nx}x{ny} crossed mesh ({mesh.n_nodes} nodes), {md.n} markers: "
          f"fit {np.median(fits):.3f} s + build {np.median(builds):.3f} s = "
          f"{np.median(fits) + np.median(builds):.3f} s (target <= 1 s); "
          f"{fit.n_evaluations} elastic solves + 1 on the refined mesh (g_mesh_change "
          f"{fit.g_mesh_change:+.2%}); γ = {fit.poisson:.4f} ± {fit.poisson_se:.4f}, "
          f"Σc error {fit.viscosity_sum / model.viscosity_sum - 1:+.2%}")


def main() -> None:
    bench_force()
    bench_shape()


if __name__ == "__main__":
    main()
