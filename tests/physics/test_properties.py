"""Property-based checks (hypothesis) of the physics invariants over wide parameter ranges.

Moduli span six decades each (E in [1e2, 1e8] Pa, c in [1e3, 1e9] Pa·s), so rates E/c span
twelve. Rates closer than 1e-3 relative are excluded where conversion is involved: there the
equivalent model's extra pole and zero nearly cancel, and its moduli are ill-conditioned by
nature (exact repeats are rejected with a ModelError, tested elsewhere).
"""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from rheosim.physics.constitutive import constitutive_law
from rheosim.physics.conversion import to_parallel, to_serial
from rheosim.physics.elements import transfer_function
from rheosim.physics.models import ParallelModel, SerialModel
from rheosim.physics.ramp_hold import (
    hold_end_viscous_strains,
    ramp_hold_stress,
    ramp_hold_stress_integral,
    recovery_strain,
    residual_strain,
)
from rheosim.physics.response import stress_response

from .test_constitutive import assert_coefficients, parallel_reference, serial_reference

SETTINGS = settings(max_examples=200, deadline=None)
log_E = st.floats(2.0, 8.0)
log_c = st.floats(3.0, 9.0)


@st.composite
def moduli(draw, n_min=1, n_max=5):
    n = draw(st.integers(n_min, n_max))
    E = 10.0 ** np.array(draw(st.lists(log_E, min_size=n, max_size=n)))
    c = 10.0 ** np.array(draw(st.lists(log_c, min_size=n, max_size=n)))
    return E, c


def separated(rates, rtol=1e-3):
    r = np.sort(np.asarray(rates))
    return len(r) < 2 or np.all(np.diff(r) > rtol * r[1:])


@SETTINGS
@given(moduli(), log_c, st.one_of(st.none(), log_E))
def test_round_trip_and_equal_moduli(Ec, log_cd, log_spring):
    E, c = Ec
    s = SerialModel(E=E, c=c, dashpot=10**log_cd,
                    spring=None if log_spring is None else 10**log_spring)
    assume(separated(s.retardation_rates))
    p = to_parallel(s)
    assume(separated(p.relaxation_rates))
    back = to_serial(p)
    o1, o2 = np.argsort(back.retardation_rates), np.argsort(s.retardation_rates)
    np.testing.assert_allclose(np.asarray(back.E)[o1], E[o2], rtol=1e-8)
    np.testing.assert_allclose(np.asarray(back.c)[o1], c[o2], rtol=1e-8)
    np.testing.assert_allclose(back.dashpot, s.dashpot, rtol=1e-8)
    # Equal moduli on s > 0 (all polynomial terms positive there, so evaluation is accurate).
    rates = np.concatenate((s.retardation_rates, p.relaxation_rates))
    sv = np.geomspace(rates.min() / 10, rates.max() * 10, 25)
    np.testing.assert_allclose(transfer_function(p)(sv), transfer_function(s)(sv), rtol=1e-9)


@SETTINGS
@given(moduli(n_max=6), log_c, log_E, st.booleans())
def test_closed_forms_equal_polynomial_arithmetic(Ec, log_cd, log_spring, serial):
    E, c = Ec
    cd, Es = 10**log_cd, 10**log_spring
    if serial:
        for spring in (None, Es):
            law = constitutive_law(SerialModel(E=E, c=c, dashpot=cd, spring=spring))
            N, D = serial_reference(E, c, cd, spring)
            assert_coefficients(law.a, N / D[-1])
            assert_coefficients(law.b, D / D[-1])
    else:
        for dash in (0.0, cd):
            law = constitutive_law(ParallelModel(E=E, c=c, dashpot=dash))
            D, N = parallel_reference(E, c, dash)
            assert_coefficients(law.a, D / D[-1])
            assert_coefficients(law.b, N / D[-1])


@SETTINGS
@given(moduli(), st.one_of(st.just(0.0), log_c), st.floats(-2, 1), st.floats(-1, 2),
       st.floats(-3, 0))
def test_ramp_hold_closed_form_equals_exact_recursion(Ec, log_cd, log_tp, log_th, log_p):
    # stress_response's exact exponential recursion is an independent algorithm; both are exact,
    # so they agree to rounding: 1e-9 of the peak stress.
    E, c = Ec
    m = ParallelModel(E=E, c=c, dashpot=0.0 if log_cd == 0.0 else 10**log_cd)
    tp, th, p = 10**log_tp, 10**log_th, 10**log_p
    t = np.concatenate((np.linspace(0, tp, 9), tp + np.linspace(0, th, 9)[1:]))
    closed = ramp_hold_stress(m, t, p, tp)
    rec = stress_response(m, t, p * np.minimum(t, tp))
    np.testing.assert_allclose(closed, rec, rtol=0, atol=1e-9 * np.max(np.abs(closed)))


def recovery_by_expm(m: ParallelModel, p, tp, th, tau):
    """ε(T+τ) from the matrix exponential of the recovery ODE (independent of the modal form).

    With a dashpot the states are (x, ε); without, ε = Σ E_i x_i / Σ E is eliminated.
    """
    un = m.unloading()
    E, c, cd = np.asarray(un.E), np.asarray(un.c), un.dashpot
    x0 = hold_end_viscous_strains(m, p, tp, th)
    n = len(E)
    if cd > 0:
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = np.diag(-E / c)
        A[:n, n] = E / c
        A[n, :n] = E / cd
        A[n, n] = -np.sum(E) / cd
        z0 = np.concatenate((x0, [p * tp]))
        return np.array([(expm(A * s) @ z0)[n] for s in tau])
    A = np.outer(E / c, E / E.sum()) - np.diag(E / c)
    return np.array([E @ (expm(A * s) @ x0) / E.sum() for s in tau])


@settings(max_examples=60, deadline=None)   # expm per example: keep it cheap
@given(moduli(n_max=4), st.one_of(st.just(0.0), log_c),
       st.lists(st.floats(-0.99, 0.99), min_size=4, max_size=4), st.floats(-0.9, 0.9))
def test_residual_and_recovery_invariants(Ec, log_cd, a, a_d):
    E, c = Ec
    n = len(E)
    cd = 0.0 if log_cd == 0.0 else 10**log_cd
    p, tp, th = 0.05, 5.0, 60.0
    linear = ParallelModel(E=E, c=c, dashpot=cd)
    dual = ParallelModel(E=E, c=c, dashpot=cd, alpha=c * np.asarray(a[:n]),
                         dashpot_alpha=a_d * cd)
    # Eq. 27 for the linear model.
    eq27 = ramp_hold_stress_integral(linear, p, tp, th) / linear.viscosity_sum
    np.testing.assert_allclose(residual_strain(linear, p, tp, th), eq27, rtol=1e-12)
    for m in (linear, dual):
        res = residual_strain(m, p, tp, th)
        # The residual is a c⁻-weighted mean of the viscous strains (and of ε(T) = p t_p).
        x = hold_end_viscous_strains(m, p, tp, th)
        if cd > 0:
            x = np.concatenate((x, [p * tp]))
        assert x.min() * (1 - 1e-12) <= res <= x.max() * (1 + 1e-12)
        # Recovery ends at the residual; with a dashpot it starts at ε(T) (no jump).
        ends = recovery_strain(m, p, tp, th, [0.0, 1e30])
        np.testing.assert_allclose(ends[1], res, rtol=1e-9)
        if cd > 0:
            np.testing.assert_allclose(ends[0], p * tp, rtol=1e-12)
        # Whole curve vs the matrix exponential, within 1e-7 of p t_p (expm's accuracy with
        # rates spread over twelve decades).
        tau = np.array([1e-3, 0.1, 3.0, 100.0])
        np.testing.assert_allclose(recovery_strain(m, p, tp, th, tau),
                                   recovery_by_expm(m, p, tp, th, tau), rtol=0,
                                   atol=1e-7 * p * tp)
