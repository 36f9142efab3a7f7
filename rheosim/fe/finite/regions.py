"""Material regions at finite strain: one PointMaterial made of a material per element set.

A layered product (a crust on a crumb, a filling in a shell) is a body whose elements carry
different laws. :class:`RegionMaterial` holds the element sets (disjoint, covering the body)
and each set's material (rheosim.fe.finite.law.LawMaterial, or any PointMaterial), and answers
the engine's point-wise update by answering each set's and stitching the results: P and the
internal variables row by row, the deferred tangent likewise when asked for. The internal
variables of a set with fewer of them (fewer Maxwell branches, no dashpot) fill the first
columns of the state and leave the rest at zero, so the state array stays (n_el, S_max).

The engine knows nothing of the regions beyond this contract; the commands build one
RegionMaterial per phase from the body's regions (loading and unloading viscosities, Eq. 36).
Direct-differentiation sensitivities are not available for it (a fit of regions at finite
strain is refused by its command).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.errors import ModelError
from rheosim.fe.finite.material import PointResponse


@dataclass(frozen=True, eq=False)
class RegionMaterial:
    """Materials on disjoint element sets that cover the body's ``n_elements`` triangles:
    ``parts`` = ((element indices, PointMaterial), …)."""

    parts: tuple
    n_elements: int

    def __post_init__(self) -> None:
        owner = np.full(self.n_elements, -1)
        for k, (elements, _) in enumerate(self.parts):
            el = np.asarray(elements, dtype=np.int64)
            if el.size == 0 or el.min() < 0 or el.max() >= self.n_elements:
                raise ModelError(f"region {k}: element indices must lie in [0, "
                                 f"{self.n_elements}) and be at least one")
            if np.any(owner[el] >= 0):
                raise ModelError(f"region {k} shares elements with region "
                                 f"{int(owner[el][owner[el] >= 0][0])}; expected disjoint sets")
            owner[el] = k
        if np.any(owner < 0):
            raise ModelError(f"{int(np.count_nonzero(owner < 0))} elements belong to no region; "
                             "expected the regions to cover the body")

    @property
    def state_size(self) -> int:
        return max(m.state_size for _, m in self.parts)

    @property
    def shortest_time(self) -> float:
        return min(m.shortest_time for _, m in self.parts)

    def initial_state(self, n: int) -> np.ndarray:
        if n != self.n_elements:
            raise ModelError(f"the regions cover {self.n_elements} elements, not {n}")
        s = np.zeros((n, self.state_size))
        for el, m in self.parts:
            s[el, :m.state_size] = m.initial_state(len(el))
        return s

    def respond(self, f: np.ndarray, s_pred: np.ndarray, beta: float) -> PointResponse:
        n = f.shape[0]
        P = np.zeros((n, 5))
        state = np.zeros((n, self.state_size))
        fzz = None
        answers = []
        for el, m in self.parts:
            r = m.respond(f[el], s_pred[el, :m.state_size], beta)
            P[el] = r.P
            state[el, :m.state_size] = r.state
            if r.f_zz is not None:
                fzz = np.ones(n) if fzz is None else fzz
                fzz[el] = r.f_zz
            answers.append((el, r))

        def tangent() -> np.ndarray:
            A = np.zeros((n, 5, 5))
            for el, r in answers:
                A[el] = r.A
            return A

        return PointResponse(P, None, state, fzz, deferred=tangent)
