"""Error-controlled steps end exactly at a phase end (regressions: the segment's times are
sums of ladder steps, so the last regular step could end 7e-12 s short of the end; that step
was accepted as ending at the end while it went a whole step past it — the plate 0.1 mm deeper
than prescribed at the end of a compression —, and, once steps were kept inside the phase, a
7e-12 s BDF2 step was left over, whose force sample was 16 N amid 4.5 N ones)."""

import numpy as np

from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.physics.models import ParallelModel

GEL = ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4))
V = 1e-3


def test_every_sample_is_at_the_prescribed_plate_position():
    """The TPA schedule on a 60 × 30 mesh at rtol 1e-7 (the case that overshot; 2 s)."""
    phases = (Phase("down1", 5.0, V), Phase("up1", 5.0, -V, viscosity_switch=True),
              Phase("wait", 5.0, 0.0, viscosity_switch=True), Phase("down2", 5.0, V),
              Phase("up2", 5.0, -V, viscosity_switch=True))
    protocol = Protocol(phases, plate_width=0.02, plate_center=0.03, unilateral=True)
    mesh = rectangle_mesh(0.06, 0.02, 60, 30, "right", x_breaks=plate_edges(0.02, 0.03))
    sim = simulate(Body(mesh, 0.03, 1100.0), GEL, 0.35, protocol, SolverOptions(rtol=1e-7),
                   OutputOptions(every=10**9))
    np.testing.assert_allclose(sim.plate_position, protocol.plate_displacement(sim.time),
                               rtol=0, atol=1e-12)
    # no step of rounding size is left before a phase end (a 7e-12 s BDF2 step there gave a
    # 16 N force sample amid 4.5 N ones): steps > 1e-9 s, no force spike against neighbours
    assert np.diff(sim.time).min() > 1e-9
    f = sim.plate_force
    spike = np.abs(f[1:-1] - 0.5 * (f[:-2] + f[2:]))
    assert spike.max() < 0.05 * f.max()
