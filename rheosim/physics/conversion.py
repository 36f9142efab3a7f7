"""Serial ↔ parallel conversion with the same constitutive law (end of §II-B, computed here).

The paper states that every serial model has a parallel equivalent and vice versa but never
computes one. Both directions use the partial-fraction (interlacing) structure of the modulus,
never np.roots on the expanded polynomial (moduli over six decades give coefficients over 36
decades, and roots of such polynomials lose all accuracy).

Serial → parallel. Compliance J(s) = Σ_{i=0}^n w_i/(s + r_i) (+ 1/E_{n+1} for type 2), with
w_i = 1/c_i, r_i = E_i/c_i of the Kelvin elements and r_0 = 0, w_0 = 1/c_{n+1} of the series
dashpot (Eq. 4). Q = 1/J has poles at the zeros s = −ρ_k of J: exactly one in each interval
between consecutive r's (J(−x) rises from −∞ to +∞ there) and, for type 2, one more beyond the
largest r. The residues of Q/s = c_d + Σ_k E_k/(s + ρ_k) give
    E_k = 1/(ρ_k Σ_i w_i/(r_i − ρ_k)²) > 0,  c_k = E_k/ρ_k,
and c_d = lim Q/s = 1/Σ_i w_i for type 1 (no dashpot for type 2, where Q(∞) = E_{n+1}).

Parallel → serial. Q/s = c_d + Σ_k E_k/(s + ρ_k) has one zero s = −r_i between consecutive ρ's
and, when c_d > 0, one beyond the largest ρ. Its reciprocal s·J(s) = w_0 + Σ_i w_i s/(s + r_i)
(+ s/E_{n+1}) gives
    1/c_i = 1/(r_i Σ_k E_k/(ρ_k − r_i)²),  series dashpot c_{n+1} = 1/w_0 = c_d + Σ_k c_k
(Q/s at s = 0; this is the Σc of Eq. 27), and for type 2 (c_d = 0) E_{n+1} = Σ_k E_k (Q(∞)).

So serial type 1 with n Kelvin elements ↔ parallel type 1 with n Maxwell branches, and serial
type 2 with n Kelvin elements ↔ parallel type 2 with n + 1 branches.
"""

from __future__ import annotations

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics._interlace import interlaced_roots, repeated_pairs, residue_weights
from rheosim.physics.models import ParallelModel, SerialModel


def to_parallel(model: SerialModel) -> ParallelModel:
    """Parallel model with the same constitutive law as a serial model.

    Parameters
    ----------
    model : serial type 1 (n Kelvin + dashpot) or type 2 (n Kelvin + Maxwell). A
        ParallelModel is returned unchanged (so callers may pass either kind).

    Returns
    -------
    ParallelModel: type 1 with n branches, or type 2 with n + 1 branches, ordered by
    increasing relaxation rate E_k/c_k.

    Raises
    ------
    ModelError : not a serial model, or two Kelvin elements with the same retardation time
        (the equivalent would have fewer branches: merge them first).
    """
    if isinstance(model, ParallelModel):
        return model
    if not isinstance(model, SerialModel):
        raise ModelError(f"to_parallel expects a SerialModel, got {type(model).__name__}")
    r = model.retardation_rates
    for i, j in repeated_pairs(r):
        raise ModelError(
            f"Kelvin elements {i} and {j} have the same retardation time c/E = {1 / r[i]:.6g} s: "
            "their poles cancel and the parallel equivalent has one branch fewer. Merge them into "
            "one Kelvin element with 1/c = 1/c_i + 1/c_j and E = c·E_i/c_i"
        )
    order = np.argsort(r)
    p = np.concatenate(([0.0], r[order]))
    w = np.concatenate(([1.0 / model.dashpot], 1.0 / np.asarray(model.c)[order]))
    const = 0.0 if model.spring is None else 1.0 / model.spring
    rho = interlaced_roots(p, w, const)
    E = residue_weights(rho, p, w)
    c = E / rho
    c_d = 1.0 / np.sum(w) if model.spring is None else 0.0
    return ParallelModel(E=tuple(E), c=tuple(c), dashpot=c_d)


def to_serial(model: ParallelModel) -> SerialModel:
    """Serial model with the same constitutive law as a parallel model.

    Parameters
    ----------
    model : parallel type 1 (n Maxwell + dashpot) or type 2 (n Maxwell), linear, no spring.
        A SerialModel is returned unchanged.

    Returns
    -------
    SerialModel: type 1 with n Kelvin elements, or type 2 with n − 1 Kelvin elements and a
    Maxwell element, Kelvin elements ordered by increasing retardation rate.

    Raises
    ------
    ModelError : a parallel (equilibrium) spring — every serial model has a free dashpot, so it
        creeps without bound and keeps a residual strain, which a parallel spring forbids; a
        dual-moduli model (not time invariant, no single constitutive law); two branches with
        the same relaxation time (poles cancel: merge them first).
    """
    if isinstance(model, SerialModel):
        return model
    if not isinstance(model, ParallelModel):
        raise ModelError(f"to_serial expects a ParallelModel, got {type(model).__name__}")
    if model.is_dual_moduli:
        raise ModelError(
            "a dual-moduli model switches its viscosities at the end of holding, so it is not "
            "time invariant and has no single serial equivalent; convert model.loading() and "
            "model.unloading() separately"
        )
    if model.spring > 0.0:
        raise ModelError(
            f"a parallel spring (equilibrium modulus {model.spring:g} Pa) has no serial "
            "equivalent: every generalized serial model contains a free dashpot, so it creeps "
            "without bound under constant stress and keeps a residual strain, while a parallel "
            "spring makes the strain recover completely"
        )
    rho = model.relaxation_rates
    for i, j in repeated_pairs(rho):
        raise ModelError(
            f"Maxwell branches {i} and {j} have the same relaxation time c/E = "
            f"{1 / rho[i]:.6g} s: the equivalent serial model has one element fewer. Merge them "
            "into one branch with E = E_i + E_j and c = c_i + c_j"
        )
    if model.n == 0:
        return SerialModel(E=(), c=(), dashpot=model.dashpot)
    order = np.argsort(rho)
    p, w = rho[order], np.asarray(model.E)[order]
    r = interlaced_roots(p, w, model.dashpot)
    c = 1.0 / residue_weights(r, p, w)
    series_dashpot = model.dashpot + float(np.sum(model.c))
    spring = None if model.dashpot > 0.0 else float(np.sum(model.E))
    return SerialModel(E=tuple(r * c), c=tuple(c), dashpot=series_dashpot, spring=spring)
