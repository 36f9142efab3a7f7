"""The one number format of summaries and reports: value to the digit of its SE, SE to two
significant digits, one power of ten, tiny rounding noise as 0."""

import math

import pytest

from rheosim.commands.numbers import (
    common_exponent,
    estimate,
    interval,
    percent,
    quantity,
    round_se,
    value,
)


@pytest.mark.parametrize("x,se,text", [
    (1.3990e7, 3.005e5, "(1.399 ± 0.030)×10⁷"),   # the case
    (0.63462, 0.0123, "0.635 ± 0.012"),
    (40.1234, 1.26, "40.1 ± 1.3"),
    (9.96, 0.996, "10.0 ± 1.0"),                    # SE rounds up to the next decade
    (3.2, 45.0, "3 ± 45"),                          # SE larger than the value
    (0.5, 45.0, "0 ± 45"),
    (-1.234, 0.0567, "-1.234 ± 0.057"),             # negative value
    (-2.5e-5, 3.1e-7, "(-2.500 ± 0.031)×10⁻⁵"),
    (0.0, 0.01, "0.000 ± 0.010"),
    (2.0e4, 0.0, "2.000×10⁴"),                      # zero SE: the value alone
    (2.0e4, None, "2.000×10⁴"),
    (2380.0, None, "2380"),
    (float("nan"), 1.0, "–"),
    (None, None, "–"),
    (1.0, float("nan"), "1.000"),
])
def test_value_rounding(x, se, text):
    assert value(x, se) == text


def test_se_rounding_and_digits():
    assert round_se(3.005e5) == (3.0e5, 4)
    assert round_se(0.0996) == (0.1, -2)


def test_one_exponent_per_column():
    column = [1.3990e7, 5.112e5, float("nan")]
    exp = common_exponent(column)
    assert exp == 7
    assert value(5.112e5, 2.0e3, exponent=exp) == "(0.05112 ± 0.00020)×10⁷"


def test_tiny_rounding_noise_is_zero():
    assert value(9.541e-18, resolution=1e-12) == "0"
    assert quantity(9.541e-18, "m", resolution=1e-12) == "0 m"


def test_quantity_si_prefix_same_in_summary_and_report():
    assert quantity(0.00481, "m") == "4.810 mm"
    assert quantity(1.99e-6, "m") == "1.990 µm"
    assert quantity(5.837, "N", 0.0123) == "5.837 ± 0.012 N"
    assert quantity(0.0614, "N") == "0.06140 N"  # forces stay in N, as in the tables
    assert quantity(1.5e-3, "N²") == "1.500×10⁻³ N²"   # no prefix for a squared unit


def test_percent():
    assert percent(0.0133, signed=True) == "+1.33 %"
    assert percent(-1e-6, signed=True) == "0.00 %"
    assert percent(0.0123, 0.003) == "1.23 ± 0.30 %"
    assert percent(math.nan) == "–"


@pytest.mark.parametrize("x,text", [
    (0.999876, "0.99988"),   # to the second significant digit of 1 − R² = 1.24e-4
    (0.93, "0.930"),         # at least three decimals
    (1.0, "1.000"),
    (-0.2, "-0.200"),
    (float("nan"), "–"),
])
def test_r_squared(x, text):
    from rheosim.commands.numbers import r_squared

    assert r_squared(x) == text


def test_an_interval_open_above_is_shown_as_such():
    """A parameter the data bound only from below (c1 of a layer too slow for the record:
    ``rheosim.fit.force``) has the interval [lo, ∞), not a dash."""
    assert interval(9.4e5, math.inf) == "[9.400, ∞)×10⁵"
    assert estimate(2.6e6, 1.3e6, (9.4e5, math.inf))[1].endswith("∞)×10⁶")
    assert interval(math.nan, 2.0) == "–"


def test_summary_rows_print_a_unit_but_not_the_unit_of_a_ratio() -> None:
    """γ and the Mooney–Rivlin w carry unit '1' in the fit files (a ratio); the summary row
    prints no '1' after them ('0.300 ± 0.019 1, 95 %' read as a number)."""
    from rheosim.commands.fitting import parameter_rows
    from rheosim.fit.estimate import Estimate

    rows = dict(parameter_rows({"w": Estimate(0.3, 0.019, (0.264, 0.337), "1"),
                                "E1": Estimate(2.998e4, 220.0, (2.955e4, 3.042e4), "Pa")}))
    assert rows["w"] == "0.300 ± 0.019, 95 % [0.264, 0.337]"
    assert rows["E1"].startswith("(2.998 ± 0.022)×10⁴ Pa, 95 %")
