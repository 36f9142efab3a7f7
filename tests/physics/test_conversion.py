"""Serial ↔ parallel conversion: round trips, equal moduli, equal stresses, errors."""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.physics.conversion import to_parallel, to_serial
from rheosim.physics.elements import transfer_function
from rheosim.physics.models import ParallelModel, SerialModel
from rheosim.physics.response import stress_response

from .physics_reference import random_history, serial_stress_ode


def serial_for(rng, n, type2=False, decades=6):
    """Kelvin moduli E in [1e2, 1e2+decades], c in [1e3, 1e3+decades]."""
    E = 10 ** rng.uniform(2, 2 + decades, n)
    c = 10 ** rng.uniform(3, 3 + decades, n)
    return SerialModel(E=E, c=c, dashpot=10 ** rng.uniform(3, 3 + decades),
                       spring=10 ** rng.uniform(2, 2 + decades) if type2 else None)


def sorted_moduli(m):
    order = np.argsort(np.asarray(m.E) / np.asarray(m.c))
    return np.asarray(m.E)[order], np.asarray(m.c)[order]


@pytest.mark.parametrize("type2", [False, True], ids=["type1", "type2"])
@pytest.mark.parametrize("n", range(1, 7))
def test_serial_parallel_serial_round_trip(n, type2):
    # Each direction computes zeros to 4ε relative and positive-term residues, so the moduli
    # come back to ~1e-13 even over six decades; 1e-10 gives room for ill-separated rates.
    rng = np.random.default_rng(300 + n + 10 * type2)
    for _ in range(5):
        s = serial_for(rng, n, type2)
        p = to_parallel(s)
        assert p.n == n + type2 and (p.dashpot > 0) == (not type2) and p.spring == 0.0
        assert all(v > 0 for v in p.E + p.c)
        back = to_serial(p)
        assert back.type == s.type and back.n == n
        for got, ref in zip(sorted_moduli(back), sorted_moduli(s), strict=True):
            np.testing.assert_allclose(got, ref, rtol=1e-10)
        assert back.dashpot == pytest.approx(s.dashpot, rel=1e-10)
        if type2:
            assert back.spring == pytest.approx(s.spring, rel=1e-10)


@pytest.mark.parametrize("dashpot", [True, False], ids=["type1", "type2"])
@pytest.mark.parametrize("n", range(1, 6))
def test_parallel_serial_parallel_round_trip(n, dashpot):
    rng = np.random.default_rng(400 + n + 10 * dashpot)
    for _ in range(5):
        p = ParallelModel(E=10 ** rng.uniform(2, 8, n), c=10 ** rng.uniform(3, 9, n),
                          dashpot=10 ** rng.uniform(3, 9) if dashpot else 0.0)
        s = to_serial(p)
        assert s.n == (n if dashpot else n - 1) and s.type == (1 if dashpot else 2)
        assert s.dashpot == pytest.approx(p.viscosity_sum, rel=1e-14)   # Eq. 27's Σc
        back = to_parallel(s)
        for got, ref in zip(sorted_moduli(back), sorted_moduli(p), strict=True):
            np.testing.assert_allclose(got, ref, rtol=1e-10)
        assert back.dashpot == pytest.approx(p.dashpot, rel=1e-10, abs=0)


def test_equivalents_have_equal_moduli():
    # Q(s) from each model's own element polynomials (independent of the conversion), on real
    # and imaginary frequencies spanning the rates; all polynomial terms are positive on s > 0.
    rng = np.random.default_rng(7)
    for n in (1, 3, 5):
        for type2 in (False, True):
            s_model = serial_for(rng, n, type2)
            p_model = to_parallel(s_model)
            rates = np.concatenate((s_model.retardation_rates, p_model.relaxation_rates))
            s = np.geomspace(rates.min() / 10, rates.max() * 10, 40)
            np.testing.assert_allclose(transfer_function(p_model)(s),
                                       transfer_function(s_model)(s), rtol=1e-10)
            np.testing.assert_allclose(transfer_function(p_model)(1j * s),
                                       transfer_function(s_model)(1j * s), rtol=1e-8)


def test_interlacing_of_rates():
    s = SerialModel(E=(1e3, 4e5, 2e7), c=(1e6, 1e5, 2e4), dashpot=5e6, spring=1e8)
    rho = np.sort(to_parallel(s).relaxation_rates)
    r = np.sort(s.retardation_rates)
    assert 0 < rho[0] < r[0] < rho[1] < r[1] < rho[2] < r[2] < rho[3]


@pytest.mark.parametrize("type2", [False, True], ids=["type1", "type2"])
def test_same_stress_for_random_strain_histories(type2):
    # The serial model is integrated from its own element equations (Eq. 2) by Radau; the
    # parallel equivalent by the exact branch update. 1e-8 of the peak stress (issue's level);
    # the reference is good to ~1e-9.
    rng = np.random.default_rng(20 + type2)
    for n in (1, 2, 4):
        s = serial_for(rng, n, type2, decades=3)
        p = to_parallel(s)
        t, strain = random_history(rng, 14, t_end=20.0)
        ref = serial_stress_ode(s, t, strain)
        got = stress_response(p, t, strain)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8 * np.max(np.abs(ref)))


def test_basic_elements_convert():
    # One Maxwell element is serial type 2 with no Kelvin element; a dashpot is serial type 1.
    assert to_serial(ParallelModel(E=(2e4,), c=(3e6,))) == SerialModel((), (), 3e6, 2e4)
    assert to_serial(ParallelModel(E=(), c=(), dashpot=5.0)) == SerialModel((), (), 5.0)
    p = to_parallel(SerialModel((), (), 3e6, 2e4))
    assert p.E == pytest.approx((2e4,)) and p.c == pytest.approx((3e6,)) and p.dashpot == 0
    # Identity on a model that is already of the requested kind.
    m = ParallelModel(E=(1.0,), c=(2.0,))
    assert to_parallel(m) is m


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: to_serial(ParallelModel(E=(1e4,), c=(1e5,), spring=1e3)), "parallel spring"),
        (lambda: to_serial(ParallelModel(E=(1e4, 2e4), c=(1e5, 2e5))),
         "same relaxation time.*Merge"),
        (lambda: to_parallel(SerialModel(E=(1e4, 2e4), c=(1e5, 2e5), dashpot=1e6)),
         "same retardation time.*Merge"),
        (lambda: to_serial(ParallelModel(E=(1e4,), c=(1e5,), alpha=(2e4,))), "dual-moduli"),
        (lambda: to_serial("x"), "ParallelModel"),
        (lambda: to_parallel(3.0), "SerialModel"),
    ],
)
def test_conversion_errors(call, match):
    with pytest.raises(ModelError, match=match):
        call()
