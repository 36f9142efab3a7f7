"""Stress of any model for a sampled strain history, relaxation modulus, creep of serial models.

Parallel models are convenient for stress (§II-B, Eq. 15): every Maxwell branch has its own
stress σ_i with σ̇_i + (E_i/c_i)σ_i = E_i ε̇. Between samples the strain is linear, ε̇ = q_k, so
each branch is updated exactly,
    σ_i(t_{k+1}) = σ_i(t_k) e^{−r_i Δt} + c_i q_k (1 − e^{−r_i Δt}),
with no time-step error. Serial models go through their parallel equivalent
(conversion.to_parallel). Serial models are convenient for strain (§II-B, Eq. 2): under a given
stress every Kelvin element and the dashpot integrate independently (strain_response).

Conventions
-----------
* Start at rest: before t_0 the model is unstressed. A non-zero ε(t_0) is a step applied at t_0:
  every branch spring takes E_i ε(t_0) at once (a parallel dashpot would need an impulse
  c_d ε(t_0) δ(t − t_0), which no sample can hold and is left out).
* Kinks: the parallel dashpot's stress c_d ε̇ jumps where the strain rate changes. The value
  reported at sample k >= 1 is the left limit (the rate of the interval ending at t_k); at t_0 it
  is the right limit (rate of the first interval). This matches Eq. 20 holding on the closed push
  interval 0 <= t <= t_p.
* Dual-moduli (Eqs. 35-36): viscosities c + α up to and including ``switch_time`` (the end of
  holding, κ = 1 for t <= t_p + t_h) and c − α after it; an interval containing the switch is
  split there exactly.
"""

from __future__ import annotations

import numpy as np

from rheosim.errors import ModelError, ProtocolError
from rheosim.physics.models import ParallelModel, SerialModel


def _parallel(model) -> ParallelModel:
    if isinstance(model, SerialModel):
        from rheosim.physics.conversion import to_parallel

        return to_parallel(model)
    if not isinstance(model, ParallelModel):
        raise ModelError(f"expected a ParallelModel or SerialModel, got {type(model).__name__}")
    return model


def _history(t, values, name: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1 or v.shape != t.shape or len(t) == 0:
        raise ProtocolError(f"t and {name} must be 1D arrays of equal non-zero length, got shapes "
                            f"{t.shape} and {v.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ProtocolError(f"t and {name} must be finite (no NaN or inf)")
    if np.any(np.diff(t) <= 0.0):
        raise ProtocolError("sample times t must be strictly increasing (s)")
    return t, v


def stress_response(model: ParallelModel | SerialModel, t, strain,
                    switch_time: float | None = None) -> np.ndarray:
    """Stress σ(t_k) for a piecewise-linear strain history (exact; conventions in module doc).

    Parameters
    ----------
    model : parallel or serial model; a dual-moduli model needs ``switch_time``.
    t : sample times in s, strictly increasing, shape (N,).
    strain : strain at the samples, dimensionless, shape (N,).
    switch_time : time in s after which dual-moduli viscosities are c − α (Eq. 36); ignored for
        a linear model. Use ``np.inf`` never to switch.

    Returns
    -------
    stress in Pa, shape (N,).
    """
    pm = _parallel(model)
    t, eps = _history(t, strain, "strain")
    if pm.is_dual_moduli and switch_time is None:
        raise ModelError("a dual-moduli model needs switch_time (the end of holding, s) to know "
                         "when its viscosities change from c + alpha to c - alpha")
    ts = np.inf if switch_time is None or not pm.is_dual_moduli else float(switch_time)
    inserted = t[0] < ts < t[-1] and not np.any(t == ts)
    if inserted:                                   # split the interval holding the switch
        k_ins = int(np.searchsorted(t, ts))
        eps = np.insert(eps, k_ins, np.interp(ts, t, eps))
        t = np.insert(t, k_ins, ts)
    load, unload = pm.loading(), pm.unloading()
    E = np.asarray(pm.E)
    c_load, c_unl = np.asarray(load.c), np.asarray(unload.c)
    dt = np.diff(t)
    q = np.diff(eps) / dt if len(t) > 1 else np.zeros(0)
    after = t[1:] > ts                              # interval k lies after the switch
    sigma_b = np.empty((len(t), len(E)))
    sigma_b[0] = E * eps[0]
    for k in range(len(dt)):
        c = c_unl if after[k] else c_load
        decay = np.expm1(-E / c * dt[k])            # e^{−rΔt} − 1, accurate for small rΔt
        sigma_b[k + 1] = sigma_b[k] * (1.0 + decay) - c * q[k] * decay
    cd = np.where(after, unload.dashpot, load.dashpot)
    dash = np.concatenate((cd[:1] * q[:1], cd * q)) if len(q) else np.zeros(1)
    sigma = sigma_b.sum(axis=1) + dash + pm.spring * eps
    if inserted:
        sigma = np.delete(sigma, k_ins)
    return sigma


def relaxation_modulus(model: ParallelModel | SerialModel, t) -> np.ndarray:
    """Relaxation modulus G(t) = E_s + Σ_i E_i e^{−r_i t} in Pa for t >= 0 (regular part).

    The stress after a unit strain step at t = 0 is G(t) plus c_d δ(t) from a parallel dashpot,
    which is not included. Serial models through their parallel equivalent.

    Parameters
    ----------
    model : linear parallel or serial model.
    t : times in s, any shape, >= 0.

    Returns
    -------
    G in Pa, shape of t.
    """
    pm = _parallel(model)
    if pm.is_dual_moduli:
        raise ModelError("a dual-moduli model has no single relaxation modulus; use "
                         "model.loading() or model.unloading()")
    t = np.asarray(t, dtype=float)
    if np.any(~np.isfinite(t)) or np.any(t < 0.0):
        raise ProtocolError("relaxation_modulus needs finite times t >= 0 s")
    return pm.spring + np.exp(-t[..., None] * pm.relaxation_rates) @ np.asarray(pm.E)


def strain_response(model: SerialModel, t, stress) -> np.ndarray:
    """Strain ε(t_k) of a serial model for a piecewise-linear stress history (Eq. 2), exact.

    Each Kelvin element obeys c_i ε̇_i + E_i ε_i = σ; with σ = σ_k + g_k (t − t_k) over a step,
        ε_i(t_k + h) = ε_i e^{−r_i h} + σ_k (1 − e^{−r_i h})/E_i + g_k φ(r_i h)/(E_i r_i),
    φ(x) = x − 1 + e^{−x}. The series dashpot adds (σ_k h + g_k h²/2)/c_{n+1}, the type 2 spring
    σ/E_{n+1}. Starts at rest: a stress σ(t_0) ≠ 0 is a step at t_0, taken by the spring only.

    Parameters
    ----------
    model : serial model (type 1 or 2).
    t : sample times in s, strictly increasing, shape (N,).
    stress : stress at the samples in Pa, shape (N,).

    Returns
    -------
    strain, dimensionless, shape (N,).
    """
    from rheosim.physics.ramp_hold import _phi

    if not isinstance(model, SerialModel):
        raise ModelError("strain_response takes a SerialModel (convert a parallel model with "
                         "conversion.to_serial)")
    t, sig = _history(t, stress, "stress")
    E, c = np.asarray(model.E), np.asarray(model.c)
    r = E / c
    dt = np.diff(t)
    g = np.diff(sig) / dt if len(t) > 1 else np.zeros(0)
    kel = np.zeros((len(t), len(E)))
    for k in range(len(dt)):
        x = r * dt[k]
        kel[k + 1] = (kel[k] * np.exp(-x) - sig[k] * np.expm1(-x) / E
                      + g[k] * _phi(x) / (E * r))
    dash = np.concatenate(([0.0], np.cumsum((sig[:-1] * dt + 0.5 * g * dt**2) / model.dashpot)))
    elastic = sig / model.spring if model.spring is not None else 0.0
    return kel.sum(axis=1) + dash + elastic
