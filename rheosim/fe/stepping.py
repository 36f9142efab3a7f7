"""Time stepping of the FE dynamic model: factorized phase systems and the step kernels.

State per dof ordering: blocks [u, v, F_1..F_n, (S = E_s M_γ u)], shape (n_blocks, N), in a dof
ordering [free dofs (RCM order), plate-y dofs, other constrained dofs] that depends on the
constraint set only. An implicit step y⁺ = ŷ + β f(y⁺) (backward Euler: ŷ = y_n, β = h; BDF2:
ŷ = (4 y_n − y_{n−1})/3, β = 2h/3) reads, with P = M_γ v⁺:

    u⁺ = û + β v⁺,   F_i⁺ = ω_i F̂_i + δ_i P,   ω_i = 1/(1 + β r_i),  δ_i = ω_i β E_i,
    S⁺ = Ŝ + β E_s P,   R⁺ = R̂ + k P,   R̂ = Σ ω F̂ (+ Ŝ),   k = Σ δ + c_d   (Pa·s),
    (M + βk M_γ) v⁺ = M v̂ − β R̂ + β A λ.

Free rows give v⁺_free by one back-substitution; the same rows then give
P_free = (M v̂ − β R̂ − M v⁺)_free / (βk) without a product with M_γ. Constrained rows whose layer
forces matter later (the plate rows, which become free after release) get P by a small dense
product. The plate force is −Σ over plate-y rows of λ = M(v⁺ − v̂)/β + R̂ + kP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rheosim.fe.linsys import SPDFactor, choose_backend, rcm_order
from rheosim.physics.models import ParallelModel


@dataclass(frozen=True, eq=False)
class Ordering:
    """Dof ordering for one constraint set: [free dofs in RCM order, plate-y dofs, other fixed]."""

    perm: np.ndarray  # position -> original dof
    inv: np.ndarray  # original dof -> position
    nf: int  # number of free dofs
    npy: int  # number of plate-y dofs (positions nf .. nf+npy-1)
    Mg: sp.csr_matrix  # M_γ in this ordering
    M: sp.csr_matrix  # mass in this ordering
    M_f: sp.csr_matrix  # its free rows
    M_py: sp.csr_matrix  # its plate-y rows
    m: np.ndarray  # its diagonal (the lumped mass)
    tracked: np.ndarray  # positions (>= nf) of constrained rows whose P is computed
    support: np.ndarray  # columns those rows touch
    D: np.ndarray  # dense block M_γ[tracked, support]


def make_ordering(
    Mg: sp.csr_matrix, M: sp.csr_matrix, constrained: np.ndarray, plate_y: np.ndarray,
    need_rows: np.ndarray,
) -> Ordering:
    """Ordering for a constraint set; need_rows = original dofs whose layer forces are tracked."""
    n = Mg.shape[0]
    free = np.setdiff1d(np.arange(n), constrained)
    cblock = np.concatenate([plate_y, np.setdiff1d(constrained, plate_y)]).astype(np.int64)
    perm = np.concatenate([free[rcm_order(Mg[free][:, free])], cblock])
    inv = np.argsort(perm)
    Mg_p = Mg[perm][:, perm].tocsr()
    M_p = M[perm][:, perm].tocsr()
    nf, npy = free.size, plate_y.size
    tracked = nf + np.flatnonzero(np.isin(cblock, need_rows))
    block = Mg_p[tracked]
    support = np.unique(block.indices) if block.nnz else np.zeros(0, dtype=np.int64)
    D = block[:, support].toarray() if support.size else np.zeros((tracked.size, 0))
    return Ordering(perm, inv, nf, npy, Mg_p, M_p, M_p[:nf].tocsr(),
                    M_p[nf : nf + npy].tocsr(), M_p.diagonal(), tracked, support, D)


@dataclass(frozen=True, eq=False)
class PhaseSystem:
    """Factorized free-dof matrix M + βk M_γ of one (constraint set, viscosities, β)."""

    order: Ordering
    beta: float
    omega: np.ndarray  # (n_y,)
    delta: np.ndarray  # (n_y,)
    k: float
    factor: SPDFactor
    K_fc: sp.csr_matrix  # free rows, constrained columns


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


def phase_system(
    order: Ordering, model: ParallelModel, switch: bool, beta: float, backend: str = "auto"
) -> PhaseSystem:
    """Assemble and factorize the free-dof system for one β (s)."""
    omega, delta, k = layer_coefficients(model, switch, beta)
    K = (order.M + (beta * k) * order.Mg).tocsr()
    nf = order.nf
    K_ff = K[:nf, :nf]
    factor = SPDFactor(K_ff, choose_backend(K_ff, backend))
    return PhaseSystem(order, beta, omega, delta, k, factor, K[:nf, nf:].tocsr())


class Stepper:
    """Buffers and step kernels for one phase (one ordering, one prescribed velocity).

    Parameters
    ----------
    order : the phase's dof ordering; n_blocks : 2 + number of force blocks;
    vc : prescribed velocities of the constrained dofs (positions nf..N-1), m/s, constant over
        the phase (the prescribed displacement is linear in time within a phase);
    lumped : diagonal mass (fast path) or consistent mass.
    """

    def __init__(self, order: Ordering, n_blocks: int, vc: np.ndarray, lumped: bool) -> None:
        self.o = order
        N = order.perm.size
        self.S = np.zeros((2, n_blocks, N))  # ring buffer of y_n, y_{n-1}
        self.hat = np.empty((n_blocks, N))
        self.Rb = np.empty(N)
        self.P = np.zeros(N)
        self.rhs0 = np.empty(order.nf)
        self.tmp = np.empty(order.nf)
        self.vc = vc
        self.lumped = lumped
        self.cur = 0

    def step(self, H: np.ndarray, sysm: PhaseSystem, out: np.ndarray) -> float:
        """One implicit step from the history combination H (n_blocks, N) into out; → force, N."""
        o, nf, npy = self.o, self.o.nf, self.o.npy
        beta, k, vc, P, Rb = sysm.beta, sysm.k, self.vc, self.P, self.Rb
        rhs0, tmp = self.rhs0, self.tmp
        uh, vh, Yh = H[0], H[1], H[2:]
        np.dot(sysm.omega * beta, Yh, out=Rb)  # β R̂
        if self.lumped:
            np.multiply(o.m[:nf], vh[:nf], out=rhs0)
        else:
            rhs0[:] = o.M_f @ vh
        rhs0 -= Rb[:nf]
        rhs = rhs0 - sysm.K_fc @ vc if vc.size else rhs0.copy()
        x = sysm.factor.solve(rhs)
        vnew = out[1]
        vnew[:nf] = x
        vnew[nf:] = vc
        np.multiply(vnew, beta, out=out[0])
        out[0] += uh
        if self.lumped:
            np.multiply(o.m[:nf], x, out=tmp)
        else:
            tmp[:] = o.M_f @ vnew
        np.subtract(rhs0, tmp, out=P[:nf])
        P[:nf] *= 1.0 / (beta * k)
        if o.tracked.size:
            P[o.tracked] = o.D @ vnew[o.support]
        np.multiply(Yh, sysm.omega[:, None], out=out[2:])
        out[2:] += sysm.delta[:, None] * P
        if not npy:
            return 0.0
        if self.lumped:
            inertia = float(np.dot(o.m[nf : nf + npy], vc[:npy] - vh[nf : nf + npy]))
        else:
            inertia = float((o.M_py @ (vnew - vh)).sum())
        lam = (inertia + Rb[nf : nf + npy].sum()) / beta + k * P[nf : nf + npy].sum()
        return -lam

    def start(self, y0: np.ndarray, half: PhaseSystem, full: PhaseSystem) -> float:
        """Second-order L-stable start: y1 = 2·BE(h/2)∘BE(h/2) − BE(h) (Richardson on backward
        Euler, local error O(h³), amplification → 0 for stiff modes). Sets y_0, y_1; → force."""
        S = self.S
        S[0] = y0
        mid = np.empty_like(y0)
        two = np.empty_like(y0)
        f_mid = self.step(y0, half, mid)  # noqa: F841  (intermediate force not reported)
        f_two = self.step(mid, half, two)
        f_one = self.step(y0, full, S[1])
        S[1] *= -1.0
        S[1] += 2.0 * two
        self.cur = 1
        return 2.0 * f_two - f_one

    def run(self, sysm: PhaseSystem, n: int, on_step) -> None:
        """n BDF2 steps; on_step(s, force, u, Y) after each (s = 1..n, u/Y views of y_{n+1})."""
        S, hat = self.S, self.hat
        S2 = S.reshape(2, -1)
        hb = hat.reshape(-1)
        coef = (np.array([4.0 / 3.0, -1.0 / 3.0]), np.array([-1.0 / 3.0, 4.0 / 3.0]))
        cur = self.cur
        step = self.step
        for s in range(1, n + 1):
            np.dot(coef[cur], S2, out=hb)
            cur = 1 - cur
            f = step(hat, sysm, S[cur])
            on_step(s, f, S[cur, 0], S[cur, 2:])
        self.cur = cur

    @property
    def current(self) -> np.ndarray:
        """y_n, shape (n_blocks, N), in this ordering."""
        return self.S[self.cur]
