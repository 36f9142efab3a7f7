"""Error-controlled steps never go past a phase end (regression: after start steps that grew
through a stiff transient at a re-contact, the time done could be an odd multiple of the
step, and the last BDF2 step overshot the end of the phase by one step while being recorded
at it: the plate 0.1 mm deeper than prescribed at the end of a compression)."""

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
    assert np.all(np.diff(sim.time) > 0)
