"""Time stepping of the FE dynamic model: factorized phase systems and the step kernels.

State per dof ordering: blocks [u, F_1..F_n, (S = E_s M_γ u), v], shape (n_blocks, N), in a dof
ordering [free dofs (RCM order), plate-y dofs, other constrained dofs] that depends on the
constraint set only. An implicit step y⁺ = ŷ + β f(y⁺) (backward Euler sub-steps of the start:
ŷ = y_n, β = h/4 or h/2; BDF2: ŷ = (4 y_n − y_{n−1})/3, β = 2h/3) reads, with P = M_γ v⁺:

    u⁺ = û + β v⁺,   F_i⁺ = ω_i F̂_i + δ_i P,   ω_i = 1/(1 + β r_i),  δ_i = ω_i β E_i,
    S⁺ = Ŝ + β E_s P,   R⁺ = R̂ + k P,   R̂ = Σ ω F̂ (+ Ŝ),   k = Σ δ + c_d   (Pa·s),
    (M + βk M_γ) v⁺ = M v̂ − β R̂ + β A λ.

Free rows give v⁺_free by one back-substitution; scaling the system by s = 1/(βk), the same rows
give P_free = s(M v̂ − β R̂ − M v⁺)_free without a product with M_γ. Constrained rows whose layer
forces matter later (the plate rows, which become free after release) get P by a small dense
product. The plate force is −Σ over plate-y rows of λ = M(v⁺ − v̂)/β + R̂ + kP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rheosim.fe.linsys import PCGSolver, SPDFactor, choose_backend, rcm_order, release_free_heap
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
        M_p.diagonal().copy(), support, np.ascontiguousarray(D),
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
    factor: SPDFactor | PCGSolver  # of s·(M + βk M_γ)_ff
    K_fc: sp.csr_matrix  # s·(M + βk M_γ), free rows, constrained columns
    wb: np.ndarray  # s β ω = ω/k, (n_y,): wb·F̂ = s β R̂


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
    order: Ordering, model: ParallelModel, switch: bool, beta: float, backend: str = "auto",
    precond: PhaseSystem | None = None,
) -> PhaseSystem:
    """Assemble and factorize the (scaled) free-dof system for one β (s).

    With ``precond`` (a factorized system of the same ordering and another β), nothing is
    factorized: solves run by conjugate gradients preconditioned with it (start steps).
    """
    omega, delta, k = layer_coefficients(model, switch, beta)
    scale = 1.0 / (beta * k)
    nf = order.nf
    K_fc = order.Mg_fc if order.M_fc is None else order.Mg_fc + scale * order.M_fc
    if precond is not None:
        Mg_ff, M_ff, m_f = order.Mg_ff, order.M_ff, scale * order.m[:nf]
        if M_ff is None:
            def apply(x):
                return m_f * x + Mg_ff @ x
        else:
            def apply(x):
                return scale * (M_ff @ x) + Mg_ff @ x
        factor = PCGSolver(apply, precond.factor)
    else:
        mass_ff = sp.diags(order.m[:nf]) if order.M_ff is None else order.M_ff
        K_ff = (scale * mass_ff + order.Mg_ff).tocsr()
        factor = SPDFactor(K_ff, choose_backend(K_ff, backend))
        del K_ff
        release_free_heap()  # the factorization's scratch (peak memory)
    return PhaseSystem(order, beta, omega, delta, k, scale, factor, K_fc.tocsr(), omega / k)


class Stepper:
    """Buffers and step kernels for one phase (one ordering, one prescribed velocity).

    Parameters
    ----------
    order : the phase's dof ordering; n_blocks : 2 + number of force blocks;
    vc : prescribed velocities of the constrained dofs (positions nf..N-1), m/s, constant over
        the phase (the prescribed displacement is linear in time within a phase);
    lumped : diagonal mass (fast path) or consistent mass.

    State rows: [u, F_1..F_n, (S), v]. The step reads the history combination from
    ``hat`` = [û, F̂.., v̂, P, v⁺], so that u⁺ = û + βv⁺ and F⁺ = ωF̂ + δP are one matrix product
    of contiguous rows, and the prescribed part of v⁺ is written once. All views are made once
    here: a step is ~15 short vector operations plus the back-substitution. With a lumped mass
    and the banded factor, the BDF2 steps run in :meth:`_run_lumped`, fused to 10 NumPy calls
    (measured interleaved on the bench protocol, best of 5: 20×10 16.3 → 15.7 µs a step with a
    ~7.5 µs back-substitution; 40×20 61-62 µs either way, where the back-substitution and the
    vector work dominate).
    """

    def __init__(self, order: Ordering, n_blocks: int, vc: np.ndarray, lumped: bool) -> None:
        self.o = order
        self.nb = nb = n_blocks
        N, nf, npy, nt = order.perm.size, order.nf, order.npy, order.nt
        self.S = np.zeros((2, nb, N))  # ring buffer: y_n and y_{n-1}
        self.slots = (self.S[0], self.S[1])  # persistent views
        self.hat = hat = np.zeros((nb + 2, N))
        hat[nb + 1, nf:] = vc  # prescribed velocities: the same every step of the phase
        self.Rb = np.empty(N)
        self.rhs0 = np.empty(nf)
        self.tmp = np.empty(nf)
        self.vc = vc
        self.lumped = lumped
        self.mf = order.m[:nf].copy()
        self.mpy = order.m[nf : nf + npy].copy()
        self.ones_py = np.ones(npy)
        self.m_vc = float(np.dot(self.mpy, vc[:npy]))
        self.Yh, self.vh, self.P, self.vn = hat[1 : nb - 1], hat[nb - 1], hat[nb], hat[nb + 1]
        self.vh_f, self.vh_py = self.vh[:nf], self.vh[nf : nf + npy]
        self.Pf, self.Pt, self.P_py = self.P[:nf], self.P[nf : nf + nt], self.P[nf : nf + npy]
        self.vf = self.vn[:nf]
        self.Rb_f, self.Rb_py = self.Rb[:nf], self.Rb[nf : nf + npy]
        self._c0: list[tuple] = []
        self._last: tuple | None = None
        self.cur = 0

    def _prepare(self, sysm: PhaseSystem) -> tuple:
        """Per-system constants, cached (the system is held, so identities stay valid):
        (system, s·K_fc·v_c, B, s·m_free, m_py/β, m_py·v_c/β).

        B (nb−1, nb+2) maps hat to [u⁺, F⁺..]: u⁺ = û + βv⁺, F_i⁺ = ω_i F̂_i + δ_i P.
        """
        if self._last is not None and self._last[0] is sysm:
            return self._last
        for entry in self._c0:
            if entry[0] is sysm:
                self._last = entry
                return entry
        nb, beta = self.nb, sysm.beta
        c0 = sysm.K_fc @ self.vc if self.vc.size else np.zeros(self.o.nf)
        B = np.zeros((nb - 1, nb + 2))
        B[0, 0], B[0, nb + 1] = 1.0, beta
        idx = np.arange(1, nb - 1)
        B[idx, idx] = sysm.omega
        B[idx, nb] = sysm.delta
        entry = (sysm, c0, B, sysm.scale * self.mf, self.mpy / beta, self.m_vc / beta)
        self._c0.append(entry)
        self._last = entry
        return entry

    def step(self, sysm: PhaseSystem, out: np.ndarray) -> float:
        """One implicit step from the history combination in ``hat`` into out (n_blocks, N).

        Returns the plate force in N. With s = 1/(βk) and the scaled system:
        rhs_s = s M v̂ − s β R̂ (free rows), (s K)_ff v⁺ = rhs_s − s K_fc v_c,
        P_free = rhs_s − s (M v⁺)_free.
        """
        o = self.o
        _, c0, B, mfs, mpy_b, mvc_b = self._prepare(sysm)
        rhs0, vf, Rb = self.rhs0, self.vf, self.Rb
        np.dot(sysm.wb, self.Yh, out=Rb)  # s β R̂ = R̂/k
        if self.lumped:
            np.multiply(mfs, self.vh_f, out=rhs0)
        else:
            rhs0[:] = o.M_f @ self.vh
            rhs0 *= sysm.scale
        rhs0 -= self.Rb_f
        np.subtract(rhs0, c0, out=vf)
        sysm.factor.solve_into(vf)
        # P = M_γ v⁺: free rows from the solved equations, tracked constrained rows directly
        if self.lumped:
            np.multiply(mfs, vf, out=self.tmp)
        else:
            self.tmp[:] = o.M_f @ self.vn
            self.tmp *= sysm.scale
        np.subtract(rhs0, self.tmp, out=self.Pf)
        if o.nt:
            np.dot(o.D, self.vn[o.support], out=self.Pt)
        np.dot(B, self.hat, out=out[: self.nb - 1])  # u⁺, F⁺ (and S⁺ = Ŝ + βE_s P)
        np.copyto(out[self.nb - 1], self.vn)
        if not o.npy:
            return 0.0
        # reaction on the plate rows: λ = M(v⁺ − v̂)/β + R̂ + kP; plate force = −Σ λ_y
        if self.lumped:
            inertia = mvc_b - np.dot(mpy_b, self.vh_py)
        else:
            inertia = float((o.M_py @ (self.vn - self.vh)).sum()) / sysm.beta
        ones = self.ones_py
        return -(inertia + sysm.k * (np.dot(ones, self.Rb_py) + np.dot(ones, self.P_py)))

    def start(self, y0: np.ndarray, fine: PhaseSystem, coarse: PhaseSystem, count: int,
              force: np.ndarray, hit: np.ndarray, store) -> None:
        """Start a phase with ``count`` (1 or 2) one-step steps of size h, no history needed.

        Each is a Richardson extrapolation of backward Euler, y⁺ = 2·BE(h/4)⁴ − BE(h/2)² (fine:
        β = h/4, coarse: β = h/2): local error O(h³), and for stiff modes (z = λh → −∞) the
        amplification 2/(1−z/4)⁴ − 1/(1−z/2)² ~ −4/z² → 0, so a velocity jump leaves no visible
        transient. Two such steps put both BDF2 history points after the jump at t0 (where v and
        its sub-step boundary layer are not smooth). force[s], hit[s], store(s, y) as in run.
        """
        nb, hat, (y_prev, y_new) = self.nb, self.hat, self.slots
        a, b = np.zeros_like(y_new), np.zeros_like(y_new)
        y_new[:] = y0
        for s in range(1, count + 1):
            y_prev[:] = y_new
            for system, n_sub, out in ((fine, 4, a), (coarse, 2, b)):
                hat[:nb] = y_prev
                for _ in range(n_sub):
                    f = self.step(system, out)
                    hat[:nb] = out
                if system is fine:
                    f_fine = f
            np.multiply(a, 2.0, out=y_new)
            y_new -= b
            force[s] = 2.0 * f_fine - f
            if hit[s]:
                store(s, y_new)
        self.cur = 1  # slots: y_{n-1}, y_n
        self._c0 = [e for e in self._c0 if e[0] is not fine and e[0] is not coarse]  # free them
        self._last = None

    def run(self, sysm: PhaseSystem, n: int, force: np.ndarray, hit: np.ndarray, store) -> None:
        """n BDF2 steps; force[s] receives step s's plate force (s = 1..n) and store(s, y) is
        called where hit[s] (y = the new state, this ordering; rows 0..n_layers are u, F_i)."""
        if self.lumped and self._run_lumped(sysm, n, force, hit, store):
            return
        S, nb = self.S, self.nb
        S2 = S.reshape(2, -1)
        hb = self.hat[:nb].reshape(-1)
        coef = (np.array([4.0 / 3.0, -1.0 / 3.0]), np.array([-1.0 / 3.0, 4.0 / 3.0]))
        slots = self.slots
        cur = self.cur
        step = self.step
        for s in range(1, n + 1):
            np.dot(coef[cur], S2, out=hb)
            cur = 1 - cur
            force[s] = step(sysm, slots[cur])
            if hit[s]:
                store(s, slots[cur])
        self.cur = cur

    @property
    def current(self) -> np.ndarray:
        """y_n, shape (n_blocks, N), in this ordering."""
        return self.slots[self.cur]

    def _run_lumped(self, sysm: PhaseSystem, n: int, force: np.ndarray, hit: np.ndarray,
                    store) -> bool:
        """The BDF2 loop of :meth:`run` for a diagonal mass, fused to 10 NumPy calls a step.

        Same equations as :meth:`step`, rearranged so that every combination is one product:
        the history also carries z = s·m∘v (s = 1/(βk) of this system), so the free-row
        right-hand side r = ẑ − R̂/k is one product over [F̂.., Ŝ, ẑ]; z⁺ = s·m∘v⁺ is the same
        product that P_free = r − s·m∘v⁺ needs; one product with B makes [u⁺, F⁺.., S⁺, z⁺, v⁺];
        the plate force k·Σ_plate(r − P) − Σ m v_c/β is one dot over the contiguous stretch of
        ``work`` from r's plate entries to P's (rows r, P adjacent; zero weights in between).
        Returns False (nothing done) when the factor cannot solve in place (SuperLU).
        """
        o, nb = self.o, self.nb
        N, nf, npy, nt = o.perm.size, o.nf, o.npy, o.nt
        ne = nb + 1  # history rows [u, F.., (S), z, v]
        iz, iv = nb - 1, nb
        work = np.zeros((ne + 4, N))  # [history (ne) | r | P | z⁺ | v⁺]
        ir, iP, izn, ivn = ne, ne + 1, ne + 2, ne + 3
        vf = work[ivn, :nf]
        solve = sysm.factor.in_place_kernel(vf) if hasattr(sysm.factor, "in_place_kernel") \
            else None
        if solve is None:
            return False
        _, c0, _, mfs, _, mvc_b = self._prepare(sysm)
        sm = sysm.scale * o.m
        S = np.empty((2, ne, N))
        for k in range(2):  # the start steps' states, with their z row
            y = self.S[k]
            S[k, :iz] = y[:iz]
            S[k, iv] = y[nb - 1]
            np.multiply(sm, y[nb - 1], out=S[k, iz])
        work[ivn, nf:] = self.vc
        work[izn, nf:] = sm[nf:] * self.vc  # z⁺ of the prescribed dofs: constant in the phase
        B = np.zeros((ne, ne + 4))
        B[0, 0], B[0, ivn] = 1.0, sysm.beta
        idx = np.arange(1, iz)
        B[idx, idx] = sysm.omega
        B[idx, iP] = sysm.delta
        B[iz, izn] = B[iv, ivn] = 1.0
        cvec = np.append(-sysm.wb, 1.0)  # r = ẑ − Σ ω F̂/k (− Ŝ/k)
        flat = work.reshape(-1)
        seg = flat[ir * N + nf : iP * N + nf + npy]
        w = np.zeros(seg.size)
        w[:npy], w[N : N + npy] = sysm.k, -sysm.k
        hb, S2, Yz = work[:ne].reshape(-1), S.reshape(2, -1), work[1:ne - 1]
        r, r_f, zf, Pf = work[ir], work[ir, :nf], work[izn, :nf], work[iP, :nf]
        Pt, vn, D, support = work[iP, nf : nf + nt], work[ivn], o.D, o.support
        gathered = np.empty(support.size)
        coef = (np.array([4.0 / 3.0, -1.0 / 3.0]), np.array([-1.0 / 3.0, 4.0 / 3.0]))
        slots = (S[0], S[1])
        dot, subtract, multiply, take = np.dot, np.subtract, np.multiply, np.take
        cur = self.cur
        for s in range(1, n + 1):
            dot(coef[cur], S2, out=hb)  # hat = (4 y_n − y_{n−1})/3
            cur = 1 - cur
            dot(cvec, Yz, out=r)
            subtract(r_f, c0, out=vf)
            solve()
            multiply(mfs, vf, out=zf)
            subtract(r_f, zf, out=Pf)
            if nt:
                take(vn, support, out=gathered)
                dot(D, gathered, out=Pt)
            y = slots[cur]
            dot(B, work, out=y)
            if npy:
                force[s] = dot(w, seg) - mvc_b
            if hit[s]:
                store(s, y)
        for k in range(2):  # back to the [u, F.., (S), v] layout of the start steps
            self.S[k, :iz] = S[k, :iz]
            self.S[k, nb - 1] = S[k, iv]
        self.cur = cur
        return True
