"""Force fit of the finite-strain model (issue 20 §4): Levenberg-Marquardt with the FE model in
the loop and its direct-differentiation sensitivities.

The fitted parameters are those of a :class:`rheosim.physics.finite_strain.FiniteLaw` (its
``parameter_names``: every Maxwell branch's E_i and c_i, the equilibrium spring, the parallel
dashpot and the Mooney–Rivlin fraction w when the law has them), at a given Poisson's ratio.
They are fitted in transformed variables x that keep them in their domain: x = log θ for the
moduli and viscosities (θ > 0) and x = logit w = log(w/(1 − w)) for w ∈ (0, 1).

The forward model returns the observables and their derivatives in one run:
``forward(law) -> (f (N,), df/dθ (N, k))`` in the law's parameter order, natural units (N/Pa,
N/(Pa·s), m/Pa, …). The FE forward model (:class:`rheosim.fe.finite.solver`) obtains df/dθ by
direct differentiation: after each converged step, the sensitivity of the step's solution
solves the step's tangent system with the parameter derivative of the residual as its right
side — one back-substitution per parameter and step instead of one more nonlinear run per
parameter (forward differences). So a Jacobian costs what a residual costs, plus k solves per
step: LM evaluates the pair at every trial point and keeps the Jacobian of the accepted one.

Residuals are scaled by the noise of their observable (``rheosim.fit.fe_loop.Observations``),
standard errors from s² (JᵀJ)⁻¹ in x (``rheosim.fit.stats``), mapped to θ by the delta method
(dθ/dx = θ; w(1 − w)), and the 95 % intervals built in x and mapped back (so a modulus's
interval is log-symmetric and w's stays within (0, 1)). LM stops at the first accepted point
whose Gauss–Newton step is within STOP_SE of the one-SE confidence ellipsoid (or by the loop's
cost and gradient tests).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rheosim.errors import DataError, FitError
from rheosim.fit import stats
from rheosim.fit.fe_loop import (
    FORCE,
    LOG_RANGE,
    LoopFit,
    LoopOptions,
    Observations,
    per_kind,
)
from rheosim.fit.force_model import (
    LMSettings,
    gauss_newton_within,
    levenberg_marquardt,
    scaled_gradient,
)
from rheosim.physics.models import ParallelModel

#: logit range of the Mooney–Rivlin fraction w: w ∈ [1.7e-4, 0.9998]
LOGIT_RANGE = 8.5
#: the start of w when a fit adds a Mooney–Rivlin law to a neo-Hookean start (w = 0 is on the
#: boundary of its domain, where logit w is −∞)
W_START = 0.2
#: LM stops once the Gauss–Newton step from an accepted point is within this fraction of the
#: one-SE confidence ellipsoid (``gauss_newton_within``: predicted Δχ² ≤ STOP_SE²·s²): closer is
#: below what the data tell apart, and the FE forward model's cost moves by ~1e-5 of itself with
#: its step sequence, so a relative cost test alone kept LM taking steps of < 0.01 SE (6 of the
#: 10 runs of tpa_large's continuum refit)
STOP_SE = 0.05

#: a start's layer is dead when its modulus is below this share of ΣE_i (a small-strain fit
#: that put a layer on its lower bound, 1e-6 Pa: d(force)/d(log E) vanishes with E there, so LM
#: in log θ never moves it) ...
MIN_LAYER_SHARE = 0.02
#: ... and two layers are one when their relaxation times are within this factor (equal τ:
#: the force depends on their sum only, the split between them is undetermined at the start)
MIN_TAU_RATIO = 2.0
#: the spacing of the separated start's relaxation times (a decade: far enough apart that LM
#: sees each layer's own time scale, near enough that both stay within the record)
START_TAU_SPACING = 10.0

Forward = Callable[[object], tuple[np.ndarray, np.ndarray]]


def separated_layers(model: ParallelModel,
                     tau_bounds: tuple[float, float] | None = None) -> ParallelModel:
    """The Maxwell layers of a start made distinct, so that a local fit can move each.

    The finite fit starts from the small-strain fit (one start: its FE runs are costly). At
    large strain the small-strain model often finds one time scale only, and then returns its
    layers collapsed — one with E_i on the search's floor (a dead coordinate in log θ) or two
    with the same τ_i (an undetermined split) — so the start the finite fit receives has fewer
    layers than it is asked to fit, and LM cannot bring one back. When any layer is below
    MIN_LAYER_SHARE of ΣE_i or two relaxation times are within MIN_TAU_RATIO, the layers are
    re-spread: the same instantaneous modulus ΣE_i (the force level at the start), equal
    shares, relaxation times START_TAU_SPACING apart about the modulus-weighted log-mean τ of
    the fit (its dominant time scale), kept within ``tau_bounds`` (s). The equilibrium spring
    and the parallel dashpot are kept. A model with distinct, live layers is returned as it is.
    """
    E, c = np.asarray(model.E, dtype=float), np.asarray(model.c, dtype=float)
    n = E.size
    if n < 2:
        return model
    total = float(E.sum())
    tau = c / np.maximum(E, np.finfo(float).tiny)
    order = np.sort(tau)
    live = bool(np.all(E >= MIN_LAYER_SHARE * total))
    if live and bool(np.all(order[1:] >= MIN_TAU_RATIO * order[:-1])):
        return model
    centre = float(np.exp(np.sum(E * np.log(tau)) / total))
    k = np.arange(n, dtype=float) - 0.5 * (n - 1)
    taus = centre * START_TAU_SPACING ** k
    if tau_bounds is not None:
        lo, hi = float(tau_bounds[0]), float(tau_bounds[1])
        # shift the whole ladder inside the bounds (keeping its spacing where it fits)
        taus = taus * min(1.0, hi / taus[-1]) * max(1.0, lo / taus[0])
        taus = np.clip(taus, lo, hi)
    Es = np.full(n, total / n)
    return replace(model, E=tuple(float(v) for v in Es),
                   c=tuple(float(v) for v in Es * taus),
                   alpha=tuple(0.0 for _ in range(n)) if model.alpha else model.alpha)


def _rheosim_name(law_name: str) -> str:
    """The fit files' parameter names (E1, c1, E_s, c_d, w) for the law's (E_1, c_1, spring,
    dashpot, w)."""
    if law_name == "spring":
        return "E_s"
    if law_name == "dashpot":
        return "c_d"
    return law_name.replace("_", "")


@dataclass(frozen=True)
class FiniteLayout:
    """The fitted parameters of a finite-strain law, in the law's order, and their variables."""

    law_names: tuple[str, ...]

    @classmethod
    def of(cls, law) -> FiniteLayout:
        from rheosim.physics.finite_strain import parameter_names

        if law.model.is_dual_moduli:
            raise FitError("the finite-strain fit takes a linear start model (no alpha)")
        return cls(tuple(parameter_names(law)))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(_rheosim_name(n) for n in self.law_names)

    @property
    def is_fraction(self) -> np.ndarray:
        """True for w (logit variable), False for the moduli and viscosities (log)."""
        return np.array([n == "w" for n in self.law_names])

    def values(self, law) -> np.ndarray:
        """θ of ``law`` in the layout's order (SI; w dimensionless)."""
        m = law.model
        out = []
        for name in self.law_names:
            if name.startswith("E_"):
                out.append(m.E[int(name[2:]) - 1])
            elif name.startswith("c_"):
                out.append(m.c[int(name[2:]) - 1])
            elif name == "spring":
                out.append(m.spring)
            elif name == "dashpot":
                out.append(m.dashpot)
            else:
                out.append(law.stiffening.w)
        return np.asarray(out, dtype=float)

    def vector(self, law) -> np.ndarray:
        """x of ``law``: log θ, logit w."""
        theta = self.values(law)
        frac = self.is_fraction
        if np.any(theta[~frac] <= 0) or np.any((theta[frac] <= 0) | (theta[frac] >= 1)):
            raise FitError("the start law's moduli and viscosities must be > 0 and its "
                           "Mooney–Rivlin fraction w within (0, 1)")
        return np.where(frac, np.log(theta / np.where(frac, 1.0 - theta, 1.0)), np.log(theta))

    def theta(self, x: np.ndarray) -> np.ndarray:
        """θ of x (the inverse of :meth:`vector`)."""
        x = np.asarray(x, dtype=float)
        return np.where(self.is_fraction, 1.0 / (1.0 + np.exp(-x)), np.exp(x))

    def dtheta_dx(self, x: np.ndarray) -> np.ndarray:
        """dθ/dx per parameter: θ (log), w(1 − w) (logit)."""
        th = self.theta(x)
        return np.where(self.is_fraction, th * (1.0 - th), th)

    def law(self, x: np.ndarray, start):
        """The start law with the parameters θ(x)."""
        from rheosim.physics.finite_strain import FiniteLaw, Stiffening

        th = dict(zip(self.law_names, self.theta(x), strict=True))
        m = start.model
        n = m.n
        model = ParallelModel(E=tuple(th.get(f"E_{i + 1}", m.E[i]) for i in range(n)),
                              c=tuple(th.get(f"c_{i + 1}", m.c[i]) for i in range(n)),
                              dashpot=th.get("dashpot", m.dashpot),
                              spring=th.get("spring", m.spring))
        stiff = start.stiffening
        if "w" in th:
            stiff = Stiffening(law=stiff.law, w=float(th["w"]))
        return FiniteLaw(model=model, poisson=start.poisson, stiffening=stiff)


def with_stiffening_start(law, w: float = W_START):
    """``law`` with a Mooney–Rivlin law of fraction ``w`` (a fit that adds the stiffening
    constant starts there; w = 0, neo-Hookean, is the boundary of its domain)."""
    from rheosim.physics.finite_strain import FiniteLaw, Stiffening

    return FiniteLaw(model=law.model, poisson=law.poisson,
                     stiffening=Stiffening(law="mooney-rivlin", w=float(w)))


class _Evaluator:
    """Scaled residuals and their x-Jacobian from one forward run each; the Jacobian of the
    last evaluated point is kept for LM's accepted-point call."""

    def __init__(self, forward: Forward, data: Observations, layout: FiniteLayout, start,
                 progress: Callable[[float], None] | None) -> None:
        self.forward, self.data, self.layout, self.start = forward, data, layout, start
        self.progress = progress
        self.runs = 0
        self._last: tuple[bytes, np.ndarray] | None = None
        self._known: tuple[bytes, np.ndarray, np.ndarray] | None = None
        self.approximate = False

    def know(self, x: np.ndarray, f: np.ndarray, J: np.ndarray,
             approximate: bool = False) -> None:
        """Take the forward run at x as done: observables f (N,) and the scaled residuals'
        x-Jacobian J (N, p) (a refit to other data values from an earlier fit's end point,
        whose run is the same; ``approximate``: predicted, not run — see ``exact``)."""
        self._known = (np.asarray(x, dtype=float).tobytes(), np.asarray(f, dtype=float),
                       np.asarray(J, dtype=float))
        self.approximate = approximate

    def exact(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(r, J) of a real run at x when x is the predicted (approximate) known point, else
        None: a fit's statistics are never those of a prediction."""
        known = self._known
        if known is None or not self.approximate or \
                known[0] != np.asarray(x, dtype=float).tobytes():
            return None
        self._known = None
        r = self.residual(x)
        return r, self._last[1]

    def residual(self, x: np.ndarray) -> np.ndarray:
        key = np.asarray(x, dtype=float).tobytes()
        if self._known is not None and self._known[0] == key:
            self._last = (key, self._known[2])
            return (self._known[1] - self.data.values) / self.data.sigma
        f, dfdth = self.forward(self.layout.law(x, self.start))
        f, dfdth = np.asarray(f, dtype=float), np.asarray(dfdth, dtype=float)
        if f.shape != self.data.values.shape or dfdth.shape != (f.size, x.size):
            raise FitError(f"the forward model returned observables {f.shape} and "
                           f"sensitivities {dfdth.shape}; expected {self.data.values.shape} and "
                           f"({f.size}, {x.size})")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(dfdth))):
            raise FitError("the forward model returned non-finite observables or sensitivities")
        self.runs += 1
        J = dfdth * self.layout.dtheta_dx(x)[None, :] / self.data.sigma[:, None]
        self._last = (np.asarray(x, dtype=float).tobytes(), J)
        if self.progress is not None:
            self.progress(1.0 - 1.0 / (1.0 + self.runs / 3.0))
        return (f - self.data.values) / self.data.sigma

    def rescaled_start(self, x0: np.ndarray) -> np.ndarray:
        """The start with every modulus and viscosity times the factor s that best fits the
        data: the plate force is homogeneous of degree one in them together (P is linear in
        each E_i at fixed b_e, and the flow depends on the ratios E_i/c_i only, so the stresses
        scale by s and the relaxation times stay), up to inertia. So one run at x0 gives
        s = Σ f y/σ² / Σ f²/σ² — a start already at the data's
        force level (the small-strain constants underestimate or overestimate a large-strain
        force by tens of %) for the price of one run. By the same homogeneity the run at
        x0 + log s is s times the run at x0, its x-Jacobian too (every column: the shift
        touches all moduli and viscosities together), so LM's first linearisation is taken
        from it (``know``, marked approximate: inertia and the step sequence differ at the
        forward model's own noise level); every trial LM then makes is a run, and should LM
        end at x0 + log s itself, :func:`fit_finite` runs it."""
        f0 = self.residual(x0) * self.data.sigma + self.data.values
        w = 1.0 / self.data.sigma**2
        den = float(np.sum(w * f0 * f0))
        scale = float(np.sum(w * f0 * self.data.values)) / den if den > 0 else 1.0
        if not (np.isfinite(scale) and scale > 0):
            return x0
        x1 = np.where(self.layout.is_fraction, x0, x0 + np.log(scale))
        self.know(x1, scale * f0, scale * self._last[1], approximate=True)
        return x1

    def jacobian(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        key = np.asarray(x, dtype=float).tobytes()
        if self._last is None or self._last[0] != key:
            self.residual(x)
        return self._last[1]


@dataclass(frozen=True, eq=False)
class FiniteFit:
    """A finite-strain fit: the fitted ``law`` (:class:`FiniteLaw`) and the fit statistics as
    a :class:`rheosim.fit.fe_loop.LoopFit` (``loop``: parameter names E1.., c1.., E_s, c_d, w in
    the law's order, values, SEs, intervals, cost, RMSE and noise per observable, …)."""

    law: object
    loop: LoopFit
    jacobian: np.ndarray | None = None  # (N, p) of the scaled residuals in x, loop's order
    residuals: np.ndarray | None = None  # (N,) the scaled residuals at the fitted constants

    def to_dict(self) -> dict:
        out = self.loop.to_dict()
        out["strain"] = "finite"
        out["stiffening"] = {"law": self.law.stiffening.law, "w": float(self.law.stiffening.w)}
        out["sensitivities"] = "direct differentiation"
        return out


#: LM's damping factor on a rejected step for records with creep positions (fit_finite)
CREEP_MU_UP = 2.0


def fit_finite(forward: Forward, data: Observations, start, options: LoopOptions = LoopOptions(),
               progress: Callable[[float], None] | None = None, rescale: bool = True,
               known: tuple[np.ndarray, np.ndarray] | None = None,
               within: float | None = None) -> FiniteFit:
    """Fit a finite-strain law by LM with ``forward`` (observables and DD sensitivities) in the
    loop (module docstring).

    Parameters
    ----------
    forward : ``forward(law) -> (f (N,), df/dθ (N, k))`` in the layout of ``data`` and the order
        of ``parameter_names(law)``.
    data : the observations (values, kinds, noise SD of each residual).
    start : the start law (e.g. the small-strain fit's model on the neo-Hookean law, with
        :func:`with_stiffening_start` to fit w too); its parameters are the fitted ones, kept
        within e^{±LOG_RANGE} of the start (w: logit ± LOGIT_RANGE).
    options : LM iterations and tolerances (``LoopOptions``; ``fd_step`` and ``workers`` unused).
    progress : optional callback receiving a fraction in [0, 1) after every forward run.
    rescale : start at the start's moduli and viscosities times the factor that best fits the
        force level (one run; ``_Evaluator.rescaled_start``; force observations only: a creep
        position has no such homogeneity); False: at the start as given.
    known : (f (N,), J (N, p)) of the run at the start, already made: the observables and the
        scaled residuals' Jacobian in x (with ``rescale`` False; a refit from a fit's end).
    within : stop as soon as an accepted point's Σr² is below this (a profile's verdict is
        in: :func:`spring_limit`), besides the usual stops.
    """
    t0 = _time.perf_counter()
    layout = FiniteLayout.of(start)
    x0 = layout.vector(start)
    p = x0.size
    if data.time.size <= p:
        raise DataError(f"need more than {p} observations to fit {p} parameters, "
                        f"got {data.time.size}")
    frac = layout.is_fraction
    lo = np.where(frac, -LOGIT_RANGE, x0 - LOG_RANGE)
    hi = np.where(frac, LOGIT_RANGE, x0 + LOG_RANGE)
    ev = _Evaluator(forward, data, layout, start, progress)
    if known is not None:
        ev.know(x0, *known)
    # the force is homogeneous of degree one in the moduli under prescribed motion only: a
    # plate position under a prescribed force (creep) is not (d(sθ; F) = d(θ; F/s), nonlinear
    # at finite strain), so such data start at the start as given
    if rescale and np.all(data.kind == FORCE):
        x0 = ev.rescaled_start(x0)
    settings = LMSettings(options.ftol, options.max_iter, xtol=options.xtol, mu0=1e-3,
                          gtol=options.gtol)
    if np.any(data.kind != FORCE):
        # a creep position with stiffening: w trades against the moduli along a curved valley,
        # where μ × 10 / ÷ 10 cycled between two values, every other run rejected, ~0.1 of χ²
        # an iteration (40 iterations short of the minimum); × 2 on a rejected step does not
        # (rheosim.fit.contact_fit's creep valleys: the same cure)
        settings = replace(settings, mu_up=CREEP_MU_UP)
    near = gauss_newton_within(STOP_SE)

    def stop(r: np.ndarray, J: np.ndarray) -> bool:
        return (within is not None and float(r @ r) < within) or near(r, J)

    res = levenberg_marquardt(ev.residual, x0, lo, hi, settings, jacobian=ev.jacobian,
                              stop=stop)
    rerun = ev.exact(res.x)
    if rerun is not None:  # LM never left the predicted start: its statistics from a run
        r, J = rerun
        res = replace(res, r=r, J=J, cost=float(r @ r), gradient=scaled_gradient(J, r))
    if progress is not None:
        progress(1.0)
    loop = _loop_fit(layout, res, (data, start, ev.runs, t0))
    perm = _slowest_first(layout, res.x)
    law = layout.law(res.x[perm], start)
    return FiniteFit(law=law, loop=replace(loop, stop_reason=res.reason,
                                           gradient=float(res.gradient)),
                     jacobian=res.J[:, perm], residuals=np.asarray(res.r, dtype=float))


@dataclass(frozen=True)
class SpringLimit:
    """The profile of a slow layer's viscosity at its end c_i → ∞ (:func:`spring_limit`):
    ``layer`` (1-based, slowest first), ``rise`` = (Σr² there − the fit's)/s² in noise units²,
    ``bounded``: rise ≥ q² (the data exclude a spring, so c_i's interval is bounded above), and
    ``runs``, the FE runs it took."""

    layer: int
    rise: float
    bounded: bool
    runs: int

    def note(self) -> str:
        i = self.layer
        where = (f"with layer {i} a spring (c{i} → ∞, the finite-strain model refitted with "
                 f"E{i} as its equilibrium spring)")
        if self.rise < 0:
            return (f"c{i} is bounded only from below: {where} the misfit is lower than at the "
                    f"constants given, by {-self.rise:.2g} noise units²; c{i}'s interval is open "
                    "above (a longer hold or the recovery would measure it)")
        return (f"c{i} is bounded only from below: {where} the misfit rises by only "
                f"{self.rise:.2g} noise units² (< the 95 % quantile²), so the data do not "
                f"exclude a layer as slow as that; c{i}'s interval is open above (a longer "
                "hold or the recovery would measure it)")


def spring_limit(forward: Forward, data: Observations, fit: FiniteFit, layer: int,
                 options: LoopOptions = LoopOptions(max_iter=8),
                 progress: Callable[[float], None] | None = None) -> SpringLimit:
    """Whether the data bound the viscosity of Maxwell layer ``layer`` (1-based, in the fit's
    slowest-first order) from above: the law refitted with that layer as a spring — its
    modulus added to the equilibrium spring, the limit c_i → ∞ of the profile likelihood —
    from the fit's own constants. The delta-method interval, symmetric in log c_i, is closed
    whatever the data; a layer far slower than the record changes the force by only the start
    of its relaxation, and when the spring's misfit is within q² noise units² of the best
    (q the 95 % t quantile, the likelihood-ratio test of one constraint, s² = Σr²/(N − p) as
    the noise scale), no upper end exists (rheosim.fit.contact_fit's profile at the top of the
    relaxation-time search, here at its limit). LM stops as soon as the verdict is in."""
    from rheosim.physics.finite_strain import FiniteLaw

    law = fit.law
    m = law.model
    k = layer - 1
    keep = [j for j in range(m.n) if j != k]
    spring = ParallelModel(E=tuple(m.E[j] for j in keep), c=tuple(m.c[j] for j in keep),
                           dashpot=m.dashpot, spring=m.spring + m.E[k])
    start = FiniteLaw(model=spring, poisson=law.poisson, stiffening=law.stiffening)
    rise, q2, runs = _constrained_rise(forward, data, fit, start, options, progress)
    return SpringLimit(layer, rise, rise >= q2, runs)


def _constrained_rise(forward: Forward, data: Observations, fit: FiniteFit, start, options,
                      progress) -> tuple[float, float, int]:
    """(rise, q², FE runs): the law ``start`` (the fit with one constraint) refitted from it,
    its misfit's rise over the fit's in noise units² (s² = Σr²/(N − p)), the likelihood-ratio
    test's q² (95 % t quantile²); LM stops as soon as the verdict is in."""
    n, p = data.time.size, fit.loop.values.size
    cost = float(fit.loop.cost)
    s2 = max(cost / max(n - p, 1), 1e-300)
    q2 = stats.t_quantile(max(n - p, 1)) ** 2
    limited = fit_finite(forward, data, start, options, progress, rescale=False,
                         within=cost + q2 * s2)
    return (float(limited.loop.cost) - cost) / s2, q2, int(limited.loop.n_fe_runs)


#: w's neo-Hookean end (w → 0) is tested when its 95 % interval starts below this
W_ZERO_TEST = 0.05


@dataclass(frozen=True)
class NeoHookeanLimit:
    """The profile of w at its end w = 0 (:func:`neo_hookean_limit`): ``rise`` = (Σr² there −
    the fit's)/s² in noise units², ``excluded``: rise ≥ q² (the data exclude a neo-Hookean
    law, so w's interval is bounded away from 0), and ``runs``, the FE runs it took."""

    rise: float
    excluded: bool
    runs: int

    def note(self) -> str:
        return (f"w is consistent with 0 (no stiffening): with the neo-Hookean law (w = 0) "
                f"refitted, the misfit rises by only {max(self.rise, 0.0):.2g} noise units² "
                "(< the 95 % quantile²); w's interval starts at 0 (fitted in logit space, its "
                "delta-method interval could not)")


def neo_hookean_limit(forward: Forward, data: Observations, fit: FiniteFit,
                      options: LoopOptions = LoopOptions(max_iter=8),
                      progress: Callable[[float], None] | None = None) -> NeoHookeanLimit:
    """Whether the data bound w away from 0: the law refitted neo-Hookean (w = 0, the other
    constants free) from the fit's own, as :func:`spring_limit` does for a slow layer. In logit
    space w's interval never contains 0: on neo-Hookean data a Mooney–Rivlin fit gave
    w = 0.026 [0.010, 0.066] with exit 0, or ran to the floor and was called undetermined."""
    from rheosim.physics.finite_strain import FiniteLaw, Stiffening

    law = fit.law
    start = FiniteLaw(model=law.model, poisson=law.poisson, stiffening=Stiffening())
    rise, q2, runs = _constrained_rise(forward, data, fit, start, options, progress)
    return NeoHookeanLimit(rise, rise >= q2, runs)


def open_at_zero(fit: FiniteFit, limit: NeoHookeanLimit) -> FiniteFit:
    """``fit`` with w's 95 % interval from 0 and the note, when the data do not exclude
    w = 0 (``limit.excluded`` False); its FE runs counted either way."""
    loop = replace(fit.loop, n_fe_runs=fit.loop.n_fe_runs + limit.runs)
    if limit.excluded:
        return replace(fit, loop=loop)
    low = np.asarray(loop.ci95_low, dtype=float).copy()
    low[list(loop.parameter_names).index("w")] = 0.0
    return replace(fit, loop=replace(loop, ci95_low=low,
                                     bound_notes=tuple(loop.bound_notes) + (limit.note(),)))


def open_above(fit: FiniteFit, limit: SpringLimit) -> FiniteFit:
    """``fit`` with c_i's 95 % interval open above and the note, for a layer the data do not
    bound from above (``limit.bounded`` False); its FE runs counted either way."""
    loop = replace(fit.loop, n_fe_runs=fit.loop.n_fe_runs + limit.runs)
    if limit.bounded:
        return replace(fit, loop=loop)
    high = np.asarray(loop.ci95_high, dtype=float).copy()
    high[list(loop.parameter_names).index(f"c{limit.layer}")] = np.inf
    return replace(fit, loop=replace(loop, ci95_high=high,
                                     bound_notes=tuple(loop.bound_notes) + (limit.note(),)))


#: a defect correction whose Gauss–Newton move is at most this many SEs in every parameter is
#: taken as that step, without FE runs (linear_move)
LINEAR_MOVE_SE = 1.0


def linear_move(fit: FiniteFit, data: Observations, defect: np.ndarray,
                within: float = LINEAR_MOVE_SE) -> FiniteFit | None:
    """The fit moved to the data less ``defect`` by one Gauss–Newton step on its own Jacobian,
    when that step is at most ``within`` SEs in every parameter (x: log θ, logit w); else None.

    Why no FE run is needed there: the step's error is second order in the move, ~|Δx|² times
    the residuals' curvature in x, and in log variables that curvature is of order one, so a
    move of one SE (~0.4 % here) errs by ~1e-5 in x, under 0.01 SE — far below LM's own stop
    at STOP_SE = 0.05 SE, which the refit it replaces would have needed one or two FE runs with
    sensitivities (~4 s each on 10 × 10) to reach. The Jacobian, and so the SEs, are the fit's
    (their change is first order in that move). Not when the step would reorder the layers or
    leave the search box (LM then)."""
    J = fit.jacobian
    if J is None or not np.all(np.isfinite(J)):
        return None
    r = fit.residuals + np.asarray(defect, dtype=float) / data.sigma  # against the data less it
    dx = -np.linalg.lstsq(J, r, rcond=None)[0]
    cov_x = stats.covariance_log(J, float(fit.residuals @ fit.residuals))
    se_x = np.sqrt(np.diag(cov_x))
    if not (np.all(np.isfinite(se_x)) and np.all(np.abs(dx) <= within * se_x)):
        return None
    layout = FiniteLayout.of(fit.law)
    x = layout.vector(fit.law) + dx
    if not np.array_equal(_slowest_first(layout, x), np.arange(x.size)):
        return None
    law = layout.law(x, fit.law)
    values = layout.values(law)
    loop = replace(fit.loop, model=law.model, values=values)
    return replace(fit, law=law, loop=loop, residuals=r + J @ dx)


def defect_corrected(forward: Forward, data: Observations, fit: FiniteFit,
                     defect: np.ndarray, share: float,
                     options: LoopOptions = LoopOptions(max_iter=8),
                     progress: Callable[[float], None] | None = None,
                     linear_within: float | None = None
                     ) -> tuple[FiniteFit, np.ndarray]:
    """The fit refitted to the data less ``defect`` (N, the model's error at the fitted
    constants: the converged model is F + defect), from its own end with the given forward
    model (a few LM iterations; the move is small against the fit's), or, with
    ``linear_within``, by one Gauss–Newton step when that moves no parameter by more than so
    many SEs (:func:`linear_move`). Returns (the moved fit: values and statistical SEs at the
    moved constants, the 95 % intervals with (share·|Δx|)² added to each variance — the
    correction's own uncertainty —, cost, RMSE and R² those of the given model at its own
    constants), and Δx, the move in x (log θ, logit w). The fit's residuals stay those
    against the data less the defect (what it was refitted to)."""
    f_h = data.values + fit.residuals * data.sigma
    target = replace(data, values=data.values - np.asarray(defect, dtype=float))
    moved = (linear_move(fit, data, defect, linear_within) if linear_within is not None
             else None)
    runs, wall = 0, 0.0  # the linear move's: none
    if moved is None:
        # the refit's first run (the fitted law on the given forward) is the fit's last: reused
        known = (f_h, fit.jacobian) if fit.jacobian is not None else None
        moved = fit_finite(forward, target, fit.law, options, progress, rescale=False,
                           known=known)
        runs, wall = moved.loop.n_fe_runs, moved.loop.wall_time
    layout = FiniteLayout.of(fit.law)
    x = layout.vector(moved.law)
    dx = x - layout.vector(fit.law)
    cov_x = stats.covariance_log(moved.jacobian, float(moved.residuals @ moved.residuals))
    values, se, _, _, cov = estimates_in_x(layout, x, cov_x, data.time.size)
    _, _, lo, hi, _ = estimates_in_x(layout, x, cov_x + np.diag((share * dx) ** 2),
                                     data.time.size)
    loop = replace(fit.loop, model=moved.law.model, values=values, standard_errors=se,
                   ci95_low=lo, ci95_high=hi, correlation=stats.correlation(cov),
                   n_fe_runs=fit.loop.n_fe_runs + runs, wall_time=fit.loop.wall_time + wall)
    return replace(fit, law=moved.law, loop=loop, jacobian=moved.jacobian,
                   residuals=moved.residuals), dx


def to_continuum(forward: Forward, data: Observations, fit: FiniteFit,
                 refined_force: np.ndarray, options: LoopOptions = LoopOptions(max_iter=8),
                 progress: Callable[[float], None] | None = None
                 ) -> tuple[FiniteFit, np.ndarray]:
    """The fit moved from the mesh's model F_h to the continuum's, by defect correction from
    one run of the fitted law on the uniformly refined mesh (``refined_force`` F_{h/2}(θ̂) at
    the observation times, the law's constants mapped to that mesh).

    With a first-order mesh error (the stick edges' singularity) the continuum model is
    F_0(θ) ≈ F_h(θ) + 2 (F_{h/2} − F_h)(θ), and the defect D = F_{h/2} − F_h changes with θ
    far more slowly than F does; so fitting F_0 to the data y is fitting F_h to y − 2 D(θ̂):
    a few more LM iterations from θ̂ with the given mesh's forward model. (A single
    Gauss–Newton step −2 J⁺D in the log variables overshoots where a weakly determined
    constant must move by tens of % — tests/fit/test_finite_fit.py —; it is taken only where
    every constant moves within LINEAR_MOVE_SE, :func:`linear_move`.)

    Returns (the moved fit: law, values and statistical SEs at the continuum's constants, the
    95 % intervals with the extrapolation's uncertainty u = |Δx|/2 added to each variance —
    were the mesh error of order 0.6 or 2 rather than 1, the continuum would lie 0.45 |Δx|
    further or 0.33 |Δx| nearer —; cost, RMSE and R² stay those of the given mesh's model
    at its own constants, the curve actually computed), and Δx, the move in x (log θ,
    logit w)."""
    f_h = data.values + fit.residuals * data.sigma
    defect = np.asarray(refined_force, dtype=float) - f_h
    # a move within LINEAR_MOVE_SE (a fine mesh) is one Gauss–Newton step, no FE run
    moved, dx = defect_corrected(forward, data, fit, 2.0 * defect, 0.5, options, progress,
                                 linear_within=LINEAR_MOVE_SE)
    # the given mesh's residuals at the fit's constants (the curve actually computed)
    return replace(moved, jacobian=fit.jacobian, residuals=fit.residuals), dx


def estimates_in_x(layout: FiniteLayout, x: np.ndarray, cov_x: np.ndarray, n_samples: int):
    """(values θ, SEs, 95 % interval low, high, natural covariance) of parameters fitted in x:
    delta method for the SEs, t intervals built in x and mapped back."""
    theta = layout.theta(x)
    d = layout.dtheta_dx(x)
    cov = cov_x * np.outer(d, d)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    se_x = np.sqrt(np.clip(np.diag(cov_x), 0.0, None))
    q = stats.t_quantile(max(n_samples - x.size, 1))
    with np.errstate(over="ignore", invalid="ignore"):
        lo, hi = layout.theta(x - q * se_x), layout.theta(x + q * se_x)
    return theta, se, lo, hi, cov


def _slowest_first(layout: FiniteLayout, x: np.ndarray) -> np.ndarray:
    """The permutation of x that orders the Maxwell branches slowest first (τ_i = c_i/E_i
    descending, the small-strain fits' canonical order): the branches are interchangeable, so
    a fit's layer 1 is always its slowest."""
    names = layout.law_names
    n = sum(1 for name in names if name.startswith("E_"))
    theta = layout.theta(x)
    e = [names.index(f"E_{i + 1}") for i in range(n)]
    c = [names.index(f"c_{i + 1}") for i in range(n)]
    order = np.argsort(-(theta[c] / theta[e]), kind="stable")
    perm = np.arange(x.size)
    for new, old in enumerate(order):
        perm[e[new]], perm[c[new]] = e[old], c[old]
    return perm


def _loop_fit(layout: FiniteLayout, res, run: tuple) -> LoopFit:
    data, start, runs, t0 = run
    perm = _slowest_first(layout, res.x)
    x, r, J = res.x[perm], res.r, res.J[:, perm]
    cost = float(r @ r)
    values, se, lo, hi, cov = estimates_in_x(layout, x, stats.covariance_log(J, cost),
                                             data.time.size)
    rmse, noise, r2 = per_kind(r, data)
    law = layout.law(x, start)
    warnings = () if res.converged else (f"LM did not converge in {res.n_iter} iterations",)
    return LoopFit(model=law.model, parameter_names=layout.names, values=values,
                   standard_errors=se, ci95_low=lo, ci95_high=hi,
                   correlation=stats.correlation(cov), cost=cost, rmse=rmse, noise=noise,
                   n_samples=int(data.time.size), n_iterations=int(res.n_iter),
                   converged=bool(res.converged), n_fe_runs=int(runs),
                   wall_time=_time.perf_counter() - t0, start=start.model,
                   route="fe-in-the-loop", warnings=warnings, r_squared=r2,
                   information_condition=stats.information_condition(J))


def information_criteria(cost: float, n_samples: int, n_parameters: int) -> dict[str, float]:
    """AIC and BIC of a fit whose noise-scaled residuals sum to ``cost`` = Σ(r/σ)² (Gaussian
    noise of known SD σ): AIC = χ² + 2p, BIC = χ² + p ln N (Burnham & Anderson 2002, §2.2;
    Schwarz 1978), so two fits of the same data (small and finite strain) compare directly:
    the lower is better, a difference above ~10 decisive."""
    if n_samples <= 0:
        raise FitError("information criteria need at least one sample")
    return {"aic": float(cost + 2.0 * n_parameters),
            "bic": float(cost + n_parameters * np.log(n_samples))}
