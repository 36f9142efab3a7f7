"""Schedule fits on the 1D contact model (rheosim.fit.contact_fit): parameter recovery from data
made by an independent route — the Radau integration with events of
``tests/physics/test_unilateral.reference`` (not the fitted code) times a plate-force factor
g — with Gaussian noise, from the default multi-start and from starts far from the truth.

Targets (issue "schedule fits you can trust"): every constant within max(2 %, 3 SE) of the truth,
the 95 % intervals covering it, the RMSE of each observable within 1.5 × the noise, a stop
at a stationary point, and ``fit_quality`` finding no reason to call the fit poor. A fit of
too few layers must be called poor. Noise: force 0.5 % of the peak, position 2 µm.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.commands.fit_checks import fit_quality, schedule_fit_facts
from rheosim.fit.contact_fit import ContactForward, ContactOptions, creep_start, fit_contact
from rheosim.fit.fe_loop import FORCE, POSITION, Observations
from rheosim.physics.models import ParallelModel
from rheosim.physics.unilateral import FORCE as FORCE_STEP
from rheosim.physics.unilateral import FREE, MOVE, PlateSegment


def _load_reference():
    """The independent integration of tests/physics/test_unilateral.py (another test package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "physics" / "test_unilateral.py"
    spec = importlib.util.spec_from_file_location("unilateral_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.reference


reference = _load_reference()

G = 0.0556  # m: a 60 × 20 mm block, 30 mm thick, under a 20 mm plate (order of magnitude)
V = 1e-3
# two bites of 25 % of a 20 mm height at 1 mm/s, 5 s apart: a 25 s record
TPA = (PlateSegment(5.0, MOVE, rate=V), PlateSegment(5.0, MOVE, rate=-V),
       PlateSegment(5.0, MOVE), PlateSegment(5.0, MOVE, rate=V),
       PlateSegment(5.0, MOVE, rate=-V))
# clay-like: the slow layer's τ = 420 s is 17 × the record
CLAY = ParallelModel(E=(3.0e4, 7.0e4), c=(3.0e4 * 420.0, 7.0e4 * 2.0))


def _truth_vector(model: ParallelModel) -> np.ndarray:
    return np.array([*model.E, *model.c] + ([model.dashpot] if model.dashpot else []))


def _tpa_data(model: ParallelModel, seed: int):
    t = np.arange(1, 1251) * 0.02                      # 50 Hz
    sigma, _, _, _, _ = reference(model, TPA, t)
    f = G * sigma
    rng = np.random.default_rng(seed)
    y = f + rng.normal(0.0, 0.005 * f.max(), t.size)
    kind = np.full(t.size, FORCE)
    return ContactForward(G, TPA, t, kind), Observations.build(t, y, kind), 0.005 * f.max()


def _check(fit, truth: ParallelModel, noise: dict) -> None:
    tv = _truth_vector(truth)
    err = np.abs(fit.values - tv)
    assert np.all(err <= np.maximum(0.02 * tv, 3.0 * fit.standard_errors)), (
        fit.parameter_names, fit.values / tv - 1, fit.standard_errors / tv)
    assert np.all((fit.ci95_low <= tv) & (tv <= fit.ci95_high))
    for kind, sd in noise.items():
        assert fit.rmse[kind] < 1.5 * sd
    assert fit.converged and fit.stop_reason in ("gradient", "cost", "no descent", "step")


def test_tpa_with_a_layer_17_times_slower_than_the_record():
    forward, data, sd = _tpa_data(CLAY, seed=11)
    fit = fit_contact(forward, data, ContactOptions(n_layers=2))
    _check(fit, CLAY, {FORCE: sd})
    assert fit.n_reached_best >= 2
    warnings, reasons = fit_quality(schedule_fit_facts(fit, data), None)
    assert reasons == [], reasons


def test_a_start_far_from_the_truth_reaches_the_same_minimum():
    """The only warm start 100 × too stiff with τ 1000 × off, and a different seed: the same
    minimum as the default search (cost to 1e-6, constants to 1e-4)."""
    forward, data, _ = _tpa_data(CLAY, seed=12)
    far = ParallelModel(E=(3e6, 7e6), c=(3e6 * 0.42, 7e6 * 2000.0))
    a = fit_contact(forward, data, ContactOptions(n_layers=2))
    b = fit_contact(forward, data, ContactOptions(n_layers=2, seed=5, starts=(far,)))
    assert b.cost == pytest.approx(a.cost, rel=1e-6)
    np.testing.assert_allclose(b.values, a.values, rtol=1e-4)


def test_push_then_three_layer_creep_with_a_dashpot():
    """A 1 mm push (force observed), 60 s at 8 N (plate position observed), release: three
    Maxwell layers (τ = 500, 10, 0.2 s) and a parallel dashpot; the creep-compliance start."""
    truth = ParallelModel(E=(8e3, 2e4, 3e4), c=(8e3 * 500, 2e4 * 10, 3e4 * 0.2), dashpot=5e4)
    segs = (PlateSegment(1.0, MOVE, rate=V), PlateSegment(60.0, FORCE_STEP, load=8.0 / G),
            PlateSegment(120.0, FREE))
    t = np.arange(1, 3051) * 0.02
    kind = np.where(t > 1.0, POSITION, FORCE)
    sigma, e, _, _, _ = reference(truth, segs, t)
    clean = np.where(kind == FORCE, G * sigma, e)
    rng = np.random.default_rng(4)
    f_sd, p_sd = 0.005 * np.max(clean[kind == FORCE]), 2e-6
    y = clean + np.where(kind == FORCE, rng.normal(0, f_sd, t.size), rng.normal(0, p_sd, t.size))
    data = Observations.build(t, y, kind)
    creep = kind == POSITION
    start = creep_start(t[creep] - 1.0, y[creep], 8.0 / G, 3, True, 1e-3)
    assert start is not None
    fit = fit_contact(ContactForward(G, segs, t, kind), data,
                      ContactOptions(n_layers=3, dashpot=True, starts=(start,)))
    _check(fit, truth, {FORCE: f_sd, POSITION: p_sd})


def test_too_few_layers_is_called_poor():
    forward, data, _ = _tpa_data(CLAY, seed=13)
    fit = fit_contact(forward, data, ContactOptions(n_layers=1))
    _, reasons = fit_quality(schedule_fit_facts(fit, data), None)
    assert any("RMSE" in r and "noise" in r for r in reasons), reasons



def _two_layer_fit(model: ParallelModel, t: np.ndarray, noise: float):
    """(fit, data, kinds): the two-layer 1D-contact fit of the TPA force of ``model`` (the
    independent reference integration) at times ``t`` with white noise of ``noise`` × its
    peak (seed 1)."""
    sigma, _, _, _, _ = reference(model, TPA, t)
    f = G * sigma
    y = f + np.random.default_rng(1).normal(0.0, noise * f.max(), t.size)
    kind = np.full(t.size, FORCE)
    fit = fit_contact(ContactForward(G, TPA, t, kind), Observations.build(t, y, kind),
                      ContactOptions(n_layers=2))
    return fit, y, kind

def test_a_layer_the_record_cannot_bound_has_an_interval_open_above():
    """τ1 = 2500 s, 100 × the 25 s TPA, under 5 % noise at 10 Hz: the data barely see the layer
    relax (fixing τ1 at the top of the search costs Δχ² ≈ 1), but the delta-method interval,
    symmetric in log τ1, was [0.8, 13.6] MPa·s for a true c1 = 75 MPa·s (and the fit "ok"). The
    profile at the top of the search opens c1's interval above, and a warning says so."""
    slow = ParallelModel(E=(3.0e4, 7.0e4), c=(3.0e4 * 2500.0, 7.0e4 * 5.0))
    t = np.arange(1, 251) * 0.1                        # 10 Hz
    fit, y, kind = _two_layer_fit(slow, t, 0.05)
    tv = _truth_vector(slow)
    assert np.all((fit.ci95_low <= tv) & (tv <= fit.ci95_high)), (fit.ci95_low, fit.ci95_high)
    assert fit.ci95_high[2] == np.inf and fit.bound_notes
    assert "c1 is bounded only from below" in fit.bound_notes[0]
    warnings, _ = fit_quality(schedule_fit_facts(fit, Observations.build(t, y, kind)), None)
    assert any("bounded only from below" in w for w in warnings)


def test_a_stop_beside_a_kink_is_a_minimum_when_the_gauss_newton_step_is_inside_the_ellipsoid():
    """The TPA misfit has kinks at lift-off, so LM can end ("no descent") with a scaled gradient
    above GTOL_ACCEPT while the minimum is a fraction of an SE away: such an end point is a
    minimum when its Gauss–Newton step lies within ELLIPSOID_ACCEPT of the one-SE ellipsoid
    (predicted Δχ² ≤ ELLIPSOID_ACCEPT²·s²), not when it lies outside, and never after the
    iteration limit. Linear residuals r = A(x − x̂) + e (the GN step is exact)."""
    from rheosim.fit.contact_fit import ELLIPSOID_ACCEPT, GTOL_ACCEPT, accepted
    from rheosim.fit.force_model import LMResult, scaled_gradient

    rng = np.random.default_rng(2)
    A = rng.normal(size=(400, 3))
    e = rng.normal(size=400)
    e -= A @ np.linalg.lstsq(A, e, rcond=None)[0]  # the residual at the minimum x̂ = 0
    s2 = float(e @ e) / (400 - 3)
    v = rng.normal(size=3)
    v /= np.sqrt(v @ (A.T @ A) @ v / s2)  # one SE of the ellipsoid

    def end(t, reason="no descent"):
        r = A @ (t * v) + e
        return LMResult(t * v, r, A, float(r @ r), 10, 10, False, reason, scaled_gradient(A, r))

    near, far = end(0.9 * ELLIPSOID_ACCEPT), end(1.1 * ELLIPSOID_ACCEPT)
    assert near.gradient > GTOL_ACCEPT and far.gradient > GTOL_ACCEPT  # the old rule: both not
    assert accepted(near) and not accepted(far)
    assert not accepted(end(0.9 * ELLIPSOID_ACCEPT, "max_iter"))
    assert accepted(end(3.0, "gradient"))  # a stationary point by the gradient test


def test_a_layer_as_fast_as_the_sampling_has_e2_open_above():
    """The fast layer of the audit's M3 (τ2 = c2/E2 = 0.05 s) in the TPA sampled at 25 Hz
    (0.04 s) with 3 % noise, data from the independent integration: the layer acts as a
    dashpot, so c2 is measured and E2 is bounded only from below. The profile likelihood opens
    E2's interval above with a note naming τ2 at the bottom of the relaxation-time search
    (the delta-method interval, symmetric in log E2, was [1.8e4, 1.4e5] Pa); every constant's
    interval covers the truth (E2's lower end 2.2e4 Pa)."""
    fast = ParallelModel(E=(2e4, 4e4), c=(2e4 * 5.0, 4e4 * 0.05))
    t = np.arange(1, 626) * 0.04
    fit, y, kind = _two_layer_fit(fast, t, 0.03)
    tv = _truth_vector(fast)
    assert np.all((fit.ci95_low <= tv) & (tv <= fit.ci95_high)), (fit.ci95_low, fit.ci95_high)
    assert "E2" in fit.profiled and fit.ci95_high[1] == np.inf
    note = [n for n in fit.bound_notes if n.startswith("E2 is bounded only from below")]
    assert note and "τ2 = c2/E2 at the bottom of the relaxation-time search" in note[0]


def test_a_spring_fitted_as_a_third_layer_gets_c1_open_and_intervals_that_hold_it():
    """A spring E_s = 1e4 Pa and two layers (τ 20 s, 0.5 s) fitted with three layers, data of
    the independent integration at 0.5 % noise: the spring is the slowest layer with c1 → ∞,
    which the data admit (its misfit within q² of the minimum), but the profile of c1 from the
    minimum stopped at a ridge: c1 [1.3e6, 3.6e6] Pa·s and E1 [1.49e4, 2.18e4] Pa for the
    spring's 1e4, status ok (an independent check). With τ1 tried at the top of the search
    (contact_fit._open_above) and that valley's local quadratic added, c1's interval is open
    above and every interval holds the truth within 2 %, the note saying why."""
    truth = ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e4 * 20.0, 5.0e4 * 0.5), spring=1.0e4)
    # noise seeds 2 and 6 left E1, E2 and c1 (2) or c1 (6) missing the truth by 5-25 % before
    forward, data, sd = _tpa_data(truth, seed=2)
    fit = fit_contact(forward, data, ContactOptions(n_layers=3, n_starts=8, seed=0))
    names = list(fit.parameter_names)
    as_layers = {"E1": 1.0e4, "E2": 2.0e4, "E3": 5.0e4, "c1": np.inf, "c2": 4.0e5, "c3": 2.5e4}
    assert np.isinf(fit.ci95_high[names.index("c1")])
    for name, value in as_layers.items():
        k = names.index(name)
        lo, hi = fit.ci95_low[k], fit.ci95_high[k]
        assert lo <= 1.02 * value and (np.isinf(value) or value <= 1.02 * hi), (name, lo, hi)
    assert any("c1 is bounded only from below" in note for note in fit.bound_notes)
    assert fit.rmse[FORCE] < 1.2 * sd
