"""Constitutive laws of the generalized models by the paper's closed forms (Eqs. 5-19).

Convention of :class:`ConstitutiveLaw`: Σ_k a_k dᵏσ/dtᵏ = Σ_k b_k dᵏε/dtᵏ, vectors ascending in
k, so that the modulus is Q(s) = b(s)/a(s).

* Parallel models (Eqs. 16, 18): a = A (A_n = 1), b = B^{p1} or B^{p2} (b_0 = 0).
* Serial models (Eqs. 12, 13) are written by the paper with strain on the left,
  Σ A_{i−1} dⁱε/dtⁱ = Σ B_j dʲσ/dtʲ, so here a = B^{s1} or B^{s2} and b = (0, A_0, ..., A_n).

A_k are the coefficients of Π(s + r_i) (Eq. 5), i.e. elementary symmetric polynomials of the
rates: A_{n−m} = e_m(r) = Σ_{i1<...<im} r_{i1}···r_{im}. The paper's Eq. 6 writes
A_{n−2} = Σ_i Σ_{j≠i} r_i r_j, which counts every pair twice (= 2 e_2); likewise B_{i,2} in Eq. 9.
We implement the true product expansion (Eq. 5 and Eq. 8 themselves), by the recursion
e_m ← e_m + r·e_{m−1}: only sums of products of positive numbers, hence every coefficient has a
relative rounding error of at most ~2n ε however widely the rates are spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from rheosim.errors import ModelError
from rheosim.physics.models import ParallelModel, SerialModel


def elementary_symmetric(r) -> np.ndarray:
    """e_0..e_n of the values r (e_0 = 1), shape (n+1,): product expansion of Π(1 + r_i x)."""
    e = np.zeros(len(r) + 1)
    e[0] = 1.0
    for k, ri in enumerate(np.asarray(r, dtype=float)):
        e[1:k + 2] = e[1:k + 2] + ri * e[0:k + 1]
    return e


def A_coefficients(r) -> np.ndarray:
    """A_0..A_n of Π_i (s + r_i) = Σ A_k s^k (Eqs. 5-6), ascending, shape (n+1,), A_n = 1.

    Parameters
    ----------
    r : rates r_i = E_i/c_i in 1/s, shape (n,).
    """
    return elementary_symmetric(r)[::-1].copy()


def B_ik_coefficients(r) -> np.ndarray:
    """B_{i,k} of Π_{j≠i}(s + r_j) = Σ_k B_{i,k} s^{n−1−k} (Eqs. 8-9), shape (n, n).

    Row i holds B_{i,0} = 1, B_{i,1} = Σ_{j≠i} r_j, ..., B_{i,n−1} = Π_{j≠i} r_j.
    """
    r = np.asarray(r, dtype=float)
    return np.array([elementary_symmetric(np.delete(r, i)) for i in range(len(r))]).reshape(
        len(r), len(r))


def Bs1_coefficients(E, c, dashpot: float) -> np.ndarray:
    """B^{s1}_0..B^{s1}_n of serial type 1 (Eq. 11), ascending, units 1/(Pa·s^{1−j}), (n+1,).

    B^{s1}_j = Σ_i B_{i,n−j}/c_i + A_j/c_{n+1} (the first sum absent for j = 0).

    Parameters
    ----------
    E, c : Kelvin moduli, Pa and Pa·s, shape (n,); dashpot : c_{n+1} in Pa·s.
    """
    E, c = np.asarray(E, float), np.asarray(c, float)
    n = len(E)
    A = A_coefficients(E / c)
    B = np.zeros(n + 1)
    if n:
        Bik = B_ik_coefficients(E / c)                      # Bik[i, k] multiplies s^{n-1-k}
        # Σ_i Π_{j≠i}(s + r_j)/c_i times s: coefficient of s^j is Σ_i B_{i, n-j}/c_i, j = 1..n.
        B[1:] = (Bik / c[:, None]).sum(axis=0)[::-1]
    return B + A / dashpot


def Bs2_coefficients(E, c, dashpot: float, spring: float) -> np.ndarray:
    """B^{s2}_0..B^{s2}_{n+1} of serial type 2 (Eq. 14), ascending, shape (n+2,).

    B^{s2}_j = B^{s1}_j + A_{j−1}/E_{n+1} (B^{s1}_{n+1} = 0, A_{−1} = 0); B^{s2}_{n+1} = 1/E_{n+1}.
    """
    E, c = np.asarray(E, float), np.asarray(c, float)
    out = np.concatenate((Bs1_coefficients(E, c, dashpot), [0.0]))
    out[1:] += A_coefficients(E / c) / spring
    return out


def Bp2_coefficients(E, c) -> np.ndarray:
    """B^{p2}_0..B^{p2}_n of parallel type 2 (Eq. 19), ascending, B^{p2}_0 = 0, shape (n+1,).

    B^{p2}_j = Σ_i B_{i,n−j} E_i, j = 1..n (units Pa·s^{j−n}).
    """
    E, c = np.asarray(E, float), np.asarray(c, float)
    n = len(E)
    B = np.zeros(n + 1)
    if n:
        B[1:] = (B_ik_coefficients(E / c) * E[:, None]).sum(axis=0)[::-1]
    return B


def Bp1_coefficients(E, c, dashpot: float) -> np.ndarray:
    """B^{p1}_0..B^{p1}_{n+1} of parallel type 1 (Eq. 17), ascending, B^{p1}_0 = 0, (n+2,).

    B^{p1}_j = Σ_i B_{i,n−j} E_i + A_{j−1} c_{n+1}; B^{p1}_{n+1} = c_{n+1}.
    """
    E, c = np.asarray(E, float), np.asarray(c, float)
    out = np.concatenate((Bp2_coefficients(E, c), [0.0]))
    out[1:] += A_coefficients(E / c) * dashpot
    return out


@dataclass(frozen=True)
class ConstitutiveLaw:
    """Σ_k a_k dᵏσ/dtᵏ = Σ_k b_k dᵏε/dtᵏ (ascending k).

    Parameters
    ----------
    a : stress coefficients, a[k] multiplies dᵏσ/dtᵏ.
    b : strain coefficients, b[k] multiplies dᵏε/dtᵏ.
    """

    a: tuple[float, ...]
    b: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", tuple(float(v) for v in self.a))
        object.__setattr__(self, "b", tuple(float(v) for v in self.b))

    def modulus(self, s):
        """Q(s) = b(s)/a(s) in Pa, s in 1/s (real or complex, any shape)."""
        return P.polyval(s, self.b) / P.polyval(s, self.a)

    def normalized(self) -> ConstitutiveLaw:
        """The same law with the highest stress-derivative coefficient equal to 1."""
        lead = self.a[-1]
        return ConstitutiveLaw(np.asarray(self.a) / lead, np.asarray(self.b) / lead)


def constitutive_law(model: ParallelModel | SerialModel) -> ConstitutiveLaw:
    """The constitutive law of a serial or parallel model by the closed forms (Eqs. 11-19).

    A parallel equilibrium spring E_s (beyond the paper) adds E_s·A_k to b_k.

    Raises
    ------
    ModelError : a dual-moduli model (it switches viscosities, so no single law); another type.
    """
    if isinstance(model, SerialModel):
        r = model.retardation_rates
        strain = np.concatenate(([0.0], A_coefficients(r)))
        if model.spring is None:
            return ConstitutiveLaw(Bs1_coefficients(model.E, model.c, model.dashpot), strain)
        return ConstitutiveLaw(Bs2_coefficients(model.E, model.c, model.dashpot, model.spring),
                               strain)
    if not isinstance(model, ParallelModel):
        raise ModelError(f"expected a ParallelModel or SerialModel, got {type(model).__name__}")
    if model.is_dual_moduli:
        raise ModelError("a dual-moduli model switches viscosities at the end of holding and has "
                         "no single constitutive law; use model.loading() or model.unloading()")
    A = A_coefficients(model.relaxation_rates)
    if model.dashpot > 0.0:
        b = Bp1_coefficients(model.E, model.c, model.dashpot)
    else:
        b = Bp2_coefficients(model.E, model.c)
    if model.spring > 0.0:
        b = b.copy()
        b[: model.n + 1] += model.spring * A
    return ConstitutiveLaw(A, b)
