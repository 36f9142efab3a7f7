"""TPA figures against hand-computed force-time areas of piecewise-linear two-bite curves.

Plate at 1 mm/s. Bite 1: contact at t = 2 s (d = 2 mm), force linear to 40 N at t = 10 s
(d = 10 mm); HOLD at the bottom for 2 s, the force relaxing to 20 N; upstroke to 0 N at t = 16 s
(d = 6 mm), adhesion down to −4 N at 18 s and back to 0 N at 22 s (d = 0); wait 5 s at the top.
Bite 2: contact at t = 31 s (d = 4 mm), linear to 30 N at 37 s (d = 10 mm), hold 2 s relaxing to
15 N, back to 0 N at 43 s (d = 6 mm), up to d = 0 at 49 s.

Force-time areas (N·s), triangles and trapezoids:
  bite 1: contact → peak ½·40·8 = 160; peak → release (40+20)/2·2 + ½·20·4 = 60 + 40 = 100;
          A₁ = 260.
  bite 2: ½·30·6 + (30+15)/2·2 + ½·15·4 = 90 + 45 + 30 = 165 = A₂.
  adhesion: ½·4·2 + ½·4·4 = 12.
Hence cohesiveness 165/260, resilience 100/160 = 0.625, springiness (distances contact → peak,
trigger 0) 6/8 = 0.75, hardness 40 N, gumminess 40·165/260 N, chewiness × 0.75. Linear sampling
makes every area exact (the trapezoid rule on a piecewise-linear curve), so tolerances are
rounding. The work-based figures of before (∫F|dd|) would miss the holds: cohesiveness 0.625
from works instead of 0.635 here.
"""

import numpy as np
import pytest

from rheosim.errors import DataError
from rheosim.fit.texture_profile import TextureProfileError, texture_profile
from rheosim.fit.tpa_strokes import find_strokes, window_weights

KNOTS = np.array([
    # t (s), d (mm), F (N)
    [0, 0, 0], [2, 2, 0], [10, 10, 40], [12, 10, 20], [16, 6, 0], [18, 4, -4], [22, 0, 0],
    [27, 0, 0], [31, 4, 0], [37, 10, 30], [39, 10, 15], [43, 6, 0], [49, 0, 0],
], dtype=float)


def _curve(knots=KNOTS, per=10):
    t = np.concatenate([np.linspace(a, b, per, endpoint=False)
                        for a, b in zip(knots[:-1, 0], knots[1:, 0], strict=True)]
                       + [knots[-1:, 0]])
    d = np.interp(t, knots[:, 0], knots[:, 1]) * 1e-3
    f = np.interp(t, knots[:, 0], knots[:, 2])
    return t, d, f


def test_hand_computed_force_time_areas_with_holds():
    tpa = texture_profile(*_curve(), trigger_force=0.0)
    assert tpa.hardness == pytest.approx(40.0, rel=1e-12)
    assert (tpa.area1, tpa.area2) == pytest.approx((260.0, 165.0), rel=1e-12)
    assert tpa.cohesiveness == pytest.approx(165 / 260, rel=1e-12)
    assert tpa.resilience == pytest.approx(0.625, rel=1e-12)
    assert tpa.adhesiveness == pytest.approx(12.0, rel=1e-12)
    assert tpa.springiness == pytest.approx(0.75, rel=1e-12)
    assert tpa.gumminess == pytest.approx(40 * 165 / 260, rel=1e-12)
    assert tpa.chewiness == pytest.approx(0.75 * 40 * 165 / 260, rel=1e-12)
    assert tpa.fracturability is None
    assert tpa.to_dict()["units"]["adhesiveness"] == "N·s"
    assert all(v == 0 for k, v in tpa.se.items() if not k.startswith("contact")), tpa.se


def test_grams_force_export_adds_g_s():
    tpa = texture_profile(*_curve(), trigger_force=0.0, force_unit="g")
    assert tpa.to_dict()["adhesiveness_g_s"] == pytest.approx(12.0 / 9.80665e-3, rel=1e-12)


def test_sign_change_inside_a_segment_is_exact():
    """Coarse sampling: upstroke 1 one segment from (t 10 s, 40 N) to (16 s, −20 N): zero at
    t = 14 s: positive area ½·40·4 = 80 N·s after the peak, negative ½·20·2 + ½·20·4 = 60."""
    knots = np.array([[0, 0, 0], [2, 2, 0], [10, 10, 40], [16, 4, -20], [20, 0, 0], [25, 0, 0],
                      [29, 4, 0], [35, 10, 30], [39, 6, 0], [45, 0, 0]], dtype=float)
    tpa = texture_profile(*_curve(knots, per=1), trigger_force=0.0)
    assert tpa.area1 == pytest.approx(160 + 80, rel=1e-12)
    assert tpa.resilience == pytest.approx(0.5, rel=1e-12)
    assert tpa.adhesiveness == pytest.approx(60.0, rel=1e-12)


def test_window_weights_integrate_partial_segments_exactly():
    t = np.array([0.0, 1.0, 3.0, 4.0])
    f = np.array([0.0, 2.0, 6.0, 4.0])  # linear pieces
    # ∫ from 0.5 to 3.5: [0.5,1]: (1+2)/2·0.5 = 0.75; [1,3]: 8; [3,3.5]: (6+5)/2·0.5 = 2.75
    assert window_weights(t, 0.5, 3.5) @ f == pytest.approx(11.5, rel=1e-14)


def test_default_trigger_follows_the_force_noise():
    """Trigger 5 σ_F = 1 N: contact 1 at d = 2 + 8·1/40 = 2.2 mm, contact 2 at 4 + 6/30 = 4.2 mm
    (springiness 5.8/7.8); the area then starts at the trigger: 160 − ½·1·0.2 s."""
    tpa = texture_profile(*_curve(), force_noise=0.2)
    assert tpa.trigger_force == pytest.approx(1.0)
    assert tpa.contact_distance1 == pytest.approx(7.8e-3, rel=1e-12)
    assert tpa.springiness == pytest.approx(5.8 / 7.8, rel=1e-12)


def test_distance_noise_in_the_wait_still_two_bites():
    """A measured curve whose distance is noisy only in the wait (20 µm at 50 Hz, a wobbling
    crosshead at rest): the noise estimate comes from the non-zero second differences, so the
    hysteresis follows it and two bites are found (before: 'found 6 strokes')."""
    t, d, f = _curve(per=100)
    wait = (t > 22) & (t < 27)
    d = d + np.where(wait, 20e-6 * np.random.default_rng(1).standard_normal(d.size), 0.0)
    tpa = texture_profile(t, d, f, trigger_force=0.0)
    assert len(tpa.strokes) == 5
    assert tpa.cohesiveness == pytest.approx(165 / 260, rel=1e-9)
    assert tpa.distance_noise == pytest.approx(20e-6, rel=0.3)


def test_short_spikes_are_merged_not_strokes():
    t, d, f = _curve(per=50)
    d = d.copy()
    d[700:702] += 5e-4  # a two-sample glitch of 0.5 mm in the wait
    points, _ = find_strokes(d, noise=0.0)
    assert len(points) == 4


def test_fracture_peak_found_before_the_maximum():
    """Bite 1 rises to 25 N at t = 6 s, drops to 18 N at 7 s (a fracture), then rises to 40 N."""
    knots = np.insert(KNOTS, 2, [[6, 6, 25], [7, 7, 18]], axis=0)
    tpa = texture_profile(*_curve(knots), trigger_force=0.0)
    assert tpa.fracturability == pytest.approx(25.0)
    assert tpa.fracture_time == pytest.approx(6.0)
    assert tpa.hardness == pytest.approx(40.0)


@pytest.mark.parametrize("knots,match", [
    (KNOTS[:8], "two compression cycles"),                                  # one cycle
    (np.vstack([KNOTS, KNOTS[1:] + [49, 0, 0]]), "two compression cycles"),  # four cycles
    (np.array([[0, 0, 0], [1, -1, 0], [2, 0, 0], [3, 1, 1], [4, 0, 0]], float), "first moves up"),
])
def test_not_two_cycles_is_a_clear_error(knots, match):
    with pytest.raises(TextureProfileError, match=match) as info:
        texture_profile(*_curve(knots))
    assert isinstance(info.value, ValueError) and isinstance(info.value, DataError)


def test_noise_alone_is_zero_adhesiveness_within_noise():
    knots = KNOTS.copy()
    knots[5, 2] = 0.0  # no adhesion
    t, d, f = _curve(knots, per=100)
    sigma = 0.05
    f = f + sigma * np.random.default_rng(4).standard_normal(f.size)
    tpa = texture_profile(t, d, f, force_noise=sigma)
    assert tpa.adhesiveness == 0.0 and "adhesiveness" in tpa.within_noise
    assert tpa.se["adhesiveness"] > 0


def test_standard_errors_match_monte_carlo():
    """300 draws of white force noise (σ_F = 0.05 N) on the curve with holds: the reported SE of
    each figure within 20 % of the SD over the draws (the trigger fixed, as an instrument's)."""
    t, d, f = _curve(per=60)
    rng = np.random.default_rng(7)
    sigma = 0.05
    names = ("cohesiveness", "resilience", "adhesiveness", "gumminess", "area1", "area2")
    draws = []
    for _ in range(300):
        tpa = texture_profile(t, d, f + sigma * rng.standard_normal(f.size), trigger_force=1.0,
                              force_noise=sigma, distance_noise_sd=0.0)
        draws.append([getattr(tpa, k) for k in names])
    empirical = np.std(np.array(draws), axis=0, ddof=1)
    reported = np.array([tpa.se[k] for k in names])
    assert reported == pytest.approx(empirical, rel=0.2), dict(zip(names, empirical, strict=True))


def test_springiness_and_chewiness_standard_errors_with_distance_noise():
    """300 draws of force (0.05 N) and distance (2 µm) noise: springiness's SE (√2 σ_d per travel
    and the trigger's σ_F/(dF/dd)) and chewiness's (gumminess and springiness in quadrature)
    within 20 % of the spread over the draws; hardness's SE is σ_F."""
    t, d, f = _curve(per=60)
    rng = np.random.default_rng(2)
    names = ("springiness", "chewiness", "hardness")
    draws, reported = [], None
    for _ in range(300):
        tpa = texture_profile(t, d + 2e-6 * rng.standard_normal(d.size),
                              f + 0.05 * rng.standard_normal(f.size), trigger_force=1.0,
                              force_noise=0.05, distance_noise_sd=2e-6)
        draws.append([getattr(tpa, k) for k in names])
        reported = [tpa.se[k] for k in names]
    empirical = np.std(np.array(draws), axis=0, ddof=1)
    assert reported == pytest.approx(empirical, rel=0.2)


def test_distance_noise_in_the_hold_at_the_bottom_still_two_bites():
    """Noise of 20 µm on the plate while it holds at the bottom of both bites."""
    t, d, f = _curve(per=100)
    hold = ((t > 10) & (t < 12)) | ((t > 37) & (t < 39))
    d = d + np.where(hold, 20e-6 * np.random.default_rng(5).standard_normal(d.size), 0.0)
    tpa = texture_profile(t, d, f, trigger_force=0.0)
    assert len(tpa.strokes) == 5
    assert tpa.cohesiveness == pytest.approx(165 / 260, rel=1e-9)
    assert tpa.resilience == pytest.approx(0.625, rel=1e-9)
