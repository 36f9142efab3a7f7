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

from dataclasses import dataclass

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


def maxwell_branch_response(t, knot_time, knot_strain, rates, initial=None,
                            derivative: bool = False):
    """Unit-viscosity Maxwell branch stresses s_i(t) for a piecewise-linear strain, exact.

    A Maxwell branch (E_i, c_i) has σ_i = c_i s_i with ṡ_i + r_i s_i = r_i ε̇ (r_i = E_i/c_i), so
        s_i(t) = s_i(τ_0) e^{−r_i (t−τ_0)} + r_i ∫_{τ_0}^t ε̇(u) e^{−r_i (t−u)} du.
    For ε linear between knots τ_k (rate q_k) this is, for τ_k < t <= τ_{k+1},
        s_i(t) = s_i(τ_k) e^{−x} + q_k (1 − e^{−x}),   x = r_i (t − τ_k),
    and r ∂s/∂r = (r ∂s/∂r)(τ_k) e^{−x} + (q_k − s_i(τ_k)) x e^{−x}. This is the one home of the
    formula: :func:`stress_response` and the force fits' basis (``rheosim.fit.force_model``)
    both use it. After the last knot the strain is held (q = 0).

    Parameters
    ----------
    t : (N,) evaluation times in s, >= τ_0, any order.
    knot_time : (K,) knot times τ_k in s, strictly increasing.
    knot_strain : (K,) strain at the knots (any unit u; s then has units u/s).
    rates : (n,) relaxation rates r_i in 1/s.
    initial : (n,) s_i(τ_0) (default 0: at rest; a step ε(τ_0) ≠ 0 is the caller's, see
        :func:`stress_response`).
    derivative : also return r_i ∂s_i/∂r_i (the initial value held fixed).

    Returns
    -------
    s : (N, n); and ds : (N, n) when ``derivative``.
    """
    tk, ek = _history(knot_time, knot_strain, "knot strain")
    return branch_response_unchecked(np.asarray(t, dtype=float), tk, ek,
                                     np.atleast_1d(np.asarray(rates, dtype=float)), initial,
                                     derivative)


def branch_response_unchecked(t, tk, ek, r, initial=None, derivative=False):
    """:func:`maxwell_branch_response` without the input checks (float arrays, knots already
    validated), for the fits' inner loops."""
    return BranchHistory.build(t, tk, ek).response(r, initial, derivative)


@dataclass(frozen=True, eq=False)
class BranchHistory:
    """A piecewise-linear strain history (knots ``tk``, rates ``q`` with 0 appended: held after
    the last knot) and the times ``t`` to evaluate it at, prepared once: the force fits evaluate
    :meth:`response` ~10² times per fit for new relaxation rates on the same history.
    ``bounds``: for sorted t, the samples of knot interval k are ``bounds[k]:bounds[k+1]``
    (None for unsorted t)."""

    t: np.ndarray
    tk: np.ndarray
    q: np.ndarray
    bounds: np.ndarray | None

    @classmethod
    def build(cls, t, tk, ek) -> BranchHistory:
        t = np.asarray(t, dtype=float)
        q = np.append(np.diff(ek) / np.diff(tk), 0.0)
        bounds = None
        if t.size > 1 and np.all(t[1:] >= t[:-1]):
            bounds = np.searchsorted(t, tk, side="right")
            bounds[0] = 0                          # t <= τ_0 belongs to the first interval
            bounds = np.append(bounds, t.size)
        return cls(t, tk, q, bounds)

    def response(self, r, initial=None, derivative: bool = False):
        """s_i(t) (N, n) for rates r (n,), and r_i ∂s_i/∂r_i with ``derivative`` (see
        :func:`maxwell_branch_response`)."""
        tk, q = self.tk, self.q
        s_k = np.empty((tk.size, r.size))
        d_k = np.zeros_like(s_k)
        s_k[0] = 0.0 if initial is None else np.asarray(initial, dtype=float)
        for k in range(tk.size - 1):
            x = r * (tk[k + 1] - tk[k])
            em1 = np.expm1(-x)                          # e^{−x} − 1, accurate for small x
            s_k[k + 1] = s_k[k] * (1.0 + em1) - q[k] * em1
            if derivative:
                d_k[k + 1] = (d_k[k] + (q[k] - s_k[k]) * x) * (1.0 + em1)
        if self.bounds is not None:
            return self._sorted(r, s_k, d_k, derivative)
        t = self.t
        seg = np.searchsorted(tk, t, side="left") - 1    # τ_seg < t <= τ_seg+1
        np.clip(seg, 0, tk.size - 1, out=seg)
        qs = q[seg][:, None]
        x = r * (t - tk[seg])[:, None]
        em1 = np.expm1(-x)                               # e^{−x} − 1
        ss = s_k[seg]
        s = ss * (1.0 + em1) - qs * em1
        if not derivative:
            return s
        return s, (d_k[seg] + (qs - ss) * x) * (1.0 + em1)

    def _sorted(self, r, s_k, d_k, derivative: bool):
        """Sorted t: one slice per knot interval instead of per-sample gathers."""
        t, tk, q, bounds = self.t, self.tk, self.q, self.bounds
        s = np.empty((t.size, r.size))
        ds = np.empty_like(s) if derivative else None
        for k in range(tk.size):
            a, b = bounds[k], bounds[k + 1]
            if a >= b:
                continue
            x = np.multiply.outer(t[a:b] - tk[k], r)
            em1 = np.expm1(-x)                          # e^{−x} − 1, accurate for small x
            jump = q[k] - s_k[k]
            np.multiply(em1, -jump, out=s[a:b])
            s[a:b] += s_k[k]
            if derivative:
                x *= jump
                x += d_k[k]
                em1 += 1.0                              # e^{−x}
                np.multiply(x, em1, out=ds[a:b])
        return (s, ds) if derivative else s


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
    q = np.diff(eps) / np.diff(t) if len(t) > 1 else np.zeros(0)
    after = t[1:] > ts                              # interval k lies after the switch
    # Branch stresses σ_i = c_i s_i (maxwell_branch_response); at t_0 a step E_i ε(t_0).
    k_sw = int(np.searchsorted(t, ts, side="right"))  # samples [0, k_sw) at or before the switch
    sigma_b = np.empty((len(t), len(E)))
    if len(E) and k_sw == 0:                       # the whole history after the switch
        sigma_b[:] = c_unl * maxwell_branch_response(t, t, eps, E / c_unl,
                                                     initial=E / c_unl * eps[0])
    elif len(E):
        sigma_b[:k_sw] = c_load * maxwell_branch_response(
            t[:k_sw], t[:k_sw], eps[:k_sw], E / c_load, initial=E / c_load * eps[0])
        if k_sw < len(t):                          # after the switch: c − α from σ_i(t_s)
            j = k_sw - 1
            sigma_b[k_sw:] = c_unl * maxwell_branch_response(
                t[k_sw:], t[j:], eps[j:], E / c_unl, initial=sigma_b[j] / c_unl)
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
