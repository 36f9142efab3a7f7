"""Ramp–hold stress (Eqs. 20, 21, 28), its integral, residual strain (Eq. 27 and the dual-moduli
form) and the stress-free recovery curve, against independent numerical integration."""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ProtocolError
from rheosim.physics.models import ParallelModel, SerialModel
from rheosim.physics.ramp_hold import (
    branch_stress_integrals,
    hold_end_viscous_strains,
    ramp_hold_stress,
    ramp_hold_stress_integral,
    recovery_modes,
    recovery_strain,
    residual_strain,
)

from .physics_reference import ramp_hold_ode, recovery_dae

P, TP, TH = 0.05, 5.0, 60.0  # strain rate 1/s, push and hold time s (paper-like protocol)


def random_model(rng, n, dashpot=False, spring=False, dual=False) -> ParallelModel:
    """Moduli over four decades, relaxation times 0.01..1000 s (keeps the ODE reference cheap)."""
    E = 10 ** rng.uniform(2, 6, n)
    tau = 10 ** rng.uniform(-2, 3, n)
    c = E * tau
    alpha = c * rng.uniform(-0.95, 0.95, n) if dual else ()
    cd = float(10 ** rng.uniform(3, 6)) if dashpot else 0.0
    Es = float(10 ** rng.uniform(2, 5)) if spring else 0.0
    return ParallelModel(E=E, c=c, dashpot=cd, spring=Es, alpha=alpha,
                         dashpot_alpha=0.5 * cd * rng.uniform(-1, 1) if dual else 0.0)


CASES = [dict(), dict(dashpot=True), dict(spring=True), dict(dashpot=True, spring=True),
         dict(dual=True), dict(dual=True, dashpot=True)]


@pytest.mark.parametrize("kind", CASES, ids=lambda k: "+".join(k) or "type2")
def test_ramp_hold_stress_matches_ode(kind):
    # Radau at rtol 1e-10 is accurate to ~1e-9; 1e-6 is the acceptance level.
    rng = np.random.default_rng(1)
    for n in (1, 3):
        m = random_model(rng, n, **kind)
        t = np.concatenate((np.linspace(0, TP, 23), np.linspace(TP, TP + TH, 31)[1:]))
        ref, _, integral = ramp_hold_ode(m, P, TP, TH, t)
        got = ramp_hold_stress(m, t, P, TP)
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-12 * np.max(np.abs(ref)))
        # The closed-form integral over push + hold (Eq. 27 numerator) against the ODE's.
        assert ramp_hold_stress_integral(m, P, TP, TH) == pytest.approx(integral, rel=1e-8)


def test_paper_equations_20_21_28_literally():
    # Eq. 20 at t_p (dashpot included: left limit) and Eq. 21 just after it (dashpot gone).
    m = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5), dashpot=2e5)
    c, r = np.asarray(m.c), m.relaxation_rates
    eq20 = np.sum(c * P * (1 - np.exp(-r * TP))) + 2e5 * P
    eq21 = np.sum(c * P * (1 - np.exp(-r * TP)) * np.exp(-r * 1.0))
    got = ramp_hold_stress(m, [TP, TP + 1.0], P, TP)
    assert got[0] == pytest.approx(eq20, rel=1e-14)
    assert got[1] == pytest.approx(eq21, rel=1e-14)
    # Type 2 (Eq. 28): no jump at t_p, continuity of the stress.
    m2 = ParallelModel(E=m.E, c=m.c)
    a, b = ramp_hold_stress(m2, [TP, TP * (1 + 1e-12)], P, TP)
    assert a == pytest.approx(b, rel=1e-9)


def test_vectorised_over_any_shape():
    m = random_model(np.random.default_rng(2), 3, dashpot=True)
    t = np.linspace(0, TP + TH, 12).reshape(3, 4)
    assert ramp_hold_stress(m, t, P, TP).shape == (3, 4)
    np.testing.assert_array_equal(ramp_hold_stress(m, t, P, TP).ravel(),
                                  ramp_hold_stress(m, t.ravel(), P, TP))


@pytest.mark.parametrize("kind", CASES, ids=lambda k: "+".join(k) or "type2")
def test_residual_strain_matches_long_recovery(kind):
    # 1e-4 is the level; the DAE reference is run 60 slowest time constants long, so its
    # own remaining transient is e^-60 and its integration error ~1e-10.
    rng = np.random.default_rng(3)
    for n in (2, 3):
        m = random_model(rng, n, **kind)
        _, end = recovery_dae(m, P, TP, TH, np.array([0.0]))
        res = residual_strain(m, P, TP, TH)
        if m.spring > 0:
            assert res == 0.0
            assert abs(end) < 1e-12 * P * TP
        else:
            assert res == pytest.approx(end, rel=1e-4)
            assert res == pytest.approx(end, rel=1e-7)  # what we actually reach


def test_linear_residual_is_eq27():
    # For α = 0 the general (dual) formula must reduce to Eq. 27: ∫σ dt / Σc.
    rng = np.random.default_rng(4)
    for kind in (dict(), dict(dashpot=True)):
        m = random_model(rng, 3, **kind)
        eq27 = ramp_hold_stress_integral(m, P, TP, TH) / m.viscosity_sum
        assert residual_strain(m, P, TP, TH) == pytest.approx(eq27, rel=1e-13)


def test_dual_residual_uses_unloading_weights():
    # Paper Table II (sweets): the dual residual differs from Eq. 27 with either viscosity set,
    # and equals the c⁻-weighted mean of the branch viscous strains at T.
    d = ParallelModel(E=(1.0553e4, 3.7340e4), c=(6.6093e6, 7.8618e4), alpha=(6.6027e6, 3.7403e4))
    x = hold_end_viscous_strains(d, P, TP, TH)
    b, _, _ = branch_stress_integrals(d, P, TP, TH)
    np.testing.assert_allclose(x, b / (np.asarray(d.c) + d.alpha), rtol=1e-14)
    cm = np.asarray(d.c) - d.alpha
    res = residual_strain(d, P, TP, TH)
    assert res == pytest.approx(np.dot(cm, x) / cm.sum(), rel=1e-14)
    assert min(x) < res < max(x)
    lin = residual_strain(d.loading(), P, TP, TH)
    assert abs(res / lin - 1) > 0.1
    _, end = recovery_dae(d, P, TP, TH, np.array([0.0]))
    assert res == pytest.approx(end, rel=1e-6)


@pytest.mark.parametrize("kind", CASES, ids=lambda k: "+".join(k) or "type2")
def test_recovery_curve_matches_dae(kind):
    # Whole curve, including the instantaneous elastic jump at release for type 2: ε(T+0) is
    # then below p·t_p. 1e-7 relative to p·t_p: the DAE accuracy at rtol 1e-10 with margin.
    rng = np.random.default_rng(5)
    for n in (1, 3):
        m = random_model(rng, n, **kind)
        tau = np.concatenate(([0.0], np.geomspace(1e-3, 1e4, 25)))
        ref, _ = recovery_dae(m, P, TP, TH, tau)
        got = recovery_strain(m, P, TP, TH, tau)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7 * P * TP)
        if m.dashpot > 0:
            assert got[0] == pytest.approx(P * TP, rel=1e-12)  # dashpot: ε continuous at release
        if m.spring == 0:  # the τ → ∞ limit is the residual strain
            assert recovery_strain(m, P, TP, TH, 1e12) == pytest.approx(
                residual_strain(m, P, TP, TH), rel=1e-12)


def test_recovery_with_equal_branch_rates():
    # Two branches with one unloading rate are merged internally; still exact vs the DAE.
    m = ParallelModel(E=(1e4, 3e4, 5e3), c=(1e5, 3e5, 5e5), dashpot=0.0)
    tau = np.geomspace(1e-2, 1e3, 9)
    ref, end = recovery_dae(m, P, TP, TH, tau)
    np.testing.assert_allclose(recovery_strain(m, P, TP, TH, tau), ref, atol=1e-7 * P * TP)
    lam, a = recovery_modes(m, P, TP, TH)
    assert len(lam) == 2 and lam[0] == 0.0 and a[0] == pytest.approx(end, rel=1e-7)


def test_serial_model_enters_through_parallel_equivalent():
    s = SerialModel(E=(2e4, 3e5), c=(4e6, 1e5), dashpot=2e7)
    from rheosim.physics.conversion import to_parallel
    p = to_parallel(s)
    t = np.linspace(0, TP + TH, 40)
    np.testing.assert_allclose(ramp_hold_stress(s, t, P, TP), ramp_hold_stress(p, t, P, TP),
                               rtol=1e-13)
    assert residual_strain(s, P, TP, TH) == pytest.approx(residual_strain(p, P, TP, TH),
                                                          rel=1e-13)


def test_recovery_is_fast_and_vectorised():
    m = random_model(np.random.default_rng(6), 2)
    tau = np.linspace(0, 200, 10_001)
    out = recovery_strain(m, P, TP, TH, tau)
    assert out.shape == tau.shape
    assert recovery_strain(m, P, TP, TH, tau.reshape(-1, 1)).shape == (10_001, 1)


@pytest.mark.parametrize(
    "call",
    [
        lambda m: ramp_hold_stress(m, [0, 1], P, 0.0),
        lambda m: ramp_hold_stress(m, [-1.0, 1], P, TP),
        lambda m: ramp_hold_stress(m, [0, np.nan], P, TP),
        lambda m: ramp_hold_stress(m, [0, 1], np.inf, TP),
        lambda m: residual_strain(m, P, TP, -1.0),
        lambda m: recovery_strain(m, P, TP, TH, [-1.0]),
    ],
)
def test_protocol_errors(call):
    m = ParallelModel(E=(1e4,), c=(1e5,))
    with pytest.raises(ProtocolError, match="(push_time|times|strain_rate|hold_time|tau)"):
        call(m)
