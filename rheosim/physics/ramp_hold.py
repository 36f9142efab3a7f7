"""Ramp–hold–release of a parallel model: closed-form stress, residual strain and recovery (§III).

Protocol: constant strain rate p (1/s) for 0 <= t <= t_p (push), constant strain p·t_p for
t_p <= t <= T = t_p + t_h (hold), then release: σ = 0 for t > T (quasi-static recovery).

Dual-moduli models (Eqs. 35-36) use viscosities c_i⁺ = c_i + α_i up to T and c_i⁻ = c_i − α_i
after it; a serial model enters through its parallel equivalent (conversion.to_parallel).

Residual strain, derivation (generalizes Eqs. 22-27). After release
    0 = σ = Σ_i σ_i + c_d⁻ ε̇,   σ_i = c_i⁻ ε̇_i^vis   (a Maxwell dashpot carries its branch stress),
so Σ_i c_i⁻ ε_i^vis + c_d⁻ ε is constant for t > T. (Viscous strains and, when c_d > 0, the total
strain cannot jump at release, so the constant is set by their values at T.) As t → ∞ every
spring relaxes, so ε_i^vis(∞) = ε(∞) for all i, and
    ε(∞) = [Σ_i c_i⁻ ε_i^vis(T) + c_d⁻ ε(T)] / (Σ_i c_i⁻ + c_d⁻),
    ε_i^vis(T) = (1/c_i⁺) ∫_0^T σ_i dt   (Eq. 26 with the loading viscosity),  ε(T) = p t_p.
For α = 0 this is Eq. 25 and, since c_i ε_i^vis(T) = ∫σ_i dt and c_d ε(T) = ∫σ_d dt, Eq. 27:
ε(∞) = ∫_0^T σ dt / Σc. A parallel equilibrium spring E_s > 0 forces ε(∞) = 0 (full recovery).

Recovery curve. For t > T the states z = (ε_1^vis..ε_n^vis[, ε]) obey C ż = −K z with
C = diag(c⁻[, c_d⁻]) and K the (symmetric, PSD) stiffness of the spring energy (ε eliminated
through Σσ = 0 when c_d = 0). Its modes e^{−λt} are the zeros λ of
    c_d⁻ + Σ_i E_i/(ρ_i − λ) − E_s/λ,   ρ_i = E_i/c_i⁻,
i.e. the retardation rates of the serial equivalent of the unloading model (interlacing with the
ρ_i), plus λ = 0 (mode z = 1, the residual) when E_s = 0. The mode vectors are
z_i = ρ_i/(ρ_i − λ), ε = 1; they are C-orthogonal, so the initial state splits exactly into
modes and ε(T + τ) = Σ_k a_k e^{−λ_k τ}. Zeros come from a bracketed root finder (relative
accuracy over any spread of rates), not from a matrix eigen-solver (absolute accuracy only).
"""

from __future__ import annotations

import numpy as np

from rheosim.errors import ModelError, ProtocolError
from rheosim.physics._interlace import REPEAT_RTOL, interlaced_roots
from rheosim.physics.models import ParallelModel, SerialModel


def _parallel(model: ParallelModel | SerialModel) -> ParallelModel:
    if isinstance(model, SerialModel):
        from rheosim.physics.conversion import to_parallel  # conversion imports nothing of ours

        return to_parallel(model)
    if not isinstance(model, ParallelModel):
        raise ModelError(f"expected a ParallelModel or SerialModel, got {type(model).__name__}")
    return model


def _check(strain_rate: float, push_time: float, hold_time: float | None = None) -> None:
    if not np.isfinite(strain_rate):
        raise ProtocolError(f"strain_rate must be a finite number in 1/s, got {strain_rate!r}")
    if not np.isfinite(push_time) or push_time <= 0.0:
        raise ProtocolError(f"push_time must be a positive duration in s, got {push_time!r}")
    if hold_time is not None and (not np.isfinite(hold_time) or hold_time < 0.0):
        raise ProtocolError(f"hold_time must be a duration >= 0 in s, got {hold_time!r}")


def _phi(x: np.ndarray) -> np.ndarray:
    """x − (1 − e^{−x}) for x >= 0 without cancellation (series below 0.5, |error| < 1e-16·x²)."""
    x = np.asarray(x, dtype=float)
    out = x + np.expm1(-x)
    small = x < 0.5
    if np.any(small):
        xs = x[small]
        # Σ_{k>=2} (−x)^k/k! = (x²/2)(1 − x/3(1 − x/4(1 − ...))), nested to k = 20
        # (the next term is 0.5^19·2/21! ~ 2e-26 relative to x²/2).
        acc = np.ones_like(xs)
        for k in range(20, 2, -1):
            acc = 1.0 - xs / k * acc
        out[small] = 0.5 * xs**2 * acc
    return out


def ramp_hold_stress(model: ParallelModel | SerialModel, t, strain_rate: float,
                     push_time: float) -> np.ndarray:
    """Stress of a ramp–hold strain history, Eqs. 20, 21 and 28.

    σ(t) = Σ c_i p (1 − e^{−r_i t}) + c_d p + E_s p t                      (0 <= t <= t_p)
    σ(t) = Σ c_i p (1 − e^{−r_i t_p}) e^{−r_i (t − t_p)} + E_s p t_p       (t > t_p)

    The parallel dashpot term c_d p holds on the closed push interval (left limit at t_p, the
    convention of stress_response). The hold formula applies to every t > t_p: the caller cuts
    at t_p + t_h (after release σ = 0). Dual-moduli models use the loading viscosities c + α.
    This is the one closed form of the ramp-hold force: the FE plate force and the fits'
    surrogate are g times it (Eqs. 31-32; the surrogate takes F(0) = 0, the plate at rest).

    Parameters
    ----------
    model : parallel or serial model (serial through its parallel equivalent).
    t : times in s, any shape, all >= 0.
    strain_rate : p in 1/s.
    push_time : t_p in s.

    Returns
    -------
    stress in Pa, shape of t.
    """
    _check(strain_rate, push_time)
    m = _parallel(model).loading()
    t = np.asarray(t, dtype=float)
    if np.any(~np.isfinite(t)) or np.any(t < 0.0):
        raise ProtocolError("times must be finite and >= 0 s (t = 0 is the start of pushing)")
    c, r = np.asarray(m.c), np.asarray(m.relaxation_rates)
    tt = t[..., None]
    push = t <= push_time
    up = -np.expm1(-r * np.minimum(tt, push_time))            # 1 − e^{−r min(t, t_p)}
    decay = np.exp(-r * np.maximum(tt - push_time, 0.0))
    sigma = strain_rate * np.sum(c * up * decay, axis=-1)
    sigma = sigma + np.where(push, m.dashpot * strain_rate, 0.0)
    return sigma + m.spring * strain_rate * np.minimum(t, push_time)


def branch_stress_integrals(model: ParallelModel | SerialModel, strain_rate: float,
                            push_time: float, hold_time: float) -> tuple[np.ndarray, float, float]:
    """∫_0^T σ_i dt of every part over push + hold, closed form (loading viscosities).

    Branch i: (c_i p / r_i)[φ(r_i t_p) + (1 − e^{−r_i t_p})(1 − e^{−r_i t_h})] with
    φ(x) = x − 1 + e^{−x};
    dashpot: c_d p t_p; spring: E_s p (t_p²/2 + t_p t_h). Units Pa·s.

    Returns
    -------
    (branches shape (n,), dashpot, spring)
    """
    _check(strain_rate, push_time, hold_time)
    m = _parallel(model).loading()
    c, r = np.asarray(m.c), np.asarray(m.relaxation_rates)
    xp, xh = r * push_time, r * hold_time
    branches = c * strain_rate / r * (_phi(xp) + np.expm1(-xp) * np.expm1(-xh))
    d = m.dashpot * strain_rate * push_time
    s = m.spring * strain_rate * (0.5 * push_time**2 + push_time * hold_time)
    return branches, float(d), float(s)


def ramp_hold_stress_integral(model: ParallelModel | SerialModel, strain_rate: float,
                              push_time: float, hold_time: float) -> float:
    """∫_0^{t_p+t_h} σ dt in Pa·s, closed form (the numerator of Eq. 27 / Eq. 34)."""
    b, d, s = branch_stress_integrals(model, strain_rate, push_time, hold_time)
    return float(np.sum(b) + d + s)


def hold_end_viscous_strains(model: ParallelModel | SerialModel, strain_rate: float,
                             push_time: float, hold_time: float) -> np.ndarray:
    """ε_i^vis(T) = (1/c_i⁺) ∫_0^T σ_i dt (Eq. 26), dimensionless, shape (n,).

    = (p/r_i)[φ(r_i t_p) + (1 − e^{−r_i t_p})(1 − e^{−r_i t_h})], all terms positive.
    """
    _check(strain_rate, push_time, hold_time)
    m = _parallel(model).loading()
    r = np.asarray(m.relaxation_rates)
    xp, xh = r * push_time, r * hold_time
    return strain_rate / r * (_phi(xp) + np.expm1(-xp) * np.expm1(-xh))


def residual_strain(model: ParallelModel | SerialModel, strain_rate: float, push_time: float,
                    hold_time: float) -> float:
    """Residual strain ε(∞) after release, Eq. 27 and its dual-moduli form (module docstring).

    ε(∞) = [Σ c_i⁻ ε_i^vis(T) + c_d⁻ p t_p] / (Σ c_i⁻ + c_d⁻), = ∫σ dt / Σc for α = 0;
    0 with a parallel spring.

    Parameters
    ----------
    model : parallel or serial model, possibly dual-moduli.
    strain_rate : p in 1/s; push_time : t_p in s; hold_time : t_h in s.

    Returns
    -------
    ε(∞), dimensionless.
    """
    pm = _parallel(model)
    x = hold_end_viscous_strains(pm, strain_rate, push_time, hold_time)
    if pm.spring > 0.0:
        return 0.0
    un = pm.unloading()
    cm = np.asarray(un.c)
    return float((np.sum(cm * x) + un.dashpot * strain_rate * push_time)
                 / (np.sum(cm) + un.dashpot))


def _merge_equal_rates(E, c, x):
    """Merge branches with equal unloading rates (exact for ε(t): see recovery_strain)."""
    order = np.argsort(E / c)
    E, c, x = E[order], c[order], x[order]
    rho = E / c
    groups = [[0]] if len(E) else []
    for k in range(1, len(E)):
        if rho[k] - rho[groups[-1][0]] <= REPEAT_RTOL * rho[k]:
            groups[-1].append(k)
        else:
            groups.append([k])
    Em = np.array([E[g].sum() for g in groups])
    cm = np.array([c[g].sum() for g in groups])
    xm = np.array([np.dot(c[g], x[g]) / c[g].sum() for g in groups])
    return Em, cm, xm


def recovery_modes(model: ParallelModel | SerialModel, strain_rate: float, push_time: float,
                   hold_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Modal form of the stress-free recovery: ε(T + τ) = Σ_k a_k e^{−λ_k τ}.

    Returns
    -------
    (rates λ_k in 1/s ascending — λ_0 = 0 is the residual mode when there is no parallel
    spring —, amplitudes a_k dimensionless), both shape (m,).
    """
    pm = _parallel(model)
    x0 = hold_end_viscous_strains(pm, strain_rate, push_time, hold_time)
    un = pm.unloading()
    # Branches with one unloading rate ρ act on ε only through c-weighted means of their
    # viscous strains (Σ E_j(ε − x_j) = ρ[(Σc_j)ε − Σ c_j x_j]), so merging them is exact.
    E, c, x = _merge_equal_rates(np.asarray(un.E), np.asarray(un.c), x0)
    rho = E / c
    cd, Es, eps_T = un.dashpot, un.spring, strain_rate * push_time
    if len(rho) == 0 and cd == 0.0:
        return np.zeros(1), np.zeros(1)       # a lone spring: back to zero at once
    p = np.concatenate(([0.0], rho)) if Es > 0.0 else rho
    w = np.concatenate(([Es], E)) if Es > 0.0 else E
    lam = interlaced_roots(p, w, cd)
    if Es == 0.0:
        lam = np.concatenate(([0.0], lam))
    # Mode vectors: viscous strains ρ/(ρ − λ) per unit total strain (ε component = 1).
    V = rho[None, :] / (rho[None, :] - lam[:, None])        # (m, n)
    if cd > 0.0:
        num = V @ (c * x) + cd * eps_T
        den = (V**2) @ c + cd
    else:
        num = V @ (c * x)
        den = (V**2) @ c
    return lam, num / den


def recovery_strain(model: ParallelModel | SerialModel, strain_rate: float, push_time: float,
                    hold_time: float, tau) -> np.ndarray:
    """Strain ε(T + τ) of the stress-free recovery after release, exact (module docstring).

    For a parallel type 2 model (no dashpot) the springs unload instantly at release, so
    ε(T + 0) < p t_p; with a dashpot ε is continuous. τ → ∞ gives residual_strain.

    Parameters
    ----------
    model : parallel or serial model, possibly dual-moduli (c⁻ after release).
    strain_rate : p in 1/s; push_time : t_p in s; hold_time : t_h in s.
    tau : times after release in s, any shape, >= 0.

    Returns
    -------
    strain, dimensionless, shape of tau.
    """
    tau = np.asarray(tau, dtype=float)
    if np.any(~np.isfinite(tau)) or np.any(tau < 0.0):
        raise ProtocolError("tau must be finite times >= 0 s after release")
    lam, a = recovery_modes(model, strain_rate, push_time, hold_time)
    return np.exp(-tau[..., None] * lam) @ a
