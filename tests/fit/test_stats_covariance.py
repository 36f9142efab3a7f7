"""The covariance of a fit's log parameters (rheosim.fit.stats.covariance_log) against the
textbook formula s² (JᵀJ)⁻¹, and what it says of a direction the data do not determine: an
infinite variance for every parameter with a share in it (a pseudo-inverse gave such a
parameter zero variance: a real Exponent cryogel fit reported E2 = 1.0e-6 Pa on its search
bound with a standard error of 1.2e-19, beside a singular information matrix)."""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fit import stats


def _jacobian(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(200, 4)) * np.array([1.0, 1e3, 1e-3, 5.0])


def test_regular_jacobian_is_the_inverse_information() -> None:
    J = _jacobian()
    cost = 150.0
    expected = cost / (200 - 4) * np.linalg.inv(J.T @ J)
    np.testing.assert_allclose(stats.covariance_log(J, cost), expected, rtol=1e-10)


def test_a_zero_column_is_undetermined_and_the_others_unchanged() -> None:
    J = _jacobian()
    J[:, 2] = 0.0                     # a layer on its search bound: no effect on the force
    cov = stats.covariance_log(J, 150.0)
    assert cov[2, 2] == np.inf and np.all(cov[2, [0, 1, 3]] == 0.0)
    keep = [0, 1, 3]
    expected = 150.0 / (200 - 3) * np.linalg.inv(J[:, keep].T @ J[:, keep])
    # the dof count is the caller's p (4): compare up to that factor
    np.testing.assert_allclose(cov[np.ix_(keep, keep)] * (200 - 4) / (200 - 3), expected,
                               rtol=1e-10)


def test_two_parameters_only_their_sum_determined_are_both_undetermined() -> None:
    J = _jacobian()
    J[:, 3] = 2.0 * J[:, 1]           # the data see one combination of p1 and p3 only
    cov = stats.covariance_log(J, 150.0)
    se = np.sqrt(np.diag(cov))
    assert np.isinf(se[1]) and np.isinf(se[3])
    assert np.all(np.isfinite(se[[0, 2]]))


def test_linear_maps_of_an_undetermined_covariance() -> None:
    cov = np.diag([1.0, np.inf, 4.0])
    T = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    out = stats.linear_covariance(T, cov)
    assert out[0, 0] == 1.0 and out[2, 2] == 16.0 and out[1, 1] == np.inf
    assert not np.isnan(out).any()
    assert stats.linear_covariance(np.array([1.0, 0.0, 1.0]), cov)[0, 0] == pytest.approx(5.0)
    full = stats.covariance_from(np.array([[1.0, 0.5, 0.2], [0.5, 1.0, 0.1], [0.2, 0.1, 1.0]]),
                                 np.array([1.0, np.inf, 2.0]))
    assert full[1, 1] == np.inf and full[0, 2] == pytest.approx(0.4) and full[0, 1] == 0.0
