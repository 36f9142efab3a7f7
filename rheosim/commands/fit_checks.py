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
from typing import Any

import numpy as np

from rheosim.errors import FitError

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
            out.append(f"{name} = {v:.3g} {unit} is physically implausible (expected "
                       f"{lo:g}..{hi:g} {unit}): the force does not determine it")
    low, high = bounds if bounds is not None else _default_bounds(time)
    span = math.log(high) - math.log(low) if high > low > 0 else 1.0
    E, c = np.asarray(ff.model.E, float), np.asarray(ff.model.c, float)
    taus = c / E
    for i, tau in enumerate(taus, start=1):
        for b, side in ((low, "lower"), (high, "upper")):
            if tau > 0 and abs(math.log(tau) - math.log(b)) <= BOUND_REL * span:
                out.append(f"τ{i} = c{i}/E{i} = {tau:.3g} s is at the {side} bound of "
                           f"fit.bounds.relaxation_time ({b:.3g} s): widen the bounds or fit "
                           "fewer layers")
    order = np.sort(taus)
    for k in range(order.size - 1):
        if order[k] > 0 and order[k + 1] / order[k] < 1.01:
            out.append(f"two layers share the relaxation time {order[k]:.3g} s (a degenerate "
                       "fit): fit one layer fewer")
            break
    r2 = float(ff.r_squared)
    if not math.isfinite(r2) or r2 < 0.5:
        if ff.viscosity_sum is not None:  # Σc fixed: the force-shape contradiction of §V
            out.append(f"R² = {r2:.3g}: with Σc fixed to {ff.viscosity_sum:.4g} Pa·s the linear "
                       "model cannot explain the force (the paper's force–shape contradiction, "
                       "§V; a dual-moduli fit can do both)")
        else:
            out.append(f"R² = {r2:.3g}: the model does not explain the force (a degenerate "
                       "fit)")
    se = np.asarray(ff.standard_errors, dtype=float)
    undetermined = [n for n, v, s in zip(names, values, se, strict=True)
                    if not math.isfinite(s) or s > 10 * abs(v)]
    if undetermined:
        out.append(f"{', '.join(undetermined)}: standard error over 10× the value or not "
                   "finite; the data do not determine them")
    return out
