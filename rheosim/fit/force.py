"""Force fit: minimise Eq. 33 over E_i, c_i with the analytic plate force of Eqs. 31-32.

The plate force of a generalized parallel model pushed at speed v for t_p and held for t_h is

    F(t) = g v [ Σ_i c_i φ_i(t) + c_d ψ(t) ],     (Eqs. 31-32, with the dashpot term of Eq. 20)
    φ_i(t) = 1 − e^{−r_i t}                       (0 ≤ t ≤ t_p),
    φ_i(t) = (1 − e^{−r_i t_p}) e^{−r_i (t − t_p)}  (t_p < t ≤ t_p + t_h),
    ψ(t) = 1 for t ≤ t_p, 0 after,

with r_i = E_i / c_i and g the plate-force factor of the mesh at the fitted Poisson ratio
(plate force of M_γ v_push per unit viscous modulus and unit speed, in m). During loading a
dual-moduli branch has viscosity c_i + α_i, so the force fit always returns loading viscosities.

Numerics (free mode). The model is linear in the c_i given the rates, so the fit is separable:
variable projection (Golub-Pereyra) over the log-rates only, the c_i solved by linear least
squares (NNLS when a c_i would turn negative) at every evaluation, with the exact VarPro
Jacobian and a small bounded Levenberg-Marquardt solver. Deterministic multi-start: one evenly
spread start plus a seeded Latin hypercube over the log-rates within the relaxation-time bounds
(and the user's initial guess, if given). The starts run on a strided subsample of at most
``STAGE_SAMPLES`` samples (the basins do not depend on the sampling density), first without
c ≥ 0 (smooth; NNLS-zeroed layers would stall their rates) and then, if a c ended ≤ 0, with it;
a start that comes within ``MERGE_TOL`` (every log-rate) of an earlier end point is merged
with it. The end points are costed on all samples and the best one is polished on all samples
(profiled: the time is ~15 evaluations per start, each dominated by numpy call overhead on
these small arrays, so fewer evaluations and cheaper small solves are what counts). Fixed-Σc
mode: the same VarPro, the
c_i solving the linear least-squares problem with the equality Σc = S eliminated (and c ≥ 0 by
an active set) — ``ForceProblem.varpro_fixed``. Only when a layer vanishes (c_i = 0) is the
full problem (log-rates and log c or softmax weights of Σc) polished by
``scipy.optimize.least_squares``. The model and solver pieces live in
:mod:`rheosim.fit.force_model`.

Canonical order: layers are reported by decreasing relaxation time τ_i = c_i/E_i, slowest first
(the layout of the paper's Table I, where layer 1 is the slow one).
"""

from __future__ import annotations

import time as _time
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares

from rheosim.errors import DataError, FitError
from rheosim.fe.protocol import Protocol
from rheosim.fit import stats
from rheosim.fit.force_model import (
    ForceProblem,
    LMSettings,
    force_basis,
    levenberg_marquardt,
    log_rate_starts,
    rate_bounds,
    surrogate_force,
)
from rheosim.fit.force_result import REACH_RTOL, ForceFit, LayerSelection
from rheosim.fit.options import FitOptions, ForceErrors
from rheosim.fit.schedule import DisplacementSchedule, as_schedule, check_full_contact
from rheosim.physics.models import ParallelModel

__all__ = ["FitOptions", "ForceErrors", "ForceFit", "LayerSelection", "fit_force",
           "fit_force_schedule", "force_basis", "select_layers", "surrogate_force"]

#: Largest number of samples used to compare the multi-start runs (free mode).
STAGE_SAMPLES = 300
#: Relative cost-decrease tolerance of the multi-start runs (the polish uses 1e-14).
STAGE_FTOL = 1e-9
#: Distance in every log-rate within which a start is merged with an earlier end point.
MERGE_TOL = 0.1
#: Relative step of Σc in the refits that give ∂log θ̂/∂log Σc (fixed-Σc mode).
SUM_STEP = 1e-3
#: Half-width of the bounds on the log of the linear parameters (a factor e^40 ≈ 2e17).
LOG_C_RANGE = 40.0


def _validate(time, force, g, schedule: DisplacementSchedule):
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    if t.ndim != 1 or f.shape != t.shape:
        raise DataError("time and force must be 1-D arrays of equal length, got "
                        f"{t.shape} and {f.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))):
        raise DataError("time and force must be finite (found NaN or inf)")
    if t.size > 1 and np.any(np.diff(t) <= 0.0):
        raise DataError("force sample times must be strictly increasing")
    if not np.isfinite(g) or g <= 0.0:
        raise FitError(f"g must be a positive finite number, got {g!r}")
    keep = (t >= 0.0) & (t <= schedule.end * (1.0 + 1e-12))
    return t[keep], f[keep]


def _push_hold_schedule(protocol: Protocol) -> DisplacementSchedule:
    protocol.require_push_hold("the force fit")
    speed, push_time, hold_time = protocol.speed, protocol.push_time, protocol.hold_time
    for name, v in (("speed", speed), ("push_time", push_time)):
        if not np.isfinite(v) or v <= 0.0:
            raise FitError(f"{name} must be a positive finite number, got {v!r}")
    if not np.isfinite(hold_time) or hold_time < 0.0:
        raise FitError(f"hold_time must be >= 0 s, got {hold_time!r}")
    return DisplacementSchedule.ramp_hold(speed, push_time, hold_time)


def fit_force(
    time: np.ndarray,
    force: np.ndarray,
    g: float,
    protocol: Protocol,
    options: FitOptions = FitOptions(),
    viscosity_sum: float | None = None,
    shape=None,
    errors: ForceErrors = ForceErrors(),
) -> ForceFit:
    """Fit n Maxwell layers (and optionally a parallel dashpot) to a measured plate force (Eq. 33).

    The paper's push-hold case of :func:`fit_force_schedule` (the same code path, the schedule
    d = V t then held; Eqs. 31-32), plus the shape fit's mesh check and uncertainties.

    Parameters
    ----------
    time, force : (N,) sample times in s and plate force in N (positive compressing). Only samples
        with 0 ≤ t ≤ t_p + t_h are used.
    g : plate-force factor of the mesh at the fitted Poisson ratio, m (FE ``plate_force_factor``).
    protocol : the test (:class:`rheosim.fe.protocol.Protocol`); must be push-hold (its speed,
        t_p and t_h enter Eqs. 31-32), else ProtocolError.
    options : n_layers, dashpot, seed, n_starts, bounds, initial (:class:`FitOptions`).
    viscosity_sum : None = mode (a), free; a value (Pa·s) = mode (b), Σc_i (+ c_d) fixed to it
        (e.g. from :func:`rheosim.fit.shape.fit_shape`).
    shape : the ShapeFit g came from (optional); its mesh check (``g_mesh_change``,
        ``mesh_systematic_rel``, ``warnings``) is copied into the result, and for a continuum
        shape fit its mesh uncertainty (of g; with Σc fixed, the larger of g's and Σc's) goes
        into the intervals (:func:`with_mesh_uncertainty`).
    errors : standard uncertainties of the fixed inputs (:class:`ForceErrors`). g scales the
        whole force, so ``g_se`` adds s_g² v vᵀ to Cov(log θ), v = ∂log θ̂/∂log g from the
        implicit-function theorem (v = −1 for every parameter in the free mode).
        ``viscosity_sum_se`` (fixed-Σc mode only) adds s_S² u uᵀ, u = ∂log θ̂/∂log Σc from two
        warm-started refits at Σc(1 ± ``SUM_STEP``); g's and Σc's errors are treated as
        independent. ``g_mesh_se`` is reported as ``mesh_rel_se`` and combined into the
        intervals only.

    Returns
    -------
    ForceFit with the best start, how many starts reached it (cost within ``REACH_RTOL``),
    e(θ) in N², RMSE, R², Jacobian standard errors (delta method) and 95% intervals (log
    space, t quantile q: [θ e^{−q se/θ}, θ e^{q se/θ}]), correlations, AIC/BIC.
    """
    t0 = _time.perf_counter()
    schedule = _push_hold_schedule(protocol)
    fit, prob, profiled = _fit_schedule(time, force, g, schedule, options, viscosity_sum, errors,
                                        t0)
    fit = profiled(fit) if options.profile else fit
    fit = replace(fit, speed=float(protocol.speed), push_time=float(protocol.push_time),
                  hold_time=float(protocol.hold_time))
    return _with_shape_check(fit, prob, g, shape, errors.g_mesh_se)


def fit_force_schedule(
    time: np.ndarray,
    force: np.ndarray,
    g: float,
    schedule: DisplacementSchedule | Protocol,
    options: FitOptions = FitOptions(),
    viscosity_sum: float | None = None,
    errors: ForceErrors = ForceErrors(),
    allow_lift_off: bool = False,
) -> ForceFit:
    """The analytic route for any displacement-controlled schedule: F(t) = g · σ_1D(d(t)).

    The same variable projection, multi-start, bounds and statistics as :func:`fit_force` (which
    is the push-hold case of this function), with the basis columns g c_i φ_i(t), φ_i the exact
    convolution of ḋ with e^{−r_i(t−s)} (:func:`rheosim.fit.force_model.schedule_basis`), and
    g c_d ḋ(t) for a parallel dashpot.

    Parameters
    ----------
    time, force : (N,) sample times in s and plate force in N; samples with 0 ≤ t ≤ the last
        knot are used.
    g : plate-force factor at the fitted Poisson ratio, m.
    schedule : a :class:`~rheosim.fit.schedule.DisplacementSchedule` (plate displacement d(t),
        m, positive down), or a Protocol (through ``schedule_from_protocol``: ProtocolError for
        a force-controlled phase).
    options, viscosity_sum, errors : as :func:`fit_force` (``errors.g_mesh_se`` included).
    allow_lift_off : the analytic route holds only while the whole plate is in contact. After
        the fit, :func:`~rheosim.fit.schedule.check_full_contact` checks that the fitted model's
        1D stress is never tensile over the schedule; if it is, FitError (use the FE-in-the-loop
        route, ``rheosim.fit.fe_loop``) unless ``allow_lift_off`` (then a warning in the fit).

    Returns
    -------
    ForceFit with ``route`` = "analytic", ``schedule`` and ``contact`` (the check) set; ``speed``
    is the schedule's reference speed, ``push_time``/``hold_time`` its moving/resting time.
    """
    t0 = _time.perf_counter()
    sched = as_schedule(schedule)
    fit, prob, profiled = _fit_schedule(time, force, g, sched, options, viscosity_sum, errors,
                                        t0)
    contact = check_full_contact(fit.model, sched, prob.t)
    # profile-likelihood intervals only where the route applies (a fit that lifts off is a
    # start for the 1D-contact route, whose intervals are its own)
    fit = profiled(fit) if options.profile and contact.full_contact else fit
    fit = replace(fit, contact=contact)
    if not contact.full_contact:
        msg = (f"the analytic force route does not apply: for the fitted model {contact.reason}; "
               "fit with the FE in the loop (rheosim.fit.fe_loop.fit_force_fe)")
        if not allow_lift_off:
            raise FitError(msg)
        fit = replace(fit, warnings=fit.warnings + (msg,))
    if errors.g_mesh_se > 0.0:
        fit = with_mesh_uncertainty(fit, float(errors.g_mesh_se) / float(g))
    return fit


def _fit_schedule(time, force, g, schedule: DisplacementSchedule, options: FitOptions,
                  viscosity_sum, errors: ForceErrors, t0: float):
    """The one code path of the analytic force fits: (ForceFit with delta-method intervals,
    its ForceProblem, the function giving that fit its profile-likelihood intervals)."""
    t, y = _validate(time, force, g, schedule)
    n = _check_options(t, options, viscosity_sum, errors)
    scale = float(np.max(np.abs(y))) or 1.0
    v_ref = schedule.reference_speed
    prob = ForceProblem(t, y, float(g) * v_ref, schedule.scaled(1.0 / v_ref), n,
                        bool(options.dashpot),
                        None if viscosity_sum is None else float(viscosity_sum), scale)
    lo, hi = rate_bounds(t, options.bounds)
    x0s = _starts(n, options, lo, hi)
    # Bounds of the linear parameters keep exp() finite: log c within ±LOG_C_RANGE of the c that
    # alone would give the peak force (free mode), softmax weights within ±LOG_C_RANGE (fixed).
    m = n + int(options.dashpot)
    k = m if viscosity_sum is None else m - 1
    centre = np.log(scale / prob.gs) if viscosity_sum is None else 0.0
    lb = np.concatenate([np.full(n, lo), np.full(k, centre - LOG_C_RANGE)])
    ub = np.concatenate([np.full(n, hi), np.full(k, centre + LOG_C_RANGE)])
    x0s = [np.clip(x0, lo, hi) for x0 in x0s]
    prob = replace(prob, log_rate_bounds=(lo, hi),
                   log_c_bounds=(centre - LOG_C_RANGE, centre + LOG_C_RANGE))
    costs, xv, n_eval = _multistart(prob, x0s, lo, hi)
    best = int(np.argmin(costs))
    full = getattr(prob, "varpro" if prob.fixed_sum is None else "varpro_fixed")
    c_v = full(xv)[2]
    x_best = np.clip(prob.initial_x(xv, c_v), lb + 1e-9 * (hi - lo), ub - 1e-9 * (hi - lo))
    if np.any(c_v <= 0.0):
        # A layer vanished (c on its bound 0): polish the full problem (all c in log form);
        # an interior VarPro optimum is the full problem's optimum already.
        x_best, ne = _polish_full(prob, x_best, lb, ub)
        n_eval += ne
    reached = int(np.sum(costs <= costs[best] * (1.0 + REACH_RTOL) + 1e-14 * np.sum(y**2)))
    sum_sens = None
    if prob.fixed_sum is not None and errors.viscosity_sum_se > 0.0:
        sum_sens, ne = _sum_sensitivity(prob, xv, lo, hi)
        n_eval += ne
    sum_rel_se = (0.0 if prob.fixed_sum is None
                  else float(errors.viscosity_sum_se) / prob.fixed_sum)
    run, meta = (costs, reached, n_eval, t0), (g, schedule)
    extra = (float(errors.g_se) / float(g), sum_sens, sum_rel_se)
    fit = _finish(prob, x_best, run, meta, extra)

    def profiled(fit: ForceFit) -> ForceFit:
        if prob.fixed_sum is not None:          # the fixed-Σc mode keeps the delta method
            return fit
        fit = _profiled(fit, prob, x_best, (lb, ub), (lo, hi), extra[0],
                        lambda x: _finish(prob, x, run, meta, extra))
        return replace(fit, wall_time=_time.perf_counter() - t0)   # the profile included
    return fit, prob, profiled


def _profiled(fit: ForceFit, prob: ForceProblem, x, box: tuple, rate_box: tuple,
              g_rel_se: float, finish) -> ForceFit:
    """``fit`` with profile-likelihood intervals for its weakly determined constants (free
    mode; :mod:`rheosim.fit.profile_likelihood`) on the full problem in x = (log r_i, log c_i,
    log c_d) with the analytic Jacobian, each relaxation rate free within its search bounds.
    g's relative SE ``g_rel_se`` (every log θ moves by −log g in the free mode) is combined
    into each side in quadrature, as in the delta-method intervals. A profile point below
    the fit's misfit restarts the fit there (``finish``: the ForceFit of an end point), at
    most ``RESTARTS`` times; after that a note says so."""
    from rheosim.fit import profile_likelihood as pl

    lb, ub, spent = box[0], box[1], 0
    for attempt in range(pl.RESTARTS + 1):
        n = prob.n
        order = np.argsort(prob.rates(x[:n]))              # canonical: slowest first
        coords = [pl.Coordinate(f"E{i + 1}", _unit(x.size, k, n + k), n + k, int(k), "E")
                  for i, k in enumerate(order)]
        coords += [pl.Coordinate(f"c{i + 1}", _unit(x.size, n + k), n + k, int(k), "c")
                   for i, k in enumerate(order)]
        if prob.dashpot:
            coords.append(pl.Coordinate("c_d", _unit(x.size, 2 * n), 2 * n))
        # the model clips its log-rates to their bounds before exp(): the profile's widened
        # refits (profile_likelihood.WIDEN beyond the search) need them unclipped there
        full = _SharedDesign(replace(prob, log_rate_bounds=(rate_box[0] - 2 * pl.WIDEN,
                                                            rate_box[1] + 2 * pl.WIDEN)))
        misfit = pl.Misfit(full.residual, lb, ub, _limits(prob, order, rate_box),
                           jacobian=full.jacobian, log_tau=-np.eye(x.size)[:n])
        dof = max(prob.t.size - fit.n_free, 1)
        # the statistical SE (g's part, (s_g/g)² in every log variance, is added back to each
        # side after the profile): which constants are weak, and the first step
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.sqrt(np.clip((fit.standard_errors / fit.values) ** 2 - g_rel_se**2, 0.0,
                                  None))
        wald = pl.Wald(fit.values, rel * fit.values, fit.ci95_low, fit.ci95_high, dof,
                       stats.t_quantile(dof))
        out = pl.profiled_intervals(misfit, x, prob.jacobian(x), coords, wald,
                                    np.full(len(coords), g_rel_se**2))
        spent += out.evaluations
        if out.better is None:
            return replace(fit, ci95_low=out.low, ci95_high=out.high, bound_notes=out.notes,
                           profiled=out.profiled, n_evaluations=fit.n_evaluations + spent)
        if attempt == pl.RESTARTS:
            break
        x = _repolished(prob, out.better, lb, ub, rate_box)
        fit = finish(x)
    return replace(fit, bound_notes=(pl.not_minimum_note(),),
                   n_evaluations=fit.n_evaluations + spent)


class _SharedDesign:
    """The full problem's residual and analytic Jacobian (free mode) sharing one design matrix:
    the profile's LM asks for the Jacobian right after the residual at the same point, and
    the design (the branches' φ_i at every sample) is what an evaluation costs."""

    def __init__(self, prob: ForceProblem):
        self.prob, self.at, self.parts = prob, None, None

    def residual(self, x: np.ndarray) -> np.ndarray:
        p = self.prob
        A, dphi = p.design(p.rates(x[: p.n]))
        c = p.coefficients(x)
        self.at, self.parts = np.array(x, dtype=float), (A, dphi, c)
        return (p.gs * (A @ c) - p.y) / p.scale

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        if self.at is None or not np.array_equal(self.at, x):
            self.residual(x)
        (A, dphi, c), n = self.parts, self.prob.n
        return np.column_stack([dphi * c[:n], A * c]) * (self.prob.gs / self.prob.scale)


def _unit(size: int, *k: int) -> np.ndarray:
    w = np.zeros(size)
    w[list(k)] = 1.0
    return w


def _limits(prob: ForceProblem, order: np.ndarray, rate_box: tuple):
    """The notes' phrases of the coordinates' bounds: log-rates (the relaxation-time search)
    and log c (the box)."""
    from rheosim.fit import profile_likelihood as pl

    n, (lo, hi) = prob.n, rate_box
    layer = {int(k): i + 1 for i, k in enumerate(order)}
    sampling = bool(np.isclose(np.exp(-hi), float(np.min(np.diff(prob.t)))))

    def limit(k: int, side: int) -> tuple[str, str]:
        if k < n:   # a rate at its lower bound is τ at the top of the search
            return pl.relaxation_limit(layer[k], -side, float(np.exp(-lo if side < 0 else -hi)),
                                       sampling)
        return pl.box_limit(f"c{layer[k - n]}" if k - n < n else "c_d")
    return limit


def _repolished(prob: ForceProblem, x, lb, ub, rate_box: tuple) -> np.ndarray:
    """The fit polished again from x (a profile point below its misfit): variable projection
    over the log-rates, the full problem where a c turns ≤ 0 or it undercuts that."""
    n, (lo, hi) = prob.n, rate_box
    res = levenberg_marquardt(prob.varpro, x[:n], lo, hi, LMSettings(1e-14))
    c = prob.varpro(res.x)[2]
    tiny = 1e-9 * (hi - lo)
    xv = np.clip(prob.initial_x(res.x, c), lb + tiny, ub - tiny)
    if np.any(c <= 0.0) or _cost(prob, x) < _cost(prob, xv):
        xv = _polish_full(prob, xv if _cost(prob, xv) <= _cost(prob, x) else x, lb, ub)[0]
    return xv


def _cost(prob: ForceProblem, x) -> float:
    r = prob.residual(x)
    return float(r @ r)


def _check_options(t: np.ndarray, options: FitOptions, viscosity_sum, errors: ForceErrors) -> int:
    """FitError/DataError for bad options or too few samples; the number of layers n."""
    n = int(options.n_layers)
    if n < 1:
        raise FitError(f"n_layers must be >= 1, got {options.n_layers!r}")
    if viscosity_sum is not None and not (np.isfinite(viscosity_sum) and viscosity_sum > 0):
        raise FitError(f"viscosity_sum must be a positive Pa·s value, got {viscosity_sum!r}")
    if not (np.isfinite(errors.viscosity_sum_se) and errors.viscosity_sum_se >= 0):
        raise FitError(f"viscosity_sum_se must be a standard error >= 0 in Pa·s, got "
                       f"{errors.viscosity_sum_se!r}")
    if not (np.isfinite(errors.g_se) and errors.g_se >= 0):
        raise FitError(f"g_se must be a standard error >= 0 in m, got {errors.g_se!r}")
    m = n + int(options.dashpot)
    p_free = n + (m if viscosity_sum is None else m - 1)
    if t.size <= p_free + 1:
        raise DataError(
            f"need more than {p_free + 1} force samples in 0 <= t <= t_p + t_h to fit "
            f"{p_free} parameters, got {t.size}"
        )
    return n


def _starts(n: int, options: FitOptions, lo: float, hi: float) -> list[np.ndarray]:
    """Log-rate starts (VarPro solves the c's; the initial guess's c's are not needed)."""
    x0s = list(log_rate_starts(n, int(options.n_starts), lo, hi, options.seed))
    if options.initial is not None:
        init = options.initial.loading()
        if init.n != n:
            raise FitError(f"initial guess has {init.n} layers, expected n_layers = {n}")
        x0s.insert(0, np.log(init.relaxation_rates))
    if not x0s:
        raise FitError("no start: give n_starts >= 1 or an initial guess")
    return x0s


def _multistart(prob: ForceProblem, x0s, lo: float, hi: float):
    """(costs of the starts' end points on all samples in N², polished best log-rates, n_eval).

    Both modes: variable projection over the log-rates only (c solved linearly for the rates;
    with Σc fixed, with the equality eliminated). The starts are run on a strided subsample
    of at most STAGE_SAMPLES samples (the basins of attraction do not depend on the sampling
    density), their end points are then costed on ALL samples (so ``start_costs`` compare
    with ``cost``), and the best one is polished on all samples.
    """
    n_eval = 0
    vp_name = "varpro" if prob.fixed_sum is None else "varpro_fixed"
    stride = max(1, -(-prob.t.size // STAGE_SAMPLES))
    stage = replace(prob, t=prob.t[::stride], y=prob.y[::stride]) if stride > 1 else prob
    # Each start first runs without c ≥ 0 (a smooth separable problem: no NNLS, whose zeroed
    # layers stall the rates) and continues with c ≥ 0 only if it ended with a c ≤ 0.
    stage_fun = getattr(stage, vp_name)

    def smooth(x):
        return stage_fun(x, positive=False)

    vres = []
    for x0 in x0s:
        done = [v[:2] for v in vres]
        stage_lm = LMSettings(STAGE_FTOL, merge_tol=MERGE_TOL)
        res = levenberg_marquardt(smooth, x0, lo, hi, stage_lm, known=done)
        x1, c1, ne = res.x, res.cost, res.n_eval
        n_eval += ne + 1
        if np.any(stage_fun(x1, positive=False)[2] <= 0.0):
            res = levenberg_marquardt(stage_fun, x1, lo, hi, stage_lm, known=done)
            x1, c1, ne = res.x, res.cost, res.n_eval
            n_eval += ne
        vres.append((x1, c1, ne))
    full = getattr(prob, vp_name)
    costs = np.array([float(r @ r) for r in (full(v[0])[0] for v in vres)]) * prob.scale**2
    n_eval += len(vres)
    best = int(np.argmin(costs))
    res = levenberg_marquardt(full, vres[best][0], lo, hi, LMSettings(1e-14))
    return costs, res.x, n_eval + res.n_eval


def _polish_full(prob: ForceProblem, x_best, lb, ub):
    """Polish the full problem (log-rates and log c or softmax weights) by least_squares."""
    polish = least_squares(prob.residual, x_best, jac=prob.jacobian, bounds=(lb, ub),
                           method="trf", ftol=1e-14, xtol=1e-14, gtol=1e-14,
                           max_nfev=50 * x_best.size)
    n_eval = polish.nfev + (polish.njev or 0)
    r0 = prob.residual(x_best)
    if polish.cost <= 0.5 * float(r0 @ r0) * (1 + 1e-12):
        x_best = polish.x
    return x_best, n_eval


def _sum_sensitivity(prob: ForceProblem, xv, lo: float, hi: float):
    """Σc's uncertainty: ∂log θ̂/∂log Σc by two warm-started refits at Σc(1 ± δ); n_eval."""
    sols, n_eval = [], 0
    for sgn in (1.0, -1.0):
        pr = replace(prob, fixed_sum=prob.fixed_sum * (1.0 + sgn * SUM_STEP))
        res = levenberg_marquardt(pr.varpro_fixed, xv, lo, hi, LMSettings(1e-14))
        xs = res.x
        n_eval += res.n_eval
        sols.append(_natural_values(pr, xs, pr.varpro_fixed(xs)[2]))
    with np.errstate(divide="ignore", invalid="ignore"):
        sum_sens = (np.log(sols[0]) - np.log(sols[1])) / np.log((1 + SUM_STEP) / (1 - SUM_STEP))
    return np.where(np.isfinite(sum_sens), sum_sens, 0.0), n_eval


def _with_shape_check(fit: ForceFit, prob: ForceProblem, g: float, shape,
                      g_mesh_se: float) -> ForceFit:
    """Copy the shape fit's mesh check into the result; add a continuum g's mesh uncertainty."""
    if shape is not None:
        fit = replace(fit, g_mesh_change=shape.g_mesh_change,
                      mesh_systematic_rel=shape.mesh_systematic_rel,
                      warnings=tuple(shape.warnings))
        if getattr(shape, "mesh", "as-given") == "continuum":
            rel = float(shape.g_mesh_se) / float(shape.g)
            if prob.fixed_sum is not None and shape.viscosity_sum > 0:
                rel = max(rel, float(shape.viscosity_sum_mesh_se) / float(shape.viscosity_sum))
            g_mesh_se = max(float(g_mesh_se), rel * float(g))
    if g_mesh_se > 0.0:
        fit = with_mesh_uncertainty(fit, float(g_mesh_se) / float(g))
    return fit


def with_mesh_uncertainty(fit: ForceFit, mesh_rel: float) -> ForceFit:
    """Add the continuum extrapolation's remaining uncertainty to a fit's intervals.

    Every fitted modulus scales as 1/g (the model is linear in g·c, and with Σc fixed Σc scales
    as 1/g too), so a relative mesh uncertainty u of g (``rheosim.fe.extrapolate``) gives each
    parameter the mesh standard uncertainty θ·u, fully correlated between parameters. Rule of
    the reported 95 % intervals: log space, exp(log θ ± q·√((SE/θ)² + u²)), q the t quantile of
    the fit — the statistical SE and the mesh uncertainty combined in quadrature (a profiled
    constant's sides: √(h² + (q·u)²), h its log half-width; ``stats.widened``). The SEs
    themselves stay statistical; ``mesh_rel_se`` = u is reported beside them.
    """
    q = stats.t_quantile(max(fit.n_samples - fit.n_free, 1))
    # each side of the fit's own interval (delta-method, or profile likelihood where the
    # constant is weakly determined; open where the data do not bound it) widened in log
    # space: for a delta-method one exactly the rule above
    lo, hi = stats.widened(fit.values, fit.ci95_low, fit.ci95_high, q, mesh_rel)
    return replace(fit, ci95_low=lo, ci95_high=hi, mesh_rel_se=float(mesh_rel))


def _natural_values(prob: ForceProblem, log_rates: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(E_1..E_n, c_1..c_n[, c_d]) in canonical order (slowest first) from log-rates and c."""
    rates = prob.rates(log_rates)
    order = np.argsort(rates)
    c_l = c[: prob.n][order]
    return np.concatenate([c_l * rates[order], c_l, c[prob.n :]])


def _finish(prob: ForceProblem, x, run: tuple, meta: tuple,
            extra: tuple = (0.0, None, 0.0)) -> ForceFit:
    """The ForceFit of the optimum x. run = (start costs, n reached, n_eval, start time);
    meta = (g in m, the DisplacementSchedule); extra = (relative SE of g, ∂log θ̂/∂log Σc or
    None, relative SE of Σc)."""
    costs, reached, n_eval, t0 = run
    g, schedule = meta
    g_rel_se, sum_sens, sum_rel_se = extra
    push_time, hold_time = schedule.moving_time, schedule.resting_time
    speed = schedule.reference_speed
    n = prob.n
    rates = prob.rates(x[:n])
    c = prob.coefficients(x)
    order = np.argsort(rates)  # slowest first = decreasing relaxation time
    rates, c_layers = rates[order], c[:n][order]
    c_d = float(c[n]) if prob.dashpot else 0.0
    E = c_layers * rates
    model = ParallelModel(E=tuple(E), c=tuple(c_layers), dashpot=c_d)
    # Residual Jacobian in N w.r.t. natural log parameters (log E_i, log c_i, log c_d).
    A, dphi = prob.design(rates)
    c_all = np.concatenate([c_layers, [c_d]]) if prob.dashpot else c_layers
    dlogE = prob.gs * dphi * c_layers
    dlogc = prob.gs * A * c_all
    dlogc[:, :n] -= dlogE
    J = np.column_stack([dlogE, dlogc])
    resid = prob.gs * (A @ c_all) - prob.y
    cost = float(resid @ resid)
    values = np.concatenate([E, c_all])
    constraint = None
    if prob.fixed_sum is not None:
        constraint = np.concatenate([np.zeros(n), c_all])
    cov_log = stats.covariance_log(J, cost, constraint)
    if g_rel_se > 0.0:
        # ∂r/∂log g = F_model; θ̂(g) moves by v = −(JᵀJ)⁻¹JᵀF (restricted to the constraint).
        Z = np.eye(values.size) if constraint is None else np.linalg.svd(
            np.atleast_2d(constraint))[2][1:].T
        a = np.linalg.lstsq(J @ Z, -(prob.gs * (A @ c_all)), rcond=None)[0]
        v = Z @ a
        cov_log = cov_log + g_rel_se**2 * np.outer(v, v)
    if sum_sens is not None and sum_rel_se > 0.0:
        # Σc's SE (fixed-Σc mode): θ̂(Σc) moves by ∂log θ̂/∂log Σc (from refits) per log Σc.
        cov_log = cov_log + sum_rel_se**2 * np.outer(sum_sens, sum_sens)
    cov = stats.natural_covariance(values, cov_log)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    n_free = values.size - (0 if constraint is None else 1)
    dof = max(prob.t.size - n_free, 1)
    q = stats.t_quantile(dof)
    sst = float(np.sum((prob.y - prob.y.mean()) ** 2))
    aic, bic = stats.information_criteria(cost, prob.t.size, n_free)
    # 95% intervals in the fit variables log θ (always > 0): exp(log θ ± q·se/θ).
    ci_low, ci_high = stats.log_interval(values, se, q)
    names = tuple([f"E{i + 1}" for i in range(n)] + [f"c{i + 1}" for i in range(n)]
                  + (["c_d"] if prob.dashpot else []))
    return ForceFit(
        model=model,
        mode="free" if prob.fixed_sum is None else "fixed-sum",
        viscosity_sum=prob.fixed_sum,
        g=float(g), speed=float(speed), push_time=float(push_time), hold_time=float(hold_time),
        parameter_names=names, values=values, standard_errors=se,
        ci95_low=ci_low, ci95_high=ci_high,
        correlation=stats.correlation(cov),
        cost=cost, rmse=stats.rmse(resid),  # RMSE_NAMES["force-fit"]
        r_squared=1.0 - cost / sst if sst > 0 else float("nan"),
        n_samples=int(prob.t.size), n_free=int(n_free), aic=aic, bic=bic,
        n_starts=len(costs), n_reached_best=int(reached), start_costs=np.asarray(costs),
        n_evaluations=int(n_eval), wall_time=_time.perf_counter() - t0,
        viscosity_sum_se=float(sum_rel_se * prob.fixed_sum) if prob.fixed_sum else 0.0,
        route="analytic", schedule=schedule,
    )


def select_layers(  # noqa: PLR0913 -- fit_force's arguments, the count, progress and known fits
    time: np.ndarray,
    force: np.ndarray,
    g: float,
    protocol: Protocol,
    options: FitOptions = FitOptions(),
    max_layers: int = 4,
    viscosity_sum: float | None = None,
    progress=None,
    known: tuple[ForceFit, ...] = (),
) -> LayerSelection:
    """Fit n = 1..``max_layers`` Maxwell layers and report AIC/BIC (arguments as fit_force;
    ``options.n_layers`` is ignored). ``progress`` (optional) receives the completed fraction
    after each fit; the n = 3, 4 fits cost the most, so it is weighted by the layer count.
    ``known``: fits already made of the same data, g, options and Σc (the command's main fit),
    taken for their layer count instead of fitting it again (the fit's optimum and cost do not
    depend on ``shape`` or ``errors``, which only widen its intervals)."""
    if int(max_layers) < 1:
        raise FitError(f"max_layers must be >= 1, got {max_layers!r}")
    made = {int(f.model.n): f for f in known}
    fits = []
    for k in range(1, int(max_layers) + 1):
        # (only their costs count here: no profile-likelihood intervals)
        fits.append(made[k] if k in made else
                    fit_force(time, force, g, protocol,
                              replace(options, n_layers=k, profile=False), viscosity_sum))
        if progress is not None:
            progress(k * (k + 1) / (int(max_layers) * (int(max_layers) + 1)))
    fits = tuple(fits)
    return LayerSelection(fits, np.array([f.aic for f in fits]), np.array([f.bic for f in fits]))
