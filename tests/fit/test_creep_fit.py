"""Creep fits on the 1D contact model (rheosim.fit.contact_fit): data from the exact creep
compliance of a two-branch parallel Maxwell model (a closed form, not the fitted code).
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.fit.contact_fit import ContactForward, _Layout, _Problem
from rheosim.fit.fe_loop import POSITION, Observations
from rheosim.physics.models import ParallelModel
from rheosim.physics.unilateral import FORCE as FORCE_STEP
from rheosim.physics.unilateral import FREE, PlateSegment, unilateral_response

G = 0.06    # m: plate-force factor of a 60 × 20 mm block under a 20 mm plate (order)
Q = 2.45    # Pa·m: plate stress F/g of the step (~3 mm of creep in 120 s below)
HOLD = 120.0


def creep(E, tau, t: np.ndarray) -> np.ndarray:
    """Top displacement (m) of two parallel Maxwell branches (E_i Pa, τ_i s, no spring) under
    the constant plate stress Q from rest: e/Q = J₀ + t/η + (J_e − J₀)(1 − e^{−t/λ}), with
    J₀ = 1/ΣE_i (the springs at once), η = Σc_i (the flow), J_e = Σc_iτ_i/η² (the steady-state
    compliance, ∫tG/(∫G)² of G(t) = ΣE_i e^{−t/τ_i}) and λ = (c₁τ₂ + c₂τ₁)/η (the retardation
    time: the root of Σ c_i/(1 + sτ_i) = 0)."""
    E, tau = np.asarray(E, float), np.asarray(tau, float)
    c = E * tau
    eta = c.sum()
    j0, je = 1.0 / E.sum(), float(c @ tau) / eta**2
    lam = (c[0] * tau[1] + c[1] * tau[0]) / eta
    return Q * (j0 + t / eta + (je - j0) * -np.expm1(-t / lam))


def test_a_trial_point_the_modal_form_cannot_resolve_is_a_wall_not_a_crash():
    """A profile's trial point at the edge of the search (E2 = 1e15 Pa beside E1 = 1.6 kPa,
    τ2 at 2 ms, τ1 at 1.2e5 s: the audit's M3 creep at 0.1 % / 500 Hz) has a modal matrix
    conditioned worse than 1e8 even after the equal-τ perturbation; the 1D run raised a private
    exception through the fit ("internal error"). Now it is a ModelError, which the contact
    problem takes as a model it cannot run (residuals 1e150: LM rejects the step)."""
    model = ParallelModel(E=(1605.2, 1e15), c=(1.9239e8, 2e12))
    segments = (PlateSegment(HOLD, FORCE_STEP, load=Q), PlateSegment(20.0, FREE))
    t = np.linspace(0.01, HOLD, 50)
    with pytest.raises(ModelError):
        unilateral_response(model, segments, t)
    kind = np.full(t.size, POSITION)
    layout = _Layout(2, False, False)
    problem = _Problem(ContactForward(G, segments, t, kind),
                       Observations.build(t, creep((4e4, 2e4), (0.05, 5.0), t), kind,
                                          noise={POSITION: 1e-6}), layout)
    assert np.all(problem.residual(layout.vector(model)) == 1e150)
