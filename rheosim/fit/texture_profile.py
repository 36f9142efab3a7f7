"""Texture profile analysis (TPA) of a two-cycle compression curve, as Bourne and instrument
software define it. Pure: arrays in, numbers out.

Sources: Friedman, Whitney & Szczesniak 1963, J. Food Sci. 28:390 [FWS63]; Bourne 1978, Food
Technol. 32(7):62-66, 72 [B78]; Bourne, Food Texture and Viscosity, 2nd ed., 2002, ch. 4
[B02]; Stable Micro Systems, Exponent "TPA" macro and its help page "TPA: texture profile
analysis" [SMS]. All areas are FORCE-TIME areas ∫F dt (N·s), as in [B78] and [SMS]: a hold at
the bottom of a bite counts (a work ∫F dd would not).

The bites are found from the plate displacement d (m, positive down), never from fixed times
(:func:`rheosim.fit.tpa_strokes.find_strokes`: smoothing and a hysteresis from the distance
noise). Bite k runs from its CONTACT (the force first rising above ``trigger_force`` in its
downstroke, interpolated) to the END OF ITS UPSTROKE, holds at the bottom included; its positive
area ends where the force falls to zero after the peak (its RELEASE, interpolated; the end of
the upstroke if it never does).

* hardness H (N): the peak force of bite 1 [B78; SMS "Hardness"].
* fracturability (N): the first significant peak before H in bite 1 — a local maximum followed
  by a drop of more than ``FRACTURE_NOISE`` force-noise SDs plus ``FRACTURE_FRACTION`` × H
  before the force rises again [B78; SMS "Fracturability"]; None when there is none.
* cohesiveness (-): A₂/A₁, Aₖ = ∫ F dt of bite k from its contact to its release [B78 "Area
  2/Area 1"; SMS "Cohesiveness"].
* adhesiveness (N·s): the negative force-time area after bite 1's positive area, from its
  release to the end of its upstroke and the wait after it (up to bite 2's downstroke),
  reported as a POSITIVE number (its magnitude) [B78 "A3"; SMS "Adhesiveness"]; also in g·s
  when ``force_unit`` is "g" (the export was in grams-force).
* resilience (-): ∫ F dt of bite 1 from its peak to its release (a hold after the peak
  included) / ∫ F dt from its contact to its peak [SMS "Resilience"].
* springiness (-): a DISTANCE ratio: the plate travel from bite 2's contact to its peak over that
  of bite 1 [B78 "distance 2/distance 1"; SMS: "Springiness" as distance (or, at constant
  speed, time) of the second compression over the first].
* gumminess (N) = H × cohesiveness [B78]; chewiness (N) = gumminess × springiness [B78; SMS
  with springiness as a ratio].

Contact trigger: ``trigger_force`` in N (as the instrument's trigger); default
``TRIGGER_NOISE`` × the force-noise SD σ_F (at least ``TRIGGER_FLOOR`` × the largest force, for
a noise-free curve).

Uncertainties (first order, white noise of SD σ_F on each force sample and σ_d on each distance
sample): an area A = w·F (trapezoid weights w, :func:`~rheosim.fit.tpa_strokes.window_weights`)
has SD σ_F ‖w‖ ≈ σ_F √(Σ Δt_k²); a ratio or product of areas and samples has SD σ_F ‖∇‖ with
its gradient in the force samples (areas that share samples correlated correctly); springiness's
distances each carry √2 σ_d and the contact's force trigger σ_F / (dF/dd); chewiness adds
gumminess's and springiness's in quadrature. The crossings (contact, release) and the peak
sample are taken as fixed: exact when the force changes by more than a few σ_F per sample
there. A figure smaller than ``ZERO_SDS`` of its SD is reported as 0 within noise (its SD kept;
listed in ``within_noise``); of a noise-free curve, adhesiveness below ``ROUNDING`` × A₁.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rheosim.fit.estimate import Estimate, to_block
from rheosim.fit.tpa_strokes import (
    TextureProfileError,
    crossing,
    distance_noise,
    find_strokes,
    interp_at,
    window_weights,
)

__all__ = ["TextureProfile", "TextureProfileError", "texture_profile", "fracture_peak"]

#: Default contact trigger: this many force-noise SDs (at least TRIGGER_FLOOR × the peak).
TRIGGER_NOISE = 5.0
TRIGGER_FLOOR = 1e-6
#: A fracture: a drop of more than FRACTURE_NOISE σ_F + FRACTURE_FRACTION × hardness.
FRACTURE_NOISE = 3.0
FRACTURE_FRACTION = 0.01
#: A figure below this many SDs is 0 within noise.
ZERO_SDS = 2.0
#: ... or, for a noise-free curve, below this fraction of A₁ (solver rounding).
ROUNDING = 1e-6
#: grams-force per newton (a force_unit of "g")
GRAMS_PER_NEWTON = 1.0 / 9.80665e-3

UNITS = {"hardness": "N", "fracturability": "N", "cohesiveness": "-", "springiness": "-",
         "resilience": "-", "adhesiveness": "N·s", "gumminess": "N", "chewiness": "N",
         "area1": "N·s", "area2": "N·s", "contact_distance1": "m", "contact_distance2": "m"}
FIGURES = ("hardness", "fracturability", "cohesiveness", "springiness", "resilience",
           "adhesiveness", "gumminess", "chewiness")


@dataclass(frozen=True)
class TextureProfile:
    """TPA figures (definitions and units in the module doc), their standard errors
    (``se[name]``, same unit), the bites' areas and travels, and the stroke boundaries (sample
    indices: start, bottom 1, top 1, bottom 2, end).

    ``fracturability`` and its time are None when bite 1 has no fracture peak.
    ``within_noise``: the figures set to 0 because they were below ``ZERO_SDS`` SDs.
    """

    hardness: float
    fracturability: float | None
    cohesiveness: float
    springiness: float
    resilience: float
    adhesiveness: float
    gumminess: float
    chewiness: float
    area1: float
    area2: float
    contact_distance1: float
    contact_distance2: float
    strokes: tuple[int, ...]
    se: dict[str, float] = field(default_factory=dict)
    within_noise: tuple[str, ...] = ()
    trigger_force: float = 0.0
    force_noise: float = 0.0
    distance_noise: float = 0.0
    fracture_time: float | None = None
    force_unit: str = "N"

    @property
    def adhesiveness_g_s(self) -> float:
        """Adhesiveness in g·s (grams-force × s)."""
        return self.adhesiveness * GRAMS_PER_NEWTON

    @property
    def estimates(self) -> dict[str, Estimate]:
        """The figures of ``FIGURES`` as estimates (their unit; SE from ``se`` where given);
        fracturability only where bite 1 has a fracture peak."""
        return {name: Estimate(float(getattr(self, name)),
                               None if self.se.get(name) is None else float(self.se[name]),
                               None, UNITS[name])
                for name in FIGURES if getattr(self, name) is not None}

    def to_dict(self) -> dict:
        """Plain values, SEs and units (YAML/JSON-ready); ``estimates``: the figures as
        :meth:`~rheosim.fit.estimate.Estimate.to_dict` mappings."""
        out = {name: getattr(self, name) for name in (*UNITS, "trigger_force", "force_noise",
                                                      "distance_noise", "fracture_time")}
        out["strokes"] = list(self.strokes)
        out["se"] = dict(self.se)
        out["within_noise"] = list(self.within_noise)
        out["units"] = dict(UNITS)
        if self.force_unit == "g":
            out["adhesiveness_g_s"] = self.adhesiveness_g_s
        out["estimates"] = to_block(self.estimates)
        return out


def _check(time, displacement, force):
    t, d, f = (np.asarray(a, dtype=float) for a in (time, displacement, force))
    if t.ndim != 1 or d.shape != t.shape or f.shape != t.shape or t.size < 5:
        raise TextureProfileError("time, displacement and force must be 1-D arrays of equal "
                                  f"length >= 5, got shapes {t.shape}, {d.shape}, {f.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
        raise TextureProfileError("time, displacement and force must be finite")
    if np.any(np.diff(t) <= 0.0):
        raise TextureProfileError("time must be strictly increasing")
    return t, d, f


def fracture_peak(f: np.ndarray, lo: int, peak: int, drop: float) -> int | None:
    """Index of the first local maximum in samples lo..peak after which the force drops by
    more than ``drop`` (N) before it rises above that maximum again; None if there is none."""
    top, k_top = -np.inf, None
    for k in range(lo, peak + 1):
        if f[k] > top:
            top, k_top = f[k], k
        elif top - f[k] > drop and k_top is not None and k_top < peak:
            return k_top
    return None


@dataclass(frozen=True)
class _Bite:
    """One bite's contact, peak and release (times s, peak index) and its area weights."""

    contact: float
    peak: int
    release: float
    rising: np.ndarray   # weights contact → peak
    falling: np.ndarray  # weights peak → release


def _bite(t, f, lo: int, hi: int, trigger: float) -> _Bite:
    """The bite in samples lo..hi (its downstroke starts at lo, its upstroke ends at hi)."""
    contact = crossing(t, f, trigger, lo, hi, rising=True)
    if contact is None:
        raise TextureProfileError(f"the force never rises above the trigger {trigger:.4g} N in "
                                  f"the bite from t = {t[lo]:.4g} s to {t[hi]:.4g} s")
    k0 = int(np.searchsorted(t, contact))
    peak = k0 + int(np.argmax(f[k0 : hi + 1]))
    release = crossing(t, f, 0.0, peak, hi, rising=False)
    release = float(t[hi]) if release is None else release
    return _Bite(contact, peak, release, window_weights(t, contact, float(t[peak])),
                 window_weights(t, float(t[peak]), release))


def _ratio(num: np.ndarray, den: np.ndarray, f: np.ndarray) -> tuple[float, np.ndarray]:
    """(N/D, its gradient in the force samples) for areas N = num·f, D = den·f."""
    n, d = float(num @ f), float(den @ f)
    r = n / d
    return r, (num - r * den) / d


def _travel_sd(t, d, f, contact: float, sigma_f: float, sigma_d: float) -> float:
    """SD of a contact-to-peak travel: √2 σ_d and the trigger's σ_F / (dF/dd) at the contact
    (the slope of the segment the contact lies on)."""
    if sigma_f == 0.0:
        return float(np.sqrt(2.0) * sigma_d)
    k = int(np.clip(np.searchsorted(t, contact, side="right") - 1, 0, t.size - 2))
    dd = d[k + 1] - d[k]
    slope = abs((f[k + 1] - f[k]) / dd) if dd != 0 else np.inf
    return float(np.sqrt(2 * sigma_d**2 + (sigma_f / slope) ** 2)) if slope > 0 else np.inf


def texture_profile(time, displacement, force, trigger_force: float | None = None,
                    tolerance: float | None = None, force_noise: float = 0.0,
                    distance_noise_sd: float | None = None,
                    force_unit: str = "N") -> TextureProfile:
    """TPA figures of a two-cycle compression curve (definitions, sources and the propagation
    of the noise in the module doc).

    Parameters
    ----------
    time : (N,) s, strictly increasing. displacement : (N,) plate displacement in m, positive
        down. force : (N,) plate force in N, positive in compression (negative = adhesion).
    trigger_force : contact trigger in N (default ``TRIGGER_NOISE`` × ``force_noise``).
    tolerance : hysteresis of the stroke detection in m (default from the distance noise,
        :func:`rheosim.fit.tpa_strokes.find_strokes`).
    force_noise : the force's noise SD σ_F in N (0: a noise-free curve, no SEs).
    distance_noise_sd : the distance's noise SD σ_d in m (default: estimated from the curve).
    force_unit : the unit of the export ("N" or "g"): "g" adds adhesiveness in g·s.

    Returns
    -------
    TextureProfile. TextureProfileError if the curve is not exactly two compression cycles.
    """
    t, d, f = _check(time, displacement, force)
    if np.ptp(d) <= 0.0:
        raise TextureProfileError("the plate never moves: not a TPA curve")
    sigma_d = distance_noise(d) if distance_noise_sd is None else float(distance_noise_sd)
    tp, _ = find_strokes(d, tolerance, sigma_d)
    if len(tp) != 4:  # down to tp[0], up to tp[1], down to tp[2], up to tp[3]
        raise TextureProfileError(f"a TPA curve has exactly two compression cycles (down, up, "
                                  f"down, up), found {len(tp)} strokes in the displacement")
    b1, t1, b2, end = tp
    sigma_f = float(force_noise)
    if np.max(f[: t1 + 1]) <= 0.0:
        raise TextureProfileError("the first compression has no positive force")
    trigger = (max(TRIGGER_NOISE * sigma_f, TRIGGER_FLOOR * float(np.max(f)))
               if trigger_force is None else float(trigger_force))
    one, two = _bite(t, f, 0, t1, trigger), _bite(t, f, t1, end, trigger)
    return _figures(t, d, f, (one, two), (sigma_f, sigma_d, trigger, force_unit),
                    (0, b1, t1, b2, end))


def _figures(t, d, f, bites: tuple[_Bite, _Bite], noise: tuple, strokes) -> TextureProfile:
    """Every figure with its SE from the two bites (noise: σ_F, σ_d, trigger, force unit)."""
    one, two = bites
    sigma_f, sigma_d, trigger, unit = noise
    a1, a2 = one.rising + one.falling, two.rising + two.falling
    hard_w = np.zeros(f.size)
    hard_w[one.peak] = 1.0
    hardness = float(f[one.peak])
    coh, g_coh = _ratio(a2, a1, f)
    res, g_res = _ratio(one.falling, one.rising, f)
    adh_w = -window_weights(t, one.release, max(float(t[strokes[2]]), one.release))
    adhesive = float(adh_w @ f)
    gum = hardness * coh
    g_gum = coh * hard_w + hardness * g_coh
    dist = [interp_at(t, d, float(t[b.peak])) - interp_at(t, d, b.contact) for b in bites]
    spring = dist[1] / dist[0] if dist[0] > 0 else float("nan")
    sd_dist = [_travel_sd(t, d, f, b.contact, sigma_f, sigma_d) for b in bites]
    se_spring = (abs(spring) * float(np.hypot(sd_dist[0] / dist[0], sd_dist[1] / dist[1]))
                 if dist[0] > 0 and dist[1] != 0 else float("nan"))
    se = {"hardness": sigma_f, "cohesiveness": sigma_f * float(np.linalg.norm(g_coh)),
          "resilience": sigma_f * float(np.linalg.norm(g_res)),
          "adhesiveness": sigma_f * float(np.linalg.norm(adh_w)),
          "gumminess": sigma_f * float(np.linalg.norm(g_gum)), "springiness": se_spring,
          "area1": sigma_f * float(np.linalg.norm(a1)),
          "area2": sigma_f * float(np.linalg.norm(a2)),
          "contact_distance1": sd_dist[0], "contact_distance2": sd_dist[1]}
    se["chewiness"] = float(np.hypot(spring * se["gumminess"], gum * se_spring))
    k0 = int(np.searchsorted(t, one.contact))
    k_frac = fracture_peak(f, k0, one.peak,
                          FRACTURE_NOISE * sigma_f + FRACTURE_FRACTION * hardness)
    if k_frac is not None:
        se["fracturability"] = sigma_f
    values = {"adhesiveness": adhesive}
    floor = {k: ZERO_SDS * se[k] if sigma_f > 0 else ROUNDING * float(a1 @ f) for k in values}
    zero = tuple(k for k, v in values.items() if abs(v) < floor[k])
    return TextureProfile(
        hardness=hardness, fracturability=None if k_frac is None else float(f[k_frac]),
        cohesiveness=coh, springiness=float(spring), resilience=res,
        adhesiveness=0.0 if "adhesiveness" in zero else adhesive, gumminess=float(gum),
        chewiness=float(gum * spring), area1=float(a1 @ f), area2=float(a2 @ f),
        contact_distance1=float(dist[0]), contact_distance2=float(dist[1]),
        strokes=tuple(int(k) for k in strokes), se=se, within_noise=zero,
        trigger_force=float(trigger), force_noise=sigma_f, distance_noise=sigma_d,
        fracture_time=None if k_frac is None else float(t[k_frac]), force_unit=unit)
