"""The one number format of summaries and reports (pure functions: floats in, text out).

Rules (Guide to the expression of uncertainty in measurement, JCGM 100:2008 §7.2.2; the
convention of the CODATA tables):

* a value with a standard error (SE): the SE rounded to TWO significant digits and the value
  rounded to the same decimal place, written ``(1.399 ± 0.030)×10⁷`` — the ± form, everywhere;
* one power of ten per value, chosen from the larger of |value| and SE; none between 10⁻² and
  10⁴ (``0.634 ± 0.012``, ``40.1 ± 1.2``); a table may pass one ``exponent`` for a whole column;
* a value without an SE: ``DIGITS`` significant digits in the same notation;
* a zero SE (a fixed or exact value): the value alone, ``DIGITS`` significant digits;
* |value| below ``resolution`` (e.g. rounding noise of a length, ``9.5e-18 m``): ``0``;
* None, NaN: ``–``.
* R² (:func:`r_squared`): to the decimal place of the second significant digit of 1 − R²
  (``0.999876`` → ``0.99988``), at least 3 decimals;
* :func:`quantity` picks an SI prefix for lengths and times (m → mm, µm; s → ms) of a row
  with its own unit,
  the same way in the command summaries and in the report, so both show the same units.
"""

from __future__ import annotations

import math

#: Significant digits of a value that has no standard error.
DIGITS = 4
#: Without an explicit exponent, plain decimals for 10**PLAIN_MIN <= |x| < 10**PLAIN_MAX.
PLAIN_MIN, PLAIN_MAX = -2, 4
DASH = "–"
_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
#: SI prefixes by power of ten (engineering steps)
PREFIXES = {-9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M", 9: "G"}
#: units that take an SI prefix in :func:`quantity` (lengths and times; forces stay in N and
#: moduli in Pa with a power of ten, as in the report's tables)
PREFIXABLE = ("m", "s")


def _finite(x) -> bool:
    return x is not None and math.isfinite(float(x))


def _order(x: float) -> int:
    """floor(log10 |x|) (0 for x = 0)."""
    return 0 if x == 0 else math.floor(math.log10(abs(x)))


def power(x: float) -> int:
    """The power of ten used to write |x| (0 in the plain range)."""
    k = _order(x)
    return 0 if PLAIN_MIN <= k < PLAIN_MAX else k


def common_exponent(values) -> int:
    """One power of ten for a table column: that of its largest finite |value| (0 if none)."""
    finite = [abs(float(v)) for v in values if _finite(v)]
    return power(max(finite)) if finite else 0


def _times(exp: int) -> str:
    return "" if exp == 0 else f"×10{str(exp).translate(_SUP)}"


def _fixed(x: float, decimals: int) -> str:
    text = f"{x:.{max(decimals, 0)}f}"
    if float(text) == 0.0:
        text = text.lstrip("-")  # no "-0.00"
    return text


def round_se(se: float) -> tuple[float, int]:
    """The SE rounded to two significant digits and the decimal place of its last digit
    (e.g. 3.005e5 → (3.0e5, -4): the last kept digit is 10⁴)."""
    place = _order(se) - 1
    rounded = round(se, -place)
    if _order(rounded) - 1 != place:  # 9.96 → 10: still two digits, one place up
        place += 1
        rounded = round(se, -place)
    return rounded, place


def value(x, se=None, exponent: int | None = None, resolution: float = 0.0) -> str:
    """A value (and its SE) in the report's notation, without unit.

    Parameters
    ----------
    x : the value (any unit); None or NaN gives '–'.
    se : its standard error, same unit (None: no SE; 0: exact).
    exponent : the power of ten to write (a table column's, :func:`common_exponent`); default
        chosen from max(|x|, SE).
    resolution : |x| (and SE) below it print as 0 (rounding noise), same unit as x.

    Examples
    --------
    >>> value(1.3990e7, 3.005e5)
    '(1.399 ± 0.030)×10⁷'
    >>> value(0.63462, 0.0123)
    '0.635 ± 0.012'
    """
    if not _finite(x):
        return DASH
    x = float(x)
    if abs(x) < resolution:
        x = 0.0
    if se is None or not _finite(se) or float(se) <= resolution:
        exp = power(x) if exponent is None else exponent
        scaled = x / 10.0**exp
        if scaled == 0:
            return "0"
        decimals = DIGITS - 1 - _order(scaled)
        return _fixed(scaled, decimals) + _times(exp)
    se = abs(float(se))
    exp = power(max(abs(x), se)) if exponent is None else exponent
    se_r, place = round_se(se / 10.0**exp)
    decimals = -place
    body = f"{_fixed(round(x / 10.0**exp, decimals), decimals)} ± {_fixed(se_r, decimals)}"
    return body if exp == 0 else f"({body}){_times(exp)}"


def quantity(x, unit: str, se=None, resolution: float = 0.0) -> str:
    """A value with its unit, an SI prefix chosen from its size for the units in
    ``PREFIXABLE`` (``0.00481 m`` → ``4.810 mm``), else as :func:`value`.

    The summary tables of the commands and the report both use it, so a quantity reads the
    same in both. ``resolution`` as in :func:`value` (in the unit's SI base).
    """
    if not _finite(x):
        return DASH
    x = float(x)
    if abs(x) < resolution:
        x = 0.0
    if unit not in PREFIXABLE or x == 0 and se is None:
        return f"{value(x, se, resolution=resolution)} {unit}".strip()
    scale, prefixed = si_prefix(max(abs(x), abs(float(se)) if _finite(se) else 0.0), unit)
    text = value(x / scale, None if se is None else float(se) / scale, exponent=0,
                 resolution=resolution / scale)
    return f"{text} {prefixed}"


def si_prefix(size: float, unit: str) -> tuple[float, str]:
    """The scale and prefixed unit :func:`quantity` writes a value of this size in (units in
    ``PREFIXABLE`` only; others: (1, unit)). ``0.0481, "m"`` → ``(1e-3, "mm")``."""
    if unit not in PREFIXABLE or not _finite(size) or size <= 0:
        return 1.0, unit
    k = 3 * math.floor(_order(size) / 3)
    k = min(max(k, min(PREFIXES)), max(PREFIXES))
    return 10.0**k, f"{PREFIXES[k]}{unit}"


def percent(x, se=None, signed: bool = False) -> str:
    """A fraction as a percentage with two decimals (0.0123 → '1.23 %', signed '+1.23 %'); with
    an SE in the :func:`value` form ('1.2 ± 0.3 %')."""
    if not _finite(x):
        return DASH
    if se is not None and _finite(se) and float(se) > 0:
        return f"{value(100 * float(x), 100 * float(se), exponent=0)} %"
    text = f"{100 * float(x):{'+' if signed else ''}.2f}"
    if float(text) == 0.0:
        text = "0.00"  # no "-0.00 %"
    return f"{text} %"


def r_squared(x) -> str:
    """A coefficient of determination: decimals to the second significant digit of 1 − R²
    (0.999876 → '0.99988', 0.93 → '0.930'), at least 3, at most 12."""
    if not _finite(x):
        return DASH
    gap = 1.0 - float(x)
    decimals = 3 if gap <= 0 or gap >= 1 else max(3, min(12, 1 - _order(gap)))
    return _fixed(float(x), decimals)


def uncertainty(se, exponent: int | None = None) -> str:
    """A standard error on its own, two significant digits (``3.005e5`` → ``3.0×10⁵``)."""
    if not _finite(se):
        return DASH
    se = abs(float(se))
    if se == 0:
        return "0"
    exp = power(se) if exponent is None else exponent
    rounded, place = round_se(se / 10.0**exp)
    return _fixed(rounded, -place) + _times(exp)


def interval(lo, hi, se=None, exponent: int | None = None) -> str:
    """A 95 % interval ``[lo, hi]`` to the digit of the SE or of (hi − lo)/3.92, the larger (one
    power of ten, that of the larger end unless given); else ``DIGITS`` significant digits.
    An interval open above (hi = +∞: a parameter the data bound only from below) is
    ``[lo, ∞)``."""
    if _finite(lo) and hi is not None and float(hi) == float("inf"):
        exp = power(abs(float(lo))) if exponent is None else exponent
        return f"[{value(float(lo) / 10.0**exp)}, ∞){_times(exp)}"
    if not (_finite(lo) and _finite(hi)):
        return DASH
    lo, hi = float(lo), float(hi)
    exp = power(max(abs(lo), abs(hi))) if exponent is None else exponent
    # to the digit of the SE, or of the interval's own spread if wider (an interval that
    # includes a systematic part): half its width / 1.96
    spread = max(abs(float(se)) if _finite(se) else 0.0, (hi - lo) / 3.92)
    if spread > 0:
        decimals = -round_se(spread / 10.0**exp)[1]
    else:
        decimals = DIGITS - 1 - _order(max(abs(lo), abs(hi)) / 10.0**exp)
    ends = ", ".join(_fixed(round(v / 10.0**exp, decimals), decimals) for v in (lo, hi))
    return f"[{ends}]{_times(exp)}"


def rounded(x, se) -> str:
    """The value alone to the digit of its SE (a table with the SE in the next column); without
    a usable SE as :func:`value`."""
    if not _finite(x) or not _finite(se) or float(se) <= 0:
        return value(x)
    exp = power(max(abs(float(x)), abs(float(se))))
    decimals = -round_se(abs(float(se)) / 10.0**exp)[1]
    return _fixed(round(float(x) / 10.0**exp, decimals), decimals) + _times(exp)


def estimate(x, se, ci95) -> list[str]:
    """A fitted parameter's cells: 'value ± SE' (to the digit of its SE) and its 95 % interval
    (``ci95`` = (lo, hi); None: '–'), in one power of ten."""
    lo, hi = (None, None) if ci95 is None else ci95
    big = max(abs(float(x)), abs(float(se)) if _finite(se) else 0.0) if _finite(x) else 0.0
    exp = power(big)
    return [value(x, se, exponent=exp), interval(lo, hi, se, exponent=exp)]


def column(values, unit: str, ses=None) -> tuple[str, list[str]]:
    """A table column in one power of ten, written once in its header: ('10⁴ Pa', cells) with
    cells as :func:`value` of value/10ⁿ (± SE/10ⁿ); None or NaN cells '–'. ``unit`` '' for a
    ratio ('10⁴' or '')."""
    ses = [None] * len(values) if ses is None else list(ses)
    exp = common_exponent(values)
    scale = 10.0**exp
    cells = [value(None if v is None else float(v) / scale,
                   None if s is None or not _finite(s) else float(s) / scale, exponent=0)
             for v, s in zip(values, ses, strict=True)]
    head = f"10{str(exp).translate(_SUP)} {unit}".strip() if exp else unit
    return head, cells
