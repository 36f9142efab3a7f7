"""Benchmark of the finite-strain FE engine (rheosim.fe.finite): a TPA-like push/hold/release.

The gel of configs/tpa.yaml (two Maxwell branches, γ = 0.35, ρ = 1100 kg/m³) on its 40 × 20
crossed mesh (3200 triangles), a stick platen wider than the body, fixed floor, unilateral
contact: push 30 % of the height at 1 mm/s, hold 5 s, lift the plate away (release) for 5 s.
Prints wall and CPU time (the machine is shared: CPU time is the figure of the run itself
when BLAS is single-threaded), steps, Newton factorizations and the peak force. Run:

    .venv/bin/python benchmarks/bench_finite_fe.py [nx ny [pattern]]
"""

from __future__ import annotations

import sys
import time

from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO, NU = 0.06, 0.02, 0.03, 1100.0, 0.35
GEL = ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4))
SPEED, STRAIN = 1e-3, 0.30


def main() -> None:
    nx, ny = (int(sys.argv[1]), int(sys.argv[2])) if len(sys.argv) > 2 else (40, 20)
    pattern = sys.argv[3] if len(sys.argv) > 3 else "crossed"
    body = Body(rectangle_mesh(W, H, nx, ny, pattern), THICK, RHO)
    push = STRAIN * H / SPEED
    protocol = Protocol((Phase("push", push, SPEED), Phase("hold", 5.0),
                         Phase("release", 5.0, 0.0, False, True)),
                        plate_width=1.5 * W, plate_center=W / 2, contact="stick",
                        floor="fixed", unilateral=True)
    law = FiniteLaw(GEL, NU)
    t0, c0 = time.perf_counter(), time.process_time()
    res = simulate_finite(body, lambda i: law, protocol, SolverOptions(),
                          OutputOptions(interval=0.5))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"finite-strain TPA push/hold/release, {nx} x {ny} {pattern} "
          f"({body.mesh.n_elements} triangles), {STRAIN:.0%} strain")
    print(f"  wall {wall:.2f} s, CPU {cpu:.2f} s; steps {res.counts.accepted} accepted, "
          f"{res.counts.rejected} rejected, {res.counts.floored} floored; "
          f"{res.counts.factorizations} LU factorizations")
    print(f"  peak force {res.plate_force.max():.4f} N; end of hold "
          f"{res.force_at(push + 5.0):.4f} N; contact width at peak "
          f"{res.contact_width.max() * 1e3:.2f} mm (body {W * 1e3:.0f} mm)")


if __name__ == "__main__":
    main()
