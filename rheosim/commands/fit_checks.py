"""Checks of a finished fit for the fit file and the report: bounds, absurd values, degeneracy.

Every finding is a warning sentence in ``fit.warnings`` (shown in the summary, on stderr and at
the top of the report); a fit with non-finite parameters or cost is no fit at all
(:class:`rheosim.errors.FitError`, exit 2). NumPy's floating-point warnings raised during a fit
(overflow in exp, ...) are recorded as one warning each instead of going raw to stderr.
"""

from __future__ import annotations

import functools
import math
import warnings as _warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rheosim.commands.numbers import quantity as q
from rheosim.commands.numbers import r_squared, value
from rheosim.errors import FitError

#: the unit of each fitted observable (the RMSE and noise in the warnings)
UNITS = {"force": "N", "position": "m"}

#: plausible ranges of a soft material's moduli (springs in Pa, dashpots in Pa·s)
E_RANGE = (1e-2, 1e12)
C_RANGE = (1e-3, 1e18)
BOUND_REL = 1e-3  # within this fraction of the log-range of a bound: "at the bound"

_CAUGHT: list[list] = []  # the warning records of the recording calls in progress


def recording_numeric_warnings(fn: Callable) -> Callable:
    """Run ``fn`` with RuntimeWarnings (NumPy, SciPy) recorded, not printed; the function reads
    them with :func:`numeric_warnings` before it writes its fit file."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any):
        with _warnings.catch_warnings(record=True) as records:
            _warnings.simplefilter("always", RuntimeWarning)
            _CAUGHT.append(records)
            try:
                return fn(*args, **kwargs)
            finally:
                _CAUGHT.pop()

    return wrapper


def numeric_warnings() -> list[str]:
    """One warning sentence per distinct numerical warning recorded so far (see above)."""
    if not _CAUGHT:
        return []
    texts = dict.fromkeys(str(w.message).splitlines()[0][:120] for w in _CAUGHT[-1]
                          if issubclass(w.category, RuntimeWarning))
    return [f"numerical warning during the fit: {t} (check the values above)" for t in texts]


def _default_bounds(time: np.ndarray) -> tuple[float, float]:
    t = np.asarray(time, dtype=float)
    dt = float(np.min(np.diff(t))) if t.size > 1 else 1.0
    return dt, 1000.0 * float(t[-1])


def force_fit_warnings(ff, time: np.ndarray, bounds: tuple[float, float] | None,
                       source: str) -> list[str]:
    """Warnings for a ForceFit; FitError if it has no finite parameters or cost.

    Parameters
    ----------
    ff : rheosim.fit.force_result.ForceFit. time : the force sample times, s (default bounds).
    bounds : ``fit.bounds.relaxation_time`` (s) or None. source : the config, for messages.
    """
    names, values = list(ff.parameter_names), np.asarray(ff.values, dtype=float)
    bad = [f"{n} = {v}" for n, v in zip(names, values, strict=True) if not math.isfinite(v)]
    if bad or not math.isfinite(ff.cost):
        raise FitError(f"{source}: no valid force fit: {', '.join(bad) or f'e = {ff.cost}'}; "
                       "expected finite parameters (check fit.bounds and the force data)")
    out = []
    for name, v in zip(names, values, strict=True):
        lo, hi = E_RANGE if name.startswith("E") else C_RANGE
        unit = "Pa" if name.startswith("E") else "Pa·s"
        if not lo <= v <= hi:
            out.append(f"{name} = {q(v, unit)} is physically implausible (expected "
                       f"{lo:g}..{hi:g} {unit}): the force does not determine it")
    low, high = bounds if bounds is not None else _default_bounds(time)
    span = math.log(high) - math.log(low) if high > low > 0 else 1.0
    E, c = np.asarray(ff.model.E, float), np.asarray(ff.model.c, float)
    taus = c / E
    for i, tau in enumerate(taus, start=1):
        for b, side in ((low, "lower"), (high, "upper")):
            if tau > 0 and abs(math.log(tau) - math.log(b)) <= BOUND_REL * span:
                out.append(f"τ{i} = c{i}/E{i} = {q(tau, 's')} is at the {side} bound of "
                           f"fit.bounds.relaxation_time ({q(b, 's')}): widen the bounds or fit "
                           "fewer layers")
    order = np.sort(taus)
    for k in range(order.size - 1):
        if order[k] > 0 and order[k + 1] / order[k] < 1.01:
            out.append(f"two layers share the relaxation time {q(order[k], 's')} (a degenerate "
                       "fit): fit one layer fewer")
            break
    r2 = float(ff.r_squared)
    if not math.isfinite(r2) or r2 < 0.5:
        if ff.viscosity_sum is not None:  # Σc fixed: the force-shape contradiction of §V
            out.append(f"R² = {r_squared(r2)}: with Σc fixed to "
                       f"{q(ff.viscosity_sum, 'Pa·s')} the linear model cannot explain the "
                       "force (the paper's force–shape contradiction, §V; a dual-moduli fit "
                       "can do both)")
        else:
            out.append(f"R² = {r_squared(r2)}: the model does not explain the force (a degenerate "
                       "fit)")
    se = np.asarray(ff.standard_errors, dtype=float)
    undetermined = [n for n, v, s in zip(names, values, se, strict=True)
                    if not math.isfinite(s) or s > 10 * abs(v)]
    if undetermined:
        out.append(f"{', '.join(undetermined)}: standard error over 10× the value or not "
                   "finite; the data do not determine them")
    return out + determination_warnings(names, values, se, taus, time)


#: A parameter is weakly determined when its SE exceeds this multiple of its value (a warning;
#: above SE_POOR it is undetermined, and the fit poor).
SE_WEAK = 1.0
#: A layer whose relaxation time exceeds this multiple of the record relaxes too little in it
#: for its viscosity to be measured: the record sees it as a spring.
SLOW_LAYER = 10.0


def determination_warnings(names, values, ses, taus, time,
                           open_above: tuple[str, ...] | None = None) -> list[str]:
    """Warnings for what the record determines only weakly: parameters whose SE exceeds
    SE_WEAK × the value (but not SE_POOR ×: those are undetermined, a poor fit), and layers
    whose relaxation time is over SLOW_LAYER × the record (the record sees them nearly as
    springs: their E_i is measured; their c_i is bounded only from below when its interval is
    open above (``open_above``: the parameters whose 95 % interval is; None: not known, as for
    the analytic route) or its SE exceeds its value — otherwise c_i rests on the start of the
    layer's relaxation the record sees, and the warning says so with its SE). ``time``: the
    fitted samples, s."""
    out = []
    weak = [n for n, v, s in zip(names, values, ses, strict=True)
            if math.isfinite(s) and SE_WEAK * abs(v) < s <= SE_POOR * abs(v)]
    if weak:
        out.append(f"{', '.join(weak)}: standard error above the value, weakly determined "
                   "(the 95 % interval spans a wide range; see it before using the value)")
    t = np.asarray(time, dtype=float)
    record = float(t.max() - t.min()) if t.size else 0.0
    spread = dict(zip(names, zip(values, ses, strict=True), strict=True))
    for i, tau in enumerate(np.asarray(taus, dtype=float), start=1):
        if not (record > 0 and tau > SLOW_LAYER * record):
            continue
        head = (f"layer {i} relaxes slowly against the record: τ{i} = c{i}/E{i} = "
                f"{q(tau, 's')}, {tau / record:.0f}× the {q(record, 's')} fitted; the record "
                f"sees it nearly as a spring, so E{i} is measured but c{i}")
        value, se = spread.get(f"c{i}", (float("nan"), float("inf")))
        bounded = (open_above is not None and f"c{i}" not in open_above
                   and math.isfinite(se) and se <= SE_WEAK * abs(value))
        if bounded:
            out.append(f"{head} only through the start of its relaxation (SE "
                       f"{100 * se / abs(value):.0f} % of c{i}; its 95 % interval is bounded "
                       "by the record, but a longer hold or the recovery would measure it "
                       "better)")
        else:
            out.append(f"{head} is not: the data bound it only from below (a longer hold or "
                       "the recovery would measure it)")
    return out


# ------------------------------------------------------------------ the honest outcome of a fit
#: A fit is poor when an observable's RMSE exceeds this multiple of its estimated noise (the
#: model does not explain the data; 3 leaves room for a noise estimate from differences that
#: misses slow correlated noise), when R² is below R2_POOR, or the information matrix is
#: numerically singular (column-scaled condition number above COND_POOR).
RMSE_POOR, R2_POOR, COND_POOR = 3.0, 0.5, 1e14
#: A parameter is undetermined when its SE exceeds this multiple of its value.
SE_POOR = 10.0
#: A shape fit is poor when the final-shape marker RMS exceeds this multiple of the marker
#: noise (from the held shape): looser than RMSE_POOR, since a linear model's residual shape
#: differs from a dual-moduli material's by design (§V) and a coarse mesh adds its own error.
FINAL_POOR = 5.0
#: A systematic misfit: an observable's RMSE above what a correct model's scatters to,
#: 1 + MISFIT_Z · MAD_SCATTER/√N over N samples (below RMSE_POOR; above it the fit is poor).
#: The noise σ̂ is 1.4826 · MAD of first differences (rheosim.fit.stats.noise_level); for a
#: correct model and white Gaussian noise RMSE/σ̂ has mean 1 and SD 1.06-1.11/√N (measured,
#: 400 draws at each of N = 250, 1,000, 6,000). Such a misfit is tested with one more layer (a
#: second fit, so a 3-SD trigger: 0.1 % of correct fits pay it); it is a warning when that fit
#: is decisively better (BIC_STRONG, every constant determined) or the ratio exceeds MISFIT_WARN
#: (a misfit the eye sees in the residuals), not otherwise (filtered or heavy-tailed noise alone
#: raises the ratio a little).
MISFIT_WARN, MISFIT_Z, MAD_SCATTER = 1.2, 3.0, 1.1
#: w whose interval starts at 0 is a finding (no stiffening seen) only when its upper end says
#: something: at w's floor the logit delta method gives [0, 1], and the moduli's intervals then
#: miss w's freedom (a neo-Hookean truth at 3 % noise: E1 +4.2 %, its interval past the truth)
W_AT_ZERO_HIGH = 0.5
#: One more layer "explains the data better" when its fit lowers BIC by more than this (Kass &
#: Raftery 1995: a BIC difference above 10 is very strong evidence).
BIC_STRONG = 10.0


@dataclass(frozen=True)
class FitFacts:
    """What the quality checks need of any fit: parameter ``names``/``values``/``ses`` (SI),
    relaxation times ``taus`` (s), per observable ``rmse``/``noise``/``r2`` ({"force"|
    "position": value}), ``converged`` and ``stop`` (why it stopped), the multi-start
    (``n_starts``, ``n_reached``), the information matrix's ``condition`` and ``times`` (the
    fitted samples, s: the default relaxation-time bounds), the fit's ``notes`` on what
    the data do not bound (warnings) and its ``poor`` notes on what they do not determine at
    all (reasons for a poor fit)."""

    names: tuple[str, ...]
    values: np.ndarray
    ses: np.ndarray
    taus: np.ndarray
    rmse: dict
    noise: dict
    r2: dict
    converged: bool
    stop: str
    n_starts: int
    n_reached: int
    condition: float
    times: np.ndarray
    notes: tuple[str, ...] = ()
    #: samples per observable ({"force"|"position": N}); empty: all of ``times``
    samples: dict = field(default_factory=dict)
    poor: tuple[str, ...] = ()
    #: the parameters whose 95 % interval is open above (ci95_high = ∞: the profile likelihood
    #: or the fit found the data bound them only from below)
    open_above: tuple[str, ...] = ()
    #: the fractions (w) whose 95 % interval starts at 0: their end there was tested and the
    #: data do not exclude it
    at_zero: tuple[str, ...] = ()


def schedule_fit_facts(fit, data) -> FitFacts:
    """FitFacts of a schedule fit: a ForceFit (analytic route; the force noise from ``data``,
    rheosim.fit.fe_loop.Observations) or a LoopFit (1D-contact or FE-in-the-loop route)."""
    E, c = np.asarray(fit.model.E, float), np.asarray(fit.model.c, float)
    common = dict(names=tuple(fit.parameter_names), values=np.asarray(fit.values, float),
                  ses=np.asarray(fit.standard_errors, float), taus=c / E,
                  n_starts=int(fit.n_starts), n_reached=int(fit.n_reached_best),
                  times=np.asarray(data.time, float),
                  notes=tuple(getattr(fit, "bound_notes", ())),
                  poor=tuple(getattr(fit, "poor_notes", ())),
                  open_above=tuple(n for n, h in zip(fit.parameter_names,
                                                     np.asarray(fit.ci95_high, float),
                                                     strict=True) if h == np.inf),
                  at_zero=tuple(n for n, lo, hi in zip(fit.parameter_names,
                                                       np.asarray(fit.ci95_low, float),
                                                       np.asarray(fit.ci95_high, float),
                                                       strict=True)
                                if n == "w" and lo == 0.0 and hi < W_AT_ZERO_HIGH))
    if hasattr(fit, "r_squared") and isinstance(fit.r_squared, dict):   # LoopFit
        name = {0: "force", 1: "position"}
        kinds = np.asarray(data.kind)
        return FitFacts(**common, rmse={name[k]: v for k, v in fit.rmse.items()},
                        samples={name[k]: int(np.sum(kinds == k)) for k in fit.rmse},
                        noise={name[k]: v for k, v in fit.noise.items()},
                        r2={name[k]: v for k, v in fit.r_squared.items()},
                        converged=bool(fit.converged), stop=fit.stop_reason,
                        condition=float(fit.information_condition))
    force = data.kind == 0
    noise = float(data.sigma[force][0]) if force.any() else float("nan")
    return FitFacts(**common, rmse={"force": float(fit.rmse)}, noise={"force": noise},
                    r2={"force": float(fit.r_squared)}, converged=True, stop="variable "
                    "projection, multi-start", condition=_correlation_condition(fit))


def _correlation_condition(fit) -> float:
    corr = np.asarray(getattr(fit, "correlation", np.eye(1)), dtype=float)
    if corr.size == 0 or not np.all(np.isfinite(corr)):
        return float("inf")
    sv = np.linalg.svd(corr, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def fit_quality(facts: FitFacts, bounds: tuple[float, float] | None,
                selfcheck: dict | None = None) -> tuple[list[str], list[str]]:
    """(warnings, poor reasons) of a fit: every reason is also a warning; a fit with reasons
    is ``fit.status: poor`` (exit 3 unless --accept-poor). The checks: non-convergence, a
    relaxation time at a bound, a parameter with SE > SE_POOR × value (undetermined), an RMSE
    above RMSE_POOR × the noise, R² < R2_POOR, what the fit found the data do not determine
    (``poor`` notes), a singular information matrix; the FE check's misfit far above the 1D
    model's is a warning (inertia or the mesh matter)."""
    reasons = []
    if not facts.converged:
        reasons.append(f"the fit did not converge (stopped by '{facts.stop}'): the constants "
                       "are not a minimum of the misfit")
    reasons += _bound_reasons(facts, bounds)
    springs = _spring_layers(facts, bounds)
    # w whose interval starts at 0 (the neo-Hookean end tested: the data admit no stiffening)
    # is a finding, not an undetermined constant
    loose = [n for n, v, s in zip(facts.names, facts.values, facts.ses, strict=True)
             if not (math.isfinite(s) and s <= SE_POOR * abs(v)) and n not in springs
             and n not in facts.at_zero]
    if loose:
        reasons.append(f"{', '.join(loose)}: standard error over {SE_POOR:g}× the value or "
                       "not finite; the data do not determine them (fit fewer layers or add "
                       "data that inform them: a longer record, the recovery)")
    reasons += _misfit_reasons(facts) + list(facts.poor)
    if not math.isfinite(facts.condition) or facts.condition > COND_POOR:
        reasons.append(f"the information matrix is singular (condition {q(facts.condition, '')}):"
                       " some combination of the parameters is not determined by the data")
    warnings = list(reasons) + determination_warnings(facts.names, facts.values, facts.ses,
                                                      facts.taus, facts.times,
                                                      facts.open_above) + list(facts.notes)
    if facts.n_starts > 1 and facts.n_reached == 1:
        warnings.append(f"only 1 of {facts.n_starts} starts reached the best fit: the misfit "
                        "has several minima; more starts (fit.starts) may find a lower one")
    return warnings + _selfcheck_warnings(facts, selfcheck), reasons


#: a layer at the top of the τ search passes for a spring while the relaxation it keeps there
#: over the record (E_i·T/τ_i) is at most this many SEs of E_i (_spring_layers) ...
SPRING_BIAS_SE = 0.5
#: ... and its modulus is measured: SE(E_i) at most this share of E_i (a layer that vanishes,
#: E_i ≈ 0 with an interval [0, ∞), is not a spring but a layer the data do not need: one-layer
#: data fitted with two put E1 = 0.9 Pa at the top of the search)
SPRING_E_SE = 0.25


def _at_bound(facts: FitFacts, bounds):
    """(layer i, τ_i, the bound, "lower"|"upper") of every relaxation time at a bound."""
    low, high = bounds if bounds is not None else _default_bounds(facts.times)
    span = math.log(high) - math.log(low) if high > low > 0 else 1.0
    for i, tau in enumerate(facts.taus, start=1):
        for b, side in ((low, "lower"), (high, "upper")):
            if tau > 0 and abs(math.log(tau) - math.log(b)) <= BOUND_REL * span:
                yield i, tau, b, side


def _spring_layers(facts: FitFacts, bounds) -> tuple[str, ...]:
    """The viscosities c_i of layers at the TOP of the relaxation-time search whose interval
    is open above: over the record such a layer is a spring (an equilibrium modulus, or a
    relaxation far slower than the record), E_i is its modulus and c_i is bounded only from
    below — which its interval says (the profile likelihood refitted every other constant
    up to that bound: rheosim.fit.profile_likelihood). That is an answer, not a failure: no
    poor reason for τ_i at the bound or for c_i's SE (meaningless on an open interval); the
    fit's notes say what the data bound. Only for a measured E_i (SPRING_E_SE), and while the
    box's top costs less than half an SE of E_i: at τ_i = the top the layer still relaxes by
    ~T/τ_i over the record T, which E_i and the other constants make up for (0.1 % at the
    default top, 1000 × T: 2.3 SE of E1 on a 0.1 %-noise, 500 Hz TPA of a solid); beyond, the
    bound stays a reason (widen the search)."""
    t = np.asarray(facts.times, float)
    record = float(t.max() - t.min()) if t.size else 0.0
    out = []
    for i, tau, _, side in _at_bound(facts, bounds):
        name = f"E{i}"
        if side != "upper" or f"c{i}" not in facts.open_above or name not in facts.names:
            continue
        k = facts.names.index(name)
        measured = facts.ses[k] <= SPRING_E_SE * abs(facts.values[k])
        if measured and abs(facts.values[k]) * record / tau <= SPRING_BIAS_SE * facts.ses[k]:
            out.append(f"c{i}")
    return tuple(out)


def _bound_reasons(facts: FitFacts, bounds) -> list[str]:
    springs = _spring_layers(facts, bounds)
    out = []
    for i, tau, b, side in _at_bound(facts, bounds):
        if f"c{i}" in springs:
            continue
        hint = (" (a layer at the top acts as a spring over the record: an equilibrium "
                f"modulus, or relaxation far slower than the test; E{i} is then its modulus)"
                if side == "upper" else "")
        out.append(f"τ{i} = {q(tau, 's')} is at the {side} bound of the relaxation-time search "
                   f"({q(b, 's')}): the data do not bound it; widen fit.bounds.relaxation_time "
                   f"or fit fewer layers{hint}")
    return out


def _misfit_reasons(facts: FitFacts) -> list[str]:
    out = []
    for kind, rmse in facts.rmse.items():
        noise = facts.noise.get(kind, float("nan"))
        if math.isfinite(noise) and noise > 0 and rmse > RMSE_POOR * noise:
            unit = UNITS.get(kind, "")
            out.append(f"{kind} RMSE {q(rmse, unit)} is {rmse / noise:.1f}× the estimated "
                       f"noise {q(noise, unit)}: the model does not explain the data "
                       "(another layer count, a wrong protocol or units, or behaviour the "
                       "linear model lacks)")
    for kind, r2 in facts.r2.items():
        if not math.isfinite(r2) or r2 < R2_POOR:
            out.append(f"{kind} R² = {r_squared(r2)} < {R2_POOR:g}: the model does not explain the "
                       "data")
    return out


def systematic_misfit(facts: FitFacts) -> dict[str, float]:
    """{observable: RMSE/noise} of the observables whose misfit is systematic but below
    RMSE_POOR (there the fit is poor already): RMSE/σ̂ above 1 + MISFIT_Z·MAD_SCATTER/√N, the
    scatter of a correct model's ratio (constants above)."""
    out = {}
    for kind, rmse in facts.rmse.items():
        noise = facts.noise.get(kind, float("nan"))
        if not (math.isfinite(noise) and noise > 0 and math.isfinite(rmse)):
            continue
        n = int(facts.samples.get(kind, np.size(facts.times)))
        ratio = rmse / noise
        if 1.0 + MISFIT_Z * MAD_SCATTER / math.sqrt(max(n, 1)) < ratio <= RMSE_POOR:
            out[kind] = ratio
    return out


@dataclass(frozen=True)
class LayerCheck:
    """A free fit with ``layers`` layers of the same data and route, against the main fit:
    ``delta_bic`` its BIC minus the main fit's (negative: better), ``rmse`` per observable,
    ``determined`` whether every constant's SE is at most its value."""

    layers: int
    delta_bic: float
    rmse: dict
    determined: bool

    @classmethod
    def of(cls, layers: int, delta_bic: float, rmse: dict, fit) -> LayerCheck:
        """The check of a fit result with ``values`` and ``standard_errors`` (SI)."""
        se, v = np.asarray(fit.standard_errors, float), np.asarray(fit.values, float)
        return cls(layers, float(delta_bic), rmse,
                   bool(np.all(np.isfinite(se) & (se <= np.abs(v)))))


def misfit_warnings(facts: FitFacts, n_layers: int, more: LayerCheck | None = None
                    ) -> list[str]:
    """Warnings for a systematic misfit (:func:`systematic_misfit`): the constants are the best
    of an n-layer model that does not explain the data to their noise, so they need not be
    the material's. ``more``: the fit with one more layer, which says whether the layer count
    is the cause (BIC lower by over BIC_STRONG with every constant determined) or not."""
    out = []
    decisive = more is not None and more.delta_bic < -BIC_STRONG and more.determined
    for kind, ratio in systematic_misfit(facts).items():
        if ratio < MISFIT_WARN and not decisive:
            continue
        unit = UNITS.get(kind, "")
        text = (f"{kind} RMSE {q(facts.rmse[kind], unit)} is {ratio:.2f}× the estimated noise "
                f"{q(facts.noise[kind], unit)}, beyond what the noise estimate's scatter "
                "allows: the residuals are systematic, so these are the best constants of a "
                f"{n_layers}-layer model that does not explain the data, not necessarily the "
                "material's")
        if decisive:
            text += (f"; a free fit with {more.layers} layers lowers BIC by "
                     f"{-more.delta_bic:.0f} ({kind} RMSE {q(more.rmse.get(kind, math.nan), unit)})"
                     f" with every constant determined: fit {more.layers} layers (fit.layers: "
                     f"{more.layers})")
        elif more is not None:
            weak = "" if more.determined else ", constants undetermined"
            text += (f"; a free fit with {more.layers} layers does not resolve it (BIC "
                     f"{more.delta_bic:+.0f}{weak})"
                     ": behaviour the linear model lacks (strain stiffening: material.strain: "
                     "finite), a protocol that is not the test's, or noise correlated between "
                     "samples (a filtered signal) or with outliers, which the difference-based "
                     "estimate misses")
        else:
            text += ("; try one more layer (fit.layers, or --compare-layers), or the noise is "
                     "correlated between samples (a filtered signal) or has outliers")
        out.append(text)
    return out


def layer_count_reasons(facts: FitFacts, n_layers: int, more: LayerCheck | None) -> list[str]:
    """The status reason (none or one) of a fit that one more layer improves decisively (BIC
    lower by over BIC_STRONG, every constant determined), whether or not its RMSE stands out
    from the noise: the constants are then those of a model the data reject, with intervals
    as tight as a right one's. A 3-layer material fitted with 2 layers at 0.5 % noise (RMSE
    2.5 × the noise, BIC −2,257 with 3) exited 0 with status ok; at 2 % noise (RMSE within
    the noise estimate's scatter, BIC −185) too."""
    if more is None or not (more.delta_bic < -BIC_STRONG and more.determined):
        return []
    # decisive whatever the RMSE ratio: at 2 % noise a 3-layer material's 2-layer fit had
    # RMSE 1.003-1.07 × the estimated noise, within that estimate's scatter, while 3 layers
    # lowered χ² by 185 (an independent check: constants 12-22 SE off, status ok)
    ratios = {kind: rmse / facts.noise[kind] for kind, rmse in facts.rmse.items()
              if math.isfinite(facts.noise.get(kind, math.nan)) and facts.noise[kind] > 0}
    misfit = ""
    if ratios:
        kind, ratio = max(ratios.items(), key=lambda kv: kv[1])
        misfit = f"the {kind} RMSE is {ratio:.2f}× the noise and "
    return [f"{n_layers} layers do not explain the data: {misfit}a free fit with "
            f"{more.layers} layers lowers BIC by {-more.delta_bic:.0f} with every constant "
            f"determined; fit {more.layers} layers (fit.layers: {more.layers})"]


def _selfcheck_warnings(facts: FitFacts, selfcheck: dict | None) -> list[str]:
    if selfcheck and "error" in selfcheck:
        return [f"the FE re-simulation of the fitted model failed ({selfcheck['error']}); the "
                "fit stands on the 1D model alone"]
    out = []
    for kind in ("force", "position"):
        fe = (selfcheck or {}).get(f"fe_{kind}_rmse")
        noise = (selfcheck or {}).get(f"{kind}_noise")
        fitted = facts.rmse.get(kind)
        if fe is not None and fitted is not None and noise and fe > max(RMSE_POOR * noise,
                                                                         2.0 * fitted):
            unit = UNITS[kind]
            out.append(f"the FE re-simulation's {kind} RMSE {q(fe, unit)} is far above the "
                       f"fit's {q(fitted, unit)}: inertia or the mesh matter here (a finer "
                       "mesh, slower steps)")
    return out


def push_hold_facts(ff, force, release_time: float) -> FitFacts | None:
    """FitFacts of a push-hold force fit (ForceFit ``ff``) on the force data's samples up to
    the release (rheosim.io.data.ForceData), None with 3 samples or fewer."""
    from rheosim.fit.fe_loop import Observations

    t, f = np.asarray(force.time, float), np.asarray(force.force, float)
    keep = (t > 0) & (t <= release_time * (1 + 1e-12))
    if keep.sum() <= 3:
        return None
    return schedule_fit_facts(ff, Observations.build(t[keep], f[keep]))


def push_hold_status(ff, force, release_time: float, mode: str) -> list[str]:
    """Poor reasons of a push-hold force fit (ForceFit ``ff`` of the force data ``force``,
    rheosim.io.data.ForceData): the checks of :func:`fit_quality` on the force, and a record
    that stops before the hold ends (its intervals describe the part, not the test). With Σc
    fixed (``mode`` viscosity-sum) the misfit is the constraint's (the paper's force-shape
    contradiction, §V) and stays a warning."""
    t = np.asarray(force.time, float)
    facts = push_hold_facts(ff, force, release_time)
    reasons = []
    if facts is not None:
        if mode == "viscosity-sum":
            facts = FitFacts(**{**facts.__dict__, "rmse": {}, "r2": {}})
        _, reasons = fit_quality(facts, None)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if t.size and t[-1] < release_time - 2.0 * dt:
        reasons.append(f"the force record ends at t = {q(t[-1], 's')} but the hold ends at "
                       f"t_p + t_h = {q(release_time, 's')}: a fit to part of the test (give the "
                       "whole record, or a protocol that ends where the record does)")
    return reasons


def shape_fit_status(shape, markers) -> list[str]:
    """Poor reasons of a shape fit (ShapeFit ``shape`` of the marker data ``markers``,
    rheosim.fit.markers.MarkerData): too few markers for γ and a noise estimate, duplicated
    markers (they shrink the SEs), held displacements within the marker noise (no signal),
    final-shape residuals far above the held shape's noise (the residual shape is not the
    model's), γ at a bound of its search or undetermined."""
    out = []
    n = int(shape.n_markers)
    if n < 3:
        out.append(f"{n} marker(s): at least 3 are needed to estimate γ and the marker noise")
    x0 = np.asarray(getattr(markers, "initial", np.zeros((0, 2))), dtype=float)
    if x0.size and np.unique(np.round(x0, 12), axis=0).shape[0] < x0.shape[0]:
        dup = x0.shape[0] - np.unique(np.round(x0, 12), axis=0).shape[0]
        out.append(f"{dup} duplicated marker row(s) (the same initial position): duplicates "
                   "count the same measurement twice and shrink the standard errors")
    held = np.asarray(getattr(markers, "held", np.zeros((0, 2))), dtype=float)
    noise = float(shape.marker_noise or 0.0)
    if held.shape == x0.shape and held.size and noise > 0:
        signal = float(np.sqrt(np.mean(np.sum((held - x0) ** 2, axis=1))))
        if signal < 3.0 * noise:
            out.append(f"the held-shape displacements (RMS {q(signal, 'm')}) are within 3× the "
                       f"marker noise ({q(noise, 'm')}): the markers do not show the held shape")
    if noise > 0 and shape.final_rms > FINAL_POOR * max(noise, 1e-300):
        out.append(f"final-shape RMS marker error {q(shape.final_rms, 'm')} is "
                   f"{shape.final_rms / noise:.1f}× the marker noise: the residual shape is not "
                   "the model's (markers, final_time or the protocol)")
    from rheosim.fit.shape import POISSON_MESH_POOR

    mesh_se = float(getattr(shape, "poisson_mesh_se", 0.0) or 0.0)
    if mesh_se > POISSON_MESH_POOR:
        given = getattr(shape, "poisson_given_mesh", None)
        moved = f" (γ {given:.3f} on it, {shape.poisson:.3f} extrapolated)" if given else ""
        out.append(f"the mesh is too coarse for the held shape: γ's mesh uncertainty is "
                   f"{mesh_se:.3f}{moved}, above {POISSON_MESH_POOR}; refine geometry.mesh")
    if not (0.0 < shape.poisson < 0.4989) or not math.isfinite(shape.poisson_se) \
            or shape.poisson_se > 0.1:
        out.append(f"γ = {value(shape.poisson, shape.poisson_se)} is at a bound of its "
                   "search or undetermined by the markers")
    return out
