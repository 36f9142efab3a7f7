"""The analytic force route for any displacement-controlled schedule (fit_force_schedule).

Synthetic curves are g · stress_response(d(t)) (the exact 1D stress, physics.response) plus
Gaussian noise of 1 % of the peak force; they check the basis, the optimiser and the statistics
on multi-step schedules, not the FE (the FE-in-the-loop comparison is in test_fe_loop.py).
"""

from types import SimpleNamespace

import numpy as np
import pytest

from rheosim.errors import FitError, ProtocolError
from rheosim.fe.protocol import Phase, Protocol, push_hold_release
from rheosim.fit import force as F
from rheosim.fit import force_model as FM
from rheosim.fit.options import FitOptions
from rheosim.fit.schedule import (
    DisplacementSchedule,
    check_full_contact,
    schedule_force,
    schedule_from_protocol,
)
from rheosim.physics.models import ParallelModel
from rheosim.physics.response import maxwell_branch_response, stress_response

G = 0.05
TRUTH = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
#: Stress relaxation at three depths: move 1 mm/s for 2 s, hold 20 s, three times.
STEPS = DisplacementSchedule(np.array([0, 2, 22, 24, 44, 46, 66.0]),
                             1e-3 * np.array([0, 2, 2, 4, 4, 6, 6.0]))
#: Loading-unloading before lift-off: push 5 mm in 5 s, hold 10 s, withdraw 1 mm in 15 s, hold
#: (the 1D stress stays >= 2.9 % of its peak: no lift-off).
CYCLE = DisplacementSchedule(np.array([0, 5, 15, 30, 50.0]), 1e-3 * np.array([0, 5, 5, 4, 4]))
TIME = np.linspace(0.0, 66.0, 1321)[1:]
NOISE = 0.01  # × peak force


def _data(schedule, rng, model=TRUTH, noise=NOISE):
    t = TIME[TIME <= schedule.end]
    grid = np.union1d(schedule.time, t)
    f = G * np.interp(t, grid, stress_response(model, grid, schedule.at(grid)))
    return t, f + noise * f.max() * rng.standard_normal(t.size)


def test_branch_response_derivative_and_ramp_hold_basis():
    r = np.array([0.03, 0.8])
    s, ds = maxwell_branch_response(TIME, STEPS.time, STEPS.displacement, r, derivative=True)
    h = 1e-6
    kt, kd = STEPS.time, STEPS.displacement
    num = (maxwell_branch_response(TIME, kt, kd, r * np.exp(h))
           - maxwell_branch_response(TIME, kt, kd, r * np.exp(-h))) / (2 * h)
    np.testing.assert_allclose(ds, num, rtol=1e-6, atol=1e-9 * np.abs(ds).max())
    # Σ c_i s_i is the branch part of stress_response (the one formula, two callers).
    grid = np.union1d(STEPS.time, TIME)
    sig = stress_response(TRUTH, grid, STEPS.at(grid))
    branch = maxwell_branch_response(grid, STEPS.time, STEPS.displacement,
                                     TRUTH.relaxation_rates) @ np.asarray(TRUTH.c)
    np.testing.assert_allclose(branch, sig, rtol=1e-12, atol=1e-12 * sig.max())


def test_push_hold_fit_is_the_ramp_hold_schedule():
    protocol = push_hold_release(1e-3, 5.0, 60.0, 1.0, 1.0, 0.5)
    sched = schedule_from_protocol(protocol)
    np.testing.assert_array_equal(sched.time, [0.0, 5.0, 65.0])
    np.testing.assert_allclose(sched.displacement, [0.0, 5e-3, 5e-3])
    t = np.linspace(0.0, 65.0, 651)[1:]
    y = F.surrogate_force(TRUTH, t, G, 1e-3, 5.0)
    a = F.fit_force(t, y, G, protocol, FitOptions(n_layers=2))
    b = F.fit_force_schedule(t, y, G, protocol, FitOptions(n_layers=2))
    assert a.route == b.route == "analytic" and b.contact.full_contact
    np.testing.assert_allclose(b.values, a.values, rtol=1e-9)
    np.testing.assert_allclose(a.predict(t), F.surrogate_force(a.model, t, G, 1e-3, 5.0),
                               rtol=1e-12, atol=1e-12 * y.max())
    np.testing.assert_allclose(a.values, np.concatenate([TRUTH.E, TRUTH.c]), rtol=1e-6)


@pytest.mark.parametrize("schedule", [STEPS, CYCLE], ids=["three-depths", "load-unload"])
def test_parameters_recovered_within_three_standard_errors(schedule):
    """1 % noise: every parameter within 3 SE of the truth (a 3σ band: |z| < 3 for all four
    parameters has probability ≈ 0.99 if the SEs are right), and within 10 % of it."""
    t, y = _data(schedule, np.random.default_rng(11))
    fit = F.fit_force_schedule(t, y, G, schedule, FitOptions(n_layers=2))
    truth = np.concatenate([TRUTH.E, TRUTH.c])
    z = (fit.values - truth) / fit.standard_errors
    assert np.all(np.abs(z) < 3.0), z
    np.testing.assert_allclose(fit.values, truth, rtol=0.1)
    assert fit.contact.full_contact and fit.rmse == pytest.approx(NOISE * y.max(), rel=0.1)
    np.testing.assert_allclose(fit.predict(t), schedule_force(fit.model, t, G, schedule))


def test_interval_coverage_over_seeds():
    """30 noise draws on the three-depth schedule: the 95 % intervals cover the truth in
    >= 80 % of the 120 (parameter, draw) cases (binomial: 95 % expected, 80 % is > 5 SD below)."""
    truth = np.concatenate([TRUTH.E, TRUTH.c])
    hits = []
    for seed in range(30):
        t, y = _data(STEPS, np.random.default_rng(100 + seed))
        fit = F.fit_force_schedule(t, y, G, STEPS, FitOptions(n_layers=2, n_starts=4))
        hits.append((fit.ci95_low <= truth) & (truth <= fit.ci95_high))
    assert np.mean(hits) >= 0.8


def test_a_layer_the_record_cannot_bound_has_an_interval_open_above():
    """Relaxation at two depths (24 s) of a material whose slow layer has τ1 = 2400 s, 100 ×
    the record, 5 % noise at 10 Hz: fixing τ1 at the top of the search costs Δχ² < q², but the
    delta-method interval of c1, symmetric in log τ1, excluded the true 72 MPa·s in some draws
    (and the fit was "ok"). The profile opens c1's interval above, with a note."""
    slow = ParallelModel(E=(3e4, 7e4), c=(3e4 * 2400.0, 7e4 * 5.0))
    sched = DisplacementSchedule(np.array([0, 2, 12, 14, 24.0]), 1e-3 * np.array([0, 2, 2, 4, 4]))
    t = np.arange(1, 241) * 0.1
    truth = np.concatenate([slow.E, slow.c])
    f = schedule_force(slow, t, G, sched)
    fits = [F.fit_force_schedule(t, f + 0.05 * f.max() * np.random.default_rng(seed)
                                 .standard_normal(t.size), G, sched, FitOptions(n_layers=2))
            for seed in range(6)]
    missed = [k for k, fit in enumerate(fits)
              if not np.all((fit.ci95_low <= truth) & (truth <= fit.ci95_high))]
    assert missed == [], missed
    opened = [fit for fit in fits if getattr(fit, "bound_notes", ())]
    assert len(opened) >= 3
    for fit in opened:
        assert fit.ci95_high[2] == np.inf and "c1 is bounded only" in fit.bound_notes[0]


def test_dashpot_column_is_the_plate_speed():
    model = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4), dashpot=2e4)
    t, y = _data(CYCLE, np.random.default_rng(0), model=model, noise=0.0)
    fit = F.fit_force_schedule(t, y, G, CYCLE, FitOptions(n_layers=2, dashpot=True))
    np.testing.assert_allclose(fit.values, np.concatenate([model.E, model.c, [2e4]]), rtol=1e-5)


def test_lift_off_is_detected_and_refused():
    """Withdrawing fast after relaxation makes the 1D stress tensile: the analytic route refuses
    it (the FE route is needed), unless allowed, then it warns."""
    fast = DisplacementSchedule(np.array([0, 5, 25, 27, 40.0]), 1e-3 * np.array([0, 5, 5, 3, 3]))
    chk = check_full_contact(TRUTH, fast)
    assert not chk.full_contact and 25.0 < chk.lift_off_time <= 27.0
    assert chk.min_stress_ratio < 0
    assert check_full_contact(TRUTH, CYCLE).full_contact
    t, y = _data(fast, np.random.default_rng(1), noise=0.0)
    with pytest.raises(FitError, match="tensile"):
        F.fit_force_schedule(t, y, G, fast, FitOptions(n_layers=2))
    fit = F.fit_force_schedule(t, y, G, fast, FitOptions(n_layers=2), allow_lift_off=True)
    assert not fit.contact.full_contact and any("FE in the loop" in w for w in fit.warnings)
    assert fit.to_dict()["contact"]["full_contact"] is False


def test_protocol_adapter():
    cyclic = Protocol((Phase("push", 2.0, 1e-3), Phase("hold", 20.0), Phase("push 2", 2.0, 1e-3),
                       Phase("back", 4.0, -0.5e-3), Phase("lift", 5.0, 0.0, False, True)),
                      plate_width=1.0, plate_center=0.5)
    s = schedule_from_protocol(cyclic)
    np.testing.assert_allclose(s.time, [0, 2, 22, 24, 28])
    np.testing.assert_allclose(s.displacement, 1e-3 * np.array([0, 2, 2, 4, 2]))
    assert s.rate_at(np.array([0.0, 1.0, 2.0, 2.5, 25.0, 30.0])).tolist() == [
        0.0, 1e-3, 1e-3, 0.0, -0.5e-3, 0.0]
    # Force-controlled phases (the extended Phase.plate_force) are refused: FE route.
    creep = SimpleNamespace(phases=(Phase("push", 2.0, 1e-3),
                                    SimpleNamespace(name="creep", plate_force=1.0,
                                                    plate_attached=True)))
    with pytest.raises(ProtocolError, match="force-controlled"):
        schedule_from_protocol(creep)
    assert not check_full_contact(TRUTH, creep).full_contact
    with pytest.raises(ProtocolError, match="start at rest"):
        DisplacementSchedule(np.array([0, 1.0]), np.array([1e-3, 2e-3]))


def test_force_problem_accepts_a_schedule_or_a_push_time():
    a = FM.ForceProblem(TIME, TIME, 1.0, 5.0, 2, True, None, 1.0)
    b = FM.ForceProblem(TIME, TIME, 1.0, DisplacementSchedule.ramp_hold(1.0, 5.0, 61.0), 2, True,
                        None, 1.0)
    r = np.array([0.1, 1.0])
    np.testing.assert_allclose(a.design(r)[0], b.design(r)[0], rtol=1e-14, atol=1e-15)
