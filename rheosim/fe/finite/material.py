"""What the finite-strain engine asks of a material: one point-wise implicit update.

The engine (rheosim.fe.finite.stepper) evaluates the material once per Newton iteration at all
integration points at once, with the shared conventions (docs/finite_strain.md): f (n, 5) =
(F_xx, F_xy, F_yx, F_yy, F_zz), P (n, 5) in the same order, A = dP/df (n, 5, 5), internal
variables flat (n, S) updated implicitly by s = s_pred + β ṡ(s) (β = 2h/3 for BDF2, h for
backward Euler; the engine forms s_pred).

:class:`PointMaterial` is that contract; :class:`LawMaterial` adapts a
``rheosim.physics.finite_strain.FiniteLaw`` to it (plane stress through the law's local
P_zz = 0 solve and condensed tangent). Tests may pass any object with the same methods (e.g. a
hyperelastic neo-Hookean with an analytic tangent).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np


class PointResponse:
    """Stress P (n, 5) in Pa, consistent tangent A = dP/df (n, 5, 5) in Pa (at fixed s_pred),
    and the updated internal variables (n, S). Plane stress: P_zz = 0, A condensed onto the
    in-plane components (its zz row and column zero), ``f_zz`` the solved F_zz (n,); else None.

    ``deferred``: a function computing A on first use instead (A None): a Newton iterate whose
    tangent is never factorized (chord steps, the convergence test, line-search trials) then
    costs the stress alone."""

    __slots__ = ("P", "_A", "state", "f_zz", "_deferred")

    def __init__(self, P: np.ndarray, A: np.ndarray | None, state: np.ndarray,
                 f_zz: np.ndarray | None = None,
                 deferred: Callable[[], np.ndarray] | None = None) -> None:
        self.P, self._A, self.state, self.f_zz, self._deferred = P, A, state, f_zz, deferred

    @property
    def A(self) -> np.ndarray:
        if self._A is None:
            self._A, self._deferred = self._deferred(), None
        return self._A


@runtime_checkable
class PointMaterial(Protocol):
    """The material contract of the engine (module docstring)."""

    @property
    def state_size(self) -> int:
        """S, the number of internal variables per point."""
        ...

    @property
    def shortest_time(self) -> float:
        """The shortest relaxation time in s (inf for none): the first step's scale."""
        ...

    def initial_state(self, n: int) -> np.ndarray:
        """The internal variables of the undeformed, relaxed body, (n, S)."""
        ...

    def respond(self, f: np.ndarray, s_pred: np.ndarray, beta: float) -> PointResponse:
        """The implicit update at f (n, 5) from s_pred (n, S) with step weight β (s)."""
        ...
