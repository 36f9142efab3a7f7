"""The FE dynamic model's implicit step: dof orderings, factorized step systems, the kernel.

State per dof ordering: blocks [u, F_1..F_n, (S = E_s M_γ u), v], shape (n_blocks, N), in a dof
ordering [free dofs (RCM order), plate-y dofs, other constrained dofs] that depends on the
constraint set only. Every step of every scheme (backward Euler sub-steps of a phase start:
ŷ = y_n, β = h_sub; BDF2: ŷ = (4 y_n − y_{n−1})/3, β = 2h/3) is one implicit step
y⁺ = ŷ + β f(y⁺), which reads, with P = M_γ v⁺:

    u⁺ = û + β v⁺,   F_i⁺ = ω_i F̂_i + δ_i P,   ω_i = 1/(1 + β r_i),  δ_i = ω_i β E_i,
    S⁺ = Ŝ + β E_s P,   R⁺ = R̂ + k P,   R̂ = Σ ω F̂ (+ Ŝ),   k = Σ δ + c_d   (Pa·s),
    (M + βk M_γ) v⁺ = M v̂ − β R̂ + β A λ.

Free rows give v⁺_free by one back-substitution; scaling the system by s = 1/(βk), the same rows
give P_free = s(M v̂ − β R̂ − M v⁺)_free without a product with M_γ. Constrained rows whose layer
forces matter later (the plate rows, which become free after release) get P by a small dense
product. The plate force is −Σ over plate-y rows of λ = M(v⁺ − v̂)/β + R̂ + kP.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rheosim.fe.linsys import SPDFactor, choose_backend, rcm_order
from rheosim.physics.models import ParallelModel


@dataclass(frozen=True, eq=False)
class Ordering:
    """Dof ordering for one constraint set.

    Positions: [free dofs in RCM order | plate-y dofs | other tracked constrained dofs |
    untracked constrained dofs]; "tracked" rows (plate-y included when tracked) get P = M_γ v
    every step because their layer forces matter later (after release) or are stored.
    """

    perm: np.ndarray  # position -> original dof
    inv: np.ndarray  # original dof -> position
    nf: int  # number of free dofs
    npy: int  # number of plate-y dofs (positions nf .. nf+npy-1)
    nt: int  # number of tracked constrained rows (positions nf .. nf+nt-1)
    Mg_ff: sp.csr_matrix  # M_γ, free rows and columns
    M_ff: sp.csr_matrix | None  # consistent mass: free block (None when lumped)
    M_f: sp.csr_matrix | None  # consistent mass: free rows, all columns
    M_py: sp.csr_matrix | None  # consistent mass: plate-y rows, all columns
    Mg_fc: sp.csr_matrix  # M_γ, free rows, constrained columns
    M_fc: sp.csr_matrix | None  # consistent mass: free rows, constrained columns
    m: np.ndarray  # lumped mass per position (diagonal of the mass matrix)
    support: np.ndarray  # columns the tracked rows touch
    D: np.ndarray  # dense block M_γ[tracked, support]
    mg_diag: np.ndarray  # diagonal of M_γ per position (m of stiffness per Pa), error scaling


def make_ordering(
    Mg: sp.csr_matrix, M: sp.csr_matrix, constrained: np.ndarray, plate_y: np.ndarray,
    need_rows: np.ndarray, lumped: bool = True,
) -> Ordering:
    """Ordering for a constraint set; need_rows = original dofs whose layer forces are tracked.

    The plate-y dofs are always tracked: their P = M_γ v enters the plate reaction every step
    (and their layer forces matter after a release).
    """
    n = Mg.shape[0]
    free = np.setdiff1d(np.arange(n), constrained)
    others = np.setdiff1d(constrained, plate_y)
    tracked_others = others[np.isin(others, need_rows)]
    cblock = np.concatenate([plate_y, tracked_others, np.setdiff1d(others, tracked_others)])
    cblock = cblock.astype(np.int64)
    perm = np.concatenate([free[rcm_order(Mg[free][:, free])], cblock])
    inv = np.argsort(perm)
    nf, npy = free.size, plate_y.size
    nt = npy + tracked_others.size
    Mg_p = Mg[perm][:, perm].tocsr()
    M_p = M[perm][:, perm].tocsr()
    block = Mg_p[nf : nf + nt]
    support = np.unique(block.indices) if block.nnz else np.zeros(0, dtype=np.int64)
    D = block[:, support].toarray() if support.size else np.zeros((nt, 0))
    dense_mass = None if lumped else M_p
    return Ordering(
        perm, inv, nf, npy, nt,
        Mg_p[:nf, :nf].tocsr(),
        None if lumped else M_p[:nf, :nf].tocsr(),
        None if dense_mass is None else M_p[:nf].tocsr(),
        None if dense_mass is None else M_p[nf : nf + npy].tocsr(),
        Mg_p[:nf, nf:].tocsr(),
        None if lumped else M_p[:nf, nf:].tocsr(),
        M_p.diagonal().copy(), support, np.ascontiguousarray(D), Mg_p.diagonal().copy(),
    )




@dataclass(frozen=True, eq=False)
class PhaseSystem:
    """Factorized free-dof matrix of one (constraint set, viscosities, β), scaled by 1/(βk).

    Scaling the system (M + βk M_γ) v = rhs by s = 1/(βk) to (s M + M_γ) v = s·rhs makes the
    scaled right-hand side minus s M v⁺ equal to P = M_γ v⁺ on the free rows directly.
    """

    order: Ordering
    beta: float
    omega: np.ndarray  # (n_y,)
    delta: np.ndarray  # (n_y,)
    k: float  # Pa·s
    scale: float  # s = 1/(βk)
    factor: SPDFactor  # of s·(M + βk M_γ)_ff
    K_fc: sp.csr_matrix  # s·(M + βk M_γ), free rows, constrained columns
    force_weights: np.ndarray  # s β ω = ω/k, (n_y,): force_weights·F̂ = s β R̂


def layer_coefficients(model: ParallelModel, switch: bool, beta: float):
    """(ω, δ, k) of the module docstring; switch selects the unloading viscosities (Eq. 37)."""
    m = model.unloading() if switch else model.loading()
    E, c = np.asarray(m.E, dtype=float), np.asarray(m.c, dtype=float)
    omega = 1.0 / (1.0 + beta * E / c)
    delta = omega * beta * E
    if m.spring > 0:
        omega = np.append(omega, 1.0)
        delta = np.append(delta, beta * m.spring)
    return omega, delta, float(delta.sum() + m.dashpot)


def phase_system(order: Ordering, model: ParallelModel, switch: bool, beta: float,
                 backend: str = "auto") -> PhaseSystem:
    """Assemble and factorize the (scaled) free-dof system for one β (s)."""
    omega, delta, k = layer_coefficients(model, switch, beta)
    scale = 1.0 / (beta * k)
    nf = order.nf
    K_fc = order.Mg_fc if order.M_fc is None else order.Mg_fc + scale * order.M_fc
    mass_ff = sp.diags(order.m[:nf]) if order.M_ff is None else order.M_ff
    K_ff = (scale * mass_ff + order.Mg_ff).tocsr()
    factor = SPDFactor(K_ff, choose_backend(K_ff, backend))
    return PhaseSystem(order, beta, omega, delta, k, scale, factor, K_fc.tocsr(), omega / k)


class SystemLadder:
    """The factorized systems of one (ordering, viscosity set) by step coefficient β, kept LRU.

    Adaptive steps are b·2^(−j), so β takes few distinct values (a ladder) and each is
    factorized once while it stays among the most recently used: at least ``keep``, more while
    they take at most ``budget`` bytes (one factor is ~1 MB on 40×20, 33 MB on 160×80).
    ``factorizations`` counts what was factorized.
    """

    def __init__(self, order: Ordering, model: ParallelModel, switch: bool, backend: str = "auto",
                 keep: int = 4, budget: float = 256e6) -> None:
        self.order, self.model, self.switch, self.backend = order, model, switch, backend
        self.keep, self.budget = keep, budget
        self.systems: OrderedDict[float, PhaseSystem] = OrderedDict()
        self.factorizations = 0

    def get(self, beta: float) -> PhaseSystem:
        """The factorized system for β (s), factorizing it if it is not kept."""
        system = self.systems.get(beta)
        if system is not None:
            self.systems.move_to_end(beta)
            return system
        def full() -> bool:
            held = len(self.systems)
            size = sum(x.factor.nbytes for x in self.systems.values()) * (held + 1) / max(held, 1)
            return held >= self.keep and size > self.budget

        while self.systems and full():
            self.systems.popitem(last=False)  # before factorizing: peak memory
        system = self.build(beta)
        self.factorizations += 1
        self.systems[beta] = system
        return system

    def build(self, beta: float) -> PhaseSystem:
        """Assemble and factorize the system for β (s)."""
        return phase_system(self.order, self.model, self.switch, beta, self.backend)

    def keep_only(self, beta: float) -> None:
        """Drop every kept system except β's (fixed steps after the phase start: memory)."""
        for key in [key for key in self.systems if key != beta]:
            del self.systems[key]


class StepKernel:
    """One implicit step y⁺ = ŷ + β f(y⁺) of one phase (one ordering, one prescribed velocity).

    Parameters
    ----------
    order : the phase's dof ordering; n_blocks : 2 + number of force blocks;
    v_prescribed : velocities of the constrained dofs (positions nf..N-1), m/s, constant over
        the phase (the prescribed displacement is linear in time within a phase);
    lumped : diagonal mass (fast path) or consistent mass.

    The caller writes ŷ into :attr:`hat` and calls :meth:`step`. The buffer ``work`` holds
    [û, F̂.., (Ŝ), v̂, P, v⁺], so that [u⁺, F⁺.., (S⁺)] = ``update``·work is one product of
    contiguous rows (u⁺ = û + βv⁺, F_i⁺ = ω_i F̂_i + δ_i P, S⁺ = Ŝ + βE_s P) and the prescribed
    part of v⁺ is written once. All views are made once here: a step is ~14 NumPy calls, one
    of them the back-substitution (with the banded factor, dpbtrs bound to the v⁺ buffer).
    """

    def __init__(self, order: Ordering, n_blocks: int, v_prescribed: np.ndarray,
                 lumped: bool) -> None:
        self.order = order
        self.n_blocks = nb = n_blocks
        N, nf, npy, nt = order.perm.size, order.nf, order.npy, order.nt
        self.work = work = np.zeros((nb + 2, N))
        work[nb + 1, nf:] = v_prescribed  # the same every step of the phase
        self.hat = work[:nb]
        self.v_prescribed = v_prescribed
        self.lumped = lumped
        self.m_free = order.m[:nf].copy()
        self.m_plate = order.m[nf : nf + npy].copy()
        self.ones_plate = np.ones(npy)
        self.plate_momentum = float(np.dot(self.m_plate, v_prescribed[:npy]))  # Σ m v_c, kg·m/s
        self.hat_forces, self.hat_v = work[1 : nb - 1], work[nb - 1]
        self.P, self.v_new = work[nb], work[nb + 1]
        self.hat_v_free, self.hat_v_plate = self.hat_v[:nf], self.hat_v[nf : nf + npy]
        self.P_free, self.P_tracked = self.P[:nf], self.P[nf : nf + nt]
        self.P_plate = self.P[nf : nf + npy]
        self.v_free = self.v_new[:nf]
        self.R_over_k = np.empty(N)  # R̂/k = s β R̂
        self.R_over_k_free, self.R_over_k_plate = self.R_over_k[:nf], self.R_over_k[nf : nf + npy]
        self.rhs = np.empty(nf)
        self.tmp = np.empty(nf)
        self.gathered = np.empty(order.support.size)
        self._constants: dict[int, tuple] = {}

    def _constants_of(self, system: PhaseSystem) -> tuple:
        """Per-system constants, cached by identity (the tuple holds the system, so ids stay
        valid): (system, s·K_fc·v_c, update matrix, s·m_free, m_plate/β, Σ m v_c/β, solve)."""
        entry = self._constants.get(id(system))
        if entry is not None:
            return entry
        nb, beta, nf = self.n_blocks, system.beta, self.order.nf
        vc = self.v_prescribed
        c0 = system.K_fc @ vc if vc.size else np.zeros(nf)
        update = np.zeros((nb - 1, nb + 2))
        update[0, 0], update[0, nb + 1] = 1.0, beta
        idx = np.arange(1, nb - 1)
        update[idx, idx] = system.omega
        update[idx, nb] = system.delta
        solve = system.factor.in_place_kernel(self.v_free)
        if solve is None:  # SuperLU: solves into a copy
            def solve(factor=system.factor, b=self.v_free):
                factor.solve_into(b)
        entry = (system, c0, update, system.scale * self.m_free, self.m_plate / beta,
                 self.plate_momentum / beta, solve)
        if len(self._constants) >= 6:  # systems of other step sizes come and go
            self._constants.pop(next(iter(self._constants)))
        self._constants[id(system)] = entry
        return entry

    def step(self, system: PhaseSystem, out: np.ndarray) -> float:
        """One implicit step from ŷ in :attr:`hat` into out (n_blocks, N); the plate force, N.

        With s = 1/(βk) and the scaled system: rhs_s = s M v̂ − s β R̂ (free rows),
        (s K)_ff v⁺ = rhs_s − s K_fc v_c, P_free = rhs_s − s (M v⁺)_free. The reaction on the
        plate rows is λ = M(v⁺ − v̂)/β + R̂ + kP, and the plate force −Σ λ_y.
        """
        constants = self._constants_of(system)
        return self._step(system, out, constants[1], constants[5], constants)

    def _step(self, system: PhaseSystem, out: np.ndarray, c0: np.ndarray, momentum_b: float,
              constants: tuple) -> float:
        """:meth:`step` with the prescribed velocities' terms given: c0 = s·K_fc·v_c (free rows)
        and momentum_b = Σ m v_c/β over the plate-y rows (the velocities in ``work`` must match)."""
        o = self.order
        _, _, update, m_free_s, m_plate_b, _, solve = constants
        rhs, R_over_k = self.rhs, self.R_over_k
        np.dot(system.force_weights, self.hat_forces, out=R_over_k)
        if self.lumped:
            np.multiply(m_free_s, self.hat_v_free, out=rhs)
        else:
            np.multiply(o.M_f @ self.hat_v, system.scale, out=rhs)
        rhs -= self.R_over_k_free
        np.subtract(rhs, c0, out=self.v_free)
        solve()
        # P = M_γ v⁺: free rows from the solved equations, tracked constrained rows directly
        if self.lumped:
            np.multiply(m_free_s, self.v_free, out=self.tmp)
        else:
            np.multiply(o.M_f @ self.v_new, system.scale, out=self.tmp)
        np.subtract(rhs, self.tmp, out=self.P_free)
        if o.nt:
            np.take(self.v_new, o.support, out=self.gathered)
            np.dot(o.D, self.gathered, out=self.P_tracked)
        np.dot(update, self.work, out=out[: self.n_blocks - 1])
        np.copyto(out[self.n_blocks - 1], self.v_new)
        if not o.npy:
            return 0.0
        if self.lumped:
            inertia = momentum_b - np.dot(m_plate_b, self.hat_v_plate)
        else:
            inertia = float((o.M_py @ (self.v_new - self.hat_v)).sum()) / system.beta
        ones = self.ones_plate
        return -(inertia + system.k * (np.dot(ones, self.R_over_k_plate)
                                       + np.dot(ones, self.P_plate)))

    def plate_reactions(self, system: PhaseSystem) -> np.ndarray:
        """Compressive reaction −λ_y of every plate-y row after the last :meth:`step`, N, shape
        (npy,): −[M(v⁺ − v̂)/β + R̂ + kP] on those rows (their sum is the plate force)."""
        o, nf, npy = self.order, self.order.nf, self.order.npy
        if self.lumped:
            inertia = self.m_plate * (self.v_new[nf : nf + npy] - self.hat_v_plate) / system.beta
        else:
            inertia = (o.M_py @ (self.v_new - self.hat_v)) / system.beta
        return -(inertia + system.k * (self.R_over_k_plate + self.P_plate))
