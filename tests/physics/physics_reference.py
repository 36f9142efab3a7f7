"""Independent numerical references for the physics tests (scipy solve_ivp of the branch ODEs).

Nothing here uses rheosim's closed forms: the models are integrated directly from their
element equations (Eq. 15 for branches, σ = c ε̇ for dashpots), so agreement with the closed
forms is a real check of the mathematics.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from rheosim.physics.models import ParallelModel

RTOL = 1e-10


def ramp_hold_ode(model: ParallelModel, p: float, tp: float, th: float, t_eval: np.ndarray):
    """Integrate push (ε̇ = p) then hold (ε̇ = 0) with loading viscosities c + α.

    States: branch stresses σ_i (σ̇_i = E_i ε̇ − E_i/c_i σ_i), branch viscous strains
    x_i (ẋ_i = σ_i/c_i) and the running integral of the total stress.

    Returns
    -------
    (stress at t_eval (Pa), viscous strains at T (n,), ∫_0^T σ dt (Pa·s))
    """
    E = np.asarray(model.E)
    c = np.asarray(model.c) + np.asarray(model.alpha)
    cd = model.dashpot + model.dashpot_alpha
    n = len(E)

    def rhs(t, y, rate):
        sig = y[:n]
        eps = p * min(t, tp)
        total = np.sum(sig) + cd * rate + model.spring * eps
        return np.concatenate((E * rate - E / c * sig, sig / c, [total]))

    def jac(t, y, rate):
        J = np.zeros((2 * n + 1, 2 * n + 1))
        J[np.arange(n), np.arange(n)] = -E / c
        J[n + np.arange(n), np.arange(n)] = 1.0 / c
        J[2 * n, :n] = 1.0
        return J

    scale = max(abs(p) * (np.sum(c) + cd + model.spring * tp), 1e-300)
    atol = np.concatenate((np.full(n, 1e-15 * scale), np.full(n, 1e-15 * abs(p) * tp),
                           [1e-15 * scale * (tp + th)]))
    y0 = np.zeros(2 * n + 1)
    push = solve_ivp(rhs, (0.0, tp), y0, method="Radau", args=(p,), jac=jac, rtol=RTOL,
                     atol=atol, dense_output=True)
    hold = solve_ivp(rhs, (tp, tp + th), push.y[:, -1], method="Radau", args=(0.0,), jac=jac,
                     rtol=RTOL, atol=atol, dense_output=True) if th > 0 else None
    out = np.empty_like(t_eval, dtype=float)
    for k, t in enumerate(t_eval):
        if t <= tp:
            y = push.sol(t)
            out[k] = np.sum(y[:n]) + cd * p + model.spring * p * t
        else:
            y = hold.sol(t)
            out[k] = np.sum(y[:n]) + model.spring * p * tp
    yT = (hold if hold is not None else push).y[:, -1]
    return out, yT[n:2 * n], yT[2 * n]


def recovery_dae(model: ParallelModel, p: float, tp: float, th: float, tau_eval: np.ndarray,
                 tau_end: float | None = None):
    """Integrate the stress-free recovery (σ = 0) after release with unloading viscosities c − α.

    With a parallel dashpot c_d: c_d ε̇ = −Σ E_i(ε − x_i) − E_s ε; without: the algebraic
    constraint Σ E_i(ε − x_i) + E_s ε = 0 is solved for ε. Branch dashpots: c_i ẋ_i = E_i(ε − x_i).
    The initial viscous strains come from ramp_hold_ode (the loading phase).

    Returns
    -------
    (strain at tau_eval, strain at tau_end (default 60 × the slowest non-zero mode time))
    """
    _, x0, _ = ramp_hold_ode(model, p, tp, th, np.array([0.0]))
    E = np.asarray(model.E)
    c = np.asarray(model.c) - np.asarray(model.alpha)
    cd = model.dashpot - model.dashpot_alpha
    Es = model.spring
    n = len(E)
    if cd > 0:
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = np.diag(-E / c)
        A[:n, n] = E / c
        A[n, :n] = E / cd
        A[n, n] = -(np.sum(E) + Es) / cd
        y0 = np.concatenate((x0, [p * tp]))
        strain = lambda y: y[n]  # noqa: E731
    else:
        S = np.sum(E) + Es
        # ε = Σ E_j x_j / S, so ẋ_i = E_i/c_i (Σ_j E_j x_j / S − x_i).
        A = np.outer(E / c, E / S) - np.diag(E / c)
        y0 = x0.copy()
        strain = lambda y: E @ y[:n] / S  # noqa: E731
    lam = -np.linalg.eigvals(A).real
    slow = np.min(lam[lam > 1e-9 * np.max(lam)]) if np.any(lam > 1e-9 * np.max(lam)) else 1.0
    if tau_end is None:
        tau_end = 60.0 / slow
    tau_end = max(tau_end, float(np.max(tau_eval)))
    ts = np.unique(np.concatenate((np.asarray(tau_eval, float), [tau_end])))
    sol = solve_ivp(lambda t, y: A @ y, (0.0, tau_end), y0, method="Radau", jac=lambda t, y: A,
                    rtol=RTOL, atol=1e-16 * abs(p) * tp, t_eval=ts)
    vals = np.array([strain(sol.y[:, k]) for k in range(len(ts))])
    lookup = dict(zip(ts, vals, strict=True))
    return np.array([lookup[t] for t in np.asarray(tau_eval, float)]), lookup[tau_end]


def parallel_stress_ode(model: ParallelModel, t: np.ndarray, strain: np.ndarray,
                        switch_time: float = np.inf) -> np.ndarray:
    """Stress of a parallel model for a piecewise-linear strain, interval by interval (Radau).

    Branch viscosities c + α on intervals ending at or before switch_time, c − α after; the
    dashpot stress at sample k is c_d × the rate of the interval ending there (left limit), at
    t_0 the rate of the first interval. Branches start at E_i ε(t_0) (a step from rest).
    """
    E = np.asarray(model.E)
    alpha = np.asarray(model.alpha)
    t = np.asarray(t, float)
    strain = np.asarray(strain, float)
    if t[0] < switch_time < t[-1] and switch_time not in t:
        k = int(np.searchsorted(t, switch_time))
        strain = np.insert(strain, k, np.interp(switch_time, t, strain))
        t = np.insert(t, k, switch_time)
        drop = k
    else:
        drop = None
    sig = E * strain[0]
    out = np.empty(len(t))
    rates = np.diff(strain) / np.diff(t)
    scale = max(np.max(np.abs(strain)) * (np.sum(E) + 1.0), 1e-300)
    cd_first = model.dashpot + (model.dashpot_alpha if t[1] <= switch_time else
                                -model.dashpot_alpha)
    out[0] = np.sum(sig) + cd_first * rates[0] + model.spring * strain[0]
    for k in range(len(t) - 1):
        kappa = 1.0 if t[k + 1] <= switch_time else -1.0
        c = np.asarray(model.c) + kappa * alpha
        q = rates[k]
        sol = solve_ivp(lambda _t, y, c=c, q=q: E * q - E / c * y, (t[k], t[k + 1]), sig,
                        method="Radau", jac=lambda _t, y, c=c: np.diag(-E / c), rtol=RTOL,
                        atol=1e-14 * scale)
        sig = sol.y[:, -1]
        cd = model.dashpot + kappa * model.dashpot_alpha
        out[k + 1] = np.sum(sig) + cd * q + model.spring * strain[k + 1]
    return np.delete(out, drop) if drop is not None else out


def serial_stress_ode(model, t: np.ndarray, strain: np.ndarray) -> np.ndarray:
    """Stress of a serial model (Eq. 2) for a piecewise-linear strain from rest, ε(t_0) = 0.

    Type 1: with Kelvin strains ε_i, σ = c_d(q + Σ r_i ε_i)/(1 + c_d Σ 1/c_i) (eliminating the
    dashpot strain ε − Σε_i), ε̇_i = σ/c_i − r_i ε_i. Type 2: states ε_i and the dashpot strain
    ε_d, σ = E_s(ε − Σε_i − ε_d), ε̇_d = σ/c_d. Dashpot rates are left limits at the samples.
    """
    E, c = np.asarray(model.E), np.asarray(model.c)
    r, w, cd, n = E / c, 1.0 / c, model.dashpot, len(E)
    rates = np.diff(strain) / np.diff(t)
    if model.spring is None:
        def sigma(y, q, _t):
            return cd * (q + np.dot(r, y)) / (1.0 + cd * np.sum(w))

        def rhs(_t, y, q):
            return w * sigma(y, q, _t) - r * y

        y = np.zeros(n)
    else:
        Es = model.spring

        def sigma(y, q, _t):
            return Es * (np.interp(_t, t, strain) - np.sum(y[:n]) - y[n])

        def rhs(_t, y, q):
            s = sigma(y, q, _t)
            return np.concatenate((w * s - r * y[:n], [s / cd]))

        y = np.zeros(n + 1)

    out = np.empty(len(t))
    out[0] = sigma(y, rates[0], t[0])
    scale = np.max(np.abs(strain))
    for k in range(len(t) - 1):
        q = rates[k]
        sol = solve_ivp(rhs, (t[k], t[k + 1]), y, method="Radau", args=(q,), rtol=RTOL,
                        atol=1e-15 * scale)
        y = sol.y[:, -1]
        out[k + 1] = sigma(y, q, t[k + 1])
    return out


def random_history(rng, n_samples: int = 12, t_end: float = 30.0):
    """Random piecewise-linear strain from rest: non-uniform times, rates of both signs."""
    t = np.sort(np.concatenate(([0.0, t_end], rng.uniform(0, t_end, n_samples - 2))))
    strain = np.concatenate(([0.0], np.cumsum(rng.normal(0, 0.02, n_samples - 1))))
    return t, strain
