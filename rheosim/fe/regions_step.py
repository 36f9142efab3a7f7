"""The implicit step of a body with several materials (regions), each its own parallel model.

A layer is (material r, branch i): a Maxwell layer of material r's model or its parallel
spring. With P_r = M_γ^r v⁺ (M_γ^r the stiffness per unit modulus of material r's elements, m)
the step y⁺ = ŷ + β f(y⁺) of rheosim.fe.stepping reads

    u⁺ = û + β v⁺,   F_{r,i}⁺ = ω_{r,i} F̂_{r,i} + δ_{r,i} P_r,   R̂ = Σ ω F̂   (N),
    (M/β + Σ_r k_r M_γ^r) v⁺ = M v̂/β − R̂ + A λ,   k_r = Σ_i δ_{r,i} + c_d^r   (Pa·s),

(the system scaled by s = 1/β). The single-material trick (P from the solved equations) does
not separate the materials' P_r, so each is one sparse product M_γ^r v⁺ per step (all rows:
every layer force is then exact on every row, the constrained ones included). The plate force
is −Σ over the plate-y rows of λ = M(v⁺ − v̂)/β + R̂ + Σ_r k_r P_r.

State rows: [u, the Maxwell layers of material 1, of material 2, .., the springs of the
materials that have one, v]; the Maxwell layers are contiguous (the solver's layer-force
output). The classes here are drop-in replacements of stepping's :class:`Ordering`,
:class:`PhaseSystem`, :class:`SystemLadder` and :class:`StepKernel`, so the integrators and the
contact kernel run on them unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import scipy.sparse as sp

from rheosim.fe.contact import ContactKernel
from rheosim.fe.linsys import SPDFactor, choose_backend
from rheosim.fe.stepping import Ordering, StepKernel, SystemLadder, make_ordering
from rheosim.physics.models import ParallelModel


@dataclass(frozen=True, eq=False)
class RegionOrdering(Ordering):
    """An :class:`Ordering` (of Σ_r M_γ^r) with each material's M_γ^r in its positions.

    Mg_r : M_γ^r permuted, all rows and columns (csr, m); Mg_r_ff, Mg_r_fc : its free block and
    its free rows × constrained columns; mg_r_diag : its diagonal per position, (R, N).
    """

    Mg_r: tuple
    Mg_r_ff: tuple
    Mg_r_fc: tuple
    mg_r_diag: np.ndarray


def make_region_ordering(stiffnesses: tuple, M: sp.csr_matrix, constrained: np.ndarray,
                         plate_y: np.ndarray, need_rows: np.ndarray,
                         lumped: bool = True) -> RegionOrdering:
    """:func:`rheosim.fe.stepping.make_ordering` for the materials' M_γ^r (a tuple of csr)."""
    base = make_ordering(sum(stiffnesses[1:], stiffnesses[0]).tocsr(), M, constrained,
                         plate_y, need_rows, lumped)
    perm, nf = base.perm, base.nf
    Mg_r = tuple(Mg[perm][:, perm].tocsr() for Mg in stiffnesses)
    return RegionOrdering(
        *(getattr(base, f.name) for f in fields(Ordering)),
        Mg_r, tuple(m[:nf, :nf].tocsr() for m in Mg_r), tuple(m[:nf, nf:].tocsr() for m in Mg_r),
        np.array([m.diagonal() for m in Mg_r]))


@dataclass(frozen=True)
class Layers:
    """The layers of several materials in state-row order (module docstring).

    models : one parallel model per material; material : material of each layer, (n_y,);
    maxwell : True for Maxwell layers, False for springs, (n_y,); n_maxwell : their number.
    """

    models: tuple[ParallelModel, ...]

    @property
    def material(self) -> np.ndarray:
        mx = [r for r, m in enumerate(self.models) for _ in range(m.n)]
        return np.array(mx + [r for r, m in enumerate(self.models) if m.spring > 0], dtype=int)

    @property
    def n_maxwell(self) -> int:
        return sum(m.n for m in self.models)

    @property
    def n_layers(self) -> int:
        return self.n_maxwell + sum(1 for m in self.models if m.spring > 0)

    def moduli(self) -> np.ndarray:
        """E of every layer in state-row order, Pa, (n_y,)."""
        E = [float(e) for m in self.models for e in m.E]
        return np.array(E + [float(m.spring) for m in self.models if m.spring > 0])

    def coefficients(self, switch: bool, beta: float):
        """(ω (n_y,), δ (n_y,) Pa·s, k (R,) Pa·s) for step coefficient β (s); switch selects the
        unloading viscosities (Eq. 37)."""
        om, de, sp_om, sp_de, k = [], [], [], [], []
        for model in self.models:
            m = model.unloading() if switch else model.loading()
            E, c = np.asarray(m.E, dtype=float), np.asarray(m.c, dtype=float)
            omega = 1.0 / (1.0 + beta * E / c)
            delta = omega * beta * E
            om.append(omega)
            de.append(delta)
            kr = float(delta.sum() + m.dashpot)
            if m.spring > 0:
                sp_om.append(1.0)
                sp_de.append(beta * m.spring)
                kr += beta * m.spring
            k.append(kr)
        omega = np.concatenate([*om, np.array(sp_om)])
        delta = np.concatenate([*de, np.array(sp_de)])
        return omega, delta, np.array(k)


@dataclass(frozen=True, eq=False)
class RegionSystem:
    """Factorized free-dof matrix of one (constraint set, viscosities, β), scaled by s = 1/β:
    (s M + Σ_r k_r M_γ^r)_ff; K_fc its free rows × constrained columns."""

    order: RegionOrdering
    beta: float
    omega: np.ndarray
    delta: np.ndarray
    k: np.ndarray  # per material, Pa·s
    scale: float  # s = 1/β
    factor: SPDFactor
    K_fc: sp.csr_matrix
    material: np.ndarray  # material of each layer, (n_y,)


def region_system(order: RegionOrdering, layers: Layers, switch: bool, beta: float,
                  backend: str = "auto") -> RegionSystem:
    """Assemble and factorize the scaled free-dof system for one β (s)."""
    omega, delta, k = layers.coefficients(switch, beta)
    scale = 1.0 / beta
    nf = order.nf
    mass_ff = sp.diags(order.m[:nf]) if order.M_ff is None else order.M_ff
    K_ff = scale * mass_ff
    K_fc = sp.csr_matrix(order.Mg_fc.shape)
    for kr, ff, fc in zip(k, order.Mg_r_ff, order.Mg_r_fc, strict=True):
        K_ff = K_ff + kr * ff
        K_fc = K_fc + kr * fc
    if order.M_fc is not None:
        K_fc = K_fc + scale * order.M_fc
    K_ff = K_ff.tocsr()
    factor = SPDFactor(K_ff, choose_backend(K_ff, backend))
    return RegionSystem(order, beta, omega, delta, k, scale, factor, K_fc.tocsr(),
                        layers.material)


class RegionLadder(SystemLadder):
    """:class:`SystemLadder` of region systems (the materials' layers instead of one model)."""

    def __init__(self, order: RegionOrdering, layers: Layers, switch: bool,
                 backend: str = "auto", keep: int = 4, budget: float = 256e6) -> None:
        super().__init__(order, None, switch, backend, keep, budget)
        self.layers = layers

    def build(self, beta: float) -> RegionSystem:
        return region_system(self.order, self.layers, self.switch, beta, self.backend)


class RegionStepKernel(StepKernel):
    """:class:`StepKernel` for several materials (module docstring); same interface.

    ``work`` holds [û, F̂.., v̂, P_1..P_R, v⁺]; [u⁺, F⁺..] = ``update``·work.
    """

    def __init__(self, order: RegionOrdering, n_blocks: int, v_prescribed: np.ndarray,
                 lumped: bool) -> None:
        self.order = order
        self.n_blocks = nb = n_blocks
        self.n_mat = R = len(order.Mg_r)
        N, nf, npy = order.perm.size, order.nf, order.npy
        self.work = work = np.zeros((nb + R + 1, N))
        self.v_new = work[nb + R]
        self.v_new[nf:] = v_prescribed
        self.hat = work[:nb]
        self.v_prescribed = v_prescribed
        self.lumped = lumped
        self.m_free = order.m[:nf].copy()
        self.m_plate = order.m[nf : nf + npy].copy()
        self.plate_momentum = float(np.dot(self.m_plate, v_prescribed[:npy]))
        self.hat_forces, self.hat_v = work[1 : nb - 1], work[nb - 1]
        self.P = work[nb : nb + R]
        self.hat_v_free, self.hat_v_plate = self.hat_v[:nf], self.hat_v[nf : nf + npy]
        self.v_free = self.v_new[:nf]
        self.R_hat = np.empty(N)
        self.rhs = np.empty(nf)
        self._constants: dict[int, tuple] = {}

    def _constants_of(self, system: RegionSystem) -> tuple:
        """(system, s·K_fc·v_c, update matrix, m_free/β, m_plate/β, Σ m v_c/β, solve), cached
        by identity like the base class's."""
        entry = self._constants.get(id(system))
        if entry is not None:
            return entry
        nb, beta, nf, R = self.n_blocks, system.beta, self.order.nf, self.n_mat
        vc = self.v_prescribed
        c0 = system.K_fc @ vc if vc.size else np.zeros(nf)
        update = np.zeros((nb - 1, nb + R + 1))
        update[0, 0], update[0, nb + R] = 1.0, beta
        idx = np.arange(1, nb - 1)
        update[idx, idx] = system.omega
        update[idx, nb + system.material] = system.delta
        solve = system.factor.in_place_kernel(self.v_free)
        if solve is None:
            def solve(factor=system.factor, b=self.v_free):
                factor.solve_into(b)
        entry = (system, c0, update, self.m_free / beta, self.m_plate / beta,
                 self.plate_momentum / beta, solve)
        if len(self._constants) >= 6:
            self._constants.pop(next(iter(self._constants)))
        self._constants[id(system)] = entry
        return entry

    def _step(self, system: RegionSystem, out: np.ndarray, c0: np.ndarray, momentum_b: float,
              constants: tuple) -> float:
        o, nf, npy = self.order, self.order.nf, self.order.npy
        _, _, update, m_free_b, m_plate_b, _, solve = constants
        rhs, R_hat = self.rhs, self.R_hat
        np.dot(system.omega, self.hat_forces, out=R_hat)
        if self.lumped:
            np.multiply(m_free_b, self.hat_v_free, out=rhs)
        else:
            np.multiply(o.M_f @ self.hat_v, system.scale, out=rhs)
        rhs -= R_hat[:nf]
        np.subtract(rhs, c0, out=self.v_free)
        solve()
        for r, Mg in enumerate(o.Mg_r):
            self.P[r] = Mg @ self.v_new
        np.dot(update, self.work, out=out[: self.n_blocks - 1])
        np.copyto(out[self.n_blocks - 1], self.v_new)
        if not npy:
            return 0.0
        if self.lumped:
            inertia = momentum_b - np.dot(m_plate_b, self.hat_v_plate)
        else:
            inertia = float((o.M_py @ (self.v_new - self.hat_v)).sum()) / system.beta
        elastic = float(R_hat[nf : nf + npy].sum() + system.k @ self.P[:, nf : nf + npy].sum(1))
        return -(inertia + elastic)

    def plate_reactions(self, system: RegionSystem) -> np.ndarray:
        """Compressive reaction −λ_y of every plate-y row after the last step, N, (npy,)."""
        o, nf, npy = self.order, self.order.nf, self.order.npy
        if self.lumped:
            inertia = self.m_plate * (self.v_new[nf : nf + npy] - self.hat_v_plate) / system.beta
        else:
            inertia = (o.M_py @ (self.v_new - self.hat_v)) / system.beta
        return -(inertia + self.R_hat[nf : nf + npy] + system.k @ self.P[:, nf : nf + npy])


class RegionContactKernel(ContactKernel, RegionStepKernel):
    """The contact kernel (rheosim.fe.contact) on the region step (same prescriptions)."""
