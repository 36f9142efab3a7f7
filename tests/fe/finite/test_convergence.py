"""Convergence orders of the finite-strain engine: time step (2) and mesh (a punch).

* Time: fixed steps h, h/2, h/4, h/8 of a push to 20 % and a hold under a stick punch (the
  physics law, both branches τ = 2 s). BDF2 with backward-Euler start steps is second order, so the
  observed order log2((F_h − F_{h/2})/(F_{h/2} − F_{h/4})) of the plate force at fixed times
  is 2 (observed 2.05-2.19 on the finest levels; asserted within [1.8, 2.3]).
* Mesh: the quasi-static force of a stick punch (a neo-Hookean block, 20 %) on meshes
  h, h/2, h/4, h/8. The punch's edges are stress singularities, so the order is below the
  smooth-case 2: the observed order of the finest three (1.08) must agree with the previous
  three (1.10) within 0.1 (the asymptotic regime), and the errors against the Richardson
  extrapolation with that order, F_∞ = F_L + (F_L − F_{L−1})/(2^p − 1), must fall with the
  same slope on every level (np.polyfit of log error against log h: p ± 0.1).
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.models import ParallelModel

from .materials import NeoHookean

W, H = 0.02, 0.01


def _punch(phases) -> Protocol:
    return Protocol(tuple(phases), plate_width=W / 2, plate_center=W / 2, contact="stick",
                    floor="fixed")


def test_time_step_order_is_two():
    law = FiniteLaw(ParallelModel(E=(2e4, 5e4), c=(4e4, 1e5)), 0.35)
    body = Body(rectangle_mesh(W, H, 4, 2, "crossed"), 0.01, 1100.0)
    protocol = _punch([Phase("push", 1.0, 0.2 * H), Phase("hold", 1.0)])
    times = np.array([0.5, 1.0, 1.5])
    F = np.array([simulate_finite(body, lambda i: law, protocol, SolverOptions(dt=1.0 / n),
                                  OutputOptions()).force_at(times) for n in (10, 20, 40, 80)])
    d = np.diff(F, axis=0)
    order = np.log2(np.abs(d[-2] / d[-1]))
    assert np.all((order > 1.8) & (order < 2.3))


def test_mesh_order_of_the_punch_force_matches_richardson():
    mat = NeoHookean(1e5, 0.3)
    levels = (2, 4, 8, 16)
    F = []
    for k in levels:
        body = Body(rectangle_mesh(W, H, 2 * k, k, "crossed"), 0.01, 1.0)
        res = simulate_finite(body, lambda i: mat, _punch([Phase("push", 1.0, 0.2 * H)]),
                              SolverOptions(dt=0.1), OutputOptions())
        F.append(res.plate_force[-1])
    F = np.array(F)
    d = np.diff(F)
    orders = np.log2(d[:-1] / d[1:])
    assert abs(orders[-1] - orders[-2]) < 0.1
    p = orders[-1]
    assert 0.8 < p < 2.2
    F_inf = F[-1] + (F[-1] - F[-2]) / (2**p - 1)
    h = 1.0 / np.array(levels)
    slope = np.polyfit(np.log(h), np.log(np.abs(F - F_inf)), 1)[0]
    assert abs(slope - p) < 0.1
