"""Basic elements (Eq. 1), their transfer functions, and the generalized-model builders."""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.physics.elements import (
    TransferFunction,
    dashpot,
    dashpot_transfer,
    in_parallel,
    in_series,
    kelvin,
    kelvin_transfer,
    maxwell,
    maxwell_transfer,
    parallel_type1,
    parallel_type2,
    serial_type1,
    serial_type2,
    spring,
    spring_transfer,
    transfer_function,
)
from rheosim.physics.models import ParallelModel, SerialModel

S = np.array([1e-3, 0.7, 3.0 + 4.0j, 250.0, 1e4j])  # test frequencies, 1/s
E, C = 3.7e4, 1.2e6


def test_basic_element_moduli_are_eq1():
    # Laplace transforms of Eq. 1: σ = Eε, σ = c s ε, (s + E/c)σ = E s ε, σ = (E + c s)ε.
    np.testing.assert_allclose(spring_transfer(E)(S), E + 0 * S, rtol=1e-15)
    np.testing.assert_allclose(dashpot_transfer(C)(S), C * S, rtol=1e-15)
    np.testing.assert_allclose(maxwell_transfer(E, C)(S), E * S / (S + E / C), rtol=1e-14)
    np.testing.assert_allclose(kelvin_transfer(E, C)(S), E + C * S, rtol=1e-15)


def test_elements_as_parallel_models():
    assert spring(E) == ParallelModel(E=(), c=(), spring=E)
    assert dashpot(C) == ParallelModel(E=(), c=(), dashpot=C)
    assert maxwell(E, C) == ParallelModel(E=(E,), c=(C,))
    assert kelvin(E, C) == ParallelModel(E=(), c=(), dashpot=C, spring=E)
    pairs = ((spring(E), spring_transfer(E)), (dashpot(C), dashpot_transfer(C)),
             (maxwell(E, C), maxwell_transfer(E, C)), (kelvin(E, C), kelvin_transfer(E, C)))
    for model, tf in pairs:
        np.testing.assert_allclose(transfer_function(model)(S), tf(S), rtol=1e-14)


def test_series_and_parallel_arithmetic():
    a, b = maxwell_transfer(E, C), kelvin_transfer(2 * E, 0.3 * C)
    np.testing.assert_allclose(a.parallel(b)(S), a(S) + b(S), rtol=1e-13)
    np.testing.assert_allclose(a.series(b)(S), 1 / (1 / a(S) + 1 / b(S)), rtol=1e-13)
    assert isinstance(a.series(b), TransferFunction)


def test_serial_transfer_function_is_eq4():
    # Eq. 4: ε = [Σ 1/(c_i (s + r_i)) + 1/(c_{n+1} s)] σ.
    Ek, ck, cd = np.array([1e3, 4e5, 2e7]), np.array([5e6, 2e5, 3e3]), 8e6
    J = np.sum(1 / (ck * (S[:, None] + Ek / ck)), axis=1) + 1 / (cd * S)
    np.testing.assert_allclose(transfer_function(serial_type1(Ek, ck, cd))(S), 1 / J, rtol=1e-12)
    Q2 = transfer_function(serial_type2(Ek, ck, cd, 5e5))(S)
    np.testing.assert_allclose(Q2, 1 / (J + 1 / 5e5), rtol=1e-12)


def test_builders():
    s1 = serial_type1([1e3, 2e3], [1e5, 3e5], 1e7)
    assert isinstance(s1, SerialModel) and s1.type == 1 and s1.n == 2
    s2 = serial_type2([1e3], [1e5], 1e7, 4e4)
    assert s2.type == 2 and s2.spring == 4e4
    p1 = parallel_type1([1e3, 2e3, 3e3], [1e5, 3e5, 1e6], 2e4)
    assert p1.n == 3 and p1.dashpot == 2e4
    p2 = parallel_type2([1e3], [1e5])
    assert p2.n == 1 and p2.dashpot == 0.0
    # The same models from their elements.
    assert in_parallel(maxwell(1e3, 1e5), maxwell(2e3, 3e5), maxwell(3e3, 1e6), dashpot(2e4)) == p1
    assert in_series(kelvin(1e3, 1e5), kelvin(2e3, 3e5), dashpot(1e7)) == s1
    assert in_series(kelvin(1e3, 1e5), maxwell(4e4, 1e7)) == s2
    assert in_series([kelvin(1e3, 1e5)], spring(4e4), dashpot(1e7)) == s2


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: serial_type1([], [], 1e7), "n >= 1"),
        (lambda: parallel_type2([1e3, 2e3], [1e5]), "same length"),
        (lambda: parallel_type1([1e3], [1e5], 0.0), "dashpot"),
        (lambda: parallel_type2([-1e3], [1e5]), r"E\[0\]"),
        (lambda: maxwell(1e3, np.nan), "c must be"),
        (lambda: in_series(kelvin(1e3, 1e5), spring(1e4)), "free dashpot"),
        (lambda: in_series(parallel_type2([1, 2], [3, 4]), dashpot(1.0)), "basic elements"),
        (lambda: in_parallel(), "at least one"),
        (lambda: transfer_function(ParallelModel(E=(1.0,), c=(2.0,), alpha=(1.0,))), "dual"),
    ],
)
def test_builder_errors(build, match):
    with pytest.raises(ModelError, match=match):
        build()
