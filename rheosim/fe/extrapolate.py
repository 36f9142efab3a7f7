"""Continuum limit of the quasi-static push: nested uniform refinement and Richardson extrapolation.

The quantities the fits take from the mesh — the plate-force factor g (Eqs. 31-32) and the unit
push field v̂ at the markers (held shape, Eq. 34) — carry the mesh's discretisation error. On the
stick plate they converge slowly: the plate edges are stress singularities (r^{-1/2}, slightly
oscillatory for a bonded edge), and g, a stiffness (energy) functional, converges as h^1 in the
limit, with a large h^2 term before it. Measured on the 60 × 20 mm block with a 20 mm stick
plate at γ = 0.42 (40 × 20 crossed base, levels h, h/2, …, h/16): observed orders 0.52, 0.71,
0.95 between successive levels, and g on 40 × 20 is 2.8 % above the limit.

Method. Solve on the given mesh and on its nested uniform refinements (``refine_uniform``: each
triangle into four, the same boundary and the same discrete plate), h, h/2, h/4, and eliminate
the error terms h^1 and h^2 from the three values (:func:`richardson`, orders ``ORDERS``). The
expansion Q_h = Q + a h + b h^2 + … is the energy-functional expansion of a corner/edge
singularity of exponent 1/2 plus the smooth part; the remaining error is the next term. The
same extrapolation is applied to v̂ at fixed points (the markers), coordinate by coordinate.

Uncertainty. The standard uncertainty of an extrapolated value is taken as ``SAFETY`` (3) times
the change from the first-order estimate of the two finest levels (2 Q_{h/4} − Q_{h/2}) to the
two-term one: 3·|Q_{12} − Q_1|, the size of the h^2 term the first-order estimate leaves in
with the safety factor of a grid convergence index whose orders are assumed rather than
observed. Measured against independent references 4-16 × finer (tests/fit/test_continuum.py):
g's two-term error on 40 × 20 and 30 × 10 meshes is 0.01-0.2 %, within |Q_{12} − Q_1| itself;
for γ (through the marker field, which near the plate edges converges more slowly) the error
reached 2-3 × |γ_{12} − γ_1| on a 30 × 10 mesh, hence the factor.

Cost: the three levels have 1, 4 and 16 times the base mesh's elements; the h/4 solve dominates
(banded Cholesky after RCM; 51,682 dofs in 0.7 s on this project's 2-core machine).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from rheosim.fe.mesh import locate_points
from rheosim.fe.quasistatic import QuasiStatic

#: Orders of the error terms eliminated (h^1: plate-edge singularity; h^2: the smooth part).
ORDERS: tuple[float, ...] = (1.0, 2.0)
#: Number of mesh levels (the given mesh and its refinements): one more than len(ORDERS).
N_LEVELS = len(ORDERS) + 1


def richardson(values: np.ndarray, orders: Sequence[float] = ORDERS) -> np.ndarray:
    """Extrapolate values on meshes h, h/2, h/4, … to h → 0, eliminating h^p for p in ``orders``.

    Parameters
    ----------
    values : array (L, ...) with L ≥ len(orders) + 1, finest level last (cell size halved from
        one level to the next). orders : exponents of the error terms, eliminated in turn.

    Returns
    -------
    the extrapolated value, shape ``values.shape[1:]`` (from the finest len(orders) + 1 levels).
    Each elimination is T ← (2^p T_{k+1} − T_k)/(2^p − 1), exact for Q + Σ a_p h^p.
    """
    T = np.asarray(values, dtype=float)
    if T.shape[0] < len(orders) + 1:
        raise ValueError(f"need {len(orders) + 1} levels for orders {tuple(orders)}, "
                         f"got {T.shape[0]}")
    T = T[-(len(orders) + 1):]
    for p in orders:
        f = 2.0 ** float(p)
        T = (f * T[1:] - T[:-1]) / (f - 1.0)
    return T[-1]


#: Safety factor on |Q_{12} − Q_1| (Roache's grid convergence index uses 1.25 with an observed
#: order and 3 without one; the expansion's orders are assumed here, not observed: 3).
SAFETY = 3.0


def extrapolation_uncertainty(values: np.ndarray) -> np.ndarray:
    """Standard uncertainty SAFETY·|Q_{12} − Q_1| of :func:`richardson` (module docstring)."""
    return SAFETY * np.abs(richardson(values, ORDERS) - richardson(values, ORDERS[:1]))


def observed_order(values: Sequence[float]) -> float:
    """Observed order log2((Q_{L-2} − Q_{L-1}) / (Q_{L-1} − Q_L)) of the finest three levels."""
    q = np.asarray(values, dtype=float)
    d1, d2 = q[-3] - q[-2], q[-2] - q[-1]
    if d1 == 0.0 or d2 == 0.0 or d1 / d2 <= 0.0:
        return float("nan")
    return float(np.log2(d1 / d2))


@dataclass(frozen=True)
class ContinuumPush:
    """The quasi-static push at one Poisson's ratio on every level and extrapolated.

    ``g`` (m) and ``field`` (v̂ at the points, (m, 2), dimensionless per unit plate displacement)
    are the continuum estimates; ``g_uncertainty`` and ``field_uncertainty`` their standard
    uncertainties (module docstring); ``g_levels`` and ``field_levels`` ((L, m, 2)) the values on
    the given mesh (index 0) and its refinements.
    """

    poisson: float
    g: float
    g_uncertainty: float
    field: np.ndarray
    field_uncertainty: np.ndarray
    g_levels: tuple[float, ...]
    field_levels: np.ndarray

    @property
    def g_order(self) -> float:
        """Observed order of g over the levels."""
        return observed_order(self.g_levels)


@dataclass(frozen=True, eq=False)
class RefinementLevels:
    """Quasi-static solvers on a mesh and its nested uniform refinements, built once.

    Use :meth:`build`. Every level keeps the given mesh's discrete plate (the x-extent of its
    plate nodes), contact, floor and thickness, so the levels differ only in resolution.
    """

    levels: tuple[QuasiStatic, ...]
    _operators: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, quasi: QuasiStatic, n_levels: int = N_LEVELS) -> RefinementLevels:
        """The given solver and n_levels − 1 uniform refinements of its mesh."""
        levels = [quasi]
        for _ in range(int(n_levels) - 1):
            levels.append(levels[-1].refined())
        return cls(tuple(levels))

    @property
    def base(self) -> QuasiStatic:
        """The solver of the given mesh."""
        return self.levels[0]

    def _operator(self, level: int, points: np.ndarray) -> sparse.csr_matrix:
        key = (level, points.tobytes())
        if key not in self._operators:
            if len(self._operators) > 32:
                self._operators.clear()
            mesh = self.levels[level].mesh
            elem, bary = locate_points(mesh, points)
            rows = np.repeat(np.arange(len(points)), 3)
            self._operators[key] = sparse.csr_matrix(
                (bary.ravel(), (rows, mesh.triangles[elem].ravel())),
                shape=(len(points), mesh.n_nodes))
        return self._operators[key]

    def push(self, poisson: float, points: np.ndarray | None = None) -> ContinuumPush:
        """g and v̂ at ``points`` ((m, 2) in m, inside the body) on every level, extrapolated."""
        pts = np.zeros((0, 2)) if points is None else np.asarray(points, dtype=float)
        g = np.array([q.plate_force_factor(poisson) for q in self.levels])
        fields = np.array([self._operator(k, pts) @ q.push_velocity(poisson, 1.0)
                           for k, q in enumerate(self.levels)]).reshape(len(self.levels), -1, 2)
        return ContinuumPush(
            poisson=float(poisson), g=float(richardson(g)),
            g_uncertainty=float(extrapolation_uncertainty(g)),
            field=richardson(fields), field_uncertainty=extrapolation_uncertainty(fields),
            g_levels=tuple(float(v) for v in g), field_levels=fields)
