"""Stress response to sampled strain histories, relaxation modulus, creep of serial models."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from rheosim.errors import ModelError, ProtocolError
from rheosim.physics.elements import transfer_function
from rheosim.physics.models import ParallelModel, SerialModel
from rheosim.physics.ramp_hold import ramp_hold_stress
from rheosim.physics.response import relaxation_modulus, strain_response, stress_response

from .physics_reference import parallel_stress_ode, random_history


def model_for(rng, n, dashpot=False, spring=False, dual=False):
    E = 10 ** rng.uniform(2, 6, n)
    c = E * 10 ** rng.uniform(-1, 2, n)                  # relaxation times 0.1..100 s
    cd = float(10 ** rng.uniform(3, 5)) if dashpot else 0.0
    return ParallelModel(E=E, c=c, dashpot=cd, spring=1e3 if spring else 0.0,
                         alpha=c * rng.uniform(-0.9, 0.9, n) if dual else (),
                         dashpot_alpha=0.3 * cd if dual else 0.0)


@pytest.mark.parametrize("kind", [dict(), dict(dashpot=True), dict(dashpot=True, spring=True)],
                         ids=["type2", "type1", "type1+spring"])
def test_stress_matches_ode_for_random_histories(kind):
    # The exact exponential update has no step error; the Radau reference (rtol 1e-10) is
    # accurate to ~1e-9 of the peak stress, so 1e-8 of the peak is a safe, tight bound.
    rng = np.random.default_rng(10)
    for n in (1, 3):
        m = model_for(rng, n, **kind)
        t, strain = random_history(rng)
        strain[0] = 0.004                                  # include the step at t_0
        ref = parallel_stress_ode(m, t, strain)
        got = stress_response(m, t, strain)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8 * np.max(np.abs(ref)))


@pytest.mark.parametrize("switch", [11.3, "sample"])
def test_dual_moduli_switch(switch):
    rng = np.random.default_rng(11)
    m = model_for(rng, 2, dashpot=True, dual=True)
    t, strain = random_history(rng, 15)
    ts = t[7] if switch == "sample" else switch
    ref = parallel_stress_ode(m, t, strain, switch_time=ts)
    got = stress_response(m, t, strain, switch_time=ts)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8 * np.max(np.abs(ref)))
    # Before the switch the dual model is its loading model; after, it differs from it.
    lin = stress_response(m.loading(), t, strain)
    before = t <= ts
    np.testing.assert_allclose(got[before], lin[before], rtol=1e-13, atol=1e-9)
    assert np.max(np.abs(got[~before] - lin[~before])) > 1e-3 * np.max(np.abs(lin))


def test_ramp_hold_through_stress_response_is_eq20_21():
    # Sampling the ramp–hold exactly (t_p a sample) must reproduce Eqs. 20-21 to rounding, and
    # the left-limit convention gives Eq. 20 (with c_d p) at t_p itself.
    m = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5), dashpot=3e5)
    p, tp = 0.01, 5.0
    t = np.concatenate((np.linspace(0, tp, 11), np.linspace(tp, 65, 40)[1:]))
    strain = p * np.minimum(t, tp)
    np.testing.assert_allclose(stress_response(m, t, strain), ramp_hold_stress(m, t, p, tp),
                               rtol=1e-12)


def test_step_response_is_relaxation_modulus():
    m = ParallelModel(E=(2e4, 5e5), c=(2e6, 1e5), spring=3e3)
    t = np.linspace(0, 50, 101)
    eps0 = 0.02
    np.testing.assert_allclose(stress_response(m, t, np.full_like(t, eps0)),
                               eps0 * relaxation_modulus(m, t), rtol=1e-13)


@pytest.mark.parametrize("spring", [None, 4e5])
def test_relaxation_modulus_of_serial_model_by_laplace_transform(spring):
    # ∫_0^∞ G(t) e^{−st} dt = Q(s)/s − c_d, with Q from the serial model's own polynomials
    # (elements in series), so this checks the conversion and G together. quad is accurate to
    # ~1e-12 here; 1e-9 relative leaves margin.
    s_model = SerialModel(E=(2e4, 3e5), c=(4e6, 1e5), dashpot=2e7, spring=spring)
    Q = transfer_function(s_model)
    cd = 0.0 if spring else 1.0 / (1 / 2e7 + 1 / 4e6 + 1 / 1e5)
    for s in (0.01, 0.3, 5.0):
        lap, _ = quad(lambda t, s=s: relaxation_modulus(s_model, t) * np.exp(-s * t), 0, np.inf,
                      epsabs=0, epsrel=1e-12, limit=200)
        assert lap == pytest.approx(Q(s) / s - cd, rel=1e-9)


def test_strain_response_creep_of_burgers_model():
    # Burgers (serial type 2, n = 1) under constant stress σ0 applied at t = 0:
    # ε = σ0/E2 + σ0 t/c2 + σ0/E1 (1 − e^{−E1 t/c1}).
    E1, c1, E2, c2, s0 = 2e4, 3e6, 8e4, 5e7, 1e3
    m = SerialModel(E=(E1,), c=(c1,), dashpot=c2, spring=E2)
    t = np.linspace(0, 600, 61)
    exact = s0 / E2 + s0 * t / c2 + s0 / E1 * (1 - np.exp(-E1 / c1 * t))
    np.testing.assert_allclose(strain_response(m, t, np.full_like(t, s0)), exact, rtol=1e-13)


def test_strain_response_matches_ode_and_inverts_stress_response():
    rng = np.random.default_rng(12)
    m = SerialModel(E=(1e4, 2e5), c=(1e6, 4e5), dashpot=3e7)
    t = np.sort(np.concatenate(([0.0, 40.0], rng.uniform(0, 40, 10))))
    stress = np.concatenate(([0.0], np.cumsum(rng.normal(0, 500, 11))))
    E, c = np.asarray(m.E), np.asarray(m.c)

    def rhs(tt, y):
        s = np.interp(tt, t, stress)
        return np.concatenate(((s - E * y[:2]) / c, [s / m.dashpot]))

    sol = solve_ivp(rhs, (0, 40), np.zeros(3), method="DOP853", t_eval=t, rtol=1e-12,
                    atol=1e-16, max_step=0.05)
    ref = sol.y.sum(axis=0)
    got = strain_response(m, t, stress)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    # Feeding that strain, finely sampled, back into stress_response recovers the stress
    # (piecewise-linear sampling error O(h²): 1e-3 of the peak at h = 0.01 s).
    tf = np.linspace(0, 40, 4001)
    strain = strain_response(m, tf, np.interp(tf, t, stress))
    back = stress_response(m, tf, strain)
    on = np.isin(tf, t)
    assert np.max(np.abs(back - np.interp(tf, t, stress))[on][1:]) < 1e-3 * np.max(np.abs(stress))


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda m: stress_response(m, [0, 1, 1], [0, 1, 2]), ProtocolError, "increasing"),
        (lambda m: stress_response(m, [0, 1], [0, 1, 2]), ProtocolError, "equal"),
        (lambda m: stress_response(m, [0, 1], [0, np.nan]), ProtocolError, "finite"),
        (lambda m: stress_response(ParallelModel(E=(1.0,), c=(2.0,), alpha=(1.0,)), [0, 1],
                                   [0, 1]), ModelError, "switch_time"),
        (lambda m: relaxation_modulus(ParallelModel(E=(1.0,), c=(2.0,), alpha=(1.0,)), [1.0]),
         ModelError, "dual-moduli"),
        (lambda m: relaxation_modulus(m, [-1.0]), ProtocolError, ">= 0"),
        (lambda m: strain_response(m, [0, 1], [0, 1]), ModelError, "SerialModel"),
        (lambda m: stress_response("model", [0, 1], [0, 1]), ModelError, "ParallelModel"),
    ],
)
def test_errors(call, error, match):
    with pytest.raises(error, match=match):
        call(ParallelModel(E=(1e4,), c=(1e5,)))
