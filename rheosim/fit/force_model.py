"""The analytic force model of the fits (Eqs. 31-32, Eq. 20) and its least-squares machinery.

Kept apart from :mod:`rheosim.fit.force` (the user-facing fit and its statistics): the per-branch
force shapes φ_i(t), the surrogate plate force, the scaled residual/Jacobian problem in log
variables (free or fixed Σc), variable projection, the seeded starts and a small bounded
Levenberg-Marquardt solver.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import nnls

from rheosim.errors import FitError
from rheosim.fit.schedule import DisplacementSchedule
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress
from rheosim.physics.response import BranchHistory

#: Default clip of log variables before exp(): e^700 is still a finite double.
LOG_LIMIT = 700.0


def force_basis(
    t: np.ndarray, rates: np.ndarray, push_time: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-branch force shapes φ_i(t) of Eqs. 31-32 and their derivatives ∂φ_i/∂log r_i.

    The unit-speed ramp-hold case of :func:`schedule_basis` (push 1 m/s for t_p, then hold):
    φ = 1 − e^{−rt} while pushing, (1 − e^{−r t_p}) e^{−r (t − t_p)} after.

    Parameters
    ----------
    t : (N,) sample times in s, 0 ≤ t ≤ t_p + t_h, sorted.
    rates : (n,) relaxation rates r_i = E_i/c_i in 1/s.
    push_time : t_p in s.

    Returns
    -------
    phi, dphi : (N, n) arrays, dimensionless.
    """
    tp = float(push_time)
    return schedule_basis(t, rates, DisplacementSchedule(np.array([0.0, tp]), np.array([0.0, tp])))


def schedule_basis(t: np.ndarray, rates: np.ndarray, schedule: DisplacementSchedule
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per-branch force shapes φ_i(t) = r_i ∫_0^t ḋ(s) e^{−r_i (t−s)} ds for a piecewise-linear
    d(t) (the schedule; exact, ``physics.response.maxwell_branch_response``) and r_i ∂φ_i/∂r_i.

    A branch with viscous modulus c_i contributes g c_i φ_i(t) to the plate force. Units: those
    of d per s (dimensionless for a schedule scaled to unit reference speed). Shapes (N, n).
    """
    return BranchHistory.build(t, schedule.time, schedule.displacement).response(
        np.atleast_1d(np.asarray(rates, dtype=float)), derivative=True)


def surrogate_force(
    model: ParallelModel, t: np.ndarray, g: float, speed: float, push_time: float
) -> np.ndarray:
    """Analytic plate force (Eqs. 31-32 + Eq. 20's dashpot term) in N for t ≤ t_p + t_h.

    g (m) times the 1D ramp-hold stress at strain rate V (``physics.ramp_hold_stress``, with
    the loading viscosities c_i + α_i of a dual-moduli model). ``speed`` V in m/s. At t = 0 the
    plate is at rest, so F(0) = 0, where the closed form gives the right limit c_d V of a
    parallel dashpot (the first FE sample and a measured curve both start at 0).
    """
    t = np.asarray(t, dtype=float)
    sigma = ramp_hold_stress(model, t, float(speed), float(push_time))
    return float(g) * np.where(t > 0.0, sigma, 0.0)


@dataclass(frozen=True)
class ForceProblem:
    """The scaled least-squares problem of the force fit for one displacement schedule.

    ``schedule``: the plate displacement scaled to unit reference speed (d/V_ref, in s), so that
    ``gs`` = g·V_ref; a number is taken as t_p of the unit-speed push-hold (Eqs. 31-32). Basis
    columns: the branches' φ_i (:func:`schedule_basis`), then the parallel dashpot's ḋ/V_ref.
    """

    t: np.ndarray
    y: np.ndarray
    gs: float
    schedule: DisplacementSchedule | float
    n: int
    dashpot: bool
    fixed_sum: float | None
    scale: float
    #: Bounds of the log-rates and of the log linear parameters (log c, or softmax weights).
    #: Every exp() of a fit variable clips it to these first, so a trial point of an optimiser
    #: (or a finite-difference step) past a bound cannot overflow.
    log_rate_bounds: tuple[float, float] = (-LOG_LIMIT, LOG_LIMIT)
    log_c_bounds: tuple[float, float] = (-LOG_LIMIT, LOG_LIMIT)

    def __post_init__(self) -> None:
        if not isinstance(self.schedule, DisplacementSchedule):
            tp = float(self.schedule)
            object.__setattr__(self, "schedule", DisplacementSchedule(np.array([0.0, tp]),
                                                                      np.array([0.0, tp])))

    @property
    def m(self) -> int:
        return self.n + int(self.dashpot)

    def rates(self, log_rates: np.ndarray) -> np.ndarray:
        """r_i = exp(log r_i) with the log-rates clipped to their bounds (1/s)."""
        return np.exp(np.clip(log_rates, *self.log_rate_bounds))

    @cached_property
    def history(self) -> BranchHistory:
        """The schedule at the sample times, prepared once for every design()."""
        return BranchHistory.build(self.t, self.schedule.time, self.schedule.displacement)

    def design(self, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        phi, dphi = self.history.response(np.atleast_1d(np.asarray(rates, dtype=float)),
                                          derivative=True)
        if self.dashpot:
            phi = np.column_stack([phi, self.schedule.rate_at(self.t)])
        return phi, dphi

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        z = np.clip(x[self.n :], *self.log_c_bounds)
        if self.fixed_sum is None:
            return np.exp(z)
        s = np.append(z, 0.0)
        w = np.exp(s - s.max())
        return self.fixed_sum * w / w.sum()

    def residual(self, x: np.ndarray) -> np.ndarray:
        A, _ = self.design(self.rates(x[: self.n]))
        return (self.gs * (A @ self.coefficients(x)) - self.y) / self.scale

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        n = self.n
        A, dphi = self.design(self.rates(x[:n]))
        c = self.coefficients(x)
        J = np.empty((self.t.size, x.size))
        J[:, :n] = dphi * c[:n]
        if self.fixed_sum is None:
            J[:, n:] = A * c
        else:
            # c_k = S softmax(s)_k:  ∂F/∂s_j = c_j (a_j − Σ_k c_k a_k / S)
            mean = (A @ c) / self.fixed_sum
            J[:, n:] = (A[:, : self.m - 1] - mean[:, None]) * c[: self.m - 1]
        return J * (self.gs / self.scale)

    def varpro(self, log_rates: np.ndarray, positive: bool = True
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Variable projection (free mode): c solved linearly for the rates.

        Returns the scaled residual (N,), its exact Golub-Pereyra Jacobian w.r.t. the log-rates
        (N, n), and c (m,). c ≥ 0 by NNLS when the unconstrained solution has a negative entry;
        the Jacobian then uses the active (positive) columns only. ``positive=False`` skips
        that (plain separable least squares; c may be negative).
        """
        A, dphi = self.design(self.rates(log_rates))
        B = A * (self.gs / self.scale)
        yb = self.y / self.scale
        P = _pinv_t(B)
        c = P.T @ yb
        act = np.arange(self.m)
        if positive and np.any(c <= 0.0):
            c, _ = nnls(B, yb)
            act = np.flatnonzero(c > 0.0)
            P = _pinv_t(B[:, act]) if act.size else None
        res = B @ c - yb
        J = np.zeros((self.t.size, self.n))
        lay = act[act < self.n]
        if lay.size:
            # Golub-Pereyra: ∂res/∂θ_k = P⊥ (c_k a'_k) − (B⁺)ᵀ e_k (a'_k · res), B⁺ = Pᵀ.
            Da = dphi[:, lay] * (self.gs / self.scale)
            V = Da * c[lay]
            J[:, lay] = V - P @ (B[:, act].T @ V) - P[:, : lay.size] * (Da.T @ res)
        return res, J, c

    def varpro_fixed(self, log_rates: np.ndarray, positive: bool = True
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Variable projection with Σc fixed: c solves min ‖B c − y‖ s.t. 1ᵀc = S, c ≥ 0.

        The equality is eliminated: c = S e_m + T c', T = [I; −1ᵀ] (m × m−1), so c' solves an
        unconstrained linear least-squares problem with B̃ = B T and ỹ = y − S b_m. When an entry
        of c would be ≤ 0, the active set comes from NNLS on B with the constraint appended as a
        heavily weighted row, and the elimination is redone on it (exact Σc). Jacobian
        (Golub-Pereyra with a parameter-dependent right-hand side): for a layer k,
        ∂r/∂log r_k = P⊥(c_k a'_k) − (B̃⁺)ᵀ T_kᵀ (a'_k · r), T_k the k-th row of T.
        ``positive=False`` skips the c ≥ 0 active set. Returns (scaled residual (N,), Jacobian
        (N, n), c (m,) in Pa·s).
        """
        A, dphi = self.design(self.rates(log_rates))
        B = A * (self.gs / self.scale)
        yb = self.y / self.scale
        S = float(self.fixed_sum)
        act = np.arange(self.m)
        c, Bt, P, T = self._eliminated(B, yb, act)
        if positive and np.any(c[act] <= 0.0):
            w = 1e6 * float(np.max(np.linalg.norm(B, axis=0))) / S
            cn, _ = nnls(np.vstack([B, np.full((1, self.m), w)]), np.append(yb, w * S))
            act = np.flatnonzero(cn > 1e-12 * S)
            if act.size == 0:
                act = np.array([int(np.argmax(cn))])
            c, Bt, P, T = self._eliminated(B, yb, act)
            c = np.maximum(c, 0.0)
        res = B @ c - yb
        J = np.zeros((self.t.size, self.n))
        lay = act[act < self.n]
        Da = dphi[:, lay] * (self.gs / self.scale)  # a'_k of the active layers
        V = Da * c[lay]
        if P is None:
            J[:, lay] = V
        else:
            G = P @ T[np.searchsorted(act, lay)].T
            J[:, lay] = V - P @ (Bt.T @ V) - G * (Da.T @ res)
        return res, J, c

    def _eliminated(self, B, yb, act):
        """c with Σc = S on the columns ``act`` (others 0), and B̃, (B̃⁺)ᵀ and T used."""
        S = float(self.fixed_sum)
        c = np.zeros(self.m)
        if act.size == 1:
            c[act] = S
            return c, None, None, None
        Ba = B[:, act]
        T = np.vstack([np.eye(act.size - 1), -np.ones((1, act.size - 1))])
        Bt = Ba[:, :-1] - Ba[:, -1:]
        P = _pinv_t(Bt)
        cp = P.T @ (yb - S * Ba[:, -1])
        c[act[:-1]] = cp
        c[act[-1]] = S - cp.sum()
        return c, Bt, P, T

    def initial_x(self, log_rates: np.ndarray, c0: np.ndarray | None) -> np.ndarray:
        """Start vector: log-rates plus the c's (given, or by NNLS for these rates)."""
        if c0 is None:
            A, _ = self.design(self.rates(log_rates))
            c0, _ = nnls(self.gs * A / self.scale, self.y / self.scale)
        c0 = np.asarray(c0, dtype=float)
        if not np.any(c0 > 0.0):
            c0 = np.full(self.m, self.y.max() / (self.gs * self.m))
        c0 = np.maximum(c0, 1e-6 * c0.max())
        if self.fixed_sum is None:
            return np.concatenate([log_rates, np.log(c0)])
        s = np.log(c0 / c0[-1])[:-1]
        return np.concatenate([log_rates, s])


def _pinv_t(M: np.ndarray) -> np.ndarray:
    """(M⁺)ᵀ = M (MᵀM)⁻¹ of a tall (N, k) matrix, k small.

    By the column-scaled normal equations while they are well conditioned (every pivot of the
    unit-diagonal Cholesky factor > 1e-4, i.e. cond(M) ≲ 1e4, so the squared condition costs
    < 1e-8 relative accuracy), which is several times cheaper than a QR for k ≤ 5; by QR
    (R⁻ᵀ via a pseudo-inverse for a rank-deficient M) otherwise.
    """
    G = M.T @ M
    d = np.sqrt(np.diag(G))
    if np.all(d > 0):
        Gs = G / np.outer(d, d)
        try:
            L = np.linalg.cholesky(Gs)
            if np.min(np.diag(L)) > 1e-4:
                return M @ (np.linalg.inv(Gs) / np.outer(d, d))
        except np.linalg.LinAlgError:
            pass
    Q, R = np.linalg.qr(M)
    return Q @ np.linalg.pinv(R).T


def rate_bounds(t: np.ndarray, bounds) -> tuple[float, float]:
    if bounds is None:
        dt = float(np.min(np.diff(t))) if t.size > 1 else 1e-3
        tau_lo, tau_hi = dt, 1e3 * float(t.max())
    else:
        tau_lo, tau_hi = (float(b) for b in bounds)
    if not (0.0 < tau_lo < tau_hi < np.inf):
        raise FitError(
            f"relaxation-time bounds must satisfy 0 < lower < upper (s), got {(tau_lo, tau_hi)}"
        )
    return -np.log(tau_hi), -np.log(tau_lo)


def log_rate_starts(n: int, n_starts: int, lo: float, hi: float, seed: int) -> list[np.ndarray]:
    """One evenly spread start plus a seeded Latin hypercube over the log-rates (sorted)."""
    starts = []
    if n_starts >= 1:
        starts.append(lo + (hi - lo) * (np.arange(n) + 0.5) / n)
    k = n_starts - len(starts)
    if k > 0:
        rng = np.random.default_rng(seed)
        u = (np.argsort(rng.random((n, k)), axis=1).T + rng.random((k, n))) / k
        starts.extend(np.sort(lo + (hi - lo) * u, axis=1))
    return [np.sort(s) for s in starts]


@dataclass(frozen=True)
class LMSettings:
    """Settings of :func:`levenberg_marquardt`: ``ftol`` (stop when an accepted step lowers Σr²
    by less than this fraction), ``max_iter``, ``merge_tol`` (see ``known``), ``xtol`` (stop
    when no parameter moves by more), ``mu0`` (the first damping), ``gtol`` (stop when the
    scaled gradient, max_j |J_jᵀ r| / (‖J_j‖ ‖r‖), the cosine between the residual and each
    Jacobian column, is at most this: a stationary point; 0 = off).

    For a misfit whose minimum lies at the end of a long curved valley (the 1D contact fit of a
    creep record: a fast layer that the record barely sees trades its modulus against the slow
    layers' along a banana-shaped valley), three options of Transtrum & Sethna (2012,
    arXiv:1201.5885): ``geodesic`` > 0 adds the geodesic acceleration to each step (the
    residual's second directional derivative along the step by one extra residual run, so the
    step follows the valley's bend instead of leaving it; a step whose acceleration exceeds
    ``geodesic`` × its velocity, in the Marquardt metric, is rejected as too long: 0.75 theirs),
    ``mu_up``/``mu_down`` the damping's factors on a rejected/accepted step (×10/÷10 by
    default; a smaller ``mu_up``, e.g. 2, keeps μ from cycling between two values a factor 10
    apart, two runs per iteration, on such a valley), and ``active_set``: a coordinate at a
    bound whose descent direction points out of the box is held there and the step solved in
    the others (a clipped step is not the constrained minimiser's; LM then crawls along the
    bound), the scaled gradient then taken over the free coordinates (stationary on the
    box)."""

    ftol: float
    max_iter: int = 100
    merge_tol: float = 0.0
    xtol: float = 1e-12
    mu0: float = 1e-2
    gtol: float = 0.0
    geodesic: float = 0.0
    mu_up: float = 10.0
    mu_down: float = 10.0
    active_set: bool = False


@dataclass(frozen=True, eq=False)
class LMResult:
    """End point ``x``, its residual ``r`` and Jacobian ``J`` (None after a ``known`` merge),
    ``cost`` = Σr², residual evaluations ``n_eval``, iterations ``n_iter``, and ``converged``
    (a stopping rule met or no descent step left, not ``max_iter``); ``reason`` the rule that
    stopped it ("gradient", "cost", "step", "no descent", "stop rule", "merged", "max_iter")
    and ``gradient`` the scaled gradient at the end point (see LMSettings.gtol)."""

    x: np.ndarray
    r: np.ndarray | None
    J: np.ndarray | None
    cost: float
    n_eval: int
    n_iter: int
    converged: bool
    reason: str = ""
    gradient: float = float("nan")


def levenberg_marquardt(fun, x0, lo, hi, settings: LMSettings, known=(), jacobian=None,
                        stop=None) -> LMResult:
    """Bounded Levenberg-Marquardt (Marquardt scaling, steps clipped to [lo, hi]), the one LM of
    the fits: the small VarPro problems and the FE-in-the-loop fit.

    ``fun(x)`` returns ``(residual, jacobian, ...)``, or, with ``jacobian`` given, the residual
    alone and ``jacobian(x, r)`` is called at accepted points only (each Jacobian of the
    FE-in-the-loop fit costs p forward runs). ``stop(r, J)`` may end the iteration at an
    accepted point, given its residual and Jacobian (e.g. :func:`gauss_newton_within`).

    Hand-written because it costs ~one residual evaluation per iteration, a few times less than
    scipy's general trust-region machinery on these 1-4 parameter problems. Damping μ starts at
    ``mu0`` (1e-2) and moves by ×10 / ÷10 on rejected / accepted steps (measured over 1-3 layer
    fits in both modes: ~30% fewer evaluations than ×4 / ÷3 from 1e-3, same optima).

    ``known`` : (x, Σr²) end points of earlier multi-start runs; an iterate within
    ``settings.merge_tol`` of one of them (max norm, with a lower cost than the iterate's) is
    taken to converge to it and that end point is returned (the multi-start's "clustering"
    shortcut: a start that has entered a known minimum's immediate neighbourhood would only
    repeat its last iterations).
    """
    def evaluate(x):
        out = fun(x)
        return (out, jacobian(x, out)) if jacobian is not None else out[:2]

    def trial(x):
        return fun(x) if jacobian is not None else fun(x)[:2]

    x = np.asarray(x0, dtype=float)
    r, J = evaluate(x)
    cost, nfev, mu = float(r @ r), 1, settings.mu0
    if len(known):
        # Sorted: the layers are interchangeable, so a permuted end point is the same fit.
        K = np.sort(np.array([k[0] for k in known]), axis=1)
        Kc = np.array([k[1] for k in known])
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    converged, it, reason = False, 0, "max_iter"
    while it < settings.max_iter:
        it += 1
        if len(known):
            near = (np.abs(K - np.sort(x)).max(axis=1) <= settings.merge_tol) & (Kc <= cost)
            if near.any():
                j = int(np.flatnonzero(near)[0])
                return LMResult(known[j][0], None, None, known[j][1], nfev, it, True, "merged")
        free = _free(settings, x, J.T @ r, lo, hi)
        if settings.gtol > 0.0 and scaled_gradient(J[:, free], r) <= settings.gtol:
            converged, reason = True, "gradient"
            break
        improved = False
        while mu < 1e12:
            xn, out, rn, cn, runs = _trial_step(settings, trial, jacobian is not None, (x, r, J),
                                                free, mu, (lo, hi))
            nfev += runs
            if cn < cost:
                improved = True
                break
            mu *= settings.mu_up
        if not improved:
            converged, reason = True, "no descent"  # no descent step left: a numerical minimum
            break
        Jn = jacobian(xn, rn) if jacobian is not None else out[1]
        why = ("cost" if cost - cn <= settings.ftol * cost
               else "step" if np.max(np.abs(xn - x)) <= settings.xtol
               else "stop rule" if stop is not None and stop(rn, Jn) else "")
        x, r, J, cost, mu = xn, rn, Jn, cn, max(mu / settings.mu_down, 1e-12)
        if why:
            converged, reason = True, why
            break
    free = _free(settings, x, J.T @ r, lo, hi)
    return LMResult(x, r, J, cost, nfev, it, converged, reason, scaled_gradient(J[:, free], r))


def _free(settings: LMSettings, x, g, lo, hi) -> np.ndarray:
    """The coordinates an LM step may move (boolean mask): all, or with the active set those
    not at a bound that the descent direction −g points out of."""
    if not settings.active_set:
        return np.ones(x.size, dtype=bool)
    return ~(((x <= lo) & (g > 0.0)) | ((x >= hi) & (g < 0.0)))


def _trial_step(settings: LMSettings, trial, residual_only: bool, point, free, mu, box):
    """One trial of LM from ``point`` = (x, r, J) at damping ``mu``: the step on the ``free``
    coordinates (Marquardt scaling), plus half its geodesic acceleration when
    ``settings.geodesic`` (:func:`_geodesic_acceleration`), clipped to ``box`` = (lo, hi), and
    the residual there: (x_new, ``trial``'s output, residual, Σr², residual runs spent). Σr² is
    inf, and the point not run, when the acceleration exceeds ``geodesic`` × the step in the
    Marquardt metric (the valley bends within the step: a shorter one is needed)."""
    x, r, J = point
    g, H = J.T @ r, J.T @ J
    d = np.diag(H).copy()
    d[d <= 0] = 1.0
    A = (H + mu * np.diag(d))[np.ix_(free, free)]
    step = np.zeros(x.size)
    step[free] = np.linalg.solve(A, -g[free])
    runs = 0
    if settings.geodesic > 0.0:
        accel, runs = _geodesic_acceleration(trial, residual_only, point, step, A, free, box)
        if accel is None or np.linalg.norm(np.sqrt(d) * accel) > \
                settings.geodesic * np.linalg.norm(np.sqrt(d) * step):
            return x, None, r, np.inf, runs
        step = step + 0.5 * accel
    xn = np.clip(x + step, *box)
    out = trial(xn)
    rn = out if residual_only else out[0]
    return xn, out, rn, float(rn @ rn), runs + 1


#: Finite-difference length of the geodesic acceleration's directional second derivative, as a
#: fraction of the step (Transtrum & Sethna's 0.1).
GEODESIC_H = 0.1


def _geodesic_acceleration(trial, residual_only: bool, point, v, A, free, box):
    """The geodesic acceleration a of the LM step v from ``point`` = (x, r, J):
    r_vv ≈ (2/h)((r(x + h v) − r)/h − J v) (the residual's second derivative along v),
    a = −A⁻¹ Jᵀ r_vv on the free coordinates (A the damped normal matrix of v); (a, residual
    runs spent). a = 0 without a run when x + h v leaves ``box`` (the step is clipped at a face
    of the box, where the valley's bend is not what limits it; and the model is not run where
    the fit's parameters may not go); None when the residual there is not finite."""
    x, r, J = point
    h = GEODESIC_H
    probe = x + h * v
    if np.any(probe < box[0]) or np.any(probe > box[1]):
        return np.zeros(x.size), 0
    out = trial(probe)
    rh = out if residual_only else out[0]
    rvv = (2.0 / h) * ((rh - r) / h - J @ v)
    if not np.all(np.isfinite(rvv)):
        return None, 1
    a = np.zeros(x.size)
    a[free] = np.linalg.solve(A, -(J.T @ rvv)[free])
    return a, 1


def gauss_newton_within(fraction: float):
    """A ``stop(r, J)`` rule for :func:`levenberg_marquardt`: True when the Gauss–Newton step
    from the point, δ = −J⁺r, lies within ``fraction`` of the parameters' one-SE confidence
    ellipsoid, i.e. its predicted decrease of Σr², ‖Jδ‖², is at most fraction²·s²
    (s² = rᵀr/(N − p)). The minimum is then that close in the metric the data define, in
    every direction at once (a well-determined combination of correlated parameters too,
    which per-parameter SEs would hide; an undetermined direction costs nothing, and its
    parameters' huge SEs are the fit's verdict on them) — whatever LM's damping; an FE forward
    model whose cost moves by 1e-5 of itself with its step sequence never meets a relative
    cost test of 1e-6 there."""
    def stop(r: np.ndarray, J: np.ndarray) -> bool:
        n, p = J.shape
        if n <= p:
            return False
        try:
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
        except np.linalg.LinAlgError:
            return False
        decrease = float(np.sum((J @ step) ** 2))
        s2 = float(r @ r) / (n - p)
        return bool(np.isfinite(decrease) and decrease <= fraction**2 * s2)
    return stop


def scaled_gradient(J: np.ndarray, r: np.ndarray) -> float:
    """max_j |J_jᵀ r| / (‖J_j‖ ‖r‖): the largest cosine between the residual and a Jacobian
    column (0 at a stationary point, scale-free; a column of zeros counts 0)."""
    norms = np.linalg.norm(J, axis=0) * max(float(np.linalg.norm(r)), 1e-300)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(norms > 0.0, np.abs(J.T @ r) / norms, 0.0)
    return float(np.max(cos, initial=0.0))
