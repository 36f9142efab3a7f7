"""TPA figures against hand-computed values of a piecewise-linear two-cycle curve.

Plate at 1 mm/s. Cycle 1: contact at d = 2 mm, force linear to 40 N at 10 mm; upstroke to 0 N at
6 mm, adhesion down to −4 N at 4 mm and back to 0 N at 0 mm; wait 5 s at the top. Cycle 2:
contact at 4 mm, linear to 30 N at 10 mm, back to 0 N at 6 mm. Works (J = N·m), triangles:
down1 ½·40·0.008 = 0.16, up1 ½·40·0.004 = 0.08, adhesion ½·4·0.006 = 0.012,
down2 ½·30·0.006 = 0.09, up2 ½·30·0.004 = 0.06. Hence cohesiveness 0.15/0.24 = 0.625,
resilience 0.5, springiness (contact at the zero-force knot, trigger 0) 6/8 = 0.75, gumminess
25 N, chewiness 18.75 N. Linear sampling makes every area exact, so tolerances are rounding.
"""

import numpy as np
import pytest

from rheosim.errors import DataError
from rheosim.fit.texture_profile import TextureProfileError, texture_profile

KNOTS = np.array([
    # t (s), d (mm), F (N)
    [0, 0, 0], [2, 2, 0], [10, 10, 40], [14, 6, 0], [16, 4, -4], [20, 0, 0], [25, 0, 0],
    [29, 4, 0], [35, 10, 30], [39, 6, 0], [45, 0, 0],
], dtype=float)


def _curve(knots=KNOTS, per=10):
    t = np.concatenate([np.linspace(a, b, per, endpoint=False)
                        for a, b in zip(knots[:-1, 0], knots[1:, 0], strict=True)]
                       + [knots[-1:, 0]])
    d = np.interp(t, knots[:, 0], knots[:, 1]) * 1e-3
    f = np.interp(t, knots[:, 0], knots[:, 2])
    return t, d, f


def test_hand_computed_figures():
    tpa = texture_profile(*_curve(), trigger=0.0)
    assert tpa.hardness == pytest.approx(40.0, rel=1e-12)
    assert (tpa.area_down1, tpa.area_up1, tpa.area_down2, tpa.area_up2) == pytest.approx(
        (0.16, 0.08, 0.09, 0.06), rel=1e-12)
    assert tpa.adhesiveness == pytest.approx(0.012, rel=1e-12)
    assert tpa.cohesiveness == pytest.approx(0.625, rel=1e-12)
    assert tpa.resilience == pytest.approx(0.5, rel=1e-12)
    assert tpa.springiness == pytest.approx(0.75, rel=1e-12)
    assert tpa.gumminess == pytest.approx(25.0, rel=1e-12)
    assert tpa.chewiness == pytest.approx(18.75, rel=1e-12)
    assert tpa.to_dict()["units"]["adhesiveness"] == "J"


def test_default_trigger_interpolates_first_contact():
    """Trigger 2 % of the hardness = 0.8 N: contact 1 at 2 + 8·0.8/40 = 2.16 mm, contact 2 at
    4 + 6·0.8/30 = 4.16 mm, so springiness = 5.84/7.84."""
    tpa = texture_profile(*_curve())
    assert tpa.contact_distance1 == pytest.approx(7.84e-3, rel=1e-12)
    assert tpa.springiness == pytest.approx(5.84 / 7.84, rel=1e-12)


def test_sign_change_inside_a_segment_is_exact():
    """Coarse sampling: upstroke 1 one segment from (10 mm, 40 N) to (4 mm, −20 N): zero at
    6 mm, positive work ½·40·0.004 = 0.08 J, negative ½·20·0.002 + ½·20·0.004 = 0.06 J."""
    knots = np.array([[0, 0, 0], [2, 2, 0], [10, 10, 40], [16, 4, -20], [20, 0, 0], [25, 0, 0],
                      [29, 4, 0], [35, 10, 30], [39, 6, 0], [45, 0, 0]], dtype=float)
    tpa = texture_profile(*_curve(knots, per=1), trigger=0.0)
    assert tpa.area_up1 == pytest.approx(0.08, rel=1e-12)
    assert tpa.adhesiveness == pytest.approx(0.06, rel=1e-12)


def test_strokes_found_from_the_displacement_despite_noise():
    t, d, f = _curve()
    d = d + 1e-6 * np.random.default_rng(0).standard_normal(d.size)  # 1 µm, tolerance 10 µm
    tpa = texture_profile(t, d, f, trigger=0.0)
    exact = texture_profile(*_curve(), trigger=0.0)
    # The top turning point may fall anywhere in the 5 s wait (samples 50..60, where the noisy
    # displacement is lowest); the wait carries no work, so the figures do not move.
    assert tpa.strokes[:2] + tpa.strokes[3:] == exact.strokes[:2] + exact.strokes[3:]
    assert 50 <= tpa.strokes[2] <= 60
    assert tpa.cohesiveness == pytest.approx(0.625, rel=1e-3)


@pytest.mark.parametrize("knots,match", [
    (KNOTS[:6], "two compression cycles"),                                  # one cycle
    (np.vstack([KNOTS, KNOTS[1:] + [45, 0, 0]]), "two compression cycles"),  # four cycles
    (np.array([[0, 0, 0], [1, -1, 0], [2, 0, 0], [3, 1, 1], [4, 0, 0]], float), "first moves up"),
])
def test_not_two_cycles_is_a_clear_error(knots, match):
    with pytest.raises(TextureProfileError, match=match) as info:
        texture_profile(*_curve(knots))
    assert isinstance(info.value, ValueError) and isinstance(info.value, DataError)


def test_measured_noise_neither_makes_strokes_nor_adhesion():
    """A measured curve: 2 µm distance noise at 50 Hz (waits included) and 0.5 % force noise.
    The stroke hysteresis follows the distance noise (6 σ̂ from second differences), and with
    ``force_noise`` the noise about zero after lift-off is not counted as adhesion (without it,
    its negative half would be: ~σ/√(2π) times the upstroke's travel)."""
    t, d, f = _curve(per=250)
    rng = np.random.default_rng(3)
    sigma_f = 0.005 * 40.0
    d_noisy = d + 2e-6 * rng.standard_normal(d.size)
    f_noisy = f + sigma_f * rng.standard_normal(f.size)
    exact = texture_profile(t, d, f, trigger=0.0)
    naive = texture_profile(t, d_noisy, f_noisy, trigger=2.0)
    clean = texture_profile(t, d_noisy, f_noisy, trigger=2.0, force_noise=sigma_f)
    assert clean.cohesiveness == pytest.approx(exact.cohesiveness, rel=0.01)
    assert clean.resilience == pytest.approx(exact.resilience, rel=0.01)
    assert clean.adhesiveness == pytest.approx(exact.adhesiveness, rel=0.05)
    assert naive.adhesiveness > clean.adhesiveness
