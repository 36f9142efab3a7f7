"""Homogeneous uniaxial compression to 50 % strain against the material-point ODE.

A slip platen over the whole top and a floor on rollers leave the lateral faces free, so the
exact solution is homogeneous, F = diag(λ_x, λ_y, λ_z), which linear triangles represent
exactly; the plate force is then −P_yy × the reference top area (W h, or π R²), and
rheosim.physics.finite_strain_reference.uniaxial_compression integrates the same law as an ODE
(Radau, rtol 1e-10; spatial rate form, no code shared with the law's implicit update or with
the FE). What separates the two: the FE's BDF2 local error (rtol 1e-6 here; observed 1.4e-5
of the peak) and inertia, made negligible by a tiny density (ρ = 1e-3 kg/m³: inertial
stresses ~ρ H² ε̇² are < 1e-9 of the stress). Tolerance 1e-4 of the peak force (issue 20
§3), on every accepted step.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.finite_strain_reference import uniaxial_compression
from rheosim.physics.models import ParallelModel

W, H, THICK = 0.02, 0.01, 0.01
LAW = FiniteLaw(ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4), spring=5e3), 0.35)
PUSH, HOLD, STRAIN = 2.0, 1.0, 0.5


def homogeneous_compression(section: str) -> tuple[Body, Protocol]:
    """The body and protocol of the homogeneous test (module docstring): a 3 × 2 crossed mesh,
    a slip platen over the whole top pushing 50 % in PUSH s, then a hold, floor on rollers."""
    axi = section == "axisymmetric"
    mesh = rectangle_mesh(W, H, 3, 2, "crossed")
    body = Body(mesh, None if axi else THICK, 1e-3, section)
    speed = STRAIN * H / PUSH
    protocol = Protocol((Phase("push", PUSH, speed), Phase("hold", HOLD)),
                        plate_width=3 * W, plate_center=0.0 if axi else W / 2,
                        contact="slip", floor="rollers")
    return body, protocol


@pytest.mark.parametrize("section", ["plane-strain", "axisymmetric", "plane-stress"])
def test_homogeneous_compression_to_half_height_matches_the_ode(section):
    axi = section == "axisymmetric"
    body, protocol = homogeneous_compression(section)
    res = simulate_finite(body, lambda i: LAW, protocol, SolverOptions(rtol=1e-6, atol=1e-12),
                          OutputOptions())
    t = res.time
    ref = uniaxial_compression(LAW, section,
                               lambda s: 1.0 - STRAIN * np.minimum(s, PUSH) / PUSH, t,
                               breaks=[PUSH])
    area = np.pi * W**2 if axi else W * THICK
    expected = -ref.P_yy * area
    peak = np.abs(expected).max()
    assert peak > 0
    assert np.abs(res.plate_force - expected).max() <= 1e-4 * peak
    # and the field is the homogeneous one: the lateral stretch at the free side
    x_side = np.ptp(res.held_shape[:, 0]) / W  # the rollers' pin is mid-floor (plane)
    assert x_side == pytest.approx(ref.stretch_x[-1], rel=1e-5)
