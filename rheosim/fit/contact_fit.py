"""Schedule force fit on the exact 1D unilateral model: lift-off, re-contact, creep, in ms.

Quasi-statically and with one Poisson ratio, the FE plate force is g·σ_1D of the plate
displacement with lift-off, free recovery, re-contact and force control included
(:mod:`rheosim.physics.unilateral`): the field is one elastic shape times a scalar. So the
constants of any schedule — TPA with lift-off, creep after a push — are fitted to the
observables of that 1D model (plate force where the plate is displacement-controlled, plate
position where it is force-controlled; ``rheosim.fit.fe_loop.Observations``), each evaluation a
few ms. The FE model then checks the result once (inertia, mesh: the command's job).

Parameters x = (log E_i, log τ_i[, log c_d][, log E_s]), τ_i = c_i/E_i, fitted by the one
Levenberg-Marquardt (``rheosim.fit.force_model``) with forward-difference Jacobians (1D runs
are cheap; events move smoothly with the parameters, located to ~1e-13 of a segment), with its
geodesic acceleration and an active set at the bounds (``GEODESIC``): a creep record's misfit
has its minimum at the end of a long curved valley, along which plain LM crawled.

Search (why it finds the best constants from any start): the relaxation times of the starts
span the whole range the data can inform — from the sample spacing to ``TAU_RANGE`` × the
record (a slow layer far beyond the record still bends the force and the recovery), a
Latin hypercube over log τ plus any warm starts given (the analytic fit before the first
lift-off, a creep step's compliance, the user's initial guess). For each start the moduli are
set equal and scaled by the one factor the data fix (exact for a displacement-controlled
plate: all moduli × k scale the force by k and keep the events). Every start runs
``STAGE_ITER`` LM iterations on at most ``STAGE_SAMPLES`` samples; the best end point is run to
convergence on all samples, and up to ``POLISH`` − 1 distinct rivals near its cost get
2 × ``STAGE_ITER`` iterations there, and the full polish if they undercut it. The result says
how many starts reached the best cost.

Stop rule (a stop that means a minimum): the scaled gradient max_j |J_jᵀr|/(‖J_j‖‖r‖) ≤
``GTOL`` (stationary), or a relative cost decrease ≤ ``FTOL`` (or no descent step left) with a
scaled gradient ≤ ``GTOL_ACCEPT`` or a Gauss–Newton step from the end point within
``ELLIPSOID_ACCEPT`` of the one-SE confidence ellipsoid (its predicted decrease of the misfit
≤ ELLIPSOID_ACCEPT² noise units²: the misfit's kinks at lift-off keep LM from a smaller
gradient where the minimum is 0.2 SE away); otherwise the fit is not converged. Never a step
measured in per-parameter standard errors (those are huge exactly when a parameter is
undetermined; the ellipsoid's metric is the misfit's own). An end by the iteration limit is not
a minimum, whatever its Gauss–Newton step: in a curved valley that step understates what is
left (a creep fit crawling at 100 iterations had a predicted decrease inside 0.25 of the
ellipsoid, Δχ² ≤ 0.06, with 0.21 left and log E₁ 2.2 from the minimum's).

What the data do not bound: profile-likelihood 95 % intervals for the weakly determined
constants (``_profiled``, :mod:`rheosim.fit.profile_likelihood`: a slow layer's c_1 open above,
a fast layer's E_n open above), then the fastest layer's τ profiled at the bottom of the search
(``_open_below``: a layer the data cannot tell from a dashpot; E_n's interval opened above,
a warning, where the intervals cover that fit's other constants, else a reason for a poor
fit — a valley that leaves the profiles' intervals).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, replace

import numpy as np

from rheosim.errors import DataError, FitError, RheosimError
from rheosim.fit import stats
from rheosim.fit.fe_loop import FORCE, LoopFit, Observations, log_estimates, per_kind
from rheosim.fit.force_model import (
    LMSettings,
    gauss_newton_within,
    levenberg_marquardt,
    log_rate_starts,
)
from rheosim.physics.models import ParallelModel
from rheosim.physics.unilateral import unilateral_response

#: Upper end of the relaxation-time search, as a multiple of the record length.
TAU_RANGE = 1000.0
#: LM iterations of each start on the subsample, and the subsample's size.
STAGE_ITER, STAGE_SAMPLES = 10, 300
#: Distinct end points of the stage polished on all samples.
POLISH = 3
#: Stop rules (module docstring) and the iteration limit of the polish.
GTOL, FTOL, GTOL_ACCEPT, MAX_ITER = 1e-7, 1e-10, 1e-3, 100
#: ... or a Gauss–Newton step within this fraction of the one-SE confidence ellipsoid
ELLIPSOID_ACCEPT = 0.25
#: Forward-difference step in the log-parameters.
FD_STEP = 1e-6
#: LM's geodesic acceleration (acceptance ratio), damping factors and active set
#: (``rheosim.fit.force_model.LMSettings``): a creep record's misfit has its minimum at the end
#: of a long curved valley (a fast layer the record barely sees trades its modulus against the
#: slow layers'), along which plain LM crawled ~1e-3 in log-parameters per iteration, two runs
#: each (M3 creep at 1 % / 50 Hz: 736 iterations to the minimum, 31 with these). μ × 2 on a
#: rejected step keeps it from cycling between two values a factor 10 apart; ÷ 10 on an
#: accepted one, not Transtrum's ÷ 3, which took 30-50 % more runs to converge where the misfit
#: is well-behaved (and no fewer along the valleys: 18-54 polish iterations either way).
GEODESIC, MU_UP, MU_DOWN = 0.75, 2.0, 10.0
#: A start "reached the best fit" with a stage cost within AGREE_RTOL of the best stage cost or
#: every log E, log τ within AGREE_LOG of the best fit's (28 %: the stage stops early).
AGREE_RTOL, AGREE_LOG = 1e-3, 0.25
#: Share of the progress that the starts fill (the polish of the best end points the rest).
STARTS_SHARE = 0.8


@dataclass(frozen=True, eq=False)
class ContactForward:
    """The 1D unilateral model's observables at the data: ``g``·σ (N) where ``kind`` is FORCE,
    the body's top displacement e (m; the plate position of a force step) where POSITION.
    ``segments``: the plate history (``rheosim.fit.schedule.plate_segments``)."""

    g: float
    segments: tuple
    time: np.ndarray
    kind: np.ndarray

    def __call__(self, model: ParallelModel) -> np.ndarray:
        r = unilateral_response(model, self.segments, self.time)
        return np.where(self.kind == FORCE, self.g * r.stress, r.body)

    def subsample(self, keep: np.ndarray) -> ContactForward:
        return replace(self, time=self.time[keep], kind=self.kind[keep])


@dataclass(frozen=True)
class ContactOptions:
    """What to fit (``n_layers``, ``dashpot``, ``spring``) and the search (``n_starts``,
    ``seed``, relaxation-time ``bounds`` (s) or None = (sample spacing, TAU_RANGE × record),
    extra ``starts``: models tried as starts too, e.g. warm starts); ``profile``: profile-
    likelihood intervals for the weakly determined constants (False: delta-method only, for
    a fit used for its cost or as a start)."""

    n_layers: int = 2
    dashpot: bool = False
    spring: bool = False
    n_starts: int = 6
    seed: int = 0
    bounds: tuple[float, float] | None = None
    starts: tuple[ParallelModel, ...] = ()
    profile: bool = True


@dataclass(frozen=True)
class _Layout:
    n: int
    dashpot: bool
    spring: bool

    @property
    def size(self) -> int:
        return 2 * self.n + int(self.dashpot) + int(self.spring)

    def model(self, x: np.ndarray) -> ParallelModel:
        v = np.exp(x)
        n = self.n
        E, tau = v[:n], v[n:2 * n]
        k = 2 * n
        return ParallelModel(E=tuple(E), c=tuple(E * tau),
                             dashpot=float(v[k]) if self.dashpot else 0.0,
                             spring=float(v[k + int(self.dashpot)]) if self.spring else 0.0)

    def vector(self, m: ParallelModel) -> np.ndarray:
        E, c = np.asarray(m.E, float), np.asarray(m.c, float)
        extra = ([max(m.dashpot, 1e-300)] if self.dashpot else []) + \
            ([max(m.spring, 1e-300)] if self.spring else [])
        return np.log(np.concatenate([E, c / E, extra]))

    def names(self) -> tuple[str, ...]:
        return tuple([f"E{i + 1}" for i in range(self.n)] + [f"c{i + 1}" for i in range(self.n)]
                     + (["c_d"] if self.dashpot else []) + (["E_s"] if self.spring else []))

    def canonical(self, x: np.ndarray) -> np.ndarray:
        """Layers sorted slowest first (the fits' canonical order)."""
        n = self.n
        order = np.argsort(-x[n:2 * n], kind="stable")
        return np.concatenate([x[:n][order], x[n:2 * n][order], x[2 * n:]])


class _Problem:
    """Scaled residuals and forward-difference Jacobians of one data set, counting runs."""

    def __init__(self, forward: ContactForward, data: Observations, layout: _Layout):
        self.forward, self.data, self.layout = forward, data, layout
        self.runs = 0

    def residual(self, x: np.ndarray) -> np.ndarray:
        self.runs += 1
        try:
            f = self.forward(self.layout.model(x))
        except (FitError, ArithmeticError, ValueError):
            return np.full(self.data.values.size, 1e150)   # a model the 1D run cannot take
        r = (f - self.data.values) / self.data.sigma
        return r if np.all(np.isfinite(r)) else np.full(r.size, 1e150)

    def jacobian(self, x: np.ndarray, r: np.ndarray, columns=None) -> np.ndarray:
        """Forward differences of the residual at x (r = residual(x)) in the coordinates
        ``columns`` (default all)."""
        cols = []
        for j in range(x.size) if columns is None else columns:
            xj = x.copy()
            xj[j] += FD_STEP
            cols.append((self.residual(xj) - r) / FD_STEP)
        return np.column_stack(cols)


def fit_contact(forward: ContactForward, data: Observations,
                options: ContactOptions = ContactOptions(), progress=None) -> LoopFit:
    """Fit a parallel model to schedule observables with the 1D unilateral model (module doc).

    Parameters
    ----------
    forward : :class:`ContactForward` at the data's times and kinds.
    data : :class:`rheosim.fit.fe_loop.Observations` (values, kinds, noise SDs).
    options : :class:`ContactOptions`.
    progress : optional callback receiving the completed fraction in [0, 1] after every start
        (the starts fill 0 to 0.8) and every polished end point (0.8 to 1).

    Returns
    -------
    LoopFit, route "1d-contact", with ``n_starts``, ``n_reached_best``, ``stop_reason`` and
    ``gradient`` (the scaled gradient at the end point).
    """
    t0 = _time.perf_counter()
    layout = _Layout(options.n_layers, options.dashpot, options.spring)
    p = layout.size
    if data.time.size <= p + 1:
        raise DataError(f"need more than {p + 1} observations to fit {p} parameters, got "
                        f"{data.time.size}")
    lo, hi = _box(layout, data, options)
    full = _Problem(forward, data, layout)
    stage = _stage_problem(forward, data, layout)
    starts = _starts(layout, stage, options, lo, hi)
    ends = []
    for x0 in starts:
        res = levenberg_marquardt(stage.residual, x0, lo, hi,
                                  _settings(STAGE_ITER, 1e-2, geodesic=False),
                                  jacobian=stage.jacobian)
        ends.append((res.cost, layout.canonical(res.x)))
        if progress is not None:
            progress(STARTS_SHARE * len(ends) / len(starts))
    ends.sort(key=lambda e: e[0])
    # polish the distinct end points that compete with the best (the others are far up the
    # misfit: a χ² margin of 50 and a factor 4 above the best stage cost)
    picked = [e for e in _distinct(ends, POLISH) if e[0] <= 4.0 * ends[0][0] + 50.0]
    polish = _settings(MAX_ITER, 1e-3)
    best = levenberg_marquardt(full.residual, picked[0][1], lo, hi, polish,
                               jacobian=full.jacobian)
    for k, (_, x0) in enumerate(picked[1:], start=1):
        if progress is not None:
            progress(STARTS_SHARE + (1.0 - STARTS_SHARE) * k / len(picked))
        # a rival gets 2 × STAGE_ITER on all samples, and the full polish only if it then
        # undercuts the best (a flat valley would otherwise cost MAX_ITER iterations each)
        res = levenberg_marquardt(full.residual, x0, lo, hi,
                                  _settings(2 * STAGE_ITER, 1e-3), jacobian=full.jacobian)
        if res.cost < best.cost * (1.0 - 1e-9):
            res = levenberg_marquardt(full.residual, res.x, lo, hi, polish,
                                      jacobian=full.jacobian)
            best = res if res.cost < best.cost else best
    x = layout.canonical(best.x)
    stage_costs = np.array([e[0] for e in ends])
    x_stage = np.array([e[1] for e in ends])
    near = np.max(np.abs(x_stage[:, :2 * layout.n] - x[None, :2 * layout.n]), axis=1) < AGREE_LOG
    reached = int(np.sum(near | (stage_costs <= stage_costs[0] * (1 + AGREE_RTOL))))
    run = dict(converged=accepted(best), iterations=best.n_iter, runs=0,
               start=layout.model(starts[0]), n_starts=len(starts), reached=max(reached, 1),
               reason=best.reason, gradient=best.gradient, wall=0.0)
    if options.profile:
        fit, x = _profiled(full, layout, x, (lo, hi), run, polish, options.bounds is None)
        # the fastest layer against a dashpot (_open_below): the profile's intervals are
        # those of the weak constants one at a time; a valley from the minimum to a dashpot
        # can leave constants the profile judged well determined outside what the data admit
        r = full.residual(x)
        dashpot = _open_below(full, x, float(r @ r), lo, hi)
        if dashpot is not None:
            fit = _dashpot_like(fit, layout, *dashpot,
                                tau_min=float(np.exp(lo[2 * layout.n - 1])))
        # and the slowest against a spring (_open_above), its mirror
        spring = _open_above(full, x, float(r @ r), lo, hi)
        if spring is not None:
            fit = _spring_like(fit, layout, *spring, tau_max=float(np.exp(hi[layout.n])),
                               q2=stats.t_quantile(max(data.time.size - x.size, 1)) ** 2)
    else:
        r = full.residual(x)
        fit = _result(layout, x, r, full.jacobian(x, r), data, run)
    if progress is not None:
        progress(1.0)
    return replace(fit, n_fe_runs=full.runs + stage.runs, wall_time=_time.perf_counter() - t0)


def _settings(max_iter: int, mu0: float, geodesic: bool = True) -> LMSettings:
    """The LM settings of the contact-fit runs: the module's stop rules, ``max_iter``
    iterations, first damping ``mu0``, the active set, and the geodesic acceleration with its
    damping factors (``GEODESIC``) unless ``geodesic`` is False: the stage's ten iterations
    per start only rank the starts, and plain LM ranks them as well for fewer runs (the same
    minima on the audit's creep cases; the sample TPA's fit 594 runs against 681)."""
    if not geodesic:
        return LMSettings(FTOL, max_iter, gtol=GTOL, mu0=mu0, active_set=True)
    return LMSettings(FTOL, max_iter, gtol=GTOL, mu0=mu0, geodesic=GEODESIC, mu_up=MU_UP,
                      mu_down=MU_DOWN, active_set=True)


def accepted(res) -> bool:
    """Whether an LM end point (:class:`rheosim.fit.force_model.LMResult`) is a minimum by the
    module's stop rule."""
    if res.reason == "gradient":
        return True
    if res.reason not in ("cost", "no descent", "step"):
        return False
    if res.gradient <= GTOL_ACCEPT:
        return True
    return (res.r is not None and res.J is not None
            and gauss_newton_within(ELLIPSOID_ACCEPT)(res.r, res.J))


def _profiled(full: _Problem, layout: _Layout, x: np.ndarray, box: tuple, run: dict,
              polish: LMSettings, sampling: bool) -> tuple[LoopFit, np.ndarray]:
    """The LoopFit of the end point x with profile-likelihood intervals for its weakly
    determined constants (:mod:`rheosim.fit.profile_likelihood`): each E_i, c_i, c_d, E_s
    held in turn, the others refitted by LM in x = (log E, log τ, …) with forward differences,
    each τ_i free within its search bounds (``sampling``: the lower one is the sample
    spacing). A layer too slow for the record (τ_1 reaches the top of the search, c_1 open
    above) and one too fast for the sampling (τ_i reaches the bottom, E_i open above) are
    cases of it. A profile point below the fit's misfit restarts the polish there (``run``:
    the statistics' bookkeeping, updated), at most RESTARTS times; after that a note says so
    and the intervals stay delta-method. Returns (the LoopFit, its end point x)."""
    from rheosim.fit import profile_likelihood as pl

    lo, hi = box
    n, p, names = layout.n, layout.size, layout.names()
    coords = [pl.Coordinate(names[i], np.eye(p)[i], i, i, "E") for i in range(n)]
    coords += [pl.Coordinate(names[n + i], np.eye(p)[i] + np.eye(p)[n + i], i, i, "c")
               for i in range(n)]
    coords += [pl.Coordinate(names[k], np.eye(p)[k], k) for k in range(2 * n, p)]

    def limit(k: int, side: int) -> tuple[str, str]:
        if n <= k < 2 * n:
            tau = float(np.exp(lo[k] if side < 0 else hi[k]))
            return pl.relaxation_limit(k - n + 1, side, tau, sampling)
        return pl.box_limit(names[k] if k < n or k >= 2 * n else names[k - n])

    misfit = pl.Misfit(full.residual, lo, hi, limit, fd_step=FD_STEP,
                       log_tau=np.eye(p)[n:2 * n])
    for attempt in range(pl.RESTARTS + 1):
        r = full.residual(x)
        J = full.jacobian(x, r)
        fit = _result(layout, x, r, J, full.data, run)
        dof = max(full.data.time.size - p, 1)
        wald = pl.Wald(fit.values, fit.standard_errors, fit.ci95_low, fit.ci95_high, dof,
                       stats.t_quantile(dof))
        out = pl.profiled_intervals(misfit, x, J, coords, wald)
        if out.better is None:
            return replace(fit, ci95_low=out.low, ci95_high=out.high, bound_notes=out.notes,
                           profiled=out.profiled), x
        if attempt == pl.RESTARTS:
            break
        res = levenberg_marquardt(full.residual, np.clip(out.better, lo, hi), lo, hi, polish,
                                  jacobian=full.jacobian)
        x = layout.canonical(res.x)
        run = {**run, "converged": accepted(res), "iterations": run["iterations"] + res.n_iter,
               "reason": res.reason, "gradient": res.gradient}
    return replace(fit, bound_notes=(pl.not_minimum_note(),)), x


def _open_below(full: _Problem, x: np.ndarray, cost: float, lo, hi):
    """The profile of the fastest layer's relaxation time at the bottom of its search (the
    sample spacing by default): the fit with τ_n fixed at the lower bound, the others refitted.
    There the layer is nearly a dashpot of viscosity c_n (it relaxes within a sample), and
    E_n → ∞ costs nothing; when that fit's misfit is within q² noise units of the best (as
    :func:`_profile_at`) the data cannot tell the layer from a dashpot, whatever the
    delta-method interval at the minimum says (:func:`_dashpot_like` then): a creep record
    whose fast layer relaxes within the first samples lies in a valley that runs from two slow
    layers to a slow layer and a dashpot within ~2 noise units (M3 at 1 % / 50 Hz: 1.5).
    (Δχ², the end point x), or None when the data bound τ_n from below or τ_n is at the bound
    already (a poor fit by the bound check)."""
    n = full.layout.n
    j = 2 * n - 1
    if n < 1 or x[j] <= lo[j] + 1e-9 * max(abs(lo[j]), 1.0):
        return None
    return _profile_at(full, x, cost, j, lo[j], (lo, hi))


#: the slowest layer is tried as a spring (:func:`_open_above`) when its τ is at least this
#: share of the record
SPRING_CHECK_TAU = 0.2


def _open_above(full: _Problem, x: np.ndarray, cost: float, lo, hi):
    """The mirror of :func:`_open_below` for the slowest layer: the fit with τ_1 fixed at the
    top of its search, the others refitted from the minimum. There layer 1 is nearly a spring
    of modulus E_1 over the record and c_1 → ∞ costs nothing; when that fit's misfit is within
    q² noise units of the best, the data cannot tell the layer from a spring
    (:func:`_spring_like`). The profile of c_1 from the minimum need not get there: an
    independent check's TPA of a spring and two layers, fitted with three, had the spring as
    its truth 2.07 noise units² above the minimum, yet c_1's profile stopped at a ridge between
    (c_1 [1.3e6, 3.6e6] Pa·s for ∞, E_1 1.57e4 [1.49e4, 2.18e4] Pa for the spring's 1e4), status
    ok. (Δχ², the end point x), or None when the data bound τ_1 from above, τ_1 is below
    SPRING_CHECK_TAU of the record (the check would cost a refit for nothing) or at the bound
    already (the profile's own case), or the model has a spring (fit.spring)."""
    n = full.layout.n
    j = n  # log τ_1: the layers are canonical, slowest first
    span = float(np.ptp(full.data.time)) if full.data.time.size else 0.0
    if (n < 1 or full.layout.spring or x[j] >= hi[j] - 1e-9 * max(abs(hi[j]), 1.0)
            or not np.exp(x[j]) >= SPRING_CHECK_TAU * span):
        return None
    found = _profile_at(full, x, cost, j, hi[j], (lo, hi))
    if found is None:
        return None
    # on to that valley's own minimum (the profile stops as soon as it is within q²), and its
    # local quadratic: the constants its remaining budget q² − rise admits there
    _, x_top = _profile_at(full, found[1], cost, j, hi[j], (lo, hi), early=False)
    free = np.array([k for k in range(x.size) if k != j])
    r = full.residual(x_top)
    cov = np.zeros((x.size, x.size))
    cov[np.ix_(free, free)] = stats.covariance_log(full.jacobian(x_top, r, free), cost)
    dof = max(full.data.time.size - x.size, 1)
    return (float(r @ r) - cost) / max(cost / dof, 1e-300), x_top, cov


def _spring_like(fit: LoopFit, layout: _Layout, rise: float, x_top: np.ndarray,
                 cov_top: np.ndarray, tau_max: float, q2: float) -> LoopFit:
    """``fit`` for a slowest layer the data cannot tell from a spring (:func:`_open_above`):
    c_1's interval opened above and every other interval widened to hold what that valley
    admits — its minimum x_top (rise noise units² above the best) and, in its local quadratic
    (``cov_top``, the log covariance with τ_1 fixed), the constants within the remaining
    q² − rise —, with a note (a point within q² of the minimum lies inside each constant's 95 %
    profile region, which the profile from the minimum, stopped at a ridge, did not reach);
    poor when that valley's misfit is lower than the reported one (the best fit then lies at
    the bound of the search)."""
    n = layout.n
    where = (f"with τ1 = c1/E1 fixed at the top of the search ({tau_max:.4g} s, nearly a "
             "spring of modulus E1 over the record)")
    if rise < 0.0:
        note = (f"layer 1 cannot be told from a spring: {where} the misfit is lower than at "
                f"the constants given, by {-rise:.2g} noise units², so the best fit lies at the "
                "bound of the search (a longer hold or the recovery would measure c1)")
        return replace(fit, poor_notes=fit.poor_notes + (note,))
    top = _natural(layout, x_top)
    T = np.eye(layout.size)
    T[n:2 * n, :n] = np.eye(n)       # log c = log E + log τ
    half = np.sqrt(max(q2 - rise, 0.0) * np.clip(np.diag(T @ cov_top @ T.T), 0.0, None))
    with np.errstate(over="ignore"):
        top_low, top_high = top * np.exp(-half), top * np.exp(half)
    low, high = np.array(fit.ci95_low, dtype=float), np.array(fit.ci95_high, dtype=float)
    names = list(fit.parameter_names)
    others = [k for k in range(top.size) if k != n]
    outside = [names[k] for k in others
               if not (low[k] <= top_low[k] and top_high[k] <= high[k])]
    if np.isinf(high[n]) and not outside:
        return fit  # the profile likelihood opened c1 already, and covers that valley
    low[others] = np.minimum(low[others], top_low[others])
    high[others] = np.maximum(high[others], top_high[others])
    high[n] = np.inf
    note = (f"c1 is bounded only from below: {where} the misfit rises by only {rise:.2g} noise "
            "units² (< the 95 % quantile²), so the data do not exclude a layer as slow as "
            "that; c1's interval is open above")
    if outside:
        note += (f", and the intervals of {', '.join(outside)} are widened to hold what that "
                 "valley admits (the way to it passes a ridge the profile from the minimum "
                 "stopped at)")
    note += " (a longer hold or the recovery would measure it)"
    return replace(fit, ci95_low=low, ci95_high=high, bound_notes=fit.bound_notes + (note,))


def _profile_at(full: _Problem, x: np.ndarray, cost: float, j: int, value: float, box,
                early: bool = True):
    """The fit from x with coordinate j fixed at ``value``, the others refitted within ``box``
    = (lo, hi): (Δχ² over ``cost`` in noise units, the end point) when below q² (q the 95 % t
    quantile), else None; ``early``: stopped as soon as it is below q² (False: on to the
    minimum)."""
    lo, hi = box
    free = np.array([k for k in range(x.size) if k != j])

    def fixed(y: np.ndarray) -> np.ndarray:
        z = x.copy()
        z[free], z[j] = y, value
        return z

    def residual(y: np.ndarray) -> np.ndarray:
        return full.residual(fixed(y))

    def jacobian(y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return full.jacobian(fixed(y), r, free)

    dof = max(full.data.time.size - x.size, 1)
    s2, q2 = max(cost / dof, 1e-300), stats.t_quantile(dof) ** 2

    def within(r: np.ndarray, J: np.ndarray) -> bool:
        return float(r @ r) < cost + q2 * s2        # the verdict is in: not bounded

    # to the profile's minimum (an end short of it would take a valley the data do not bound
    # for a bounded one), or until it is within q² of the best
    res = levenberg_marquardt(residual, x[free], lo[free], hi[free],
                              _settings(MAX_ITER, 1e-3), jacobian=jacobian,
                              stop=within if early else None)
    rise = (float(res.cost) - cost) / s2
    return (rise, fixed(res.x)) if rise < q2 else None


def _dashpot_like(fit: LoopFit, layout: _Layout, rise: float, x_bottom: np.ndarray,
                  tau_min: float) -> LoopFit:
    """``fit`` for a fastest layer the data cannot tell from a dashpot (:func:`_open_below`:
    the fit with τ_n at the bottom of the search within q² of the best). When the intervals
    already cover that fit's constants (E_n aside: it goes up as τ_n goes down), E_n's interval
    is opened above, with a note (a wide valley the delta method spans: M2 creep at 5 % /
    10 Hz). When some lie outside, the valley runs beyond the confidence ellipsoid — a creep
    whose fast layer relaxed before the record starts: the minimum is two slow layers, c_n a
    factor 40 from that fit's — and no interval from the minimum says what the data admit:
    the fit is poor (``poor_notes``), naming them. Poor too when that fit's misfit is lower
    than the reported one (the search's best is then not the minimum, which lies at the bound:
    2 of 8 seeds of a 1 % creep at 40 and 25 Hz, by 1.9 and 1.7 noise units²)."""
    n = layout.n
    where = (f"with τ{n} = c{n}/E{n} fixed at the bottom of the search ({tau_min:.4g} s, "
             f"relaxed within a sample: nearly a dashpot of viscosity c{n})")
    if rise < 0.0:
        note = (f"layer {n} cannot be told from a dashpot: {where} the misfit is lower than at "
                f"the constants given, by {-rise:.2g} noise units², so the best fit lies at the "
                "bound of the search (fit one layer fewer, or with fit.dashpot; or data that "
                "resolve the fast response)")
        return replace(fit, poor_notes=fit.poor_notes + (note,))
    bottom = _natural(layout, x_bottom)
    covered = (fit.ci95_low <= bottom) & (bottom <= fit.ci95_high)
    covered[n - 1] = True
    head = f"{where} the misfit rises by only {rise:.2g} noise units² (< the 95 % quantile²)"
    if covered.all():
        if np.isinf(fit.ci95_high[n - 1]):
            return fit          # the profile likelihood opened E_n already, with its note
        high = fit.ci95_high.copy()
        high[n - 1] = np.inf
        note = (f"E{n} is bounded only from below: {head}, so the data do not exclude a "
                f"faster, stiffer layer {n}; E{n}'s interval is open above (the others "
                "include that fit; faster sampling of the fast response would measure it)")
        return replace(fit, ci95_high=high, bound_notes=fit.bound_notes + (note,))
    outside = ", ".join(fit.parameter_names[k] for k in np.flatnonzero(~covered))
    note = (f"layer {n} cannot be told from a dashpot: {head}, and that fit's {outside} lie "
            "outside their 95 % intervals, so the intervals do not cover what the data admit "
            f"and E{n} is not determined (fit one layer fewer, or with fit.dashpot; or data "
            "that resolve the fast response)")
    return replace(fit, poor_notes=fit.poor_notes + (note,))


def _natural(layout: _Layout, x: np.ndarray) -> np.ndarray:
    """(E, c[, c_d][, E_s]) of the fit vector x (log c = log E + log τ)."""
    n = layout.n
    T = np.eye(layout.size)
    T[n:2 * n, :n] = np.eye(n)
    return np.exp(T @ x)


def _stage_problem(forward, data: Observations, layout: _Layout) -> _Problem:
    """The problem on at most STAGE_SAMPLES samples, strided per observable kind."""
    keep = np.zeros(data.time.size, dtype=bool)
    for k in np.unique(data.kind):
        idx = np.flatnonzero(data.kind == k)
        step = max(1, int(np.ceil(idx.size * np.unique(data.kind).size / STAGE_SAMPLES)))
        keep[idx[::step]] = True
    sub = Observations(data.time[keep], data.values[keep], data.kind[keep], data.sigma[keep])
    return _Problem(forward.subsample(keep), sub, layout)


def _box(layout: _Layout, data: Observations, options: ContactOptions):
    """Bounds of x: log τ within the relaxation-time bounds, log moduli within ±46 (e^46 ≈
    1e20) of 1 Pa·(scale) — wide: the moduli are scaled by the data at every start."""
    tau_lo, tau_hi = _tau_bounds(data.time, options.bounds)
    n = layout.n
    lo = np.full(layout.size, np.log(1e-6))
    hi = np.full(layout.size, np.log(1e15))
    lo[n:2 * n], hi[n:2 * n] = np.log(tau_lo), np.log(tau_hi)
    if layout.dashpot:
        lo[2 * n], hi[2 * n] = np.log(1e-6), np.log(1e20)
    return lo, hi


def _tau_bounds(time: np.ndarray, bounds) -> tuple[float, float]:
    if bounds is not None:
        a, b = (float(v) for v in bounds)
        if not 0.0 < a < b < np.inf:
            raise FitError(f"relaxation-time bounds must satisfy 0 < lower < upper (s), got "
                           f"{(a, b)}")
        return a, b
    dt = float(np.min(np.diff(np.unique(time)))) if time.size > 1 else 1e-3
    return dt, TAU_RANGE * float(np.ptp(time))


def _starts(layout: _Layout, prob: _Problem, options: ContactOptions, lo, hi) -> list:
    """The start vectors: warm starts, then a Latin hypercube over log τ with equal moduli,
    each scaled by the one factor the data fix (module docstring)."""
    n = layout.n
    out = []
    for m in options.starts:
        if m is not None and m.n == n:
            out.append(np.clip(layout.vector(_with_layout(m, layout)), lo, hi))
    rate_lo, rate_hi = -hi[n], -lo[n]
    for rates in log_rate_starts(n, options.n_starts, rate_lo, rate_hi, options.seed):
        x = np.zeros(layout.size)
        x[n:2 * n] = -rates
        if layout.dashpot:
            x[2 * n] = float(np.median(-rates))       # c_d ~ E τ of a middle layer
        if layout.spring:
            x[-1] = np.log(0.1)
        out.append(x)
    return [_scaled_start(prob, x, lo, hi) for x in out]


def _with_layout(m: ParallelModel, layout: _Layout) -> ParallelModel:
    """A warm-start model with the fitted layout's dashpot/spring (small if it had none)."""
    scale = float(np.sum(m.E))
    tau = float(np.median(np.asarray(m.c) / np.asarray(m.E)))
    return ParallelModel(E=m.E, c=m.c,
                         dashpot=(m.dashpot or 0.1 * scale * tau) if layout.dashpot else 0.0,
                         spring=(m.spring or 0.05 * scale) if layout.spring else 0.0)


def _scaled_start(prob: _Problem, x: np.ndarray, lo, hi) -> np.ndarray:
    """x with every modulus times the k that best matches the data: forces scale as k and
    positions as 1/k (exactly so when the plate is displacement-controlled)."""
    n, lay = prob.layout.n, prob.layout
    moduli = np.r_[np.arange(n), np.arange(2 * n, lay.size)]
    try:
        f = prob.forward(lay.model(x))
    except (RheosimError, ArithmeticError, ValueError):
        return np.clip(x, lo, hi)                        # a start the 1D run cannot take
    y, s, force = prob.data.values, prob.data.sigma, prob.data.kind == FORCE

    def cost(logk):
        k = np.exp(logk)
        pred = np.where(force, k * f, f / k)
        return float(np.sum(((pred - y) / s) ** 2))

    grid = np.linspace(-46.0, 46.0, 185)
    costs = [cost(v) for v in grid]
    j = int(np.argmin(costs))
    a, b = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    for _ in range(40):                                  # golden section within the bracket
        m1, m2 = a + 0.382 * (b - a), a + 0.618 * (b - a)
        if cost(m1) < cost(m2):
            b = m2
        else:
            a = m1
    out = x.copy()
    out[moduli] += 0.5 * (a + b)
    return np.clip(out, lo, hi)


def _distinct(ends: list, k: int) -> list:
    """The k lowest-cost end points that differ by > 0.05 in some log-parameter."""
    picked = []
    for cost, x in ends:
        if all(np.max(np.abs(x - y)) > 0.05 for _, y in picked):
            picked.append((cost, x))
        if len(picked) == k:
            break
    return picked


def _result(layout: _Layout, x, r, J, data: Observations, run: dict) -> LoopFit:
    """Statistics in (log E, log c): log c = log E + log τ is linear, so J and Cov transform by
    a constant matrix; natural covariance by the delta method."""
    n = layout.n
    T = np.eye(layout.size)
    T[n:2 * n, :n] = np.eye(n)                           # (log E, log c) = T (log E, log τ)
    cost = float(r @ r)
    cov_x = stats.covariance_log(J, cost)
    values, se, lo, hi, cov = log_estimates(T @ x, stats.linear_covariance(T, cov_x),
                                            data.time.size)
    rmse, noise, r2 = per_kind(r, data)
    warnings = () if run["converged"] else (
        f"the fit did not reach a stationary point (stopped by '{run['reason']}' after "
        f"{run['iterations']} iterations, scaled gradient {run['gradient']:.2g})",)
    return LoopFit(model=layout.model(x), parameter_names=layout.names(), values=values,
                   standard_errors=se, ci95_low=lo, ci95_high=hi,
                   correlation=stats.correlation(cov), cost=cost, rmse=rmse, noise=noise,
                   n_samples=int(data.time.size), n_iterations=int(run["iterations"]),
                   converged=bool(run["converged"]), n_fe_runs=int(run["runs"]),
                   wall_time=float(run["wall"]), start=run["start"], route="1d-contact",
                   warnings=warnings, n_starts=int(run["n_starts"]),
                   n_reached_best=int(run["reached"]), stop_reason=str(run["reason"]),
                   gradient=float(run["gradient"]), r_squared=r2,
                   information_condition=stats.information_condition(J))


def creep_start(time: np.ndarray, position: np.ndarray, stress: float, n_layers: int,
                dashpot: bool, start_position: float = 0.0) -> ParallelModel | None:
    """A start model from one creep step by variable projection of its compliance.

    Under a constant stress q (= F/g, Pa·m) from rest, a parallel model of n Maxwell branches
    creeps as its serial equivalent (Eqs. 2-14, ``rheosim.physics.conversion``): without a
    parallel dashpot n−1 Kelvin elements in series with a Maxwell element,
    e/q = J₀ + t/η + Σ_k J_k (1 − e^{−t/λ_k}); with one, n Kelvin elements and a dashpot (no
    J₀). Given the retardation times λ_k the compliances are linear (NNLS); the λ_k are searched
    on a log grid from the sample spacing to 10 × the step. The best serial model, converted to
    the parallel one, is the start; None when no combination has every compliance positive.

    time : (N,) s from the step's start; position : (N,) plate positions, m (positive down);
    start_position : the position before the step, m (subtracted: memory neglected).
    """
    from itertools import combinations

    from scipy.optimize import nnls

    from rheosim.physics.conversion import to_parallel
    from rheosim.physics.models import SerialModel

    t = np.asarray(time, dtype=float)
    y = (np.asarray(position, dtype=float) - start_position) / float(stress)
    if t.size < 2 * n_layers + 2 or not np.all(np.isfinite(y)) or stress <= 0:
        return None
    kelvins = n_layers if dashpot else n_layers - 1
    dt = float(np.min(np.diff(np.unique(t)))) if t.size > 1 else 1e-3
    grid = np.geomspace(max(dt, 1e-6), 10.0 * float(t.max()), 30 if kelvins <= 2 else 12)
    fixed = [t] if dashpot else [np.ones_like(t), t]
    best = None
    for lam in combinations(grid, kelvins):
        A = np.column_stack(fixed + [-np.expm1(-t / v) for v in lam])
        scale = np.linalg.norm(A, axis=0)
        coef, res = nnls(A / scale, y)
        coef = coef / scale
        if np.any(coef > 0) and (best is None or res < best[0]):
            best = (res, coef, lam, np.max(np.abs(A), axis=0))
    if best is None:
        return None
    _, coef, lam, size = best
    # an element NNLS switched off gets a small compliance (a start needs every element):
    # 1e-3 of the largest element's contribution to the creep
    coef = np.maximum(coef, 1e-3 * np.max(coef * size) / np.maximum(size, 1e-300))
    if dashpot:
        flow, kel = coef[0], coef[1:]
        serial = SerialModel(E=tuple(1.0 / kel), c=tuple(np.array(lam) / kel),
                             dashpot=1.0 / flow)
    else:
        j0, flow, kel = coef[0], coef[1], coef[2:]
        serial = SerialModel(E=tuple(1.0 / kel), c=tuple(np.array(lam) / kel),
                             dashpot=1.0 / flow, spring=1.0 / j0)
    try:
        return to_parallel(serial)
    except (RheosimError, ArithmeticError, ValueError, np.linalg.LinAlgError):
        return None
