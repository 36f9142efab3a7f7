"""Basic elements (Wang & Hirai Eq. 1), their transfer functions, and generalized-model builders.

The four basic elements of Eq. 1 are returned as the equivalent :class:`ParallelModel`:

* spring  σ = Eε                 → ParallelModel(E=(), c=(), spring=E)
* dashpot σ = cε̇                 → ParallelModel(E=(), c=(), dashpot=c)
* Maxwell σ̇ + (E/c)σ = Eε̇        → ParallelModel(E=(E,), c=(c,))
* Kelvin  σ = Eε + cε̇            → ParallelModel(E=(), c=(), dashpot=c, spring=E)

A :class:`TransferFunction` is the modulus Q(s) = σ(s)/ε(s) = num(s)/den(s) of the Laplace
transform, as polynomials with ascending coefficients (numpy.polynomial convention). Networks are
built by polynomial arithmetic only: in parallel the moduli add, in series the compliances add.
This is independent of the paper's closed-form coefficients (constitutive.py) and the tests use it
to check them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from rheosim.errors import ModelError
from rheosim.physics.models import ParallelModel, SerialModel


@dataclass(frozen=True)
class TransferFunction:
    """Modulus Q(s) = num(s)/den(s) of a linear element or network, s in 1/s.

    Parameters
    ----------
    num : ascending coefficients of the numerator, num[k] multiplies s^k (units Pa·s^k).
    den : ascending coefficients of the denominator (den[k] multiplies s^k).
    """

    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "num", tuple(float(v) for v in np.atleast_1d(self.num)))
        object.__setattr__(self, "den", tuple(float(v) for v in np.atleast_1d(self.den)))

    def __call__(self, s):
        """Q(s) in Pa for real or complex s (scalar or array)."""
        return P.polyval(s, self.num) / P.polyval(s, self.den)

    def parallel(self, other: TransferFunction) -> TransferFunction:
        """Parallel connection: equal strain, stresses add, Q = Q1 + Q2."""
        num = P.polyadd(P.polymul(self.num, other.den), P.polymul(other.num, self.den))
        return TransferFunction(num, P.polymul(self.den, other.den))

    def series(self, other: TransferFunction) -> TransferFunction:
        """Series connection: equal stress, strains (compliances) add, 1/Q = 1/Q1 + 1/Q2."""
        den = P.polyadd(P.polymul(self.den, other.num), P.polymul(other.den, self.num))
        return TransferFunction(P.polymul(self.num, other.num), den)


def _positive(value: float, name: str, unit: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ModelError(f"{name} must be a finite positive modulus in {unit}, got {value!r}")
    return v


# --- basic elements (Eq. 1) -------------------------------------------------------------------

def spring(E: float) -> ParallelModel:
    """Elastic element σ = Eε (Eq. 1), E in Pa."""
    return ParallelModel(E=(), c=(), spring=_positive(E, "E", "Pa"))


def dashpot(c: float) -> ParallelModel:
    """Viscous element σ = cε̇ (Eq. 1), c in Pa·s."""
    return ParallelModel(E=(), c=(), dashpot=_positive(c, "c", "Pa·s"))


def maxwell(E: float, c: float) -> ParallelModel:
    """Maxwell element σ̇ + (E/c)σ = Eε̇ (Eq. 1): spring E (Pa) in series with dashpot c (Pa·s)."""
    return ParallelModel(E=(_positive(E, "E", "Pa"),), c=(_positive(c, "c", "Pa·s"),))


def kelvin(E: float, c: float) -> ParallelModel:
    """Kelvin element σ = Eε + cε̇ (Eq. 1): spring E (Pa) parallel to dashpot c (Pa·s)."""
    return ParallelModel(E=(), c=(), dashpot=_positive(c, "c", "Pa·s"),
                         spring=_positive(E, "E", "Pa"))


def spring_transfer(E: float) -> TransferFunction:
    """Q(s) = E."""
    return TransferFunction((E,), (1.0,))


def dashpot_transfer(c: float) -> TransferFunction:
    """Q(s) = c s."""
    return TransferFunction((0.0, c), (1.0,))


def maxwell_transfer(E: float, c: float) -> TransferFunction:
    """Q(s) = E c s / (E + c s): series compliances 1/E + 1/(cs)."""
    return spring_transfer(E).series(dashpot_transfer(c))


def kelvin_transfer(E: float, c: float) -> TransferFunction:
    """Q(s) = E + c s: parallel moduli."""
    return spring_transfer(E).parallel(dashpot_transfer(c))


def transfer_function(model: ParallelModel | SerialModel) -> TransferFunction:
    """Modulus Q(s) of a linear model by polynomial arithmetic of its elements' polynomials.

    Dual-moduli models are not time invariant and have no transfer function (ModelError).
    """
    if isinstance(model, SerialModel):
        parts = [kelvin_transfer(E, c) for E, c in zip(model.E, model.c, strict=True)]
        last = (dashpot_transfer(model.dashpot) if model.spring is None
                else maxwell_transfer(model.spring, model.dashpot))
        tf = last
        for part in parts:
            tf = tf.series(part)
        return tf
    if not isinstance(model, ParallelModel):
        raise ModelError(f"expected a ParallelModel or SerialModel, got {type(model).__name__}")
    if model.is_dual_moduli:
        raise ModelError("a dual-moduli model switches viscosity at the end of holding, so it "
                         "has no transfer function; use model.loading() or model.unloading()")
    parts = [maxwell_transfer(E, c) for E, c in zip(model.E, model.c, strict=True)]
    if model.dashpot > 0.0:
        parts.append(dashpot_transfer(model.dashpot))
    if model.spring > 0.0:
        parts.append(spring_transfer(model.spring))
    tf = parts[0]
    for part in parts[1:]:
        tf = tf.parallel(part)
    return tf


# --- generalized models (Figs. 3-4) from lists of moduli --------------------------------------

def _moduli(E: Sequence[float], c: Sequence[float], kind: str) -> tuple[tuple, tuple]:
    E = tuple(np.atleast_1d(np.asarray(E, dtype=float)))
    c = tuple(np.atleast_1d(np.asarray(c, dtype=float)))
    if len(E) < 1:
        raise ModelError(f"a generalized {kind} model needs n >= 1 elements, got none")
    return E, c


def serial_type1(E: Sequence[float], c: Sequence[float], dashpot: float) -> SerialModel:
    """Serial type 1 (Fig. 3a, Eq. 12): n Kelvin elements (E_i Pa, c_i Pa·s) + dashpot (Pa·s)."""
    E, c = _moduli(E, c, "serial")
    return SerialModel(E=E, c=c, dashpot=dashpot)


def serial_type2(E: Sequence[float], c: Sequence[float], dashpot: float,
                 spring: float) -> SerialModel:
    """Serial type 2 (Fig. 3b, Eq. 13): n Kelvin elements + a Maxwell element.

    The Maxwell element is ``spring`` E_{n+1} (Pa) in series with ``dashpot`` c_{n+1} (Pa·s).
    """
    E, c = _moduli(E, c, "serial")
    return SerialModel(E=E, c=c, dashpot=dashpot, spring=spring)


def parallel_type1(E: Sequence[float], c: Sequence[float], dashpot: float) -> ParallelModel:
    """Parallel type 1 (Fig. 4a, Eq. 16): n Maxwell branches (E_i Pa, c_i Pa·s) + dashpot (Pa·s)."""
    E, c = _moduli(E, c, "parallel")
    return ParallelModel(E=E, c=c, dashpot=_positive(dashpot, "dashpot", "Pa·s"))


def parallel_type2(E: Sequence[float], c: Sequence[float]) -> ParallelModel:
    """Parallel type 2 (Fig. 4b, Eq. 18): n Maxwell branches (E_i Pa, c_i Pa·s)."""
    E, c = _moduli(E, c, "parallel")
    return ParallelModel(E=E, c=c)


def in_parallel(*elements: ParallelModel) -> ParallelModel:
    """Connect elements in parallel (equal strain, stresses add): branches, dashpots and springs
    are collected into one :class:`ParallelModel`, e.g. ``in_parallel(maxwell(E1, c1),
    maxwell(E2, c2), dashpot(c3))`` is the 5-element model of Fig. 2b."""
    if not elements:
        raise ModelError("in_parallel needs at least one element")
    for el in elements:
        if not isinstance(el, ParallelModel):
            raise ModelError(f"in_parallel takes basic elements or parallel models, got "
                             f"{type(el).__name__}")
    return ParallelModel(
        E=sum((el.E for el in elements), ()),
        c=sum((el.c for el in elements), ()),
        dashpot=sum(el.dashpot for el in elements),
        spring=sum(el.spring for el in elements),
        alpha=sum((el.alpha for el in elements), ()),
        dashpot_alpha=sum(el.dashpot_alpha for el in elements),
    )


def in_series(*elements: ParallelModel) -> SerialModel:
    """Connect basic elements in series into a generalized serial model (Fig. 3).

    Accepts any number of Kelvin elements plus exactly one of: a dashpot (type 1), a Maxwell
    element (type 2), or a dashpot and a spring (type 2). Anything else has no generalized serial
    form and raises ModelError (a serial model must contain a free dashpot, §II-A).
    """
    kelvins: list[tuple[float, float]] = []
    dashpots: list[float] = []
    springs: list[float] = []
    for el in _flatten(elements):
        if not isinstance(el, ParallelModel) or el.is_dual_moduli:
            raise ModelError(f"in_series takes linear basic elements, got {el!r}")
        if el.n == 0 and el.dashpot > 0 and el.spring > 0:
            kelvins.append((el.spring, el.dashpot))
        elif el.n == 0 and el.dashpot > 0:
            dashpots.append(el.dashpot)
        elif el.n == 0:
            springs.append(el.spring)
        elif el.n == 1 and el.dashpot == 0 and el.spring == 0:
            dashpots.append(el.c[0])
            springs.append(el.E[0])
        else:
            raise ModelError(f"in_series takes basic elements (spring, dashpot, Maxwell, Kelvin), "
                             f"got a parallel model with {el.n} branches")
    if not dashpots:
        raise ModelError("a serial model needs a free dashpot (or a Maxwell element) in series: "
                         "without one it has no residual deformation and is not a generalized "
                         "serial model")
    # Dashpots in series add compliances 1/c; springs in series add 1/E.
    c_series = 1.0 / sum(1.0 / d for d in dashpots)
    E_series = 1.0 / sum(1.0 / s for s in springs) if springs else None
    return SerialModel(E=tuple(k[0] for k in kelvins), c=tuple(k[1] for k in kelvins),
                       dashpot=c_series, spring=E_series)


def _flatten(elements: Iterable) -> Iterable:
    for el in elements:
        if isinstance(el, list | tuple):
            yield from _flatten(el)
        else:
            yield el
