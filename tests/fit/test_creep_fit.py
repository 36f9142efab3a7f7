"""Creep fits on the 1D contact model (rheosim.fit.contact_fit): data from the exact creep
compliance of a two-branch parallel Maxwell model (a closed form, not the fitted code).

A creep record's misfit (plate position under a constant plate force) has its minimum at the
end of a long curved valley: a fast layer that the record barely sees trades its modulus
against the slow layer's. Plain LM crawled along it (~1e-3 in log-parameters per iteration)
and stopped at its 100 iterations far from the minimum, the fit "not converged"; where the
valley lets the fast layer go down to the sample spacing within the noise, the fit must say
that the data cannot tell it from a dashpot.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.commands.fit_checks import fit_quality, schedule_fit_facts
from rheosim.errors import ModelError
from rheosim.fit.contact_fit import (
    MAX_ITER,
    ContactForward,
    ContactOptions,
    _Layout,
    _Problem,
    fit_contact,
)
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


def _creep_fit(noise: float, first: float, E=(4e4, 2e4), tau=(0.05, 5.0), dt=0.02, seed=1):
    """Fit of the creep of E (Pa), τ (s), fast layer first, sampled every ``dt`` s from
    ``first`` s to 120 s, noise ``noise`` × the final depth (``seed``); (fit, data, truth
    slowest first)."""
    t = np.arange(first, HOLD + 1e-9, dt)
    e = creep(E, tau, t)
    y = e + np.random.default_rng(seed).normal(0.0, noise * e.max(), t.size)
    kind = np.full(t.size, POSITION)
    data = Observations.build(t, y, kind)
    segments = (PlateSegment(HOLD, FORCE_STEP, load=Q), PlateSegment(20.0, FREE))
    fit = fit_contact(ContactForward(G, segments, t, kind), data, ContactOptions(n_layers=2))
    truth = np.array([E[1], E[0], E[1] * tau[1], E[0] * tau[0]])   # (E1, E2, c1, c2)
    return fit, data, truth


def test_creep_fit_follows_the_curved_valley_to_its_minimum():
    """0.3 % noise from the first sample (0.02 s): the data determine all four constants. Plain
    LM stopped at its 100 iterations 160 noise units² above the minimum with intervals that
    missed E2 and c2 (z −4.4, +4.0); with the geodesic acceleration the polish stops at a
    stationary point in 26 iterations (z within ±0.8). Tolerances: every constant within
    max(2 %, 3 SE) and inside its 95 % interval (the statistical allowance), no poor
    reason."""
    fit, data, truth = _creep_fit(0.003, 0.02)
    assert fit.converged and fit.stop_reason in ("gradient", "cost"), fit.stop_reason
    assert fit.n_iterations < MAX_ITER // 2
    err = np.abs(fit.values - truth)
    assert np.all(err <= np.maximum(0.02 * truth, 3.0 * fit.standard_errors)), fit.values
    assert np.all((fit.ci95_low <= truth) & (truth <= fit.ci95_high))
    _, reasons = fit_quality(schedule_fit_facts(fit, data), None)
    assert reasons == [], reasons


def test_a_fast_layer_the_creep_cannot_tell_from_a_dashpot_makes_the_fit_poor():
    """1 % noise from 0.18 s (the samples after a force step's ringing): the fast layer
    (τ = 0.05 s) has relaxed before the record starts, and the misfit's valley runs from two
    slow layers (its minimum) to a slow layer and a dashpot (τ2 at the 0.02 s sample spacing)
    within 3.1 noise units². Plain LM stopped at 100 iterations in that valley; now the polish
    reaches the minimum (45 iterations), whose delta-method intervals miss the truth's E2 and
    c2 (z −12, +30: the valley is flat, not the ellipsoid; that fit's c2 is 1.7 kPa·s, the
    interval 75-125 kPa·s), so the fit must be poor, saying why."""
    fit, data, truth = _creep_fit(0.01, 0.18)
    assert fit.converged, fit.stop_reason
    inside = (fit.ci95_low <= truth) & (truth <= fit.ci95_high)
    assert not np.all(inside)        # why the status must not be "ok"
    assert fit.poor_notes and "cannot be told from a dashpot" in fit.poor_notes[0]
    _, reasons = fit_quality(schedule_fit_facts(fit, data), None)
    assert any("cannot be told from a dashpot" in r for r in reasons), reasons


def test_a_dashpot_end_below_the_reported_misfit_makes_the_fit_poor():
    """The same creep at 25 Hz, another noise draw (seed 2): the polish ends at a stationary
    point, but the fit with τ2 fixed at the 0.04 s sample spacing has a misfit 1.7 noise units²
    lower: the best fit lies at the bound of the search, and the fit must say so (poor), not
    report the stationary point's intervals."""
    fit, data, _ = _creep_fit(0.01, 0.18, dt=0.04, seed=2)
    assert fit.converged, fit.stop_reason
    assert fit.poor_notes and "the misfit is lower than at the constants given" in \
        fit.poor_notes[0]
    _, reasons = fit_quality(schedule_fit_facts(fit, data), None)
    assert any("best fit lies at the bound" in r for r in reasons), reasons


def test_a_fast_layer_whose_dashpot_end_the_intervals_cover_gets_e_open_above():
    """E = (50, 20) kPa, τ = (0.5, 10) s at 5 % noise and 10 Hz: τ2 fixed at the 0.1 s sample
    spacing raises the misfit by 2.0 noise units², but the delta-method intervals at the
    minimum are wide enough to hold that fit's E1, c1, c2: E2's interval is opened above (the
    data do not exclude a faster, stiffer layer 2) with a note, the fit not poor, and every
    interval holds the truth."""
    fit, data, truth = _creep_fit(0.05, 0.1, E=(5e4, 2e4), tau=(0.5, 10.0), dt=0.1)
    assert fit.converged, fit.stop_reason
    assert fit.ci95_high[1] == np.inf and fit.poor_notes == ()
    assert any(n.startswith("E2 is bounded only from below") for n in fit.bound_notes)
    assert np.all((fit.ci95_low <= truth) & (truth <= fit.ci95_high))
    _, reasons = fit_quality(schedule_fit_facts(fit, data), None)
    assert reasons == [], reasons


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
