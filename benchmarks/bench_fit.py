"""Benchmarks of the fits (printed, never asserted). Targets on the 2-core machine (issue 4):
fit-force, two layers, 5,000 samples, with multi-start: ≤ 50 ms (issue 8: the fit inside
fit-force ≤ 0.1 s); fit-shape (γ and Σc, continuum extrapolation) on a 40×20 mesh: ≤ 2 s.
Run alone with ``python benchmarks/bench_fit.py``.
"""

from __future__ import annotations

import time

import numpy as np

from rheosim.fe.body import Body
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.quasistatic import QuasiStatic, residual_scale
from rheosim.fit.force import fit_force, surrogate_force
from rheosim.fit.markers import MarkerData, marker_operator
from rheosim.fit.options import FitOptions, ShapeOptions
from rheosim.fit.shape import fit_shape
from rheosim.physics.models import ParallelModel

V, T_P, T_H = 1e-3, 5.0, 60.0
PROTOCOL = push_hold_release(V, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
SWEETS = ParallelModel(E=(1.0553e4, 3.7340e4), c=(1.3212e7, 1.1602e5))  # Table I, sweets set 1


def bench_force(repeats: int = 15) -> None:
    """Free and Σc-fixed modes at 8 and 16 starts (the configs use 16)."""
    t = np.linspace(0.0, T_P + T_H, 5001)[1:]
    g = 0.05
    f = surrogate_force(SWEETS, t, g, V, T_P)
    y = f + 0.005 * f.max() * np.random.default_rng(0).standard_normal(t.size)
    fixed = 0.8 * SWEETS.viscosity_sum  # binding, as the paper's Σc from the shape
    fit_force(t, y, g, PROTOCOL)  # warm-up (imports, caches)
    for label, vs in (("free", None), ("Σc fixed", fixed)):
        for n_starts in (8, 16):
            times, cpu, fit = [], [], None
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                fit = fit_force(t, y, g, PROTOCOL, options=FitOptions(n_starts=n_starts),
                                viscosity_sum=vs)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            # CPU time too: on a shared, loaded machine the wall time says more about the load.
            print(f"fit-force  {label:8s} 2 layers, {t.size} samples, {n_starts:2d} starts: "
                  f"median {1e3 * np.median(times):.1f} ms, min {1e3 * np.min(times):.1f} ms, "
                  f"CPU median {1e3 * np.median(cpu):.1f} ms "
                  f"(target <= 50 ms); {fit.n_evaluations} evaluations, "
                  f"{fit.n_reached_best}/{fit.n_starts} starts reached the best")


def bench_shape(nx: int = 40, ny: int = 20, repeats: int = 3) -> None:
    """fit-shape on continuum-like data (fields of a 4× finer mesh) in both mesh modes.

    Target (issue 8): fit-shape ≤ 2 s on a 40 × 20 mesh with the continuum extrapolation.
    """
    from rheosim.fe.extrapolate import RefinementLevels

    mesh = rectangle_mesh(0.06, 0.02, nx, ny, pattern="crossed", x_breaks=(0.02, 0.04))
    fine = rectangle_mesh(0.06, 0.02, 4 * nx, 4 * ny, pattern="crossed", x_breaks=(0.02, 0.04))
    gamma = 0.33
    ref = QuasiStatic.build(Body(fine, 0.03, 1000.0), 0.02, 0.03)
    top = np.column_stack([np.linspace(0.0024, 0.0576, 25), np.full(25, 0.02)])
    ys = np.linspace(0.002, 0.018, 6)
    pts = np.vstack([top, np.column_stack([np.zeros(6), ys]), np.column_stack([np.full(6, 0.06),
                                                                               ys])])
    vhat = marker_operator(fine, pts) @ ref.push_velocity(gamma, 1.0)
    model = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
    rng = np.random.default_rng(1)
    e = [20e-6 * rng.standard_normal(pts.shape) for _ in range(3)]
    md = MarkerData(pts + e[0], pts + V * T_P * vhat + e[1],
                    pts + residual_scale(model, V, T_P, T_H) * vhat + e[2])
    tt = np.linspace(0.0, T_P + T_H, 1301)
    f = surrogate_force(model, tt, ref.plate_force_factor(gamma), V, T_P)
    for mode in ("continuum", "as-given"):
        builds, fits, cpu, fit = [], [], [], None
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            # fresh: no cached solves
            quasi = QuasiStatic.build(Body(mesh, 0.03, 1000.0), 0.02, 0.03)
            t1 = time.perf_counter()
            fit = fit_shape(quasi, md, tt, f, PROTOCOL, ShapeOptions(mesh=mode))
            t2 = time.perf_counter()
            builds.append(t1 - t0)
            fits.append(t2 - t1)
            cpu.append(time.process_time() - c0)
        levels = RefinementLevels.build(QuasiStatic.build(Body(mesh, 0.03, 1000.0), 0.02, 0.03))
        dofs = "/".join(str(2 * q.mesh.n_nodes) for q in levels.levels)
        print(f"fit-shape  {nx}x{ny} {mode:9s} ({dofs} dofs on the levels), {md.n} outline "
              f"markers ({fit.n_projected} projected): {np.median(fits) + np.median(builds):.3f}"
              f" s wall, CPU {np.median(cpu):.3f} s (target <= 2 s); {fit.n_evaluations} base "
              f"solves; γ = {fit.poisson:.4f} ± {fit.poisson_se:.4f} (truth {gamma}, 4× finer "
              f"mesh), g {fit.g:.5g} m (4× finer mesh: {ref.plate_force_factor(gamma):.5g})")


def main() -> None:
    bench_force()
    bench_shape()


if __name__ == "__main__":
    main()
