"""The contact instant of a record with an approach, as a nuisance parameter of the force fit.

A record that starts with the probe above the sample is cut at first touch
(``rheosim.io.contact``). That instant is known only to a fraction of a sample or worse: under
5 % force noise the rise dates it to ±0.16 s, and a creep's force step to ±Δt/√12. The fitted
constants depend on it. A later contact shifts the force record against the protocol's plate
path, and it zeroes the distance v·δ lower (v the approach speed), which a creep fit reads as
a softer instantaneous compliance. Fitted at the cut instant alone, a creep's E1 came out
8,025 ± 0.14 Pa against 8,000 Pa (a 20 µm zero error, 170 SEs), with exit 0.

Here the shift δ of the contact instant is profiled (Bates & Watts 1988 §6; a nuisance
parameter with a prior). Its prior is N(0, σ_t²), σ_t the dating's ``time_se``. The record is
re-cut at t_c + δ (times − δ, distances − v·δ) and refitted. The profile is

    T(δ) = χ²(δ) + (δ/σ_t)²,

where χ² is Σ((model − data)/σ̂)² of the refit with the main fit's noise σ̂, on a fixed set of
samples every shift keeps (none within 4σ_t of the record's ends or of a force step's ringing
window, so no sample enters or leaves with δ). T is fitted by a parabola through δ̂ − h,
δ̂, δ̂ + h, starting from h = σ_t and refined once when the data pin δ much better than the
prior. That gives δ̂ = −T'/T'' and σ_δ = √(2/T''). The record is then re-dated by δ̂
(the main fit runs on it). Each constant's standard error gains the profile's slope in
quadrature:

    SE_θ² → SE_θ² + (dθ/dδ · σ_δ)²,

which is the marginal covariance of a linearised model. Intervals widen in log space, as for g
(``rheosim.fit.stats.widened``). This costs 3-6 refits without intervals, and only on records
whose approach was cut.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

#: δ is moved at most this many prior SDs (the parabola's vertex beyond is clamped)
MAX_SHIFT_PRIOR = 3.0
#: the profile is refined once, around δ̂ with a step 2σ_δ, when σ_δ < this share of the step
REFINE_SHARE = 0.25
#: a shift below this share of σ_δ is not applied (the fit on the record as cut stands)
APPLY_SHARE = 0.2


@dataclass(frozen=True)
class Dating:
    """The profiled contact instant: ``shift`` δ̂ (s, applied to the record), its standard
    uncertainty ``se`` (s), the dating's own ``prior_se`` (s), the profile's ``slope`` dlnθ/dδ
    (1/s) and the resulting relative standard uncertainty ``systematic`` of each constant by
    name, and the refits made."""

    shift: float
    se: float
    prior_se: float
    slope: dict
    systematic: dict
    refits: int
    #: the tare's standard error, N, and each constant's relative systematic from it alone
    tare_se: float = 0.0
    tare: dict | None = None

    def to_dict(self) -> dict:
        return {"shift_s": float(self.shift), "shift_se_s": float(self.se),
                "prior_se_s": float(self.prior_se),
                "relative_systematic": {k: float(v) for k, v in self.systematic.items()},
                "tare_se_N": float(self.tare_se),
                "tare_relative_systematic": {k: float(v) for k, v in (self.tare or {}).items()},
                "refits": int(self.refits),
                "note": "the contact instant of the cut approach profiled as a nuisance "
                        "parameter (prior: the dating's SE); each constant's SE includes "
                        "dθ/dδ·σ_δ and the tare's dθ/db·σ_b in quadrature, its interval "
                        "likewise (log space)"}


def shifted_force(force, delta: float, tare: float = 0.0):
    """The force record re-cut at the contact instant + δ (s): times − δ, the approach's
    distance zero v·δ further (distances − v·δ), the samples after the new 0; and its force
    less ``tare`` (N) more."""
    start = force.start
    t = force.time - delta
    keep = t > 0.0
    speed = float(start.approach_speed) if start is not None else 0.0
    distance = None if force.distance is None else (force.distance - speed * delta)[keep]
    if start is not None:
        d0 = None if start.distance is None else start.distance + speed * delta
        start = replace(start, time=start.time + delta, distance=d0,
                        index=start.index + int(np.argmax(keep)) if keep.any() else start.index)
    return replace(force, time=t[keep], force=force.force[keep] - tare, distance=distance,
                   start=start)


def shifted_protocol(protocol, delta: float, speed: float):
    """The protocol of a record re-cut δ (s) later whose first phase is the record's own
    measured plate path (a ``{file: ...}`` step cut at the same contact instant): that path
    re-zeroed there, P'(τ) = P(τ + δ) − v·δ, with P(τ) = v·τ before the first contact (the
    approach at ``speed``, m/s) and the phase δ shorter; the other phases as they are."""
    from rheosim.fe.protocol import PlatePath

    first = protocol.phases[0]
    path = first.plate_path
    times, values = np.asarray(path.times, float), np.asarray(path.displacements, float)

    def travel(tau):
        tau = np.asarray(tau, float)
        return np.where(tau < 0.0, speed * tau, np.interp(tau, times, values))

    later = times - delta
    keep = later > 1e-12
    new_t = np.concatenate([[0.0], later[keep]])
    new_d = travel(new_t + delta) - speed * delta
    new_d[0] = 0.0   # the plate just touches the top at the new contact, by definition
    phase = replace(first, duration=float(first.duration - delta),
                    plate_path=PlatePath.tabulated(new_t, new_d))
    return replace(protocol, phases=(phase, *protocol.phases[1:]))


def tare_se(force) -> float:
    """The standard error of the load cell's tare, N: the median of the approach's samples,
    1.2533 σ/√n (σ the baseline noise, n the approach's samples)."""
    start = force.start
    n = max(int(start.index), 1)
    return float(1.2533 * start.noise / np.sqrt(n))


def with_tare(dating: Dating, refit: Callable[[float], dict], sigma: float) -> Dating:
    """The dating with the tare's uncertainty added to each constant's relative systematic:
    refits of the re-dated record with the force less ±σ_b (``refit(b)``: its constants by
    name), |ln θ(+σ_b) − ln θ(−σ_b)|/2 in quadrature. A constant offset of the force is what
    a long hold's slow layer reads as its modulus: on a push-hold with an approach at 2 %
    noise the tare's 0.35 % of the peak put E1 6 SEs off, with status ok."""
    if not sigma > 0:
        return dating
    tare = {name: abs(v) for name, v in _half_log_ratios(refit(-sigma), refit(sigma)).items()}
    systematic = dict(dating.systematic)
    for name, v in tare.items():
        systematic[name] = float(np.hypot(systematic.get(name, 0.0), v))
    return replace(dating, systematic=systematic, tare_se=float(sigma), tare=tare,
                   refits=dating.refits + 2)


def _half_log_ratios(low: dict, high: dict) -> dict:
    """½ ln(high/low) of each constant positive in both (a central difference in log θ)."""
    return {name: float(np.log(hi / low[name])) / 2.0 for name, hi in high.items()
            if low.get(name) is not None and low[name] > 0 and hi > 0}


def constants(fit) -> dict:
    """A fit's constants by name (its ``parameter_names`` and ``values``)."""
    return dict(zip(fit.parameter_names, np.asarray(fit.values, float), strict=True))


def date_contact(force, refit: Callable[[float, float], object],
                 chi2_of: Callable[[object, float], float]) -> Dating:
    """The profile of the contact instant and the tare's share (module docstring) of a
    record cut at a dated contact: ``refit(δ, b)`` fits the record re-cut δ (s) later with
    the force less b (N); ``chi2_of(fit, δ)`` is that fit's χ² on the fixed samples
    (:func:`fixed_chi2`)."""
    def at(delta: float) -> tuple[float, dict]:
        fit = refit(delta, 0.0)
        return chi2_of(fit, delta), constants(fit)

    dating = profile_contact(at, float(force.start.time_se))
    return with_tare(dating, lambda b: constants(refit(dating.shift, b)), tare_se(force))


def fixed_chi2(g: float, protocol_at: Callable[[float], object], time: np.ndarray,
               values: np.ndarray, kind: np.ndarray, sigma: np.ndarray, speed: float
               ) -> Callable[[object, float], float]:
    """``chi2_of(fit, δ)`` for :func:`date_contact`: the fitted model on the exact 1D model
    (``rheosim.fit.contact_fit.ContactForward``, the plate path of ``protocol_at(δ)``, g in m)
    at the fixed samples' times − δ, against their values (a plate position's zero v·δ
    lower), scaled by ``sigma``."""
    from rheosim.fit.contact_fit import ContactForward
    from rheosim.fit.fe_loop import POSITION
    from rheosim.fit.schedule import plate_segments

    def chi2_of(fit, delta: float) -> float:
        forward = ContactForward(g, tuple(plate_segments(protocol_at(delta), g)),
                                 time - delta, kind)
        y = np.where(kind == POSITION, values - speed * delta, values)
        r = (forward(fit.model) - y) / sigma
        return float(r @ r)

    return chi2_of


def needs_dating(force) -> bool:
    """Whether the record's start was cut at a dated contact instant with an uncertainty."""
    start = getattr(force, "start", None)
    return bool(start is not None and start.cut and start.dating and start.time_se > 0)


#: the fixed samples of the profile keep this many prior SDs from the record's ends and from
#: a force step's ringing window (the largest shift the profile may try, MAX_SHIFT_PRIOR, and
#: a step beyond it)
GUARD_PRIOR = 4.0


def profile_contact(chi2_at: Callable[[float], tuple[float, dict]], prior_se: float
                    ) -> Dating:
    """The profile of the module docstring. ``chi2_at(δ)``: the χ² of the refit at δ on the
    fixed samples, and its constants by name."""
    refits = 0
    center, h = 0.0, float(prior_se)
    best = None
    for _round in range(2):
        deltas = (center - h, center, center + h)
        points = [chi2_at(d) for d in deltas]
        refits += 3
        T = [c + (d / prior_se) ** 2 for (c, _), d in zip(points, deltas, strict=True)]
        curv = (T[2] - 2.0 * T[1] + T[0]) / h**2
        grad = (T[2] - T[0]) / (2.0 * h)
        lim = MAX_SHIFT_PRIOR * prior_se
        if curv > 0 and np.isfinite(curv):
            shift = float(np.clip(center - grad / curv, -lim, lim))
            se = float(np.sqrt(2.0 / curv))
        else:  # no curvature: the prior alone
            shift, se = center, float(prior_se)
        slope = {name: v / h for name, v in _half_log_ratios(points[0][1], points[2][1]).items()}
        best = (shift, se, slope)
        if not se < REFINE_SHARE * h:
            break
        center, h = shift, 2.0 * se
    shift, se, slope = best
    if abs(shift) < APPLY_SHARE * se:
        shift = 0.0
    systematic = {name: abs(s) * se for name, s in slope.items()}
    return Dating(shift, se, float(prior_se), slope, systematic, refits)


def widened_estimates(estimates: dict, systematic: dict, q: float) -> dict:
    """Each Estimate (name → rheosim.fit.estimate.Estimate) with the relative systematic of
    its name: SE in quadrature, the interval widened in log space."""
    from rheosim.fit.estimate import Estimate
    from rheosim.fit.stats import widened

    out = {}
    for name, e in estimates.items():
        rel = float(systematic.get(name, 0.0))
        if rel <= 0 or not (e.value > 0):
            out[name] = e
            continue
        se = None if e.standard_error is None else float(np.hypot(e.standard_error,
                                                                  rel * e.value))
        ci = e.ci95
        if ci is not None:
            lo, hi = widened(np.array([e.value]), np.array([ci[0]]), np.array([ci[1]]), q, rel)
            ci = (float(lo[0]), float(hi[0]))
        out[name] = Estimate(e.value, se, ci, e.unit)
    return out
