"""The banded Cholesky of a nearly symmetric matrix's symmetric part as approximate factors.

An FE-like matrix (the 5-point Laplacian of a 30 × 20 grid plus a mass term, SPD) with a
skew part of relative size ε added: S⁻¹ is an approximate inverse of J with ‖I − S⁻¹J‖ of
the order of ε, so the plain solve is within ~ε of J⁻¹b and each refinement step against J
gains that factor again (the contraction rheosim.fe.finite.sensitivity.refined_solve and the
chord-step Newton rely on); beyond MAX_ASYMMETRY, or for an indefinite symmetric part, there
are no such factors (None: the caller takes J's LU).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from rheosim.fe.linsys import MAX_ASYMMETRY, single_threaded_blas, symmetric_part_factor


@pytest.fixture(autouse=True)
def _one_blas_thread():
    """As the engine runs them (rheosim.fe.finite.solver): a threaded dpbtrf with other
    processes on the cores took 6.8 s here instead of 25 ms."""
    with single_threaded_blas():
        yield


def _laplacian(nx: int = 30, ny: int = 20, shift: float = 0.1) -> sp.csc_matrix:
    lap = lambda n: sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])  # noqa: E731
    eye = lambda n: sp.identity(n)  # noqa: E731
    A = sp.kron(lap(nx), eye(ny)) + sp.kron(eye(nx), lap(ny)) + shift * sp.identity(nx * ny)
    # a random permutation: the factor finds its own (RCM) order
    p = np.random.default_rng(1).permutation(nx * ny)
    return sp.csc_matrix(A)[p][:, p]


def _with_skew(A: sp.csc_matrix, eps: float) -> sp.csc_matrix:
    """A + a skew-symmetric part on A's pattern of max size eps·max|diag A|."""
    rng = np.random.default_rng(2)
    B = A.copy().tocoo()
    B.data = rng.uniform(-1.0, 1.0, B.nnz)
    K = sp.csc_matrix(B - B.T)
    K = K * (eps * np.abs(A.diagonal()).max() / np.abs(K).max())
    return sp.csc_matrix(A + K)


@pytest.mark.parametrize("eps", [1e-6, 1e-4, 3e-3])
def test_solve_and_refinement_contract_by_the_asymmetry(eps):
    J = _with_skew(_laplacian(), eps)
    rng = np.random.default_rng(3)
    b = rng.standard_normal((J.shape[0], 3))
    exact = np.column_stack([spsolve(J, b[:, k]) for k in range(3)])
    factors = symmetric_part_factor(J)
    assert factors is not None
    x = factors.solve(b)
    errors = []
    for _ in range(3):
        errors.append(np.abs(x - exact).max() / np.abs(exact).max())
        x = x + factors.solve(b - J @ x)
    # error and contraction per step at most 10 ε (‖S⁻¹K‖ can exceed ε by the condition
    # number; measured: first error 1.5 ε, then 7e-6 / 7e-4 / 0.02 per step for these ε)
    rate = 10 * eps
    assert errors[0] < rate
    for before, after in zip(errors[:-1], errors[1:], strict=True):
        assert after < max(rate * before, 1e-13)
    # one right-hand side as a vector gives the same
    np.testing.assert_allclose(factors.solve(b[:, 0]), factors.solve(b)[:, 0], rtol=0, atol=1e-14)


def test_no_factors_for_a_skew_or_indefinite_matrix():
    A = _laplacian()
    assert symmetric_part_factor(_with_skew(A, 10 * MAX_ASYMMETRY)) is None
    assert symmetric_part_factor(_with_skew(A, 0.5 * MAX_ASYMMETRY)) is not None
    assert symmetric_part_factor(_laplacian(shift=-0.05)) is None   # an eigenvalue < 0
    # a symmetric matrix: its own Cholesky, the exact solve
    b = np.arange(A.shape[0], dtype=float)
    np.testing.assert_allclose(symmetric_part_factor(A).solve(b), spsolve(A, b), rtol=1e-10)


def test_patterns_get_their_own_orders():
    """Two patterns (two contact sets) in turn: each solve is its own matrix's."""
    A, B = _laplacian(30, 20), _laplacian(20, 30)
    Bp = sp.csc_matrix(B[::-1][:, ::-1])
    b = np.ones(A.shape[0])
    for M in (A, Bp, A, Bp):
        np.testing.assert_allclose(symmetric_part_factor(M).solve(b), spsolve(M, b),
                                   rtol=1e-10)
