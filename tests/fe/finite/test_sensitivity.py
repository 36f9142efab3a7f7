"""Direct-differentiation sensitivities of the finite-strain engine against central
differences of whole runs.

The derivative of the discrete scheme is what DD computes, so the difference quotients use the
same fixed steps (a step sequence that does not change with θ). Central differences with a
relative step 1e-5 have a truncation error ~1e-10 relative and a rounding error ~Newton's
tolerance / 1e-5 ≈ 1e-5 relative (residual_rtol 1e-10 of the force scale); the tolerance,
2e-4 of the largest derivative of each parameter's column, leaves a factor ~20 over that
noise. Cases: a TPA-like bite with lift-off (stick platen, unilateral), Mooney–Rivlin springs,
a parallel dashpot and an equilibrium spring, on plane strain, axisymmetric and plane stress;
and a Coulomb platen (sliding nodes, their friction rows in the sensitivity system).
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.physics.finite_strain import FiniteLaw, Stiffening, parameter_names
from rheosim.physics.models import ParallelModel

W, H, RHO = 0.02, 0.01, 1100.0
SPEED = 0.01  # m/s


def _law(theta: dict) -> FiniteLaw:
    return FiniteLaw(ParallelModel(E=(theta["E_1"], theta["E_2"]),
                                   c=(theta["c_1"], theta["c_2"]),
                                   dashpot=theta["dashpot"], spring=theta["spring"]), 0.3,
                     Stiffening("mooney-rivlin", theta["w"]))


THETA = {"E_1": 2.0e4, "c_1": 4.0e4, "E_2": 5.0e4, "c_2": 2.5e3, "spring": 8.0e3,
         "dashpot": 40.0, "w": 0.3}


def _run(body, protocol, theta, friction=None, sens=False):
    law = _law(theta)
    return simulate_finite(body, (law, law), protocol, SolverOptions(dt=0.02),
                           OutputOptions(every=10**9), friction=friction, sensitivities=sens)


def _check(body, protocol, friction=None, until: float | None = None):
    res = _run(body, protocol, THETA, friction, sens=True)
    keep = res.time <= (until if until is not None else res.time[-1])
    assert res.sensitivity_names == parameter_names(_law(THETA))
    S = res.plate_force_sensitivity
    assert S.shape == (res.time.size, len(THETA))
    for j, name in enumerate(res.sensitivity_names):
        h = 1e-5 * THETA[name]
        up = _run(body, protocol, {**THETA, name: THETA[name] + h}, friction).plate_force
        dn = _run(body, protocol, {**THETA, name: THETA[name] - h}, friction).plate_force
        fd = (up - dn)[keep] / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 0, name
        np.testing.assert_allclose(S[keep, j], fd, atol=2e-4 * scale, rtol=0, err_msg=name)


PUSH = 0.2 * H / SPEED  # 20 % compression, then back past the top: lift-off


def _bite(floor="fixed", contact="stick", axisymmetric=False):
    return Protocol((Phase("push", PUSH, SPEED), Phase("lift", 1.5 * PUSH, -SPEED)),
                    plate_width=1.5 * W, plate_center=0.0 if axisymmetric else W / 2,
                    contact=contact, floor=floor, unilateral=True)


@pytest.mark.parametrize("section", ["plane-strain", "axisymmetric", "plane-stress"])
def test_plate_force_sensitivities_equal_central_differences(section):
    axi = section == "axisymmetric"
    mesh = rectangle_mesh(W / 2 if axi else W, H, 3, 2, "crossed")
    body = Body(mesh, None if axi else 0.01, RHO, section)
    _check(body, _bite(axisymmetric=axi))


def test_sensitivities_with_coulomb_friction():
    """Over the push, where the platen's nodes slide outwards: at the turn they stick again,
    a stick–slip event whose step (not a smooth function of θ) the difference quotients of
    the lift straddle, so those samples are not compared."""
    body = Body(rectangle_mesh(W, H, 3, 2, "crossed"), 0.01, RHO)
    _check(body, _bite(contact="slip"), friction=0.15, until=PUSH * (1 - 1e-9))


def test_sensitivities_with_chord_steps_equal_those_of_full_newton(monkeypatch):
    """With chord steps (kept factors, ``NewtonOptions.reuse``) a step's sensitivity system is
    solved with factors of an earlier iterate or step, iteratively refined
    (rheosim.fe.finite.sensitivity.refined_solve): the plate-force sensitivities equal those of
    full Newton (every iterate factorized) to 1e-7 of each column's largest (both Newton
    solutions within residual_rtol 1e-10 of the force scale)."""
    import dataclasses

    import rheosim.fe.finite.solver as solver
    from rheosim.fe.finite.newton import NewtonOptions

    axi = True
    mesh = rectangle_mesh(W / 2, H, 3, 2, "crossed")
    body = Body(mesh, None, RHO, "axisymmetric")
    protocol = _bite(axisymmetric=axi)
    full = _run(body, protocol, THETA, sens=True)
    monkeypatch.setattr(solver, "NewtonOptions",
                        lambda: dataclasses.replace(NewtonOptions(), reuse=True))
    chord = _run(body, protocol, THETA, sens=True)
    assert chord.counts.factorizations < full.counts.factorizations / 2
    S, S_full = chord.plate_force_sensitivity, full.plate_force_sensitivity
    scale = np.abs(S_full).max(axis=0)
    assert np.all(np.abs(S - S_full).max(axis=0) <= 1e-7 * scale)


def test_refined_solve_with_nearby_factors_is_the_exact_solve():
    """refined_solve against a direct solve: factors of J·(1 + 1e-2 noise) are refined to the
    solution of J (1e-10 of it); factors of a matrix far from J (no contraction) fall back to
    factorizing J."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu, spsolve

    from rheosim.fe.finite.sensitivity import refined_solve

    rng = np.random.default_rng(3)
    n = 60
    J = sp.random(n, n, 0.1, random_state=4) + sp.diags(4.0 + rng.random(n))
    J = sp.csr_matrix(J)
    b = rng.standard_normal((n, 3))
    exact = np.column_stack([spsolve(J.tocsc(), b[:, j]) for j in range(3)])
    near = sp.csc_matrix(J.multiply(1.0 + 1e-2 * rng.standard_normal(J.shape)))
    far = sp.csc_matrix(sp.diags(1.0 + rng.random(n)))
    for factors in (splu(near), splu(far)):
        x = refined_solve(factors, J, b)
        assert np.abs(x - exact).max() <= 1e-9 * np.abs(exact).max()


def test_refined_solve_factorizes_early_and_hands_the_factors_on():
    """Factors whose refinement contracts too slowly to reach 1e-10 within REFINE_STEPS (J·(1 +
    0.3 noise): rate ~0.3, 1e-10 needs ~20 steps) are given up after the first step shows the
    rate: J is factorized (at most two solves with the slow factors), the solution is
    J's, and ``on_factorized`` receives factors that solve J; fast-contracting factors
    (J·(1 + 1e-6 noise)) are refined and hand nothing on."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu, spsolve

    from rheosim.fe.finite.sensitivity import refined_solve

    rng = np.random.default_rng(5)
    n = 60
    J = sp.csr_matrix(sp.random(n, n, 0.1, random_state=6) + sp.diags(4.0 + rng.random(n)))
    b = rng.standard_normal((n, 2))
    exact = np.column_stack([spsolve(J.tocsc(), b[:, j]) for j in range(2)])
    solves = []

    class Counted:  # the slow factors, counting their solves (the refinement steps taken)
        def __init__(self, lu):
            self.lu = lu

        def solve(self, rhs):
            solves.append(1)
            return self.lu.solve(rhs)

    handed = []
    slow = splu(sp.csc_matrix(J.multiply(1.0 + 0.3 * rng.standard_normal(J.shape))))
    x = refined_solve(Counted(slow), J, b, lambda lu, M: handed.append(lu))
    assert np.abs(x - exact).max() <= 1e-9 * np.abs(exact).max()
    assert len(solves) <= 2 and len(handed) == 1
    assert np.abs(handed[0].solve(b) - exact).max() <= 1e-9 * np.abs(exact).max()
    handed.clear()
    fast = splu(sp.csc_matrix(J.multiply(1.0 + 1e-6 * rng.standard_normal(J.shape))))
    x = refined_solve(fast, J, b, lambda lu, M: handed.append(lu))
    assert np.abs(x - exact).max() <= 1e-9 * np.abs(exact).max() and not handed


def _creep(axisymmetric=False, contact="stick"):
    """A plate force held 0.6 s (the body creeps), then the plate taken away."""
    return Protocol((Phase("creep", 0.6, plate_force=2.0),
                     Phase("release", 0.4, 0.0, False, True)),
                    plate_width=1.5 * W, plate_center=0.0 if axisymmetric else W / 2,
                    contact=contact, floor="fixed", unilateral=True)


@pytest.mark.parametrize(("section", "contact"), [("plane-strain", "stick"),
                                                  ("axisymmetric", "slip")])
def test_plate_position_sensitivities_of_a_creep_step_equal_central_differences(section,
                                                                                contact):
    """Under force control the plate position d is the response (an unknown of the step, the
    contact nodes' y tied to it): its direct-differentiation sensitivity solves the Newton
    matrix Tᵀ K̃ T of (u_free, d). Against central differences as above (2e-4 of each column's
    largest; observed ≤ 2e-8), over the creep (the release's NaN positions not compared); the
    force's sensitivity is 0 there (prescribed; observed ≤ 1e-12 of F/θ)."""
    axi = section == "axisymmetric"
    mesh = rectangle_mesh(W / 2 if axi else W, H, 4, 2, "crossed")
    body = Body(mesh, None if axi else 0.01, RHO, section)
    protocol = _creep(axi, contact)
    res = _run(body, protocol, THETA, sens=True)
    S = res.plate_position_sensitivity
    assert S.shape == (res.time.size, len(THETA))
    creep = res.time <= 0.6
    for j, name in enumerate(res.sensitivity_names):
        h = 1e-5 * THETA[name]
        up = _run(body, protocol, {**THETA, name: THETA[name] + h}).plate_position
        dn = _run(body, protocol, {**THETA, name: THETA[name] - h}).plate_position
        fd = (up - dn)[creep] / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 0, name
        np.testing.assert_allclose(S[creep, j], fd, atol=2e-4 * scale, rtol=0, err_msg=name)
        # d F/dθ of a prescribed 2 N: 0, to 1e-9 of F/θ
        assert np.abs(res.plate_force_sensitivity[creep, j]).max() <= 1e-9 * 2.0 / THETA[name]
    assert not S[~creep].any()  # the plate away: no position to differentiate


def test_sensitivities_of_a_move_that_starts_where_a_creep_left_the_plate_are_refused():
    from rheosim.errors import ModelError

    body = Body(rectangle_mesh(W, H, 3, 2, "crossed"), 0.01, RHO)
    protocol = Protocol((Phase("creep", 0.4, plate_force=2.0), Phase("lift", 0.2, -SPEED)),
                        plate_width=1.5 * W, plate_center=W / 2, contact="stick",
                        floor="fixed", unilateral=True)
    with pytest.raises(ModelError, match="where a force-controlled one left the plate"):
        _run(body, protocol, THETA, sens=True)
