"""Closed-form coefficients (Eqs. 5-19) against independent polynomial arithmetic.

The reference builds each model's modulus Q(s) = σ/ε from the elements' own polynomials with
numpy.polynomial only (Kelvin E + cs, dashpot cs, spring E, Maxwell Ecs/(E + cs); series: add
compliances, parallel: add moduli), never from rates r_i or symmetric polynomials.

Tolerance: 1e-10 relative, coefficient by coefficient (not merely relative to the largest
coefficient, which would leave the small ones untested). Both computations only add and multiply
positive numbers, so each coefficient carries at most ~4n rounding errors (≲ 1e-14 relative) no
matter how many decades the moduli span; 1e-10 is the issue's level and leaves a wide margin.
"""

from __future__ import annotations

from functools import reduce

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from rheosim.errors import ModelError
from rheosim.physics.constitutive import (
    A_coefficients,
    B_ik_coefficients,
    Bs1_coefficients,
    ConstitutiveLaw,
    constitutive_law,
)
from rheosim.physics.models import ParallelModel, SerialModel

RTOL = 1e-10


def draw(rng, n):
    """Moduli over six decades each: E in [1e2, 1e8] Pa, c in [1e3, 1e9] Pa·s."""
    return 10 ** rng.uniform(2, 8, n), 10 ** rng.uniform(3, 9, n)


def prod(polys):
    return reduce(P.polymul, polys, np.array([1.0]))


def serial_reference(E, c, cd, Es=None):
    """Q = D/N with compliance N/D = Σ 1/k_j over the series elements k_j(s)."""
    k = [np.array([Ei, ci]) for Ei, ci in zip(E, c, strict=True)] + [np.array([0.0, cd])]
    if Es is not None:
        k.append(np.array([Es]))
    D = prod(k)
    N = reduce(P.polyadd, [prod(k[:j] + k[j + 1:]) for j in range(len(k))])
    return N, D  # σ-side ∝ N, ε-side ∝ D


def parallel_reference(E, c, cd=0.0, Es=0.0):
    """Q = N/D with D = Π(E_i + c_i s), N = Σ E_i c_i s Π_{j≠i}(E_j + c_j s) + (c_d s + E_s) D."""
    den = [np.array([Ei, ci]) for Ei, ci in zip(E, c, strict=True)]
    D = prod(den)
    N = np.array([0.0])
    for i in range(len(E)):
        N = P.polyadd(N, P.polymul([0.0, E[i] * c[i]], prod(den[:i] + den[i + 1:])))
    N = P.polyadd(N, P.polymul([Es, cd], D))
    return D, N  # σ-side ∝ D, ε-side ∝ N


def assert_coefficients(got, ref):
    got, ref = np.asarray(got), np.asarray(ref)
    ref = np.concatenate((ref, np.zeros(max(0, len(got) - len(ref)))))
    assert got.shape == ref.shape
    zero = ref == 0.0
    assert np.all(got[zero] == 0.0)
    np.testing.assert_allclose(got[~zero], ref[~zero], rtol=RTOL, atol=0)


@pytest.mark.parametrize("n", range(1, 7))
def test_serial_type1_and_type2(n):
    rng = np.random.default_rng(100 + n)
    for _ in range(5):
        E, c = draw(rng, n)
        cd = 10 ** rng.uniform(3, 9)
        law = constitutive_law(SerialModel(E=E, c=c, dashpot=cd))
        N, D = serial_reference(E, c, cd)
        assert_coefficients(law.a, N / D[-1])   # B^{s1} (Eq. 11)
        assert_coefficients(law.b, D / D[-1])   # (0, A_0..A_n) (Eq. 12)
        Es = 10 ** rng.uniform(2, 8)
        law = constitutive_law(SerialModel(E=E, c=c, dashpot=cd, spring=Es))
        N, D = serial_reference(E, c, cd, Es)
        assert_coefficients(law.a, N / D[-1])   # B^{s2} (Eq. 14)
        assert_coefficients(law.b, D / D[-1])


@pytest.mark.parametrize("n", range(1, 7))
def test_parallel_type1_and_type2(n):
    rng = np.random.default_rng(200 + n)
    for _ in range(5):
        E, c = draw(rng, n)
        cd = 10 ** rng.uniform(3, 9)
        law = constitutive_law(ParallelModel(E=E, c=c, dashpot=cd))
        D, N = parallel_reference(E, c, cd)
        assert_coefficients(law.a, D / D[-1])   # A (Eqs. 5-6), A_n = 1
        assert_coefficients(law.b, N / D[-1])   # B^{p1} (Eq. 17)
        law = constitutive_law(ParallelModel(E=E, c=c))
        D, N = parallel_reference(E, c)
        assert_coefficients(law.a, D / D[-1])
        assert_coefficients(law.b, N / D[-1])   # B^{p2} (Eq. 19)
        Es = 10 ** rng.uniform(2, 8)            # beyond the paper: a parallel spring
        law = constitutive_law(ParallelModel(E=E, c=c, dashpot=cd, spring=Es))
        D, N = parallel_reference(E, c, cd, Es)
        assert_coefficients(law.b, N / D[-1])


def test_paper_forms_for_n2_and_eq6_double_count():
    E, c, cd, Es = np.array([3e4, 7e4]), np.array([1.3e7, 7e5]), 2e6, 5e4
    r = E / c
    A = A_coefficients(r)
    np.testing.assert_allclose(A, [r[0] * r[1], r[0] + r[1], 1.0], rtol=1e-15)
    # Eq. 6 as printed: A_{n-2} = Σ_i Σ_{j≠i} r_i r_j counts each pair twice.
    r3 = np.array([0.1, 2.0, 30.0])
    printed = sum(r3[i] * r3[j] for i in range(3) for j in range(3) if i != j)
    assert A_coefficients(r3)[1] == pytest.approx(printed / 2, rel=1e-15)
    Bik = B_ik_coefficients(r3)
    np.testing.assert_allclose(Bik[0], [1.0, r3[1] + r3[2], r3[1] * r3[2]], rtol=1e-15)
    # Eq. 11, n = 2: B_2 = 1/c1 + 1/c2 + 1/c3, B_1 = r2/c1 + r1/c2 + (r1 + r2)/c3, B_0 = r1r2/c3.
    Bs1 = Bs1_coefficients(E, c, cd)
    np.testing.assert_allclose(
        Bs1, [r[0] * r[1] / cd, r[1] / c[0] + r[0] / c[1] + (r[0] + r[1]) / cd,
              1 / c[0] + 1 / c[1] + 1 / cd], rtol=1e-15)
    # Eq. 14: B_3 = 1/E3, B_2 = ... + A_1/E3.
    law = constitutive_law(SerialModel(E=E, c=c, dashpot=cd, spring=Es))
    assert law.a[3] == pytest.approx(1 / Es, rel=1e-15)
    assert law.a[2] == pytest.approx(Bs1[2] + (r[0] + r[1]) / Es, rel=1e-15)
    # Eq. 17: B_3 = c3, B_2 = E1 + E2 + A_1 c3, B_1 = r2 E1 + r1 E2 + A_0 c3.
    law = constitutive_law(ParallelModel(E=E, c=c, dashpot=cd))
    np.testing.assert_allclose(
        law.b, [0.0, r[1] * E[0] + r[0] * E[1] + A[0] * cd, E.sum() + A[1] * cd, cd], rtol=1e-15)


def test_law_helpers_and_elements():
    law = constitutive_law(ParallelModel(E=(2e4,), c=(1e6,)))   # Maxwell: σ̇ + rσ = E ε̇
    assert law.a == pytest.approx((0.02, 1.0)) and law.b == pytest.approx((0.0, 2e4))
    law = constitutive_law(ParallelModel(E=(), c=(), dashpot=5e3, spring=1e4))  # Kelvin
    assert law.a == (1.0,) and law.b == (1e4, 5e3)
    s1 = constitutive_law(SerialModel(E=(1e3,), c=(1e5,), dashpot=1e7))
    n1 = s1.normalized()
    assert n1.a[-1] == 1.0
    s = np.array([0.5, 3 + 2j])
    np.testing.assert_allclose(n1.modulus(s), s1.modulus(s), rtol=1e-14)
    assert isinstance(n1, ConstitutiveLaw)


def test_dual_moduli_has_no_single_law():
    with pytest.raises(ModelError, match="dual-moduli"):
        constitutive_law(ParallelModel(E=(1e3,), c=(1e5,), alpha=(5e4,)))
    with pytest.raises(ModelError, match="ParallelModel or SerialModel"):
        constitutive_law("maxwell")
