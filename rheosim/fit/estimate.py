"""One estimate type for every fit: :class:`Estimate` (value, SE, 95 % interval, unit).

Every fit result (``ForceFit``, ``JointFit``, ``DualFit``, ``ShapeFit``, ``LoopFit`` of the FE
loop and the 1D-contact fit, ``TextureProfile``) gives its estimated quantities as a mapping
name → :class:`Estimate` (its ``estimates`` property) and writes them to its fit-file block
through :meth:`Estimate.to_dict`; :mod:`rheosim.io.fitfiles` reads them back into the same type
with :meth:`Estimate.from_dict` (lmfit's one ``Parameter`` for every method, STYLE.md).

On disk an estimate is ``{value, standard_error, ci95: [low, high], unit}`` (SI; ``unit``
omitted when dimensionless or unknown, ``standard_error``/``ci95`` null when not given): the
``fit.*.parameters`` mappings of fit files.

Two interval rules are used, named here once:

* :func:`from_arrays` takes intervals already built by the fit (log space for the log-parameter
  fits: ``rheosim.fit.stats.log_interval``);
* :meth:`Estimate.normal`: value ± z·√(SE² + u_mesh²), z = 1.959964 (the shape fit's γ, Σc, g:
  the statistical SE and the mesh's standard uncertainty in quadrature).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

#: Two-sided 95 % quantile of the standard normal distribution.
Z95 = 1.959964

#: SI units of the fit parameters by name stem (E1 → E → Pa).
UNITS = {"E": "Pa", "c": "Pa·s", "alpha": "Pa·s", "c_d": "Pa·s", "E_s": "Pa", "poisson": "1",
         "viscosity_sum": "Pa·s", "g": "m", "unloading_c": "Pa·s", "alpha_d": "Pa·s",
         "unloading_c_d": "Pa·s", "w": "1"}


def parameter_unit(name: str) -> str:
    """SI unit of a fit parameter name: E1 → Pa, c2 → Pa·s, alpha1 → Pa·s, c_d, E_s, g…"""
    if name in UNITS:
        return UNITS[name]
    stem = name.rstrip("0123456789")
    return UNITS.get(stem, "")


class FieldError(ValueError):
    """A malformed field of an estimate: ``field`` is its key ("" for the estimate itself)."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def _number(value) -> float:
    if isinstance(value, bool) or value is None:
        raise ValueError(f"expected a number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Estimate:
    """An estimated quantity: value, standard error and 95 % interval (None: not given), unit.

    ``to_dict()`` gives the fit files' ``{value, standard_error, ci95: [lo, hi]}`` mapping plus
    ``unit`` (when not empty); ``from_dict`` reads it back (``unit`` optional).
    """

    value: float
    standard_error: float | None = None
    ci95: tuple[float, float] | None = None
    unit: str = ""

    def to_dict(self) -> dict:
        """Plain floats for YAML/JSON (None stays None)."""
        out: dict[str, Any] = {
            "value": float(self.value),
            "standard_error": None if self.standard_error is None else float(self.standard_error),
            "ci95": None if self.ci95 is None else [float(self.ci95[0]), float(self.ci95[1])]}
        if self.unit:
            out["unit"] = self.unit
        return out

    @classmethod
    def from_dict(cls, data: Mapping, unit: str = "") -> Estimate:
        """From ``{value, standard_error?, ci95?: [lo, hi], unit?}`` (:class:`FieldError`, a
        ValueError naming the key, if malformed); ``unit`` is the default unit."""
        if not isinstance(data, Mapping) or "value" not in data:
            raise FieldError("", "expected a mapping with a value")
        se, ci = data.get("standard_error"), data.get("ci95")
        if ci is not None and (not isinstance(ci, list | tuple) or len(ci) != 2):
            raise FieldError("ci95", f"expected [low, high], got {ci!r}")

        def number(field: str, v):
            try:
                return _number(v)
            except (TypeError, ValueError):
                raise FieldError(field, f"expected a number, got {v!r}") from None

        return cls(value=number("value", data["value"]),
                   standard_error=None if se is None else number("standard_error", se),
                   ci95=None if ci is None else (number("ci95", ci[0]), number("ci95", ci[1])),
                   unit=str(data.get("unit", unit)))

    @classmethod
    def normal(cls, value: float, se: float | None, mesh_se: float = 0.0,
               unit: str = "") -> Estimate:
        """Value ± Z95·√(SE² + u_mesh²) (module docstring); no interval without an SE."""
        if se is None:
            return cls(float(value), None, None, unit)
        half = Z95 * math.hypot(float(se), float(mesh_se))
        return cls(float(value), float(se), (float(value) - half, float(value) + half), unit)


def from_arrays(names: Iterable[str], values, standard_errors, ci95_low,
                ci95_high) -> dict[str, Estimate]:
    """name → :class:`Estimate` of a fit's parallel arrays (SI; units from the names)."""
    return {str(n): Estimate(float(v), float(se), (float(lo), float(hi)), parameter_unit(str(n)))
            for n, v, se, lo, hi in zip(names, values, standard_errors, ci95_low, ci95_high,
                                        strict=True)}


def to_block(estimates: Mapping[str, Estimate]) -> dict[str, dict]:
    """A fit file's ``parameters`` mapping: name → :meth:`Estimate.to_dict`."""
    return {name: e.to_dict() for name, e in estimates.items()}


def from_block(block: Mapping) -> dict[str, Estimate]:
    """Inverse of :func:`to_block` (units from the names where the block has none)."""
    return {str(n): Estimate.from_dict(item, parameter_unit(str(n))) for n, item in block.items()}
