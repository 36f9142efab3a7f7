"""Generalized serial and parallel spring-dashpot models (Wang & Hirai, §II, Figs. 2-4).

Plain frozen dataclasses holding moduli in SI units: Young's moduli ``E`` in Pa, viscous moduli
``c`` in Pa·s, dual-moduli offsets ``alpha`` in Pa·s. They know nothing of meshes or files.

* :class:`ParallelModel` — n Maxwell branches in parallel, optionally with a parallel dashpot
  (``dashpot > 0``: parallel type 1, Eqs. 15-17; otherwise parallel type 2, Eqs. 18-19) and an
  optional parallel (equilibrium) spring (beyond the paper). Each branch may carry a dual-moduli
  viscous element (Eqs. 35-36): viscosity ``c_i + alpha_i`` up to the end of holding and
  ``c_i - alpha_i`` after it.
* :class:`SerialModel` — n Kelvin elements in series with a dashpot (serial type 1, Eqs. 2-12) or
  with a Maxwell element (serial type 2, Eqs. 13-14, when ``spring`` is given).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import isfinite

import numpy as np

from rheosim.errors import ModelError


def _as_tuple(values, name: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in np.atleast_1d(np.asarray(values, dtype=float)))
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be a list of numbers, got {values!r}") from exc
    return out


def _check_positive(values: tuple[float, ...], name: str, unit: str) -> None:
    for i, v in enumerate(values):
        if not isfinite(v) or v <= 0.0:
            raise ModelError(f"{name}[{i}] must be a finite positive modulus in {unit}, got {v!r}")


@dataclass(frozen=True)
class ParallelModel:
    """Generalized parallel model: Maxwell branches (E_i, c_i) in parallel.

    Parameters
    ----------
    E : Young's moduli of the Maxwell springs, Pa, shape (n,).
    c : viscous moduli of the Maxwell dashpots, Pa·s, shape (n,).
    dashpot : viscous modulus c_{n+1} of a parallel dashpot, Pa·s (0 = none; > 0 = type 1).
    spring : Young's modulus of a parallel equilibrium spring, Pa (0 = none; beyond the paper).
    alpha : dual-moduli offsets α_i, Pa·s, shape (n,) (Eqs. 35-36); all zero = linear model.
        Branch viscosity is c_i + α_i for t <= t_p + t_h and c_i − α_i after; |α_i| < c_i.
    dashpot_alpha : dual-moduli offset of the parallel dashpot, Pa·s; |dashpot_alpha| < dashpot.
    """

    E: tuple[float, ...]
    c: tuple[float, ...]
    dashpot: float = 0.0
    spring: float = 0.0
    alpha: tuple[float, ...] = field(default=())
    dashpot_alpha: float = 0.0

    def __post_init__(self) -> None:
        E = _as_tuple(self.E, "E")
        c = _as_tuple(self.c, "c")
        if len(E) != len(c):
            raise ModelError(f"E and c must have the same length, got {len(E)} and {len(c)}")
        has_alpha = len(np.atleast_1d(self.alpha)) > 0
        alpha = _as_tuple(self.alpha, "alpha") if has_alpha else (0.0,) * len(E)
        if len(alpha) != len(E):
            raise ModelError(f"alpha must have one entry per branch ({len(E)}), got {len(alpha)}")
        _check_positive(E, "E", "Pa")
        _check_positive(c, "c", "Pa·s")
        for i, (ci, ai) in enumerate(zip(c, alpha, strict=True)):
            if not isfinite(ai) or abs(ai) >= ci:
                raise ModelError(
                    f"alpha[{i}] = {ai!r} Pa·s must satisfy |alpha| < c = {ci!r} Pa·s so that both "
                    "dual-moduli viscosities c+alpha and c-alpha stay positive"
                )
        for name, v in (("dashpot", self.dashpot), ("spring", self.spring)):
            if not isfinite(float(v)) or float(v) < 0.0:
                raise ModelError(f"{name} must be >= 0 (0 means absent), got {v!r}")
        da = float(self.dashpot_alpha)
        if da != 0.0 and not abs(da) < float(self.dashpot):
            raise ModelError(
                f"dashpot_alpha = {da!r} Pa·s must satisfy |dashpot_alpha| < dashpot = "
                f"{float(self.dashpot)!r} Pa·s"
            )
        if len(E) == 0 and float(self.dashpot) == 0.0 and float(self.spring) == 0.0:
            raise ModelError("a parallel model needs at least one branch, dashpot or spring")
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "dashpot", float(self.dashpot))
        object.__setattr__(self, "spring", float(self.spring))
        object.__setattr__(self, "dashpot_alpha", da)

    @property
    def n(self) -> int:
        """Number of Maxwell branches."""
        return len(self.E)

    @property
    def relaxation_times(self) -> np.ndarray:
        """τ_i = c_i / E_i in s (loading-phase viscosities), shape (n,)."""
        return np.asarray(self.c) / np.asarray(self.E)

    @property
    def relaxation_rates(self) -> np.ndarray:
        """r_i = E_i / c_i in 1/s (loading-phase viscosities), shape (n,) (paper's r_i, Eq. 4)."""
        return np.asarray(self.E) / np.asarray(self.c)

    @property
    def viscosity_sum(self) -> float:
        """Σ c_i including the parallel dashpot, Pa·s (the denominator of Eq. 27)."""
        return float(np.sum(self.c) + self.dashpot)

    @property
    def is_dual_moduli(self) -> bool:
        """True when any branch (or the dashpot) has a non-zero dual-moduli offset α."""
        return any(a != 0.0 for a in self.alpha) or self.dashpot_alpha != 0.0

    def loading(self) -> ParallelModel:
        """The linear model in force up to the end of holding: c_i + α_i (Eq. 36, κ=1)."""
        return ParallelModel(
            E=self.E,
            c=tuple(np.asarray(self.c) + np.asarray(self.alpha)),
            dashpot=self.dashpot + self.dashpot_alpha,
            spring=self.spring,
        )

    def unloading(self) -> ParallelModel:
        """The linear model in force after holding: viscosities c_i − α_i (Eq. 36, κ=−1)."""
        return ParallelModel(
            E=self.E,
            c=tuple(np.asarray(self.c) - np.asarray(self.alpha)),
            dashpot=self.dashpot - self.dashpot_alpha,
            spring=self.spring,
        )


@dataclass(frozen=True)
class SerialModel:
    """Generalized serial model: Kelvin elements (E_i, c_i) in series with a dashpot or a Maxwell.

    Parameters
    ----------
    E : Young's moduli of the Kelvin springs, Pa, shape (n,).
    c : viscous moduli of the Kelvin dashpots, Pa·s, shape (n,).
    dashpot : viscous modulus c_{n+1} of the series dashpot, Pa·s (> 0; it causes the residual
        deformation).
    spring : Young's modulus E_{n+1} of the series spring, Pa. ``None`` = serial type 1
        (Fig. 3a, Eq. 12); a value = serial type 2 (Fig. 3b, Eq. 13): the series dashpot and this
        spring form a Maxwell element.
    """

    E: tuple[float, ...]
    c: tuple[float, ...]
    dashpot: float
    spring: float | None = None

    def __post_init__(self) -> None:
        E = _as_tuple(self.E, "E") if len(np.atleast_1d(self.E)) else ()
        c = _as_tuple(self.c, "c") if len(np.atleast_1d(self.c)) else ()
        if len(E) != len(c):
            raise ModelError(f"E and c must have the same length, got {len(E)} and {len(c)}")
        _check_positive(E, "E", "Pa")
        _check_positive(c, "c", "Pa·s")
        _check_positive((float(self.dashpot),), "dashpot", "Pa·s")
        if self.spring is not None:
            _check_positive((float(self.spring),), "spring", "Pa")
            object.__setattr__(self, "spring", float(self.spring))
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "dashpot", float(self.dashpot))

    @property
    def n(self) -> int:
        """Number of Kelvin elements."""
        return len(self.E)

    @property
    def type(self) -> int:
        """1 for n Kelvin + dashpot (Fig. 3a), 2 for n Kelvin + Maxwell (Fig. 3b)."""
        return 1 if self.spring is None else 2

    @property
    def retardation_rates(self) -> np.ndarray:
        """r_i = E_i / c_i of the Kelvin elements in 1/s (Eq. 4), shape (n,)."""
        return np.asarray(self.E) / np.asarray(self.c)
