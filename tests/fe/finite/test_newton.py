"""Newton's method with the consistent tangent converges quadratically.

One backward-Euler step of 10 % compression under a stick punch from rest (a far start: ~8
iterations, the line search active in the first ones), the physics law with two Maxwell
branches (β = 0.2 s: the viscous update and its algorithmic tangent matter). With e_k the
residual relative to the force scale, quadratic convergence is e_{k+1} = C e_k²: the ratios
log e_{k+1}/log e_k tend to 2 (from above, by log C < 0; observed 2.5, 2.2) and
e_{k+1}/e_k² is constant (observed 0.051, 0.053) over the last iterations before round-off.
A wrong tangent (e.g. the elastic one without the viscous part) gives linear convergence.
"""

from __future__ import annotations

import numpy as np

import rheosim.fe.finite.contact as ct
from rheosim.fe.body import Body
from rheosim.fe.finite.kinematics import build_kinematics
from rheosim.fe.finite.law import LawMaterial
from rheosim.fe.finite.system import UNIT_FLOOR, FiniteSystem, StepInput, elastic_tangent
from rheosim.fe.mesh import rectangle_mesh
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.models import ParallelModel

W, H = 0.02, 0.01


def _two_bite_run():
    """(run, protocol): the two-bite TPA at 30 % on a 6 × 3 stick-platen block at rtol 1e-3,
    run() simulating it with the NewtonOptions in force when it is called."""
    from rheosim.fe.finite import simulate_finite
    from rheosim.fe.solver import OutputOptions, SolverOptions

    from .materials import two_bite_tpa

    law = FiniteLaw(ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4)), 0.35)
    protocol = two_bite_tpa(W, H, 0.3, 0.01, "stick", "fixed")
    body = Body(rectangle_mesh(W, H, 6, 3, "crossed"), 0.01, 1100.0)

    def run():
        return simulate_finite(body, lambda i: law, protocol, SolverOptions(rtol=1e-3),
                               OutputOptions())

    return run, protocol


def test_newton_converges_quadratically():
    body = Body(rectangle_mesh(W, H, 8, 4, "crossed"), 0.01, 1100.0)
    law = FiniteLaw(ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4)), 0.35)
    mat = LawMaterial(law, "plane-strain")
    kin = build_kinematics(body.mesh, body.section_of)
    sets, bd = body.boundary(W / 2, W / 2, "stick", "fixed")
    cand = ct.Candidates.build(body.mesh, sets.floor, sets.plate, W / 2, W / 2, False, True)
    _, unit = elastic_tangent(kin, mat)
    system = FiniteSystem(kin, body.mass(True), bd.floor, cand, ct.Tangential("stick"), False,
                          UNIT_FLOOR * unit)
    n = kin.n_dof
    contact = ct.ContactState.initial(cand, True, n)
    inp = StepInput(np.zeros(n), np.zeros(n), mat.initial_state(kin.n_elements), 0.2, 0.1 * H,
                    True, contact, np.zeros(n))
    sol = system.solve(inp, mat)
    assert sol is not None
    _, _, _, scale = system.balance(sol.u, inp, mat)
    e = np.array(sol.residuals) / scale
    assert e[-1] < 1e-12
    tail = e[(e < 1e-2)]  # the quadratic regime: from 1e-2 down to round-off
    assert tail.size >= 3
    ratios = np.log(tail[1:]) / np.log(tail[:-1])
    assert np.all((ratios > 1.8) & (ratios < 2.8))
    C = tail[1:] / tail[:-1] ** 2
    assert C.max() / C.min() < 3.0


def test_adaptive_steps_stop_newton_at_a_share_of_their_own_error(monkeypatch):
    """With error-controlled steps (rtol), Newton stops at 0.1·rtol of the displacement and
    1e-2·rtol of the force scale (``NewtonOptions.for_step_tolerance``), as ODE codes stop their
    nonlinear iteration at a fraction of the local-error test. A two-bite TPA at 30 % strain
    with lift-off and re-contact (rtol 1e-3): the plate force is that of Newton converged to
    the defaults (1e-10 / 1e-7) within 0.01·rtol of its peak (RMS over the record, measured
    0.006·rtol; the time steps' own error is ~0.5·rtol of it), with fewer LU factorizations
    (measured 15 against 246); fixed steps keep the defaults (the convergence-order tests
    measure their time error alone)."""
    from rheosim.fe.finite.newton import NewtonOptions

    assert NewtonOptions.for_step_tolerance(1e-3) == NewtonOptions(1e-5, 1e-4, reuse=True)
    assert NewtonOptions.for_step_tolerance(1e-8) == NewtonOptions(reuse=True)
    run, protocol = _two_bite_run()
    loose = run()
    monkeypatch.setattr(NewtonOptions, "for_step_tolerance", classmethod(lambda cls, r: cls()))
    tight = run()
    grid = np.linspace(0.0, protocol.total_time, 2001)
    diff = np.interp(grid, loose.time, loose.plate_force) - np.interp(grid, tight.time,
                                                                     tight.plate_force)
    peak = tight.plate_force.max()
    assert np.sqrt(np.mean(diff**2)) < 0.01 * 1e-3 * peak  # measured 5.9e-6 of the peak
    assert loose.counts.factorizations < 0.9 * tight.counts.factorizations


def test_chord_steps_with_kept_factors_give_the_newton_solution():
    """Chord steps (``NewtonOptions.reuse``: the factors of an earlier iterate or step while
    they contract 10× per step) stop at the same tests as full Newton, so the two-bite TPA at
    rtol 1e-3 has the same steps (within one: the two iterations' ends differ within the
    tests, which can tip one step's acceptance) and a plate force within RESIDUAL_SHARE·rtol of
    its peak (RMS; the test bounds the iteration error by that share of the force scale),
    with a third of the LU factorizations or fewer."""
    import dataclasses

    from rheosim.fe.finite.newton import RESIDUAL_SHARE, NewtonOptions

    run, protocol = _two_bite_run()
    chord = run()
    same_tests = NewtonOptions.for_step_tolerance(1e-3)  # the chord run's (rtol 1e-3)
    full_newton = classmethod(lambda cls, r: dataclasses.replace(same_tests, reuse=False))
    import pytest

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(NewtonOptions, "for_step_tolerance", full_newton)
        newton = run()
    assert abs(chord.counts.accepted - newton.counts.accepted) <= 1
    grid = np.linspace(0.0, protocol.total_time, 2001)
    diff = np.interp(grid, chord.time, chord.plate_force) - np.interp(grid, newton.time,
                                                                      newton.plate_force)
    assert np.sqrt(np.mean(diff**2)) < RESIDUAL_SHARE * 1e-3 * newton.plate_force.max()
    assert chord.counts.factorizations < newton.counts.factorizations / 3
