"""Small-strain limit: the finite-strain engine against today's engine (rheosim.fe.solver).

The same body (a narrow stick punch on a fixed floor: a non-homogeneous field), the same
parallel model (two Maxwell branches and a dashpot, the finite law of it), the same protocol
(push, hold, release) and the same fixed steps. The finite-strain response differs from the
linear one by its geometric and material nonlinearity, O(ε) relative at strain ε, plus a time
discretisation difference D₀ that does not depend on ε (both schemes are linear in the limit
but start each phase differently: backward-Euler half steps here, extrapolated BE there; with
h = 0.01 s and τ = 2-5 s it is ~2e-5 of the peak). So, with Δ(ε, t) = (F_finite − F_small)/peak:

* at ε = 1e-5, max|Δ| < 1e-4 (issue 20 §3's 1e-4 of the peak);
* Δ(ε) = Δ₀ + ε Δ₁ + O(ε²): the differences Δ(1e-3) − Δ(1e-4) and Δ(1e-4) − Δ(1e-5) are in
  the ratio 10 (first order in ε; observed 10.01; asserted order within 1 ± 0.05); the same
  for the held shape's displacements (which have no D₀ at the end of the hold to speak of).
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fe.body import Body
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import OutputOptions, SolverOptions, simulate
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO, NU = 0.02, 0.01, 0.01, 1100.0, 0.3
MODEL = ParallelModel(E=(2.0e4, 5.0e4), c=(1e5, 1e5), dashpot=50.0)
STRAINS = (1e-5, 1e-4, 1e-3)


@pytest.fixture(scope="module")
def differences():
    body = Body(rectangle_mesh(W, H, 6, 3, "right"), THICK, RHO)
    law = FiniteLaw(MODEL, NU)
    out = []
    for eps in STRAINS:
        p = push_hold_release(eps * H / 1.0, 1.0, 1.0, 1.0, W / 3, W / 2, "stick", "fixed")
        small = simulate(body, MODEL, NU, p, SolverOptions(dt=0.01), OutputOptions())
        big = simulate_finite(body, lambda i: law, p, SolverOptions(dt=0.01), OutputOptions())
        assert np.allclose(small.time, big.time, rtol=1e-12, atol=1e-12)
        peak = np.abs(small.plate_force).max()
        u_peak = np.abs(small.held_shape - small.initial_shape).max()
        out.append(((big.plate_force - small.plate_force) / peak,
                    (big.held_shape - small.held_shape) / u_peak,
                    (big.final_shape - small.final_shape) / u_peak))
    return out


def test_at_1e_5_strain_the_engines_agree_within_1e_4_of_peak(differences):
    force, held, final = differences[0]
    assert np.abs(force).max() < 1e-4
    assert np.abs(held).max() < 1e-4
    assert np.abs(final).max() < 1e-4


@pytest.mark.parametrize("which", [0, 1])
def test_the_difference_is_first_order_in_the_strain(differences, which):
    d5, d4, d3 = (d[which] for d in differences)
    order = np.log10(np.abs(d3 - d4).max() / np.abs(d4 - d5).max())
    assert order == pytest.approx(1.0, abs=0.05)
