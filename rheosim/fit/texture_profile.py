"""Texture profile analysis (TPA) of a two-cycle compression curve. Pure: arrays in, numbers out.

Definitions (Friedman, Whitney & Szczesniak 1963, J. Food Sci. 28:390; Bourne 1978, Food
Technol. 32(7):62; Bourne, Food Texture and Viscosity, 2nd ed., 2002, ch. 4), with the cycles
found from the plate displacement d (m, positive down) — never from fixed times:

* strokes: turning points of d with hysteresis ``tolerance`` (m): downstroke 1, upstroke 1,
  downstroke 2, upstroke 2 (holds and waits in between allowed). Anything else (one cycle,
  three, starting upwards) raises :class:`TextureProfileError` (a DataError and a ValueError).
* areas are works W = ∫ F |dd| in J over force-displacement segments (exact for a piecewise-
  linear curve, including segments where F changes sign). For a constant crosshead speed v they
  equal v times the classical force-time areas, so every area RATIO is the classical one.
* hardness (N): peak force of the first compression (downstroke 1 and any hold at its bottom).
* cohesiveness (-): positive-force area of compression 2 / that of compression 1, each counting
  its downstroke AND its upstroke (Bourne 2002: A2/A1).
* springiness (-): DISTANCE travelled by the plate during compression 2 from first contact to the
  peak force, divided by that of compression 1 (at constant speed equal to the time ratio, the
  Stable Micro Systems convention). First contact: where the force first rises above
  ``trigger`` (N) in the downstroke, linearly interpolated; default 2 % of the hardness.
* resilience (-): positive-force area of upstroke 1 / that of downstroke 1.
* adhesiveness (J): work of the negative force after compression 1's downstroke (upstroke 1 and
  the wait before downstroke 2; of a measured curve only the force below 3 noise SDs), REPORTED
  AS A POSITIVE NUMBER (its magnitude; Bourne draws it as
  a negative area).
* gumminess (N) = hardness × cohesiveness; chewiness (N) = gumminess × springiness (springiness
  being a ratio here, chewiness has the unit of force, as in most texture-analyser software).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rheosim.errors import DataError
from rheosim.fit.stats import noise_level

#: Default hysteresis of the stroke detection: this fraction of the displacement range, or
#: NOISE_FACTOR × the displacement's noise SD (a measured distance), whichever is larger.
TOLERANCE_FRACTION = 1e-3
NOISE_FACTOR = 6.0
#: ... at most this fraction of the range (a curve sampled only at its kinks has second
#: differences that are all signal).
NOISE_CAP = 0.05
#: Adhesion is force below this many force-noise SDs (``force_noise``).
ADHESION_NOISE = 3.0
#: Default contact trigger, as a fraction of the hardness.
TRIGGER_FRACTION = 0.02


class TextureProfileError(DataError, ValueError):
    """A compression curve that is not a two-cycle TPA test (or bad arrays)."""


@dataclass(frozen=True)
class TextureProfile:
    """TPA figures (see the module doc for definitions and units) and the stroke boundaries
    (sample indices: start, bottom 1, top 1, bottom 2, end)."""

    hardness: float
    cohesiveness: float
    springiness: float
    resilience: float
    adhesiveness: float
    gumminess: float
    chewiness: float
    area_down1: float
    area_up1: float
    area_down2: float
    area_up2: float
    contact_distance1: float
    contact_distance2: float
    strokes: tuple[int, ...]

    def to_dict(self) -> dict:
        out = asdict(self)
        out["strokes"] = list(self.strokes)
        out["units"] = {"hardness": "N", "gumminess": "N", "chewiness": "N", "adhesiveness": "J",
                        "area_*": "J", "contact_distance*": "m", "springiness": "distance ratio"}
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


def turning_points(displacement, tolerance: float) -> list[int]:
    """Indices of the displacement's turning points (hysteresis ``tolerance`` in m): each is the
    LAST sample of its extreme (so a hold at a bottom or top belongs to the stroke before)."""
    d = np.asarray(displacement, dtype=float)
    points, direction, ext = [], 0, 0  # direction +1: moving down (d increasing), −1: up
    for k in range(1, d.size):
        if direction == 0:
            if d[k] < d[0] - tolerance:
                raise TextureProfileError("the plate first moves up: a TPA curve starts with a "
                                          "downstroke (displacement positive down)")
            if d[k] > d[0] + tolerance:
                direction, ext = 1, k
        elif direction * (d[k] - d[ext]) >= 0.0:   # on (or level with) the current extreme
            ext = k
        elif abs(d[k] - d[ext]) > tolerance:       # reversed beyond the hysteresis
            points.append(ext)
            direction, ext = -direction, k
    return points + ([ext] if direction != 0 else [])


def _areas(d: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-segment positive- and negative-force works ∫ F⁺|dd|, ∫ F⁻|dd| (J, both >= 0),
    exact for F linear in d on each segment."""
    h = np.abs(np.diff(d))
    a, b = f[:-1], f[1:]
    pos = np.where((a >= 0) & (b >= 0), 0.5 * (a + b), 0.0)
    neg = np.where((a <= 0) & (b <= 0), -0.5 * (a + b), 0.0)
    cross = a * b < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        span = np.abs(a) + np.abs(b)
        p = np.maximum(a, b)
        pos = np.where(cross, 0.5 * p**2 / span, pos)
        neg = np.where(cross, 0.5 * np.minimum(a, b) ** 2 / span, neg)
    return pos * h, neg * h


def _contact_distance(d, f, lo: int, peak: int, trigger: float) -> float:
    """Distance (m) from the first rise of F above ``trigger`` in samples lo..peak (linearly
    interpolated) to the peak; 0 if the force never rises above it."""
    above = np.flatnonzero(f[lo : peak + 1] > trigger)
    if above.size == 0:
        return 0.0
    k = lo + int(above[0])
    if k == lo:
        d_c = d[k]
    else:
        w = (trigger - f[k - 1]) / (f[k] - f[k - 1])
        d_c = d[k - 1] + w * (d[k] - d[k - 1])
    return float(d[peak] - d_c)


def _adhesion(d: np.ndarray, f: np.ndarray, neg: np.ndarray, force_noise: float) -> np.ndarray:
    """Per-segment negative-force work counted as adhesion: all of it for a noise-free curve;
    for a measured one, the force where it lies below −ADHESION_NOISE × the noise SD."""
    if force_noise <= 0.0:
        return neg
    return _areas(d, np.where(f < -ADHESION_NOISE * force_noise, f, 0.0))[1]


def texture_profile(time, displacement, force, trigger: float | None = None,
                    tolerance: float | None = None, force_noise: float = 0.0) -> TextureProfile:
    """TPA figures of a two-cycle compression curve (definitions in the module doc).

    Parameters
    ----------
    time : (N,) s, strictly increasing. displacement : (N,) plate displacement in m, positive
        down. force : (N,) plate force in N, positive in compression (negative = adhesion).
    trigger : contact force in N for springiness (default ``TRIGGER_FRACTION`` × hardness).
    force_noise : the force's noise SD in N (a measured curve): adhesiveness then counts the
        force only where it lies below −``ADHESION_NOISE`` × it, so that sensor noise about zero
        after the body has let go of the plate is not taken for adhesion (0: every negative
        force counts).
    tolerance : hysteresis of the stroke detection in m (default ``TOLERANCE_FRACTION`` × the
        displacement range or ``NOISE_FACTOR`` × its robust noise SD, the larger: a measured
        distance's noise must not make strokes).

    Returns
    -------
    TextureProfile. TextureProfileError if the curve is not exactly two compression cycles.
    """
    t, d, f = _check(time, displacement, force)
    span = float(np.ptp(d))
    if span <= 0.0:
        raise TextureProfileError("the plate never moves: not a TPA curve")
    if tolerance is None:
        noise = min(NOISE_FACTOR * noise_level(d, order=2), NOISE_CAP * span)
        tol = max(TOLERANCE_FRACTION * span, noise)
    else:
        tol = float(tolerance)
    tp = turning_points(d, tol)
    # down to tp[0], up to tp[1], down to tp[2], up to tp[3]
    if len(tp) != 4:
        raise TextureProfileError(f"a TPA curve has exactly two compression cycles (down, up, "
                                  f"down, up), found {len(tp)} strokes in the displacement")
    b1, t1, b2, end = tp
    pos, neg = _areas(d, f)
    down1, up1 = pos[:b1].sum(), pos[b1:t1].sum()
    # the second downstroke starts at the last sample of top 1 (t1); waits add no work
    down2, up2 = pos[t1:b2].sum(), pos[b2:end].sum()
    hardness = float(np.max(f[: b1 + 1]))
    if hardness <= 0.0:
        raise TextureProfileError("the first compression has no positive force")
    trig = TRIGGER_FRACTION * hardness if trigger is None else float(trigger)
    peak1 = int(np.argmax(f[: b1 + 1]))
    peak2 = t1 + int(np.argmax(f[t1 : b2 + 1]))
    dist1 = _contact_distance(d, f, 0, peak1, trig)
    dist2 = _contact_distance(d, f, t1, peak2, trig)
    cohesiveness = float((down2 + up2) / (down1 + up1))
    springiness = dist2 / dist1 if dist1 > 0 else float("nan")
    gumminess = hardness * cohesiveness
    return TextureProfile(
        hardness=hardness, cohesiveness=cohesiveness, springiness=float(springiness),
        resilience=float(up1 / down1),
        adhesiveness=float(_adhesion(d, f, neg, force_noise)[b1:t1].sum()),
        gumminess=float(gumminess), chewiness=float(gumminess * springiness),
        area_down1=float(down1), area_up1=float(up1), area_down2=float(down2),
        area_up2=float(up2), contact_distance1=dist1, contact_distance2=dist2,
        strokes=(0, b1, t1, b2, end))
