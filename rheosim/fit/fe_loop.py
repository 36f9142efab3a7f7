"""FE-in-the-loop force fit: Levenberg-Marquardt on log-parameters, each residual an FE run.

For schedules the analytic route (``rheosim.fit.force.fit_force_schedule``) cannot take — the
plate lifts off (unilateral contact) or a phase is force-controlled (creep) — the observables
come from the FE model itself. The fit is written against a small forward-model interface, a
callable ``forward(model: ParallelModel) -> observables (N,)`` in the layout of the
:class:`Observations`, so the same code runs on

* :class:`FEForward` — ``rheosim.fe.solver.simulate`` on the given mesh (γ given, e.g. from the
  shape fit): plate force where the plate is displacement-controlled, plate position where it is
  force-controlled (``SimulationResult.plate_position``, the extended FE engine);
* :class:`OneDForward` — the 1D model g·σ_1D(d(t)) (displacement-controlled) or the creep
  displacement of the serial equivalent (force-controlled from rest), for speed and tests.

Parameters θ = (E_1..E_n, c_1..c_n[, c_d][, E_s]) — a parallel dashpot / equilibrium spring is
fitted when the start model has one — are fitted in log form. Residuals r_k = (f_k(θ) − y_k)/s_k
are scaled by a noise estimate per observable kind (robust: MAD of first differences / √2,
:func:`noise_level`), so force (N) and position (m) weigh by their own noise. Sensitivities:
forward differences in log θ (p extra forward runs per Jacobian, run on ``workers`` processes).
The Jacobian is only formed at accepted points; a rejected LM step costs one forward run.
Standard errors from s² (JᵀJ)⁻¹ (``rheosim.fit.stats``), s² = Σr²/(N − p).

Warm start: :func:`warm_start` fits the analytic route to the part of the curve before the
first lift-off (where the measured force first drops to its noise level after the peak).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from rheosim.errors import DataError, FitError
from rheosim.fit import stats
from rheosim.fit.estimate import Estimate, from_arrays, to_block
from rheosim.fit.force_model import LMSettings, levenberg_marquardt
from rheosim.fit.options import FitOptions
from rheosim.fit.schedule import DisplacementSchedule, as_schedule, schedule_force
from rheosim.fit.stats import noise_level
from rheosim.physics.models import ParallelModel

#: Observable kinds: plate force (N; displacement-controlled plate) and plate position (m,
#: positive down; force-controlled plate).
FORCE, POSITION = 0, 1
#: Half-width of the log-parameter box around the start (a factor e^8 ≈ 3000 either way).
LOG_RANGE = 8.0


@dataclass(frozen=True, eq=False)
class Observations:
    """Measured observables: ``time`` (N,) s, ``values`` (N,) in N or m, ``kind`` (N,) FORCE or
    POSITION, ``sigma`` (N,) the noise SD each residual is scaled by (from :func:`noise_level`
    per kind unless given)."""

    time: np.ndarray
    values: np.ndarray
    kind: np.ndarray
    sigma: np.ndarray

    @classmethod
    def build(cls, time, values, kind=None, noise: dict | None = None) -> Observations:
        """Check the arrays; ``kind`` default all FORCE; ``noise`` {kind: SD} overrides the
        robust estimate (needed for noise-free synthetic data, where it is 0)."""
        t = np.asarray(time, dtype=float)
        y = np.asarray(values, dtype=float)
        k = np.zeros(t.size, dtype=int) if kind is None else np.asarray(kind, dtype=int)
        if t.ndim != 1 or y.shape != t.shape or k.shape != t.shape:
            raise DataError(f"time, values and kind must be 1-D of equal length, got {t.shape}, "
                            f"{y.shape}, {k.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise DataError("observations must be finite (found NaN or inf)")
        if not np.all(np.isin(k, (FORCE, POSITION))):
            raise DataError("observation kind must be 0 (plate force) or 1 (plate position)")
        sigma = np.empty(t.size)
        for kk in np.unique(k):
            sel = k == kk
            s = (noise or {}).get(int(kk))
            s = observed_noise(y[sel]) if s is None else float(s)
            if not (np.isfinite(s) and s > 0.0):
                raise FitError(f"the noise level of observable kind {int(kk)} is {s!r}; give it "
                               "(noise={kind: SD}) for noise-free data")
            sigma[sel] = s
        return cls(t, y, k, sigma)


def observed_noise(y: np.ndarray) -> float:
    """Noise SD of a sampled observable: the robust estimate from second differences
    (``noise_level(y, 2)``: slopes and the strokes' corners do not count), at least the
    quantisation noise q/√12 of a channel whose values lie on a grid of step q (the smallest
    non-zero difference; quantised slow curves otherwise give 0)."""
    y = np.asarray(y, dtype=float)
    s = noise_level(y, 2)
    d = np.abs(np.diff(y))
    d = d[d > 0]
    if d.size:
        q = float(d.min())
        if np.allclose(np.round(y / q) * q, y, rtol=0.0, atol=1e-6 * q):
            s = max(s, q / np.sqrt(12.0))
    return s


@dataclass(frozen=True, eq=False)
class FEForward:
    """Forward model by the FE engine: ``simulate(body, model, poisson, protocol, solver)``
    sampled at the observation times (``kind`` FORCE: ``force_at``; POSITION:
    ``plate_position``, interpolated). Use a fixed step (``SolverOptions(dt=...)``) so that
    the observables are smooth in the parameters (forward differences)."""

    body: object
    poisson: float
    protocol: object
    solver: object
    time: np.ndarray
    kind: np.ndarray

    def __call__(self, model: ParallelModel) -> np.ndarray:
        from rheosim.fe.solver import OutputOptions, simulate

        sim = simulate(self.body, model, self.poisson, self.protocol, self.solver,
                       OutputOptions(every=10**9))
        return sampled_observables(sim, self.time, self.kind)


@dataclass(frozen=True, eq=False)
class RegionFEForward:
    """Forward model of one material region's constants (the others held): ``model`` goes to
    region ``region`` of the body of ``forward`` (``Body.with_region_model``), and ``forward``
    (:class:`FEForward`: its body, Poisson's ratio, protocol, solver and observation times)
    runs with ``base`` on the elements no region claims."""

    forward: FEForward
    region: str
    base: ParallelModel

    @property
    def body(self):
        return self.forward.body

    def __call__(self, model: ParallelModel) -> np.ndarray:
        body = self.body.with_region_model(self.region, model)
        return replace(self.forward, body=body)(self.base)


def sampled_observables(sim, time: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """The observables of a SimulationResult at ``time``: plate force (N) where kind is FORCE,
    plate position (m, positive down) where POSITION (the extended engine's
    ``plate_position``, same samples as ``plate_force``). The one adapter to the FE result."""
    out = np.empty(time.size)
    f = kind == FORCE
    if np.any(f):
        out[f] = sim.force_at(time[f])
    if np.any(~f):
        pos = getattr(sim, "plate_position", None)
        if pos is None:
            raise FitError("plate-position observables need SimulationResult.plate_position "
                           "(force-controlled phases of the extended FE engine)")
        out[~f] = np.interp(time[~f], sim.time, pos)
    return out


@dataclass(frozen=True, eq=False)
class OneDForward:
    """1D forward model: F = g σ_1D(d(t)) over ``schedule`` (FORCE samples), or the creep
    position d(t) = ε(t) of the serial equivalent under σ = F/g (POSITION samples; the plate
    force ``plate_force(t)`` in N applied from rest, piecewise linear through ``time``)."""

    g: float
    time: np.ndarray
    kind: np.ndarray
    schedule: DisplacementSchedule | None = None
    plate_force: np.ndarray | None = None

    def __call__(self, model: ParallelModel) -> np.ndarray:
        from rheosim.physics.conversion import to_serial
        from rheosim.physics.response import strain_response

        if np.all(self.kind == FORCE) and self.schedule is not None:
            return schedule_force(model, self.time, self.g, self.schedule)
        if np.all(self.kind == POSITION) and self.plate_force is not None:
            t = np.concatenate([[0.0], self.time]) if self.time[0] > 0 else self.time
            f = np.interp(t, self.time, self.plate_force, left=0.0)
            eps = strain_response(to_serial(model), t, f / self.g)
            return eps[-self.time.size:]
        raise FitError("OneDForward takes all-force samples with a schedule or all-position "
                       "samples with a plate force (mixed 1D histories are not implemented)")


@dataclass(frozen=True)
class LoopOptions:
    """Options of :func:`fit_force_fe`: LM iterations, forward-difference step in log θ,
    convergence tolerances (relative cost decrease, max |Δlog θ|, and ``gtol``: the scaled
    gradient of a stationary point, ``rheosim.fit.force_model.scaled_gradient``), processes
    for the Jacobian (1 = in this process; 2 pays when a forward run takes ≳ 0.1 s and two
    cores are free). A step small against the standard errors no longer stops the fit: the
    SEs are huge exactly when a parameter is undetermined, and that stop then meant nothing."""

    max_iter: int = 30
    fd_step: float = 1e-3
    ftol: float = 1e-8
    xtol: float = 1e-5
    workers: int = 1
    gtol: float = 1e-6


@dataclass(frozen=True, eq=False)
class LoopFit:
    """Result of :func:`fit_force_fe`. ``values``/``standard_errors``/``ci95_*`` in SI, in the
    order of ``parameter_names`` (E_i Pa, c_i Pa·s slowest layer first, c_d Pa·s, E_s Pa);
    ``cost`` = Σ r² of the noise-scaled residuals; ``rmse`` per observable kind in its unit
    (N, m); ``noise`` the SD used per kind; ``n_fe_runs`` forward runs; ``route``."""

    model: ParallelModel
    parameter_names: tuple[str, ...]
    values: np.ndarray
    standard_errors: np.ndarray
    ci95_low: np.ndarray
    ci95_high: np.ndarray
    correlation: np.ndarray
    cost: float
    rmse: dict
    noise: dict
    n_samples: int
    n_iterations: int
    converged: bool
    n_fe_runs: int
    wall_time: float
    start: ParallelModel
    route: str = "fe-in-the-loop"
    warnings: tuple[str, ...] = field(default=())
    n_starts: int = 1
    n_reached_best: int = 1
    stop_reason: str = ""
    gradient: float = float("nan")
    r_squared: dict = field(default_factory=dict)
    information_condition: float = float("nan")
    #: what the data do not bound (sentences for the fit's warnings, e.g. an interval open
    #: above: ``rheosim.fit.contact_fit``)
    bound_notes: tuple[str, ...] = field(default=())
    #: the constants whose 95 % interval is the profile-likelihood one (the 1D-contact
    #: route, ``rheosim.fit.profile_likelihood``), the others' the delta-method one
    profiled: tuple[str, ...] = field(default=())
    #: what the data do not determine at all (reasons for a poor fit, e.g. a layer the data
    #: cannot tell from a dashpot: ``rheosim.fit.contact_fit``)
    poor_notes: tuple[str, ...] = field(default=())

    @property
    def estimates(self) -> dict[str, Estimate]:
        """name → :class:`~rheosim.fit.estimate.Estimate` (SI, log-space 95 % intervals)."""
        return from_arrays(self.parameter_names, self.values, self.standard_errors,
                           self.ci95_low, self.ci95_high)

    def to_dict(self) -> dict:
        return {
            "route": self.route,
            "E": [float(v) for v in self.model.E], "c": [float(v) for v in self.model.c],
            "dashpot": float(self.model.dashpot), "spring": float(self.model.spring),
            "parameters": to_block(self.estimates),
            "correlation": np.asarray(self.correlation, dtype=float).tolist(),
            "cost_scaled": float(self.cost),
            "rmse": {("force_N" if k == FORCE else "position_m"): float(v)
                     for k, v in self.rmse.items()},
            "noise": {("force_N" if k == FORCE else "position_m"): float(v)
                      for k, v in self.noise.items()},
            "r_squared": {("force" if k == FORCE else "position"): float(v)
                          for k, v in self.r_squared.items()},
            "n_samples": int(self.n_samples), "n_iterations": int(self.n_iterations),
            "converged": bool(self.converged), "stop_reason": self.stop_reason,
            "scaled_gradient": float(self.gradient),
            "information_condition": float(self.information_condition),
            "n_starts": int(self.n_starts), "n_starts_reaching_best": int(self.n_reached_best),
            "n_forward_runs": int(self.n_fe_runs),
            "wall_time_s": float(self.wall_time),
            "start": {"E": list(self.start.E), "c": list(self.start.c),
                      "dashpot": self.start.dashpot, "spring": self.start.spring},
            "warnings": list(self.warnings),
            "bound_notes": list(self.bound_notes),
            "ci95_profiled": list(self.profiled),
            "poor_notes": list(self.poor_notes),
        }


@dataclass(frozen=True)
class _Layout:
    """Which parameters are fitted: n layers, a parallel dashpot, an equilibrium spring."""

    n: int
    dashpot: bool
    spring: bool

    @classmethod
    def of(cls, model: ParallelModel) -> _Layout:
        if model.is_dual_moduli:
            raise FitError("the FE-in-the-loop fit takes a linear start model (no alpha)")
        return cls(model.n, model.dashpot > 0.0, model.spring > 0.0)

    def names(self) -> tuple[str, ...]:
        return tuple([f"E{i + 1}" for i in range(self.n)] + [f"c{i + 1}" for i in range(self.n)]
                     + (["c_d"] if self.dashpot else []) + (["E_s"] if self.spring else []))

    def vector(self, m: ParallelModel) -> np.ndarray:
        return np.log(np.concatenate([m.E, m.c, [m.dashpot] if self.dashpot else [],
                                      [m.spring] if self.spring else []]))

    def model(self, x: np.ndarray) -> ParallelModel:
        v = np.exp(x)
        n, k = self.n, 2 * self.n
        return ParallelModel(E=tuple(v[:n]), c=tuple(v[n:k]),
                             dashpot=float(v[k]) if self.dashpot else 0.0,
                             spring=float(v[k + int(self.dashpot)]) if self.spring else 0.0)


_WORKER_FORWARD: Callable | None = None


def _worker_init(forward) -> None:
    global _WORKER_FORWARD
    _WORKER_FORWARD = forward


def _worker_run(model: ParallelModel) -> np.ndarray:
    return _WORKER_FORWARD(model)


class _Evaluator:
    """Scaled residuals and forward-difference Jacobians, counting forward runs; a process pool
    of ``workers`` (forked once, the forward model sent once) for the Jacobian columns."""

    def __init__(self, forward, data: Observations, layout: _Layout, options: LoopOptions,
                 progress: Callable[[float], None] | None = None):
        self.forward, self.data, self.layout, self.options = forward, data, layout, options
        self.progress = progress
        self.runs = 0
        self.pool = None
        if options.workers > 1:
            import multiprocessing as mp

            self.pool = ProcessPoolExecutor(options.workers, mp_context=mp.get_context("fork"),
                                            initializer=_worker_init, initargs=(forward,))

    def residual(self, x: np.ndarray) -> np.ndarray:
        self.runs += 1
        f = np.asarray(self.forward(self.layout.model(x)), dtype=float)
        self._report()
        return (f - self.data.values) / self.data.sigma

    def _report(self) -> None:
        if self.progress is not None:
            scale = 2.0 * (len(self.layout.names()) + 1)
            self.progress(1.0 - 1.0 / (1.0 + self.runs / scale))

    def jacobian(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        h = self.options.fd_step
        models = [self.layout.model(x + h * (np.arange(x.size) == j)) for j in range(x.size)]
        if self.pool is not None:
            outs = list(self.pool.map(_worker_run, models))
            self.runs += len(models)
            self._report()
        else:
            outs = []
            for m in models:
                outs.append(self.forward(m))
                self.runs += 1
                self._report()
        cols = [((np.asarray(o, dtype=float) - self.data.values) / self.data.sigma - r) / h
                for o in outs]
        return np.column_stack(cols)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


def fit_force_fe(forward: Callable[[ParallelModel], np.ndarray], data: Observations,
                 start: ParallelModel, options: LoopOptions = LoopOptions(),
                 progress: Callable[[float], None] | None = None) -> LoopFit:
    """Fit a parallel model by LM with the forward model in the loop (see the module doc).

    Parameters
    ----------
    forward : ``forward(model) -> (N,)`` observables in the layout of ``data`` (N or m), e.g.
        :class:`FEForward` or :class:`OneDForward`.
    data : :class:`Observations` (values, kinds and the noise SD of each residual).
    start : the start model (e.g. :func:`warm_start`); its layout (n layers, dashpot > 0,
        spring > 0) is the fitted one. The parameters are kept within e^{±LOG_RANGE} of it.
    options : :class:`LoopOptions`.
    progress : optional callback receiving a fraction in [0, 1) after every forward run (1 at
        the end): 1 − 1/(1 + runs/(2(p+1))) for p parameters, so it moves with every run and
        every iteration (a third done after the first Jacobian), without knowing in advance
        how many iterations LM will take.

    Returns
    -------
    LoopFit (frozen), route "fe-in-the-loop".
    """
    t0 = _time.perf_counter()
    layout = _Layout.of(start)
    x = layout.vector(start)
    lo, hi = x - LOG_RANGE, x + LOG_RANGE
    p = x.size
    if data.time.size <= p:
        raise DataError(f"need more than {p} observations to fit {p} parameters, "
                        f"got {data.time.size}")
    ev = _Evaluator(forward, data, layout, options, progress)
    settings = LMSettings(options.ftol, options.max_iter, xtol=options.xtol, mu0=1e-3,
                          gtol=options.gtol)
    try:
        res = levenberg_marquardt(ev.residual, x, lo, hi, settings, jacobian=ev.jacobian)
    finally:
        ev.close()
    if progress is not None:
        progress(1.0)
    x, r, J, it, converged = res.x, res.r, res.J, res.n_iter, res.converged
    fit = _result(layout, x, r, J, (data, start, it, converged, ev.runs, t0))
    return replace(fit, stop_reason=res.reason, gradient=float(res.gradient))


def _result(layout: _Layout, x, r, J, run: tuple) -> LoopFit:
    data, start, it, converged, runs, t0 = run
    cost = float(r @ r)
    # Canonical order: slowest layer first (as the analytic ForceFit).
    m = layout.model(x)
    order = np.argsort(np.asarray(m.E) / np.asarray(m.c))
    n = layout.n
    perm = np.concatenate([order, n + order, np.arange(2 * n, x.size)])
    x, J = x[perm], J[:, perm]
    model = layout.model(x)
    values, se, lo, hi, cov = log_estimates(x, stats.covariance_log(J, cost), data.time.size)
    rmse, noise, _ = per_kind(r, data)
    warnings = () if converged else (f"LM did not converge in {it} iterations",)
    return LoopFit(model=model, parameter_names=layout.names(), values=values,
                   standard_errors=se, ci95_low=lo, ci95_high=hi,
                   correlation=stats.correlation(cov), cost=cost, rmse=rmse, noise=noise,
                   n_samples=int(data.time.size), n_iterations=int(it), converged=converged,
                   n_fe_runs=int(runs), wall_time=_time.perf_counter() - t0, start=start,
                   warnings=warnings, information_condition=stats.information_condition(J))


def log_estimates(x_log: np.ndarray, cov_log: np.ndarray, n_samples: int):
    """(values, SEs, 95 % interval low, high, natural covariance) of parameters fitted in log
    form: delta method, log-space t intervals (``rheosim.fit.stats``)."""
    values = np.exp(x_log)
    cov = stats.natural_covariance(values, cov_log)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    q = stats.t_quantile(max(n_samples - x_log.size, 1))
    lo, hi = stats.log_interval(values, se, q)
    return values, se, lo, hi, cov


def per_kind(r: np.ndarray, data: Observations) -> tuple[dict, dict, dict]:
    """RMSE (in the observable's unit), noise SD and R² per observable kind of noise-scaled
    residuals ``r`` of ``data``."""
    resid = r * data.sigma
    rmse, noise, r2 = {}, {}, {}
    for k in (int(v) for v in np.unique(data.kind)):
        sel = data.kind == k
        rmse[k] = stats.rmse(resid[sel])
        noise[k] = float(data.sigma[sel][0])
        y = data.values[sel]
        ss = float(np.sum((y - y.mean()) ** 2))
        r2[k] = 1.0 - float(np.sum(resid[sel] ** 2)) / ss if ss > 0 else float("nan")
    return rmse, noise, r2


def contact_end_time(time, force, noise: float | None = None) -> float | None:
    """First time after the force peak at which the measured force falls to 3 noise SDs or
    below (the first lift-off), None if it never does. ``noise`` default :func:`noise_level`."""
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    s = noise_level(f) if noise is None else float(noise)
    k = int(np.argmax(f))
    low = np.flatnonzero(f[k:] <= 3.0 * s)
    return None if low.size == 0 else float(t[k + low[0]])


def warm_start(time, force, g: float, schedule, options: FitOptions = FitOptions(),
               noise: float | None = None) -> ParallelModel:
    """Start model for :func:`fit_force_fe`: the analytic route (``fit_force_schedule``) on the
    curve up to the first lift-off (:func:`contact_end_time`) or the schedule's end.

    ``schedule``: DisplacementSchedule or a displacement-controlled Protocol. The analytic fit
    is allowed to predict lift-off (the FE fit is what handles it).
    """
    from rheosim.fit.force import fit_force_schedule

    sched = as_schedule(schedule)
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    t_end = contact_end_time(t, f, noise)
    if t_end is not None and t_end < sched.end:
        sched = sched.truncated(t_end)
    keep = t <= sched.end
    fit = fit_force_schedule(t[keep], f[keep], g, sched, replace(options, profile=False),
                             allow_lift_off=True)
    return replace(fit.model)
