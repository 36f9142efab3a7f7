"""The finite-strain law's data: :class:`Stiffening`, :class:`FiniteLaw`, :class:`Response`.

See :mod:`rheosim.physics.finite_strain` for the equations; this module only validates and holds
the constants (plain frozen dataclasses, SI units).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import isfinite

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics.models import ParallelModel

LAWS = ("neo-hookean", "mooney-rivlin")
_IDENTITY = np.array([1.0, 1.0, 1.0, 0.0])     # (xx, yy, zz, xy)


class LocalUpdateError(ModelError):
    """The local flow update of a Maxwell branch did not converge (step too large or F extreme)."""


@dataclass(frozen=True)
class Stiffening:
    """The elastic law of every branch and the spring.

    Parameters
    ----------
    law : "neo-hookean" (default) or "mooney-rivlin".
    w : fraction of the shear modulus on the Ī₂ term of Mooney–Rivlin, 0 ≤ w < 1 (dimensionless);
        must be 0 for "neo-hookean".
    """

    law: str = "neo-hookean"
    w: float = 0.0

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ModelError(f"stiffening law must be one of {LAWS}, got {self.law!r}")
        w = float(self.w)
        if not isfinite(w) or not 0.0 <= w < 1.0:
            raise ModelError(f"Mooney-Rivlin fraction w must lie in [0, 1), got {self.w!r}")
        if self.law == "neo-hookean" and w != 0.0:
            raise ModelError(f"w = {w!r} applies only to law 'mooney-rivlin' "
                             "(neo-hookean has w = 0)")
        object.__setattr__(self, "w", w)

    @property
    def mooney_rivlin(self) -> bool:
        return self.law == "mooney-rivlin"


@dataclass(frozen=True)
class FiniteLaw:
    """A parallel model at finite strain.

    Parameters
    ----------
    model : the (single-phase) parallel model; for dual moduli pass ``model.loading()`` or
        ``model.unloading()``.
    poisson : the body's Poisson ratio γ, −1 < γ < 0.5 (dimensionless).
    stiffening : the elastic law (:class:`Stiffening`).
    """

    model: ParallelModel
    poisson: float
    stiffening: Stiffening = Stiffening()

    def __post_init__(self) -> None:
        if not isinstance(self.model, ParallelModel):
            raise ModelError("a finite-strain law needs a ParallelModel, got "
                             f"{type(self.model).__name__}")
        if self.model.is_dual_moduli:
            raise ModelError("a finite-strain law takes one phase of a dual-moduli model: pass "
                             "model.loading() or model.unloading()")
        g = float(self.poisson)
        if not isfinite(g) or not -1.0 < g < 0.5:
            raise ModelError(f"Poisson's ratio must lie in (-1, 0.5), got {self.poisson!r}")
        if not isinstance(self.stiffening, Stiffening):
            raise ModelError(f"stiffening must be a Stiffening, got {self.stiffening!r}")
        object.__setattr__(self, "poisson", g)

    @property
    def n_branches(self) -> int:
        return self.model.n

    @property
    def has_dashpot(self) -> bool:
        return self.model.dashpot > 0.0

    @property
    def state_size(self) -> int:
        """S = 4 per Maxwell branch + 4 for the dashpot's Green–Lagrange strain."""
        return 4 * self.model.n + (4 if self.has_dashpot else 0)

    @property
    def lame_per_modulus(self) -> tuple[float, float]:
        """(λ/E, μ/E) of the 3D isotropic tensor C1(γ)."""
        g = self.poisson
        return g / ((1 + g) * (1 - 2 * g)), 1.0 / (2 * (1 + g))


@dataclass(frozen=True)
class Response:
    """The update at n points.

    P : (n, 5) first Piola–Kirchhoff stress, Pa. A : (n, 5, 5) consistent tangent dP/df at fixed
    s_pred, Pa. state : (n, S) updated internal variables. dP_dpred (n, 5, S), dstate_df
    (n, S, 5), dstate_dpred (n, S, S): sensitivity blocks (None unless asked for).
    """

    P: np.ndarray
    A: np.ndarray
    state: np.ndarray
    dP_dpred: np.ndarray | None = None
    dstate_df: np.ndarray | None = None
    dstate_dpred: np.ndarray | None = None


def initial_state(law: FiniteLaw, n: int) -> np.ndarray:
    """(n, S): C_v⁻¹ = I in every branch, dashpot strain 0."""
    blocks = [np.tile(_IDENTITY, (n, law.n_branches))]
    if law.has_dashpot:
        blocks.append(np.zeros((n, 4)))
    return np.concatenate(blocks, axis=1)
