"""Factorized symmetric positive definite systems, reused for many back-substitutions.

Two back ends:

* banded Cholesky after reverse Cuthill–McKee (LAPACK dpbtrf/dpbtrs called directly, no
  per-call checks). Measured on this 2-core machine it beats SuperLU at every benchmark size,
  in time and memory: 40×20 (1,618 dofs) 40 µs vs ~105 µs per solve; 160×80 (25,600 dofs)
  4.1 ms vs 6.0-7.2 ms, factor 33 MB vs 42 MB (SuperLU treats the SPD matrix as unsymmetric);
* SuperLU with the COLAMD ordering, used when the band would exceed ``BANDED_MAX_ENTRIES``
  (very wide meshes), and for one-shot solves (``solve_spd``) past ``ONE_SHOT_BANDED_MAX``:
  on the 51,246-dof level of a 40 × 20 crossed mesh refined twice, COLAMD factors and solves
  in 1.5 s with a 107 MB factor where the band (615 wide) needs 252 MB and 2.0 s (both with
  another process on the cores); MMD_AT_PLUS_A took 4.8 s.

And for the finite-strain Newton matrices, which are not symmetric but nearly so (the viscous
flow's algorithmic tangent: max|J − Jᵀ| ~1e-8 to 1e-3 of max|J|), the banded Cholesky of their
symmetric part as approximate Newton factors (:func:`symmetric_part_factor`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial

import numpy as np
import scipy.sparse as sp
from scipy.linalg.lapack import dpbtrf, dpbtrs
from scipy.sparse.csgraph import reverse_cuthill_mckee

#: the banded back end is used while n·(bandwidth+1) stays below this many entries (400 MB).
BANDED_MAX_ENTRIES = 50_000_000
#: ``solve_spd`` (one factorization, one solve) takes SuperLU past this many band entries
#: (64 MB): there the band costs more memory and time than COLAMD's fill-in.
ONE_SHOT_BANDED_MAX = 8_000_000


def rcm_order(A: sp.csr_matrix) -> np.ndarray:
    """Reverse Cuthill–McKee permutation of a structurally symmetric matrix, shape (n,)."""
    return np.asarray(reverse_cuthill_mckee(A.tocsr(), symmetric_mode=True), dtype=np.int64)


def bandwidth(A: sp.spmatrix) -> int:
    """Half bandwidth max |i − j| over the non-zeros of A."""
    C = A.tocoo()
    return int(np.abs(C.row - C.col).max()) if C.nnz else 0


def choose_backend(A: sp.csr_matrix, backend: str = "auto") -> str:
    """"banded" or "superlu" for a matrix already in RCM order ("auto": by band size)."""
    if backend in ("banded", "superlu"):
        return backend
    if backend != "auto":
        raise ValueError(f"unknown linear solver {backend!r}; expected auto, banded or superlu")
    return "banded" if A.shape[0] * (bandwidth(A) + 1) <= BANDED_MAX_ENTRIES else "superlu"


class SPDFactor:
    """A factorized SPD matrix; ``solve(b)`` overwrites and returns b for the banded back end.

    Parameters
    ----------
    A : SPD matrix, shape (n, n), ideally already in RCM order (the band is what it is).
    backend : "banded" or "superlu".
    """

    def __init__(self, A: sp.csr_matrix, backend: str) -> None:
        self.backend = backend
        self.n = A.shape[0]
        if backend == "banded":
            U = sp.triu(A, format="coo")
            kd = int((U.col - U.row).max()) if U.nnz else 0
            ab = np.zeros((kd + 1, self.n), order="F")
            ab[kd + U.row - U.col, U.col] = U.data
            cb, info = dpbtrf(ab, lower=0, overwrite_ab=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"system matrix not positive definite (info={info})")
            self._cb = cb
            self.nbytes = cb.nbytes
        else:  # scipy.sparse.linalg imported here: ~0.1 s of every banded run's start
            import scipy.sparse.linalg as spla

            self._lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
            self.nbytes = int((self._lu.L.nnz + self._lu.U.nnz) * 12)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x = A⁻¹ b, shape (n,) (b may be overwritten)."""
        if self.backend == "banded":
            x, _ = dpbtrs(self._cb, b, lower=0, overwrite_b=1)
            return x
        return self._lu.solve(b)

    def solve_into(self, b: np.ndarray) -> None:
        """b ← A⁻¹ b in place (b a contiguous float64 vector, e.g. a row slice)."""
        x = self.solve(b)
        if x is not b and not np.may_share_memory(x, b):
            b[:] = x

    def in_place_kernel(self, b: np.ndarray) -> Callable[[], object] | None:
        """A no-argument callable doing b ← A⁻¹ b with the least call overhead, or None.

        Banded back end only: a partial of dpbtrs bound to this buffer (no Python frame per
        call), after one probe solve (b's current content is overwritten by its solution)
        confirms that LAPACK writes into b itself rather than into a copy.
        """
        if self.backend != "banded" or not (b.flags.c_contiguous and b.dtype == np.float64):
            return None
        kernel = partial(dpbtrs, self._cb, b, lower=0, overwrite_b=1)
        x, info = kernel()
        return kernel if (x is b or np.shares_memory(x, b)) and info == 0 else None


#: the largest max|J − Jᵀ| / max|diag J| for which the symmetric part stands in for J's LU
#: (the chord steps' factors already differ from J by CHORD_RATE; this is ~100 × less)
MAX_ASYMMETRY = 1e-2
_PLANS: dict = {}
#: plans kept, one per contact set: a 40 × 20 TPA meets 53 in 221 factorizations, a set coming
#: back after up to 45 others; bounded in memory too (~0.2 MB a plan there)
_PLANS_KEPT, _PLANS_BYTES = 64, 32_000_000


class SymmetricPartFactor:
    """Banded Cholesky of S = (J + Jᵀ)/2 in RCM order, ``solve(b)`` = S⁻¹ b, for a matrix J
    whose asymmetry is small (:func:`symmetric_part_factor`).

    S⁻¹ is an approximate inverse of J: S⁻¹J = I + S⁻¹(J − S), a relative error of the order of
    the asymmetry. A Newton iteration with it contracts by that factor each step (it converges
    to the same root: the tests are on the residual), and an iterative refinement against J
    (rheosim.fe.finite.sensitivity.refined_solve) gains that factor per step. Measured on
    the 3,139 free dofs of configs/tpa_large.yaml on 40 × 20 (2 branches, Mooney–Rivlin), one
    thread: factor 2.6 ms vs SuperLU's (MMD on J + Jᵀ) 4.7 ms, solve 0.14 ms vs 0.37 ms.
    """

    def __init__(self, perm: np.ndarray, cb: np.ndarray) -> None:
        self.perm, self._cb = perm, cb
        self.nbytes = cb.nbytes

    def solve(self, b: np.ndarray) -> np.ndarray:
        """S⁻¹ b, b of shape (n,) or (n, k)."""
        x, info = dpbtrs(self._cb, np.asarray(b, dtype=float)[self.perm], lower=0,
                         overwrite_b=1)
        out = np.empty_like(x)
        out[self.perm] = x
        return out


def _band_plan(J: sp.csc_matrix) -> tuple:
    """(RCM permutation, half bandwidth kd, each entry's slot in the (kd+1, n) upper band,
    each entry's sign in J − Jᵀ's band) for J's sparsity pattern, cached by the pattern (the
    Newton matrices of one contact set share it)."""
    key = (J.shape[0], J.nnz, hash(J.indptr.tobytes()), hash(J.indices.tobytes()))
    plan = _PLANS.get(key)
    if plan is None:
        n = J.shape[0]
        pattern = sp.csc_matrix((np.ones(J.nnz), J.indices, J.indptr), shape=J.shape)
        perm = rcm_order((pattern + pattern.T).tocsr())
        inverse = np.empty(n, dtype=np.int64)
        inverse[perm] = np.arange(n)
        row = inverse[J.indices]
        col = inverse[np.repeat(np.arange(n), np.diff(J.indptr))]
        lo, hi = np.minimum(row, col), np.maximum(row, col)
        kd = int((hi - lo).max(initial=0))
        slot = hi * (kd + 1) + (kd + lo - hi)   # ab[kd + i − j, j], i ≤ j, Fortran order
        if (kd + 1) * n < np.iinfo(np.int32).max:
            slot = slot.astype(np.int32)
        sign = np.sign(col - row).astype(np.int8)  # + above the diagonal, − below, 0 on it
        plan = (perm, kd, slot, sign)
        _PLANS[key] = plan
        while len(_PLANS) > _PLANS_KEPT or (len(_PLANS) > 1 and sum(
                sum(a.nbytes for a in p if isinstance(a, np.ndarray))
                for p in _PLANS.values()) > _PLANS_BYTES):
            del _PLANS[next(iter(_PLANS))]  # the oldest
    return plan


def symmetric_part_factor(J: sp.spmatrix, max_asymmetry: float = MAX_ASYMMETRY
                          ) -> SymmetricPartFactor | None:
    """The banded Cholesky of J's symmetric part (:class:`SymmetricPartFactor`), or None when
    J is too asymmetric for it (max|J − Jᵀ| > max_asymmetry · max|diag J|: friction rows),
    its band too wide (``BANDED_MAX_ENTRIES``), or the symmetric part is not positive definite
    (then an LU of J is needed)."""
    J = sp.csc_matrix(J)
    if not J.has_sorted_indices:
        J = J.sorted_indices()
    n = J.shape[0]
    perm, kd, slot, sign = _band_plan(J)
    size = (kd + 1) * n
    if size > BANDED_MAX_ENTRIES or n == 0:
        return None
    diag = np.abs(J.diagonal()).max(initial=0.0)
    skew = np.bincount(slot, weights=J.data * sign, minlength=size)
    if not np.abs(skew).max(initial=0.0) <= max_asymmetry * diag:
        return None
    band = np.bincount(slot, weights=J.data, minlength=size)
    ab = band.reshape(n, kd + 1).T   # Fortran-ordered (kd+1, n): J_ij + J_ji in each slot
    ab *= 0.5
    ab[kd] *= 2.0                    # the diagonal was counted once
    cb, info = dpbtrf(ab, lower=0, overwrite_ab=1)
    return SymmetricPartFactor(perm, cb) if info == 0 else None


def solve_spd(A: sp.spmatrix, b: np.ndarray, backend: str = "auto") -> np.ndarray:
    """x = A⁻¹ b for one SPD system: RCM order, then the banded Cholesky, or SuperLU (COLAMD)
    when the band would pass ``ONE_SHOT_BANDED_MAX`` entries (module docstring).

    For the quasi-static elastic solves (one per Poisson's ratio and mesh level).
    """
    A = sp.csr_matrix(A)
    perm = rcm_order(A)
    Ap = A[perm][:, perm].tocsr()
    if backend == "auto" and Ap.shape[0] * (bandwidth(Ap) + 1) > ONE_SHOT_BANDED_MAX:
        backend = "superlu"
    # single-threaded: with another process on the cores a threaded dpbtrf of this band took
    # 18.7 s instead of 0.66 s (oversubscription; see single_threaded_blas)
    with single_threaded_blas():
        x = SPDFactor(Ap, choose_backend(Ap, backend)).solve(np.array(b, dtype=float)[perm])
    out = np.empty_like(x)
    out[perm] = x
    return out


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run BLAS/LAPACK single-threaded inside the block (threadpoolctl), restoring it after.

    Why: each time step does one banded back-substitution of ~10⁵ flops plus short vector
    operations; OpenBLAS threads only add synchronisation there, and with other processes on
    the cores (``make -j2 demo``) they oversubscribe them. Measured on the 2-core machine (40×20
    mesh, 1,640 dofs): dpbtrs 40 µs single-threaded vs 65 µs threaded, dpbtrf 0.5 ms vs
    10-70 ms when other processes share the cores.
    """
    from threadpoolctl import threadpool_limits  # ~10 ms import, only where the engine runs

    with threadpool_limits(limits=1, user_api="blas"):
        yield
