"""Factorized symmetric positive definite systems, reused for many back-substitutions.

Two back ends:

* banded Cholesky after reverse Cuthill–McKee (LAPACK dpbtrf/dpbtrs called directly, no
  per-call checks). Measured on this 2-core machine it beats SuperLU at every benchmark size,
  in time and memory: 40×20 (1,618 dofs) 40 µs vs ~105 µs per solve; 160×80 (25,600 dofs)
  4.1 ms vs 6.0-7.2 ms, factor 33 MB vs 42 MB (SuperLU treats the SPD matrix as unsymmetric);
* SuperLU with the MMD_AT_PLUS_A ordering, used only when the band would exceed
  ``BANDED_MAX_ENTRIES`` (very wide meshes, e.g. a fine 3D one).
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dpbtrf, dpbtrs
from scipy.sparse.csgraph import reverse_cuthill_mckee

#: the banded back end is used while n·(bandwidth+1) stays below this many entries (400 MB).
BANDED_MAX_ENTRIES = 50_000_000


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
        else:
            self._lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A")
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


def solve_spd(A: sp.spmatrix, b: np.ndarray, backend: str = "auto") -> np.ndarray:
    """x = A⁻¹ b for one SPD system: RCM order, then the banded Cholesky (or SuperLU) above.

    For the quasi-static elastic solves (one per Poisson's ratio and mesh level). Measured on a
    51,682-dof crossed mesh: 0.7 s, against 14 s for SuperLU with MMD_AT_PLUS_A (its fill-in on
    these meshes is far larger than the RCM band).
    """
    A = sp.csr_matrix(A)
    perm = rcm_order(A)
    Ap = A[perm][:, perm].tocsr()
    x = SPDFactor(Ap, choose_backend(Ap, backend)).solve(np.array(b, dtype=float)[perm])
    out = np.empty_like(x)
    out[perm] = x
    return out


class PCGSolver:
    """Solve A x = b by conjugate gradients preconditioned with a factorized nearby matrix.

    Used for the few start steps of a phase, whose matrices M + β'k' M_γ differ from the
    factorized BDF2 matrix M + βk M_γ only by the weight of M_γ: the preconditioned spectrum
    lies between 1 and β'k'/(βk) (≤ 1.5 here), so CG reaches round-off in ~10-20 iterations
    without a second factorization (memory).

    Parameters
    ----------
    apply : x ↦ A x, shape (n,) → (n,); precond : factor of the nearby SPD matrix;
    rtol : relative residual at which to stop; maxiter : iteration limit.
    """

    def __init__(self, apply, precond: SPDFactor, rtol: float = 1e-14, maxiter: int = 200):
        self.apply, self.precond, self.rtol, self.maxiter = apply, precond, rtol, maxiter
        self.backend = f"pcg({precond.backend})"
        self.nbytes = 0

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.array(b, dtype=float)
        x = np.zeros_like(b)
        r = b.copy()
        nb = np.linalg.norm(b)
        if nb == 0.0:
            return x
        z = self.precond.solve(r.copy())
        p = z.copy()
        rz = float(r @ z)
        for _ in range(self.maxiter):
            Ap = self.apply(p)
            alpha = rz / float(p @ Ap)
            x += alpha * p
            r -= alpha * Ap
            if np.linalg.norm(r) <= self.rtol * nb:
                return x
            z = self.precond.solve(r.copy())
            rz_new = float(r @ z)
            p *= rz_new / rz
            p += z
            rz = rz_new
        raise np.linalg.LinAlgError(f"PCG did not converge in {self.maxiter} iterations")

    def solve_into(self, b: np.ndarray) -> None:
        b[:] = self.solve(b)


def _load_malloc_trim():
    """glibc's malloc_trim, or None (other C libraries, other systems)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


_MALLOC_TRIM = _load_malloc_trim()


def release_free_heap() -> None:
    """Return freed heap memory to the operating system (glibc malloc_trim; else a no-op).

    Why: assembling and factorizing a system frees several MB of scratch (the free-dof CSR
    matrix, its triangle in COO form, index arrays) that glibc keeps resident in its heap once
    its mmap threshold has grown. Measured on 160×80 (paper protocol): the simulation's peak
    RSS drops from 109 MiB to 100 MiB (outputs 53 MiB, factor 34 MiB). Costs ~1 ms a call,
    called once per factorization.
    """
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


_SETTERS = (
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
    ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
)


def _openblas_handles() -> list[tuple[object, object]]:
    """(set, get) thread-count functions of every OpenBLAS loaded in this process (Linux)."""
    if not sys.platform.startswith("linux"):
        return []
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if "openblas" in line.lower()}
    except OSError:
        return []
    out = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _SETTERS:
            setter, getter = getattr(lib, set_name, None), getattr(lib, get_name, None)
            if setter is not None and getter is not None:
                getter.restype = ctypes.c_int
                out.append((setter, getter))
                break
    return out


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run BLAS/LAPACK single-threaded inside the block, restoring the thread counts after.

    Why: each time step does one banded back-substitution of ~10⁵ flops plus short vector
    operations; OpenBLAS threads only add synchronisation there. Measured on the 2-core
    machine (40×20 mesh, 1,640 dofs): dpbtrs 40 µs single-threaded vs 65 µs threaded, dpbtrf
    0.5 ms vs 10-70 ms when other processes share the cores. No-op where OpenBLAS is not found.
    """
    handles = _openblas_handles()
    saved = [(setter, getter()) for setter, getter in handles]
    for setter, _ in saved:
        setter(1)
    try:
        yield
    finally:
        for setter, n in saved:
            setter(n)
