"""Step schedules on the FE engine (unilateral contact, creep): wall times, printed only.

TPA (texture profile analysis, two compression cycles) on the paper-like block of bench_fe:
0.06 × 0.02 × 0.03 m, ρ = 1200 kg/m³, two Maxwell layers (Table I, clay), γ = 0.2902, stick
plate a quarter of the width, fixed floor, "right" meshes with grid lines at the plate edges.
Schedule: down 5 mm at 1 mm/s, up 5 mm (the plate leaves the body on the way), wait 2 s off the
body, down 5 mm (re-contact with the partly recovered surface), up 5 mm; unloading viscosities
on the way up. Also a creep schedule: down 2 mm, then 5 N for 30 s, then up 5 mm (lift-off).

For each: adaptive steps (default rtol/atol) and fixed dt = 0.01 s, the wall time, accepted
steps, factorizations, the contact changes (samples where the contact width changes) and the
peak force. The FE-in-the-loop fits call simulate dozens of times: a 40×20 TPA must take
seconds. Run alone with ``python benchmarks/bench_schedule.py [sizes...]``, e.g. ``40x20``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from rheosim.fe.mesh import plate_edges, rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO, GAMMA = 0.06, 0.02, 0.03, 1200.0, 0.2902
MODEL = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))
V = 1e-3
PLATE = W / 4
TPA = (("down1", 5.0, V), ("up1", 5.0, -V), ("wait", 2.0, 0.0), ("down2", 5.0, V),
       ("up2", 5.0, -V))
SIZES = ((20, 10), (40, 20), (80, 40))


def protocols() -> dict[str, Protocol]:
    tpa = tuple(Phase(n, d, v, viscosity_switch=v < 0) for n, d, v in TPA)
    creep = (Phase("down", 2.0, V), Phase("creep", 30.0, plate_force=5.0),
             Phase("up", 5.0, -V, viscosity_switch=True))
    common = dict(plate_width=PLATE, plate_center=W / 2, contact="stick", floor="fixed",
                  unilateral=True)
    return {"tpa": Protocol(tpa, **common), "creep": Protocol(creep, **common)}


def run(name: str, protocol: Protocol, nx: int, ny: int, dt: float | None) -> str:
    mesh = rectangle_mesh(W, H, nx, ny, "right",
                          x_breaks=plate_edges(PLATE, W / 2))
    t0 = time.perf_counter()
    res = simulate(Body(mesh, THICK, RHO), MODEL, GAMMA, protocol, SolverOptions(dt=dt),
                   OutputOptions(interval=1.0))
    wall = time.perf_counter() - t0
    changes = int(np.count_nonzero(np.diff(res.contact_width)))
    c = res.counts
    return (f"{name:>6} {nx}x{ny:<4} {'adaptive' if dt is None else f'dt={dt:g}':>9} "
            f"{wall:7.2f} s {c.accepted:>6} acc {c.rejected:>3} rej {c.factorizations:>4} fact "
            f"{changes:>3} contact changes, peak {res.plate_force.max():7.3f} N")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    sizes = [tuple(int(x) for x in a.split("x")) for a in argv] or SIZES
    simulate(Body(rectangle_mesh(W, H, 4, 2, "right", x_breaks=plate_edges(PLATE, W / 2)), THICK,
                  RHO), MODEL, GAMMA,
             protocols()["tpa"], SolverOptions(dt=0.5))  # warm-up (imports, BLAS)
    for nx, ny in sizes:
        for name, protocol in protocols().items():
            for dt in (None, 0.01):
                print(run(name, protocol, nx, ny, dt), flush=True)
    print("target: a 40x20 TPA in seconds (FE-in-the-loop fits call simulate dozens of times)")


if __name__ == "__main__":
    main()
