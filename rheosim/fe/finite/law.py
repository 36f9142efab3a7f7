"""The physics law (rheosim.physics.finite_strain.FiniteLaw) as the engine's PointMaterial.

Plane strain and axisymmetric sections pass f (n, 5) to ``respond`` as it is (F_zz = 1, or
the hoop stretch from the kinematics). Plane stress: the law solves P_zz(f, F_zz) = 0 per point
and returns the statically condensed in-plane tangent A_ii − A_iz A_zi/A_zz
(``plane_stress_response``); here it is embedded in the 5-component convention with P_zz = 0
and a zero zz row and column, so the kinematics (whose F_zz row is zero in plane stress) need
not know. The last solved F_zz per point is the next call's starting guess (a cache, not a
state: any guess converges; a good one saves local iterations); likewise, in every section,
the branches' b_e of the last call with the same β starts the local flow solve of the next
(the next global Newton iterate, or the next step), by a Newton step from it in b_tr.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rheosim.fe.finite.material import PointResponse
from rheosim.physics.finite_strain import (
    FiniteLaw,
    initial_state,
    plane_stress_response,
    respond_deferred,
)


@dataclass(frozen=True, eq=False)
class LawMaterial:
    """A :class:`FiniteLaw` on a section ("plane-strain", "plane-stress", "axisymmetric")."""

    law: FiniteLaw
    section: str
    _fzz: dict = field(default_factory=dict, repr=False)
    _be: dict = field(default_factory=dict, repr=False)

    @property
    def state_size(self) -> int:
        return self.law.state_size

    @property
    def shortest_time(self) -> float:
        """The shortest Maxwell relaxation time c_i/E_i in s (inf without branches)."""
        tau = self.law.model.relaxation_times
        return float(tau.min()) if tau.size else float("inf")

    def initial_state(self, n: int) -> np.ndarray:
        return initial_state(self.law, n)

    def last_be(self, s_pred: np.ndarray, beta: float):
        """The branches' b_e of the last call if it had this β, else None: a start for the local
        solve (a rheosim.physics._finite_flow.LocalStart, with its b_tr and factors). The local
        problem R(b_e; b_tr, β) = 0 depends on s_pred only through b_tr = F s_pred Fᵀ, so a call
        of an earlier step with the same β starts it as well as the previous Newton iterate's
        (``s_pred`` is kept in the signature for the callers)."""
        last = self._be.get("last")
        return last[2] if last is not None and last[1] == beta else None

    def respond(self, f: np.ndarray, s_pred: np.ndarray, beta: float) -> PointResponse:
        if self.section != "plane-stress":
            # the last b_e with this β starts the next local solve (held by reference, so
            # never stale)
            # the tangent is deferred: only the iterates Newton factorizes need it
            r, be, tangent = respond_deferred(self.law, f, s_pred, beta,
                                              self.last_be(s_pred, beta))
            self._be["last"] = (s_pred, beta, be) if be is not None else None
            return PointResponse(r.P, None, r.state, deferred=tangent)
        guess = self._fzz.get("last")
        if guess is not None and guess.shape[0] != f.shape[0]:
            guess = None
        r, fzz = plane_stress_response(self.law, f[:, :4], s_pred, beta, fzz_guess=guess)
        self._fzz["last"] = fzz
        n = f.shape[0]
        P = np.zeros((n, 5))
        P[:, :4] = r.P
        A = np.zeros((n, 5, 5))
        A[:, :4, :4] = r.A
        return PointResponse(P, A, r.state, fzz)
