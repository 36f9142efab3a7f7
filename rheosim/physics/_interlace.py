"""Zeros of interlacing rational functions (shared by conversion and stress-free recovery).

Every serial↔parallel conversion and every stress-free recovery of a spring–dashpot network
reduces to the zeros of

    φ(x) = C + Σ_k w_k / (p_k − x),   p_k ≥ 0 distinct and sorted, w_k > 0, C ≥ 0,

(a compliance or a modulus over s evaluated at s = −x). φ increases strictly between
consecutive poles from −∞ to +∞, so it has exactly one zero in each interval (p_{k−1}, p_k), and
one more in (p_last, p_last + Σw/C] when C > 0 (there φ rises from −∞ to C, and at
x = p_last + Σw/C already Σ_k w_k/(x − p_k) ≤ Σw/(x − p_last) = C; the search bracket ends at
p_last + 2Σw/C, where φ >= C/2 > 0 strictly, so rounding cannot hide the sign change).

The zeros are found by a bracketed root finder (Brent) on φ multiplied by the bracket's
distances to its poles, h(x) = φ(x)(x − lo)(hi − x), which is finite at the bracket ends, so
the bracket is exactly the open interval and no root can be missed however close it lies to a
pole. Brent's relative tolerance is 4ε, so the zeros keep full relative accuracy even when the
poles span many decades (expanding the polynomial and calling np.roots would not: moduli over
six decades give coefficients over 36).
"""

from __future__ import annotations

import numpy as np


def _brentq(*args, **kwargs):
    """scipy.optimize.brentq, imported when a conversion needs it (~0.1 s of import that every
    command would otherwise pay through ``rheosim.physics``)."""
    from scipy.optimize import brentq

    return brentq(*args, **kwargs)

_RTOL = 4.0 * np.finfo(float).eps
# Relative separation under which two poles are treated as one (pole-zero cancellation).
REPEAT_RTOL = 1e-12


def repeated_pairs(p: np.ndarray) -> list[tuple[int, int]]:
    """Index pairs (into the sorting order's original indices) of poles closer than REPEAT_RTOL.

    Parameters
    ----------
    p : poles, shape (m,), any order.

    Returns
    -------
    list of (i, j) original indices with |p_i − p_j| <= REPEAT_RTOL·max(|p_i|, |p_j|).
    """
    order = np.argsort(p, kind="stable")
    ps = np.asarray(p)[order]
    out = []
    for k in range(1, len(ps)):
        if ps[k] - ps[k - 1] <= REPEAT_RTOL * max(abs(ps[k]), abs(ps[k - 1])):
            out.append((int(order[k - 1]), int(order[k])))
    return out


def interlaced_roots(p: np.ndarray, w: np.ndarray, constant: float = 0.0) -> np.ndarray:
    """All real zeros of φ(x) = constant + Σ_k w_k/(p_k − x), ascending.

    Parameters
    ----------
    p : poles, strictly increasing, p[0] >= 0, shape (m,).
    w : positive weights, shape (m,).
    constant : C >= 0.

    Returns
    -------
    zeros, shape (m − 1,) if constant == 0 else (m,); zero k lies in (p[k], p[k+1]) (the last,
    when constant > 0, beyond p[-1]).
    """
    p = np.asarray(p, dtype=float)
    w = np.asarray(w, dtype=float)
    m = len(p)
    roots = []
    for k in range(m - 1):
        lo, hi = p[k], p[k + 1]
        others = np.ones(m, dtype=bool)
        others[[k, k + 1]] = False
        po, wo, wlo, whi = p[others], w[others], w[k], w[k + 1]

        def h(x, lo=lo, hi=hi, po=po, wo=wo, wlo=wlo, whi=whi):
            return (-wlo * (hi - x) + whi * (x - lo)
                    + (x - lo) * (hi - x) * (constant + np.sum(wo / (po - x))))

        roots.append(_brentq(h, lo, hi, xtol=1e-300, rtol=_RTOL, maxiter=500))
    if constant > 0.0 and m > 0:
        lo = p[-1]
        hi = lo + 2.0 * np.sum(w) / constant   # φ(hi) >= C/2 > 0 (module docstring)
        po, wo, wlo = p[:-1], w[:-1], w[-1]

        def h_last(x):
            return -wlo + (x - lo) * (constant + np.sum(wo / (po - x)))

        roots.append(_brentq(h_last, lo, hi, xtol=1e-300, rtol=_RTOL, maxiter=500))
    return np.asarray(roots, dtype=float)


def residue_weights(x: np.ndarray, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """1 / (x_k Σ_i w_i/(p_i − x_k)²) for each zero x_k: the weights of the reciprocal function.

    With s = −x, the reciprocal of the partial-fraction function has simple poles at the zeros
    x_k, with residues fixed by φ'(x_k) = Σ_i w_i/(p_i − x_k)² (see conversion.py for the two
    uses). All terms are positive, so the result is positive and accurate to rounding.

    Parameters
    ----------
    x : zeros of φ, shape (q,).
    p, w : poles and weights of φ, shape (m,).

    Returns
    -------
    weights, shape (q,).
    """
    x = np.asarray(x, dtype=float)[:, None]
    return 1.0 / (x[:, 0] * np.sum(np.asarray(w) / (np.asarray(p) - x) ** 2, axis=1))
