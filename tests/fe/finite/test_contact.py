"""Unilateral contact with the plate in the deformed configuration; stick, slip, Coulomb.

* Bulging: a block (W = 2H, ν = 0.45) under a stick platen wider than it, fixed floor, pushed
  to 50 %: the free sides bulge and roll onto the platen, so the deformed contact width grows
  beyond the initial width W (observed 1.19 W: the first side node below each corner is on the
  platen; at 40 % it is still 0.2 mm below it on this block, so 50 % is the test); and no free
  candidate penetrates the plate (to the contact tolerance, 1e-9 H).
* Lift-off: pushed 10 % and lifted 30 %: the plate leaves the viscoelastic body (whose top
  stays below its height H), the force returns to exactly 0 (no node in contact) and no contact
  node ever carries a tensile reaction beyond the active-set tolerance (1e-9 of the largest
  reaction, so ≤ 1e-8 of the peak force summed over nodes).
* Coulomb: μ = 0 is frictionless — the same equations as slip, so the same force to the
  Newton tolerance (1e-8 relative); μ = 5 (beyond any |λ_x/λ_y| of this test) never slides,
  so it equals stick to 1e-8; μ = 0.2 lies strictly between them (the force of a block under
  a rough platen grows with the friction).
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
from rheosim.physics.models import ParallelModel

from .materials import NeoHookean

W, H, THICK, RHO = 0.02, 0.01, 0.01, 1000.0
SPEED = 0.01  # m/s: 10 % of H in 0.1 s


def _protocol(phases, contact="stick", floor="fixed"):
    return Protocol(tuple(phases), plate_width=1.5 * W, plate_center=W / 2, contact=contact,
                    floor=floor, unilateral=True)


def test_bulging_sides_roll_onto_a_stick_platen():
    body = Body(rectangle_mesh(W, H, 8, 8, "crossed"), THICK, RHO)
    mat = NeoHookean(1e5, 0.45, c=2e3)
    push = 0.5 * H / SPEED
    res = simulate_finite(body, lambda i: mat, _protocol([Phase("push", push, SPEED)]),
                          SolverOptions(dt=push / 40), OutputOptions())
    assert res.contact_width[0] == pytest.approx(W, rel=1e-12)
    assert res.contact_width[-1] > 1.1 * W
    assert res.contact_width[len(res.time) // 2] == pytest.approx(W, rel=1e-12)  # at 25 %
    assert res.penetration.max() <= 1e-9 * H
    assert res.contact_tension.max() <= 1e-8 * res.plate_force.max()


def test_lift_off_returns_the_force_to_zero_without_tension():
    body = Body(rectangle_mesh(W, H, 8, 4, "crossed"), THICK, RHO)
    law = FiniteLaw(ParallelModel(E=(2e4, 5e4), c=(2e5, 2.5e4)), 0.35)
    t = 0.1 * H / SPEED
    protocol = _protocol([Phase("push", t, SPEED), Phase("lift", 3 * t, -SPEED)], "slip")
    res = simulate_finite(body, lambda i: law, protocol, SolverOptions(dt=t / 20),
                          OutputOptions())
    peak = res.plate_force.max()
    assert peak > 0
    end = res.time > 2.1 * t  # the plate above the undeformed top: the block cannot reach it
    assert np.all(res.plate_force[end] == 0.0)
    assert np.all(res.contact_width[end] == 0.0)
    assert res.contact_tension.max() <= 1e-8 * peak
    assert np.all(res.plate_force >= -1e-8 * peak)


@pytest.fixture(scope="module")
def friction_forces():
    body = Body(rectangle_mesh(W, H, 6, 3, "crossed"), THICK, RHO)
    mat = NeoHookean(1e5, 0.3)
    push = 0.3 * H / SPEED
    out = {}
    for name, contact, mu in (("slip", "slip", None), ("stick", "stick", None),
                              ("mu0", "stick", 0.0), ("mu_big", "stick", 5.0),
                              ("mu_mid", "stick", 0.2)):
        res = simulate_finite(body, lambda i: mat,
                              _protocol([Phase("push", push, SPEED)], contact, "fixed"),
                              SolverOptions(dt=push / 30), OutputOptions(), friction=mu)
        out[name] = res.plate_force
    return out


def test_coulomb_zero_friction_is_slip(friction_forces):
    f = friction_forces
    assert np.allclose(f["mu0"], f["slip"], rtol=1e-8, atol=1e-8 * f["slip"].max())


def test_coulomb_large_friction_is_stick(friction_forces):
    f = friction_forces
    assert np.allclose(f["mu_big"], f["stick"], rtol=1e-8, atol=1e-8 * f["stick"].max())


def test_coulomb_intermediate_friction_lies_between(friction_forces):
    f = friction_forces
    assert f["stick"][-1] > f["slip"][-1] * 1.01  # the platen's friction matters here
    assert f["slip"][-1] < f["mu_mid"][-1] < f["stick"][-1]
