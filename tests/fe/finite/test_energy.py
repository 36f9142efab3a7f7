"""Energy balance: the work of the plate = stored + dissipated + kinetic energy.

A block under a stick punch (fixed floor), pushed to 30 % and held, with the physics law
(two Maxwell branches, a spring and a dashpot). From the monitor's states:
work W = ∫ F dd (trapezoid over the accepted steps), stored E = Σ_e V_e W(f_e, s_e)
(rheosim.physics.finite_strain.stored_energy), dissipated D = ∫ Σ_e V_e 𝒟(f_e, s_e, ḟ_e) dt
(dissipation_rate, ḟ = G u̇ exactly for linear elements; trapezoid), kinetic K = ½ vᵀ M v.
None of these is computed by the engine, so the balance checks its force, state update and
time integration together. What the balance may miss: the trapezoid's O(h²) error on the
accepted steps and BDF2's own numerical damping of the elastic waves, both of the order of the
local error control, so the relative imbalance must fall with rtol (observed 2.5e-4 at
rtol 1e-4 and 7.7e-5 at 1e-5, 1.5e-6 over the push alone; asserted < 1e-3 and < 1.5e-4, and
a decrease). The release is left out on purpose: taking the plate away at once turns the
stored elastic energy into elastic waves that the L-stable steps damp rather than resolve
(rheosim.fe.integrate's wave-damping floor), a numerical dissipation by design (18 % of the
work here) that no energy balance of the model accounts for.
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.finite.kinematics import build_kinematics, deformation_gradient
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.physics.finite_strain import FiniteLaw, dissipation_rate, stored_energy
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO = 0.02, 0.01, 0.01, 1100.0
LAW = FiniteLaw(ParallelModel(E=(2e4, 5e4), c=(4e4, 5e4), dashpot=200.0, spring=5e3), 0.35)


def _imbalance(rtol: float, until: float = 2.0) -> float:
    body = Body(rectangle_mesh(W, H, 8, 4, "crossed"), THICK, RHO)
    kin = build_kinematics(body.mesh, body.section_of)
    M = body.mass(True)
    protocol = push_hold_release(0.3 * H / 1.0, 1.0, 1.0, 1.0, W / 2, W / 2, "stick", "fixed")
    rows = []

    def monitor(t, u, v, s):
        f = deformation_gradient(kin, u)
        f_dot = np.einsum("eij,ej->ei", kin.G, v[kin.dofs])
        rows.append((t, float(kin.volume @ stored_energy(LAW, f, s)),
                     float(kin.volume @ dissipation_rate(LAW, f, s, f_dot)),
                     0.5 * float(v @ (M @ v))))

    res = simulate_finite(body, lambda i: LAW, protocol, SolverOptions(rtol=rtol),
                          OutputOptions(), monitor=monitor)
    t, E, Dr, K = np.array(rows).T
    assert np.allclose(t, res.time)
    keep = t <= until * (1 + 1e-12)
    t, E, Dr, K = t[keep], E[keep], Dr[keep], K[keep]
    d, F = res.plate_position[keep], res.plate_force[keep]
    on = np.isfinite(d[1:]) & np.isfinite(d[:-1])  # the plate does no work once it is gone
    work = np.sum((0.5 * (F[1:] + F[:-1]) * np.diff(d))[on])
    dissipated = np.sum(0.5 * (Dr[1:] + Dr[:-1]) * np.diff(t))
    assert work > 0 and dissipated > 0.1 * work  # a viscous case, not a nearly elastic one
    return abs(work - (E[-1] + dissipated + K[-1])) / work


def test_work_of_the_plate_is_stored_plus_dissipated_plus_kinetic():
    coarse, fine = _imbalance(1e-4), _imbalance(1e-5)
    assert coarse < 1e-3
    assert fine < 1.5e-4
    assert fine < coarse
