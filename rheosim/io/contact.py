"""The test as the instrument starts it: sign, contact, tare and zero of a measured record.

A texture analyser starts its probe above the sample: the record begins with an *approach* (the
plate travels, the load cell reads its offset and noise), then the probe touches and the force
rises. rheosim's model starts at first touch (t = 0, plate at 0, force 0). This module turns a
record into that start, once, at the edge:

1. **Sign.** Compression recorded as negative force (the dominant excursion from the first
   sample is negative) is flipped; so is a distance that goes negative as the plate goes down
   (negative at the force peak). Both are noted.
2. **Noise and quantisation.** The baseline noise of the first samples is the larger of their
   robust second-difference SD (``rheosim.fit.stats.noise_level``) and the robust SD of their
   scatter about a line (:func:`baseline_noise`: mains hum at a quarter of the sampling rate
   has half its second differences zero, and their MAD took an Exponent record's 1.1 mN hum
   for 0.14 mN), at least the channel's quantisation step (:func:`quantisation_step`): a
   quantised channel is never noise-free.
3. **Trigger.** The trigger force is ``experiment.trigger_force`` (N) or
   ``TRIGGER_NOISE`` (5) × that noise, at least ``TRIGGER_STEPS`` (3) quantisation steps, above
   the level of the first samples.
4. **Contact instant** (:func:`contact_instant`), between samples: the baseline before it and
   the rise after the trigger's crossing, up to ``RISE_FIT`` (4) × the trigger (at least 5
   samples, at most half the peak), are fitted by a hinge: flat, then a quadratic from the
   contact instant (first touch of a flat plate, where the force starts rising linearly).
   An abrupt rise (fewer than 3 samples below half the peak: a creep's force step) puts
   contact halfway between the last sample under the trigger and the first over it, uniform in
   between. Both give a standard uncertainty ``time_se``. The last sample at baseline level before
   the crossing, used before, lay 1-2 samples early under noise: 20-40 µm of travel at 1 mm/s.
   With the distance zeroed there, a creep fit on such a record came out with E1 629 SEs off,
   exit 0.
5. **Cut, tare, zero.** The samples up to the contact instant are the approach: cut off. The
   load cell is tared by the median of the approach. Time is zeroed at the contact instant, so
   the first sample kept is a fraction of a sample after 0. The distance is zeroed at the
   approach's travel there: a line through the last ``APPROACH_SAMPLES`` samples before contact,
   not one noisy sample (a 5 % distance noise put one sample's zero 0.42 mm off). The fits
   carry ``time_se`` into their standard errors
   (``rheosim.commands.contact_uncertainty``).

``experiment.contact`` chooses: ``auto`` (default) cuts only where the record has a flat
pre-contact baseline of at least ``MIN_BASELINE`` samples whose slope is well below the rise's
after it (a noisy slow rise from t = 0 is no approach), so a record that starts in contact
(rheosim's own format: t = 0 at first touch, force ~0) is used exactly as written;
``trigger`` always cuts at the trigger (no tare when there is no baseline); ``at-start``:
never (sign only).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

TRIGGER_NOISE = 5.0  # trigger = this × baseline noise (the largest of ~10³ Gaussian deviates)
TRIGGER_STEPS = 3.0  # ... and at least this many quantisation steps
MIN_BASELINE = 10  # samples of flat approach before the auto mode cuts
RISE_TRIGGERS = 2.0  # the rise after contact, up to this × the trigger, gives its slope
RISE_FIT = 4.0  # the rise up to this × the trigger is the line that dates the contact
RISE_MAX = 30  # ... at most this many samples of it
RISE_MIN = 5  # ... at least this many (a rise steep against the noise)
RISE_PEAK = 0.5  # ... and never past this share of the record's peak force
HINGE_BASELINE = 20  # baseline samples before the rise in the contact's hinge fit
HINGE_GRID = 400  # candidate contact instants of the hinge fit
APPROACH_SAMPLES = 50  # the approach's last samples whose line zeroes the distance
_LEVEL_SAMPLES = 10  # the first samples that give the pre-contact level
_NOISE_SAMPLES = 50  # ... and its noise


def quantisation_step(y: np.ndarray) -> float:
    """The step of a quantised channel (its values on a grid k·q), else 0.

    q is the smallest of the differences between sorted distinct values (or of their lowest
    quantiles: a few off-grid values aside) of which at least 90 % of the differences are
    near-integer multiples (an ADC's or a display's resolution); a
    channel with continuous values gives 0.
    """
    v = np.unique(np.asarray(y, dtype=float))
    if v.size < 3:
        return 0.0
    gaps = np.diff(v)
    scale = max(float(np.max(np.abs(v))), 1e-300)
    gaps = gaps[gaps > 1e-12 * scale]
    if gaps.size < 2:
        return 0.0
    for share in (0.0, 0.02, 0.05, 0.1, 0.25, 0.5):  # the smallest step that fits, a few
        q = float(np.quantile(gaps, share))            # off-grid values (a tare) aside
        ratio = gaps / q
        near = (np.abs(ratio - np.round(ratio)) < 0.02) | (ratio < 0.5)
        if float(np.mean(near)) > 0.9:
            return q
    return 0.0


def baseline_noise(y: np.ndarray) -> float:
    """The noise SD of a baseline segment: the larger of the robust second-difference SD
    (white noise) and 1.4826 · MAD of the residuals of a straight line fitted to it (any
    noise, periodic too: a sine of amplitude A gives ~1.05 A, its SD being 0.71 A — on the
    safe side for a trigger)."""
    y = np.asarray(y, dtype=float)
    if y.size < 4:
        from rheosim.fit.stats import noise_level

        return noise_level(y, order=2)
    return float(_segment_noise(y[None, :])[0])


def _segment_noise(Y: np.ndarray) -> np.ndarray:
    """:func:`baseline_noise` of every row of Y (m, n ≥ 4) at once."""
    n = Y.shape[1]
    d2 = np.diff(Y, n=2, axis=1)
    white = 1.4826 * np.median(np.abs(d2 - np.median(d2, axis=1, keepdims=True)), axis=1) \
        / np.sqrt(6.0)
    x = np.arange(n, dtype=float) - 0.5 * (n - 1)           # centred: the line's two terms
    slope = (Y @ x) / float(x @ x)
    resid = Y - Y.mean(axis=1, keepdims=True) - slope[:, None] * x[None, :]
    spread = 1.4826 * np.median(np.abs(resid - np.median(resid, axis=1, keepdims=True)), axis=1)
    return np.maximum(white, spread)


def channel_noise(y: np.ndarray, noise: float) -> float:
    """A noise estimate of a channel raised to at least its quantisation step."""
    return max(float(noise), quantisation_step(y))


@dataclass(frozen=True)
class Start:
    """Where the test starts in a record, and what was done to it.

    index : first sample kept (contact); time, distance : the record's values there (s, m;
    distance None without a distance channel); force : the tared force there, N; tare : N
    subtracted; trigger : N above the level; noise : baseline force noise, N; cut : whether an
    approach was cut; flipped_force, flipped_distance : sign changes.
    """

    index: int = 0
    time: float = 0.0
    distance: float | None = None
    force: float = 0.0
    tare: float = 0.0
    trigger: float = 0.0
    noise: float = 0.0
    cut: bool = False
    flipped_force: bool = False
    flipped_distance: bool = False
    #: the contact instant's standard uncertainty, s (0: read as written), how it was found
    #: ("rise line" | "abrupt rise" | ""), and the approach's speed there, m/s (downward;
    #: 0 without a distance channel): a later contact zeroes the distance v·δt lower
    time_se: float = 0.0
    dating: str = ""
    approach_speed: float = 0.0

    def describe(self) -> dict:
        """Plain types for the provenance and the fit file."""
        return {"approach_cut": self.cut, "contact_sample": self.index,
                "contact_time_s": self.time, "contact_time_se_s": self.time_se,
                "contact_dating": self.dating, "approach_speed_m_per_s": self.approach_speed,
                "contact_distance_m": self.distance,
                "contact_force_N": self.force, "tare_N": self.tare,
                "trigger_force_N": self.trigger, "force_sign_flipped": self.flipped_force,
                "distance_sign_flipped": self.flipped_distance}


def _chunk_noise(y: np.ndarray) -> float:
    """The median over consecutive chunks of _NOISE_SAMPLES samples of each chunk's
    :func:`baseline_noise` (white noise, hum, a slow drift: each chunk detrended by its line):
    the noise of a whole approach, whose first samples may be quieter than the rest (an
    Exponent record: 0.39 mN in its first 0.25 s, at rest, 1.1 mN once the probe moves)."""
    n = _NOISE_SAMPLES
    m = y.size // n
    if m < 2:
        return baseline_noise(y)
    return float(np.median(_segment_noise(np.asarray(y[:m * n], dtype=float).reshape(m, n))))


def _contact(force: np.ndarray, trigger: float | None) -> tuple[int, int, float, float, float]:
    """(contact index, crossing index or -1, level, trigger, noise) of a force record.

    The crossing is the first sample over level + trigger. Without a given trigger the noise is
    first that of the first _NOISE_SAMPLES samples, then raised to the :func:`_chunk_noise` of
    the samples before the crossing — and past it by _NOISE_SAMPLES when the crossing does not
    persist (the median of the next _NOISE_SAMPLES samples less than half the trigger above the
    level: a burst of hum, not a touch) — and the crossing is found again, until the noise no
    longer grows (the trigger only grows, so this ends). A quiet start then does not set a
    trigger that the approach's own noise crosses. A crossing that does not persist when the
    noise cannot grow (a lone spike) gives way to the first one that does."""
    level = float(np.median(force[:_LEVEL_SAMPLES]))
    step = quantisation_step(force)
    n = _NOISE_SAMPLES
    noise = channel_noise(force[:n], baseline_noise(force[:n]))

    def trig_of(noise: float) -> float:
        return trigger if trigger is not None else max(TRIGGER_NOISE * noise, TRIGGER_STEPS * step)

    def persists(k: int, trig: float) -> bool:
        return float(np.median(force[k:k + n])) - level > 0.5 * trig

    for _ in range(40):
        trig = trig_of(noise)
        above = np.flatnonzero(force - level > trig)
        if above.size == 0:
            return 0, -1, level, trig, noise
        k = int(above[0])
        if trigger is not None:
            break
        lasting = persists(k, trig)
        # the approach's noise up to the last sample at its level: the rise before the
        # crossing is no noise (counted, a 2 % noise's trigger grew to 17 SDs, and the rise
        # it then took for the contact's line ran to the peak)
        below = np.flatnonzero(force[:k] - level <= 0.0)
        window = force[:int(below[-1]) + 1 if below.size else k] if lasting else force[:k + n]
        wider = channel_noise(window, _chunk_noise(window)) if window.size >= 2 else 0.0
        if wider > noise * (1.0 + 1e-9):
            noise = wider
            continue
        if not lasting:  # a lone spike: the first crossing that lasts (else the first)
            k = next((int(j) for j in above[:2000] if persists(int(j), trig)), k)
        break
    # the last sample within one noise SD of the level: "at or below the level" strayed a
    # dozen samples back when the first samples' median sat a noise fifth low
    below = np.flatnonzero(force[:k] - level <= noise)
    return (int(below[-1]) if below.size else 0), k, level, trig, noise


def contact_instant(time: np.ndarray, force: np.ndarray, c: int, k: int, level: float,
                    trigger: float, noise: float) -> tuple[float, float, str]:
    """(t_c, its standard uncertainty in s, how) of first touch, between samples (module
    docstring, step 4): ``c`` the last sample at baseline level before the crossing ``k`` of
    level + trigger.

    Rise (a hinge fit): over the last HINGE_BASELINE baseline samples and the rise from k
    (while the force is at most RISE_FIT × the trigger above the level, at least RISE_MIN and
    at most RISE_MAX samples, never past RISE_PEAK of the peak), F = level before t_c and
    level + a·τ + b·τ² after it (τ = t − t_c: a flat plate's force rises linearly from touch,
    curved by relaxation or stiffening), a and b linear least squares for each t_c on a grid
    between the window's first sample and t_k; t_c minimises the sum of squares S and its SE is
    √(2σ²/S'') from the parabola through the minimum (σ the baseline noise). A straight line
    through the rise alone, followed back, put a convex rise's contact 3 samples late.
    Abrupt rise (fewer than 3 samples below half the peak: a creep's force step): t_c is
    halfway between t_{k−1} and t_k, SE (t_k − t_{k−1})/√12 (uniform)."""
    k = max(int(k), 1)
    end, last = k, min(force.size, k + RISE_MAX)
    peak = float(np.max(force)) - level
    while end < last and force[end] - level <= RISE_PEAK * peak and (
            force[end] - level <= RISE_FIT * trigger or end - k < RISE_MIN):
        end += 1
    prev, hi = float(time[k - 1]), float(time[k])
    if end - k < 3:
        return 0.5 * (prev + hi), (hi - prev) / np.sqrt(12.0), "abrupt rise"
    i0 = max(0, min(c, k - 1) - HINGE_BASELINE)
    t, y = time[i0:end], force[i0:end] - level
    grid = np.linspace(float(t[0]), hi, HINGE_GRID)
    tau = np.clip(t[None, :] - grid[:, None], 0.0, None)          # (grid, samples)
    # per candidate: the 2 × 2 normal equations of (τ, τ²)
    s11, s12, s22 = (tau**2).sum(1), (tau**3).sum(1), (tau**4).sum(1)
    r1, r2 = tau @ y, (tau**2) @ y
    det = s11 * s22 - s12**2
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(det > 0, (s22 * r1 - s12 * r2) / det, 0.0)
        b = np.where(det > 0, (s11 * r2 - s12 * r1) / det, 0.0)
    ss = ((y[None, :] - a[:, None] * tau - b[:, None] * tau**2) ** 2).sum(1)
    ss = np.where((det > 0) & (a >= 0), ss, np.inf)               # a rise, not a dip
    j = int(np.argmin(ss))
    if not np.isfinite(ss[j]):
        return 0.5 * (prev + hi), (hi - prev) / np.sqrt(12.0), "abrupt rise"
    h = grid[1] - grid[0]
    j = min(max(j, 1), grid.size - 2)
    curv = (ss[j + 1] - 2.0 * ss[j] + ss[j - 1]) / h**2
    lo3 = ss[j - 1:j + 2]
    tc = float(grid[j])
    if np.all(np.isfinite(lo3)) and curv > 0:
        tc = float(grid[j] - 0.5 * h * (ss[j + 1] - ss[j - 1]) / (ss[j + 1] - 2 * ss[j]
                                                                  + ss[j - 1]))
        se = float(np.sqrt(2.0 * max(noise, 1e-300) ** 2 / curv))
    else:
        se = (hi - prev) / np.sqrt(12.0)
    tc = min(max(tc, float(t[0])), hi)
    return tc, max(se, h), "rise line"


def approach_at(time: np.ndarray, distance: np.ndarray, c: int, t_c: float
                ) -> tuple[float, float]:
    """(the travel at t_c, the approach's speed in m/s): the least-squares line of the last
    APPROACH_SAMPLES samples up to the last baseline sample ``c``, at t_c (the sample itself
    with fewer than 3)."""
    i0 = max(0, c + 1 - APPROACH_SAMPLES)
    t, d = time[i0:c + 1], distance[i0:c + 1]
    if t.size < 3:
        return float(distance[max(c, 0)]), 0.0
    tm = float(np.mean(t))
    x = t - tm
    sxx = float(x @ x)
    v = float(x @ (d - np.mean(d))) / sxx if sxx > 0 else 0.0
    return float(np.mean(d) + v * (t_c - tm)), v


def _flat(time: np.ndarray, force: np.ndarray, c: int, level: float, trigger: float,
          k: int | None = None) -> bool:
    """Whether force[:c] is a flat baseline: its two halves' medians within the trigger, and
    its slope less than half the rise's after it. A record that starts in contact under noise
    looks flat until the force clears the trigger (5 noise SDs), which a slow rise takes a while
    to do; but then the "baseline" rises as fast as the force after it (faster: a relaxing
    rise is concave), and nothing is cut. The rise's slope: the line fitted from contact until
    the force is RISE_TRIGGERS × the trigger above the level; a record whose force never gets
    that far above its first samples (a creep loaded from t = 0: its "crossing" is a noise
    spike) has no rise and is not cut either."""
    if c < MIN_BASELINE:
        return False
    h = c // 2
    if abs(float(np.median(force[h:c])) - float(np.median(force[:h]))) > trigger:
        return False
    high = np.flatnonzero(force[c:] - level > RISE_TRIGGERS * trigger)
    if not high.size:
        return False                              # no rise: a record loaded from its start
    m = c + int(high[0])
    if m - c < 3:
        return True                               # an abrupt rise: the kink is at contact
    # the line runs past the crossing k by a few samples: [c, m) may be all baseline noise
    # when the rise clears 2 × the trigger in its first sample
    m = max(m, min(force.size, (k if k is not None else c) + 4))
    rise = float(np.polyfit(time[c:m], force[c:m], 1)[0])
    base = float(np.polyfit(time[:c], force[:c], 1)[0])
    return bool(base < 0.5 * rise)


def find_start(time: np.ndarray, force: np.ndarray, distance: np.ndarray | None,
               mode: str = "auto", trigger_force: float | None = None
               ) -> tuple[Start, np.ndarray, np.ndarray, np.ndarray | None]:
    """The start of the test in a record and the record from it (time s, force N, distance m).

    Parameters
    ----------
    time, force : shape (N,); distance : shape (N,) or None.
    mode : ``auto`` | ``trigger`` | ``at-start`` (module docstring).
    trigger_force : N above the pre-contact level (None: from the baseline noise).

    Returns
    -------
    (Start, time, force, distance) — the arrays cut, tared and zeroed as ``Start`` says; with no
    cut they are the input arrays (sign flips aside), untouched.
    """
    flip_f = bool(force.size) and _compression_negative(force)
    if flip_f:
        force = -force
    start = Start(time=float(time[0]) if time.size else 0.0,
                  distance=None if distance is None or not distance.size else float(distance[0]),
                  force=float(force[0]) if force.size else 0.0, flipped_force=flip_f)
    if mode != "at-start" and force.size > 2:
        c, k, level, trig, noise = _contact(force, trigger_force)
        if mode == "trigger" or (k >= 0 and _flat(time, force, c, level, trig, k)):
            tare = float(np.median(force[:c])) if c >= 2 else 0.0
            if k >= 1 and c >= 1:
                t0, se, dating = contact_instant(time, force, c, k, level, trig, noise)
            else:  # contact at the first sample: nothing to date it between
                t0, se, dating = float(time[c]), 0.0, ""
            i0 = int(np.searchsorted(time, t0, side="right")) if dating else c
            d0, speed = None, 0.0
            if distance is not None:
                d0, speed = (approach_at(time, distance, c, t0) if dating
                             else (float(distance[c]), 0.0))
                distance = distance[i0:] - d0
            time, force = time[i0:] - t0, force[i0:] - tare
            start = Start(i0, t0, d0, float(force[0]), tare, float(trig), float(noise), c > 0,
                          flip_f, time_se=float(se), dating=dating, approach_speed=speed)
    if distance is not None and distance.size and force.size:
        peak = int(np.argmax(force))
        if distance[peak] - distance[0] < 0:
            distance = -distance
            start = replace(start, flipped_distance=True,
                            distance=None if start.distance is None else -start.distance,
                            approach_speed=-start.approach_speed)
    return start, time, force, distance


def _compression_negative(force: np.ndarray) -> bool:
    """Whether a record writes compression as negative force: its dominant excursion from the
    first sample is negative when it starts at its baseline (a load-cell offset of any size
    then cancels), or — when it starts under load, the first sample over LOADED_START of the
    largest |force| (a creep recorded from the moment the set force is reached) — its dominant
    value is: from a loaded start, the unloading that follows is a negative excursion whatever
    the sign convention, which flipped such records and tared their load away."""
    first, big = abs(float(force[0])), float(np.max(np.abs(force)))
    if big > 0 and first > LOADED_START * big:
        return _negative(force)
    return _negative(force - force[0])


#: a record whose first force sample exceeds this share of its largest |force| starts under load
LOADED_START = 0.1


def _negative(excursion: np.ndarray) -> bool:
    """Whether the dominant excursion of a force record is negative (compression < 0)."""
    return float(-np.min(excursion)) > float(np.max(excursion))


def describe_source(source: dict) -> list[tuple[str, str]]:
    """Summary rows of how a record was read: nothing for rheosim's format read as written."""
    start = source.get("start") or {}
    rows = []
    if source.get("instrument") != "rheosim":
        cols = ", ".join(f"{q} {source['columns'][q]!r} ({source['units'][q]})"
                         for q in source.get("columns", {}))
        rows.append(("read as", f"{source['instrument']}: {cols}; {source['encoding']}, "
                     f"{source['delimiter']} delimiter, decimal {source['decimal']}"))
    notes = []
    if start.get("approach_cut"):
        d = start["contact_distance_m"]
        where = "" if d is None else f", distance {d * 1e3:.4g} mm"
        notes.append(f"approach cut: contact at t = {start['contact_time_s']:.4g} s{where}, "
                     f"force {start['contact_force_N']:.3g} N (tare {start['tare_N']:.3g} N, "
                     f"trigger {start['trigger_force_N']:.3g} N); time and distance zeroed there")
    if start.get("force_sign_flipped"):
        notes.append("compression recorded as negative force: sign flipped")
    if start.get("distance_sign_flipped"):
        notes.append("distance recorded as negative going down: sign flipped")
    rows += [("start of the test", n) for n in notes]
    return rows
