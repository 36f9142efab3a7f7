"""FE engine performance (issue 3, "Performance"): printed, never asserted.

Paper-like protocol: t_p = 5 s, t_h = 60 s, t_r = 200 s, dt = 0.01 s (26,500 steps), two Maxwell
layers (Table I, clay), 0.06 × 0.02 × 0.03 m block, stick plate a quarter of the width at the
centre, fixed floor, "right" diagonal meshes 20×10 … 160×80 (40×20: 1,618 free dofs while the
plate is attached). For each mesh: wall time, steps/s, one back-substitution of the factorized
push/hold matrix, their ratio, peak memory (tracemalloc, a second run; plus the size of a SuperLU
factor, which tracemalloc cannot see) against the size of the stored outputs (displacements every
1 s = 100 steps, force and time every step).

Run alone with ``python benchmarks/bench_fe.py [sizes...]``, e.g. ``40x20``.
"""

from __future__ import annotations

import sys
import time
import tracemalloc

import numpy as np

from rheosim.fe.assembly import connection_matrices, mass_matrix, stiffness_per_modulus
from rheosim.fe.constraints import boundary_dofs
from rheosim.fe.linsys import single_threaded_blas
from rheosim.fe.mesh import node_sets, rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import simulate
from rheosim.fe.stepping import make_ordering, phase_system
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO, GAMMA = 0.06, 0.02, 0.03, 1200.0, 0.2902
MODEL = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))
PROTOCOL = push_hold_release(1e-3, 5.0, 60.0, 200.0, W / 4, W / 2, contact="stick", floor="fixed")
DT, OUTPUT_EVERY = 0.01, 100
SIZES = ((20, 10), (40, 20), (80, 40), (160, 80))


def back_substitution_time(mesh) -> tuple[float, int, str, int]:
    """Seconds per back-substitution of the push/hold BDF2 matrix, its size, back end and the
    bytes of a SuperLU factor (allocated in C, so tracemalloc does not see it; 0 if banded)."""
    J_lambda, J_mu = connection_matrices(mesh, THICK)
    Mg = stiffness_per_modulus(J_lambda, J_mu, GAMMA)
    M = mass_matrix(mesh, THICK, RHO)
    sets = node_sets(mesh, PROTOCOL.plate_width, PROTOCOL.plate_center)
    bd = boundary_dofs(mesh, sets, PROTOCOL.contact, PROTOCOL.floor, PROTOCOL.plate_center)
    order = make_ordering(Mg, M, bd.constrained(True), bd.plate_y, np.zeros(0, np.int64))
    with single_threaded_blas():
        system = phase_system(order, MODEL, False, 2 * DT / 3)
        rhs = np.random.default_rng(0).standard_normal(order.nf)
        best = np.inf
        reps = max(20, int(2e5 // order.nf))
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(reps):
                system.factor.solve(rhs.copy())
            best = min(best, (time.perf_counter() - t0) / reps)
        # the copy is part of every step too; subtract nothing (conservative ratio)
    f = system.factor
    return best, order.nf, f.backend, (f.nbytes if f.backend == "superlu" else 0)


def run(nx: int, ny: int) -> dict:
    mesh = rectangle_mesh(W, H, nx, ny, "right")
    t0 = time.perf_counter()
    res = simulate(mesh, THICK, RHO, MODEL, GAMMA, PROTOCOL, DT, output_every=OUTPUT_EVERY)
    wall = time.perf_counter() - t0
    n_steps = res.time.size - 1
    solve, nf, backend, untraced = back_substitution_time(mesh)
    out_bytes = sum(a.nbytes for a in (res.time, res.plate_force, res.output_time,
                                       res.displacement, res.held_shape, res.final_shape,
                                       res.initial_shape))
    del res
    tracemalloc.start()
    res = simulate(mesh, THICK, RHO, MODEL, GAMMA, PROTOCOL, DT, output_every=OUTPUT_EVERY)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    del res
    return dict(mesh=f"{nx}x{ny}", dofs=nf, backend=backend, wall=wall, steps=n_steps,
                per_step=wall / n_steps, solve=solve, peak=peak + untraced, out=out_bytes)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    sizes = [tuple(int(v) for v in a.lower().split("x")) for a in argv] or SIZES
    print(f"protocol t_p=5 s, t_h=60 s, t_r=200 s, dt={DT} s, two Maxwell layers, stick plate")
    head = (f"{'mesh':>8} {'free dofs':>9} {'solver':>7} {'wall s':>7} {'steps/s':>8} "
            f"{'solve µs':>8} {'step µs':>8} {'ratio':>5} {'peak MB':>8} {'out MB':>7} {'mem×':>5}")
    print(head)
    for nx, ny in sizes:
        r = run(nx, ny)
        print(f"{r['mesh']:>8} {r['dofs']:>9} {r['backend']:>7} {r['wall']:7.2f} "
              f"{r['steps'] / r['wall']:8.0f} {r['solve'] * 1e6:8.1f} {r['per_step'] * 1e6:8.1f} "
              f"{r['per_step'] / r['solve']:5.2f} {r['peak'] / 1e6:8.2f} {r['out'] / 1e6:7.2f} "
              f"{r['peak'] / r['out']:5.2f}", flush=True)
    print("targets: 40x20 <= 2 s; step/solve ratio <= 3; peak memory <= 2x outputs")


if __name__ == "__main__":
    main()
