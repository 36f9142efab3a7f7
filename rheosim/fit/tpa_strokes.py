"""The building blocks of a texture profile: strokes from a noisy plate displacement, force-time
areas as linear functionals of the sampled force, crossings. Pure: arrays in, arrays out.

Stroke detection (the plate displacement d, m, positive down): d is first smoothed by a running
median of ``MEDIAN_WINDOW`` samples (a spike of up to two samples is removed, a ramp is kept),
then its turning points are found with a hysteresis: a reversal counts only once d has moved
back by more than the tolerance (``NOISE_FACTOR`` × the distance noise SD, at least
``TOLERANCE_FRACTION`` of the range, at most ``NOISE_CAP`` of it). Strokes shorter than
``MIN_STROKE_SAMPLES`` samples are merged into their neighbours (records of at least
``DENSE_SAMPLES`` samples; a path sampled only at its kinks is taken as it is). The distance
noise is measured where the distance is noisy: a robust SD of the second differences that lie
in runs of non-zero ones (noise everywhere, or only in a wait where the crosshead rests), not
the isolated ones at the kinks of a noise-free path.

Areas: ``window_weights(t, a, b)`` gives w with w·F = ∫ₐᵇ F dt for F linear between samples
(the trapezoid rule, exact for a piecewise-linear curve, with partial end segments). An area's
SD under white force noise σ_F is then σ_F ‖w‖ (≈ σ_F √(Σ Δt_k²) for uniform sampling), and any
ratio of areas has the first-order SD σ_F ‖∇‖ with its gradient built from the weights.
"""

from __future__ import annotations

import numpy as np

from rheosim.errors import DataError

#: Hysteresis of the stroke detection: NOISE_FACTOR × the distance noise SD, at least
#: TOLERANCE_FRACTION and at most NOISE_CAP of the displacement range.
TOLERANCE_FRACTION = 1e-3
NOISE_FACTOR = 6.0
NOISE_CAP = 0.05
#: The distance noise is measured from at least this many second differences (fewer: none).
MIN_NOISY = 8
#: Records of fewer samples (a path sampled at its kinks) are neither smoothed nor merged.
DENSE_SAMPLES = 200
#: Running-median width (samples) before the turning points are looked for.
MEDIAN_WINDOW = 5
#: A stroke of fewer samples is merged into its neighbours (a glitch, not a plate move).
MIN_STROKE_SAMPLES = 4


class TextureProfileError(DataError, ValueError):
    """A compression curve that is not a two-cycle TPA test (or bad arrays)."""


def distance_noise(displacement) -> float:
    """Robust SD (m) of a displacement's noise: 1.4826 MAD / √6 of its second differences that
    lie in runs of at least three non-zero ones (noise), not the isolated ones at the kinks of a
    noise-free piecewise-linear path (0 for such a path)."""
    d = np.asarray(displacement, dtype=float)
    d2 = np.diff(d, n=2)
    span = float(np.ptp(d)) if d.size else 0.0
    nz = np.abs(d2) > 1e-9 * max(span, 1e-300)
    if d2.size < 3:
        return 0.0
    run = nz[:-2] & nz[1:-1] & nz[2:]
    keep = np.zeros_like(nz)
    for shift in range(3):
        keep[shift : shift + run.size] |= run
    if keep.sum() < MIN_NOISY:
        return 0.0
    x = d2[keep]
    return float(1.4826 * np.median(np.abs(x - np.median(x))) / np.sqrt(6.0))


def running_median(x: np.ndarray, window: int = MEDIAN_WINDOW) -> np.ndarray:
    """Centred running median (odd ``window``; the ends use the samples there are)."""
    x = np.asarray(x, dtype=float)
    h = window // 2
    if x.size <= window or h == 0:
        return x.copy()
    pad = np.concatenate([np.full(h, x[0]), x, np.full(h, x[-1])])
    view = np.lib.stride_tricks.sliding_window_view(pad, window)
    return np.median(view, axis=1)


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


def merge_short(points: list[int], min_samples: int = MIN_STROKE_SAMPLES) -> list[int]:
    """Drop the turning points that bound a stroke of fewer than ``min_samples`` samples (the
    two ends of an inner stroke, so that directions keep alternating; the last point of a short
    final stroke)."""
    pts = list(points)
    while True:
        starts = [0, *pts[:-1]]
        short = [i for i, (a, b) in enumerate(zip(starts, pts, strict=True)) if b - a < min_samples]
        if not short:
            return pts
        i = short[0]
        if i == len(pts) - 1:
            del pts[i]
        elif i == 0:
            del pts[0:2]
        else:
            del pts[i - 1 : i + 1]


def find_strokes(displacement, tolerance: float | None = None,
                 noise: float | None = None) -> tuple[list[int], float]:
    """Turning points of a (noisy) plate displacement and the hysteresis used (m).

    ``noise``: the distance noise SD in m (default :func:`distance_noise`); ``tolerance``
    overrides the hysteresis.
    """
    d = np.asarray(displacement, dtype=float)
    span = float(np.ptp(d))
    if tolerance is None:
        sd = distance_noise(d) if noise is None else float(noise)
        tolerance = max(TOLERANCE_FRACTION * span, min(NOISE_FACTOR * sd, NOISE_CAP * span))
    if d.size < DENSE_SAMPLES:
        return turning_points(d, tolerance), float(tolerance)
    return merge_short(turning_points(running_median(d), tolerance)), float(tolerance)


def window_weights(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Weights w (s, shape (N,)) with w·F = ∫ₐᵇ F dt for F linear between the samples t."""
    t = np.asarray(t, dtype=float)
    w = np.zeros(t.size)
    if b <= a:
        return w
    h = np.diff(t)
    lo = (np.clip(a, t[:-1], t[1:]) - t[:-1]) / h
    hi = (np.clip(b, t[:-1], t[1:]) - t[:-1]) / h
    second = 0.5 * (hi**2 - lo**2)
    w[:-1] += h * ((hi - lo) - second)
    w[1:] += h * second
    return w


def crossing(t: np.ndarray, f: np.ndarray, level: float, lo: int, hi: int,
             rising: bool) -> float | None:
    """The first time in samples lo..hi where f crosses ``level`` upwards (``rising``: from
    ≤ level to > level) or downwards (from > level to ≤ level), linearly interpolated; a
    sample already beyond it at lo gives t[lo]; None if it never does."""
    seg = f[lo : hi + 1]
    hit = np.flatnonzero(seg > level if rising else seg <= level)
    if hit.size == 0:
        return None
    k = lo + int(hit[0])
    if k == lo:
        return float(t[k])
    w = (level - f[k - 1]) / (f[k] - f[k - 1])
    return float(t[k - 1] + w * (t[k] - t[k - 1]))


def interp_at(t: np.ndarray, y: np.ndarray, when: float) -> float:
    """y linearly interpolated at time ``when`` (s)."""
    return float(np.interp(when, t, y))
