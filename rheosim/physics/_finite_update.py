"""The material update of :mod:`rheosim.physics.finite_strain`: :func:`respond`.

Local problem per Maxwell branch in the spatial variable b_e (the C_v⁻¹ residual pushed forward,
F r Fᵀ), solved by Newton with analytic Jacobians (neo-Hookean and Mooney–Rivlin). The consistent
tangent and the sensitivity blocks follow from the implicit-function theorem with analytic
partials (:mod:`rheosim.physics._finite_tangent`): every elastic part's Kirchhoff stress is summed
before the one Piola map P = τ F⁻ᵀ, so the tangent is

    A_j = (Σ_i T_i J_i⁻¹ ∂b_tr,i/∂F_j + T_s ∂b/∂F_j) F⁻ᵀ − P_el E_jᵀ F⁻ᵀ + ∂P_d/∂F_j,

T = ∂τ/∂b_e, J = 1 + 2β ∂h/∂b_e (the local Newton: :mod:`rheosim.physics._finite_flow`).
Arrays are "structure of arrays": one (n_branches, n) array per tensor component, so the only
Python loops run over components and directions, never over points; per-branch constants are
full (n_branches, n) arrays (broadcasting a (n_branches, 1) array costs 2–3× a same-shape
operation).
"""

from __future__ import annotations

from math import isfinite

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics import _finite_kernels as kern
from rheosim.physics import _finite_tangent as tan
from rheosim.physics._finite_flow import (
    LocalStart,
    _local_solve,
    _local_solve_chord,
    _local_solve_parts,
    _stack,
)
from rheosim.physics._finite_flow import _Stack as _Stack  # re-exported for the tests
from rheosim.physics._finite_heap import prepare
from rheosim.physics._finite_law import FiniteLaw, Response


def _check(law: FiniteLaw, f, s_pred, beta):
    f = np.asarray(f, dtype=float)
    if f.ndim != 2 or f.shape[1] != 5:
        raise ModelError(f"f must have shape (n, 5), got {f.shape}")
    s_pred = np.asarray(s_pred, dtype=float)
    if s_pred.shape != (f.shape[0], law.state_size):
        raise ModelError(f"s_pred must have shape {(f.shape[0], law.state_size)}, "
                         f"got {s_pred.shape}")
    beta = float(beta)
    if not isfinite(beta) or beta < 0.0:
        raise ModelError(f"beta must be a finite number >= 0, got {beta!r}")
    detF = (f[:, 0] * f[:, 3] - f[:, 1] * f[:, 2]) * f[:, 4]
    bad = ~(detF > 0.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ModelError(f"det F must be > 0 at every point, got {detF[i]!r} at point {i} "
                         f"({int(bad.sum())} points)")
    return f, s_pred, beta


def _block_size(law: FiniteLaw) -> int:
    """Points per block so that a (n_branches, block) float array stays ≤ ~96 kB.

    Larger NumPy temporaries fall above glibc's mmap threshold (128 kB) and are mapped and
    unmapped at every operation: an expression on 32 000 doubles measured ~30× slower than on
    16 000 on this machine, so a 3200-point call with 2 branches (6400) is one block."""
    return max(256, 12000 // max(1, law.n_branches))



def respond(law: FiniteLaw, f: np.ndarray, s_pred: np.ndarray, beta: float,
            sensitivities: bool = False) -> Response:
    """Stress, consistent tangent and updated state at n points.

    Parameters
    ----------
    law : the material.
    f : (n, 5) deformation gradient at the new time (F_xx, F_xy, F_yx, F_yy, F_zz).
    s_pred : (n, S) predictor of the internal variables (BDF2 (4 s_n − s_{n−1})/3, BE s_n).
    beta : 2h/3 (BDF2), h (backward Euler) or 0 (elastic, state frozen), s.
    sensitivities : also return dP_dpred, dstate_df, dstate_dpred.

    Returns
    -------
    :class:`Response`; P and A in Pa.
    """
    prepare()
    f, s_pred, beta = _check(law, f, s_pred, beta)
    parts = in_blocks(law, f, s_pred,
                      lambda fb, sb: _respond_block(law, fb, sb, beta, sensitivities))
    return parts[0] if len(parts) == 1 else joined(parts, sensitivities)


def in_blocks(law: FiniteLaw, f: np.ndarray, s_pred: np.ndarray, one) -> list:
    """``one(f_block, s_pred_block)`` on consecutive blocks of :func:`_block_size` points
    (one block, the input itself, when it fits)."""
    n, block = f.shape[0], _block_size(law)
    if n <= block:
        return [one(f, s_pred)]
    return [one(f[j:j + block], s_pred[j:j + block]) for j in range(0, n, block)]


def joined(parts: list, sensitivities: bool) -> Response:
    """The Responses of consecutive blocks as one."""
    fields = ("P", "A", "state") + (("dP_dpred", "dstate_df", "dstate_dpred")
                                    if sensitivities else ())
    return Response(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in fields})


class _Out:
    """Output arrays of one block, filled part by part (``be``: the branches' b_e; P and A are
    stacked at the end)."""

    be = None

    def __init__(self, n: int, S: int, sensitivities: bool) -> None:
        self.state = np.empty((n, S))
        if sensitivities:
            self.dP_dpred = np.zeros((n, 5, S))
            self.dstate_df = np.zeros((n, S, 5))
            self.dstate_dpred = np.zeros((n, S, S))


def _branches(law, geo, s_pred, beta, sensitivities, out, y0=None, deferred=False):
    """All Maxwell branches at n points: fills the branch rows of the state and sensitivity
    blocks, returns Σ_i τ_i and [Σ_i dτ_i/dF_j for j = 0..4] as (n,) components.

    db_e/dF_j = J⁻¹ ∂b_tr/∂F_j (R depends on F only through b_tr = F s_pred Fᵀ, ∂R/∂b_tr = 1),
    dτ/dF_j = T db_e/dF_j; dC_v⁻¹/dF_j = F⁻¹ (db_e/dF_j − sym₂(E_j F⁻¹ b_e)) F⁻ᵀ (the explicit
    part from dF⁻¹ = −F⁻¹ dF F⁻¹). For s_pred the maps are linear: db_e/ds_k = J⁻¹ F e_k Fᵀ,
    dC_v⁻¹/ds_k = F⁻¹ db_e F⁻ᵀ. F and F⁻¹ are repeated per branch: mixing (n,) and (nb, n)
    operands costs 2–3× a same-shape operation.
    """
    nb = law.n_branches
    n = s_pred.shape[0]
    pred = [np.ascontiguousarray(s_pred[:, k:4 * nb:4].T) for k in range(4)]   # (nb, n)
    F = [np.repeat(c[None], nb, axis=0) for c in geo.F]
    Fi = [np.repeat(c[None], nb, axis=0) for c in geo.Finv]
    st = _stack(law, n, beta)
    btr = kern.elastic_b(F, pred)[1]
    parts = chord = None
    if beta > 0.0:
        if deferred and not sensitivities:   # the tangent may never be asked for: chord
            chord = _local_solve_chord(st, btr, beta, y0)
        y, LU, parts = chord if chord is not None else _local_solve_parts(st, btr, beta, y0)
        x = kern.elastic_b(Fi, y)[1]                      # C_v⁻¹ = F⁻¹ b_e F⁻ᵀ
    else:
        y, LU, x = btr, None, pred
    _put_blocks(out.state, [[xk] for xk in x])
    if chord is not None and LU is None:
        # chord iterations ended on the start's factors: τ from its values, T and J(b_e)'s
        # factors built at b_e only if the tangent is asked for (they then also start the next
        # call's predictor)
        out.be = LocalStart(y, btr, y0.LU)
        tau = (tan.from_values(y, parts) if parts is not None
               else tan.kirchhoff_tangent(y, st.mu, st.lam, st.wm, st.mr)[0])
        tau_sum = [_branch_sum(t) for t in tau]
        start = out.be

        def dtau_of_f():
            _, J, full = st.newton_system(btr, y)
            factors = kern.lu_factor(J)
            start.LU = factors
            T = (tan.from_parts(y, full) if full is not None
                 else tan.kirchhoff_tangent(y, st.mu, st.lam, st.wm, st.mr))[1]
            return [[_branch_sum(d) for d in tan.apply(T, kern.lu_solve(factors, rhs))]
                    for rhs in tan.elastic_b_derivatives(F, pred)]

        return tau_sum, dtau_of_f
    out.be = LocalStart(y, btr, LU)

    def solve(rhs):
        return rhs if LU is None else kern.lu_solve(LU, rhs)

    # τ and T at b_e: from the local solve's last system when it has them
    tau, T = (tan.from_parts(y, parts) if parts is not None
              else tan.kirchhoff_tangent(y, st.mu, st.lam, st.wm, st.mr))
    tau_sum = [_branch_sum(t) for t in tau]

    def dtau_of_f():
        return [[_branch_sum(d) for d in tan.apply(T, solve(rhs))]
                for rhs in tan.elastic_b_derivatives(F, pred)]

    if deferred and not sensitivities:
        return tau_sum, dtau_of_f
    if not sensitivities:
        return tau_sum, dtau_of_f()
    dtau = []
    Vb = tan.times_symmetric(Fi, y) if LU is not None else None
    dxs = []
    for j, rhs in enumerate(tan.elastic_b_derivatives(F, pred)):
        dy = solve(rhs)
        dtau.append([_branch_sum(d) for d in tan.apply(T, dy)])
        if Vb is not None:
            dxs.append(kern.elastic_b(Fi, tan.minus_sym_unit_product(dy, j, Vb))[1])
    if dxs:
        _put_blocks(out.dstate_df, [[dx[m] for dx in dxs] for m in range(4)], cols=False)
    _pred_blocks(nb, Fi, tan.push_forward_units(F), solve, T, LU is None, out)
    return tau_sum, dtau


def _put_blocks(target, comps, rows=True, cols=True):
    """target[:, R_i, C_i] = comps[r][c][i] for every branch i (target (n, S) or (n, ·, ·)).

    comps: nested lists of (nb, n) arrays, one per (row, column) of a branch's block; R_i (C_i)
    is branch i's slice 4i … 4i + len when ``rows`` (``cols``), else the whole axis; a 2D target
    takes comps[r][0] in its columns 4i + r. One stack and one strided copy per branch: ~10×
    faster than a fancy-indexed assignment per component."""
    nr, nc = len(comps), len(comps[0])
    blk = np.stack([c for row in comps for c in row], axis=-1)      # (nb, n, nr·nc)
    blk = blk.reshape(blk.shape[:2] + ((nr,) if target.ndim == 2 else (nr, nc)))
    for i in range(blk.shape[0]):
        r = slice(4 * i, 4 * i + nr) if rows else slice(None)
        if target.ndim == 2:
            target[:, r] = blk[i]
        else:
            target[:, r, slice(4 * i, 4 * i + nc) if cols else slice(None)] = blk[i]


def _branch_sum(d):
    """Σ over the leading (branch) axis; a plain addition for ≤ 2 branches is ~3× cheaper than a
    reduction at small n."""
    if d.shape[0] == 1:
        return d[0]
    if d.shape[0] == 2:
        return d[0] + d[1]
    return d.sum(axis=0)


def _pred_blocks(nb, Fi, units, solve, T, frozen, out):
    """The branch columns of dP_dpred and dstate_dpred (block diagonal: each branch sees its
    own s_pred only)."""
    dPs, dxs = [], []
    for rhs in units:
        dy = solve(rhs)
        dPs.append(tan.piola(Fi, tan.apply(T, dy)))
        if not frozen:
            dxs.append(kern.elastic_b(Fi, dy)[1])
    _put_blocks(out.dP_dpred, [[dP[a] for dP in dPs] for a in range(5)], rows=False)
    if frozen:
        for i in range(nb):
            out.dstate_dpred[:, 4 * i:4 * i + 4, 4 * i:4 * i + 4] = np.eye(4)
    else:
        _put_blocks(out.dstate_dpred, [[dx[m] for dx in dxs] for m in range(4)])


class _Geometry:
    """F and F⁻¹ (in-plane entries row-major, then 1/F_zz) as (n,) components."""

    def __init__(self, f):
        self.F = [np.ascontiguousarray(f[:, j]) for j in range(5)]
        a, b, c, d, z = self.F
        idet = 1.0 / (a * d - b * c)
        self.Finv = (d * idet, -b * idet, -c * idet, a * idet, 1.0 / z)


def _elastic(law, geo, s_pred, beta, sensitivities, out, y0=None, deferred=False):
    """P and A of the Maxwell branches and the spring (None if there are none): their
    Kirchhoff stresses and derivatives summed, then one Piola map P = τ F⁻ᵀ. ``deferred``: A
    as a function computing it (the branches' factors and T kept), not an array."""
    tau = dtau = None
    if law.n_branches:
        tau, dtau = _branches(law, geo, s_pred, beta, sensitivities, out, y0, deferred)
    spring = None
    if law.model.spring > 0.0:
        lam1, mu1 = law.lame_per_modulus
        Es, w = law.model.spring, law.stiffening.w
        b = kern.left_cauchy_green(geo.F)
        ts, Ts = tan.kirchhoff_tangent(b, mu1 * Es, lam1 * Es, w * mu1 * Es,
                                       law.stiffening.mooney_rivlin)
        spring = Ts
        tau = ts if tau is None else [t + u for t, u in zip(tau, ts, strict=True)]
    if tau is None:
        return None
    P = tan.piola(geo.Finv, tau)

    def tangent():
        d = dtau() if callable(dtau) else dtau
        if spring is not None:
            dts = [tan.apply(spring, rhs) for rhs in tan.elastic_b_derivatives_identity(geo.F)]
            d = dts if d is None else [[t + u for t, u in zip(dt, du, strict=True)]
                                       for dt, du in zip(d, dts, strict=True)]
        return tan.piola_tangent(geo.Finv, P, [tan.piola(geo.Finv, dk) for dk in d])

    return P, (tangent if deferred and not sensitivities else tangent())


def _dashpot(law, geo, s_pred, beta, sensitivities, out):
    """P and A of the parallel dashpot (None if absent or β = 0: no stress, state frozen);
    fills its state rows and sensitivity blocks."""
    nb = law.n_branches
    sl = slice(4 * nb, 4 * nb + 4)
    if beta == 0.0:
        out.state[:, sl] = s_pred[:, sl]
        if sensitivities:
            out.dstate_dpred[:, sl, sl] = np.eye(4)
        return None
    lam1, mu1 = law.lame_per_modulus
    F = geo.F
    coef = law.model.dashpot / beta
    P, A = tan.dashpot_response(F, [s_pred[:, 4 * nb + k] for k in range(4)], coef, lam1, mu1)
    for k, Ek in enumerate(kern.green(F)):
        out.state[:, 4 * nb + k] = Ek
    if sensitivities:
        for j, dE in enumerate(tan.green_derivatives(F)):
            for k in range(4):
                if dE[k] is not None:
                    out.dstate_df[:, 4 * nb + k, j] = dE[k]
        # P_d = F S_d(E(F) − E_pred), S_d linear: dP_d/dE_pred,k = −F (coef C1:e_k)
        for k in range(4):
            for a, Pa in enumerate(tan.times_f(F, tan.unit_stress(k, -coef, lam1, mu1))):
                out.dP_dpred[:, a, 4 * nb + k] = Pa
    return P, A


def respond_warm(law: FiniteLaw, f: np.ndarray, s_pred: np.ndarray, beta: float,
                 be_start=None, sensitivities: bool = False) -> tuple[Response, object]:
    """:func:`respond`, its local Newton started at ``be_start`` (the branches' b_e,
    4 × (nb, n), of a nearby F at the same s_pred and β: the previous global Newton iterate's,
    or the converged one's for the sensitivity blocks) instead of the small-strain closed form;
    returns (Response, b_e for the next call). The solution is the same (the local problem has
    one root; the tolerance 1e-13), only ~2 of the ~3 local iterations are saved. Inputs above
    one block (:func:`_block_size`) run as :func:`respond` and return b_e None."""
    prepare()
    f, s_pred, beta = _check(law, f, s_pred, beta)
    if f.shape[0] > _block_size(law):
        return respond(law, f, s_pred, beta, sensitivities), None
    if be_start is not None and np.shape(be_start[0]) != (law.n_branches, f.shape[0]):
        be_start = None
    return respond_and_be(law, f, s_pred, beta, sensitivities, be_start)


def _respond_block(law: FiniteLaw, f, s_pred, beta, sensitivities) -> Response:
    """:func:`respond` on one block of points."""
    return respond_and_be(law, f, s_pred, beta, sensitivities)[0]


def respond_and_be(law: FiniteLaw, f, s_pred, beta, sensitivities, y0=None, deferred=False):
    """(:func:`respond` on one block of checked input, the branches' b_e as 4 × (nb, n) or
    None); ``y0``: a start for the local Newton (b_e of a nearby F). ``deferred`` (no
    sensitivities): the Response's A is None and a third item, a function returning A, follows
    (the tangent directions cost ~40 % of an update; a Newton iterate may never need them)."""
    n = f.shape[0]
    geo = _Geometry(f)
    out = _Out(n, law.state_size, sensitivities)
    lazy = deferred and not sensitivities
    parts = [_elastic(law, geo, s_pred, beta, sensitivities, out, y0, lazy)]
    if law.has_dashpot:
        parts.append(_dashpot(law, geo, s_pred, beta, sensitivities, out))
    parts = [p for p in parts if p is not None]

    def tangent():
        if not parts:
            return np.zeros((n, 5, 5))
        A = parts[0][1]() if callable(parts[0][1]) else parts[0][1]
        if len(parts) == 2:
            A = [[p + q for p, q in zip(ra, rb, strict=True)]
                 for ra, rb in zip(A, parts[1][1], strict=True)]
        return np.stack([c for row in A for c in row], axis=1).reshape(n, 5, 5)

    if not parts:
        out.P = np.zeros((n, 5))
    else:
        P = parts[0][0]
        if len(parts) == 2:
            P = [p + q for p, q in zip(P, parts[1][0], strict=True)]
        out.P = np.stack(P, axis=1)
    if lazy:
        return Response(P=out.P, A=None, state=out.state), out.be, tangent
    out.A = tangent()
    if not sensitivities:
        return Response(P=out.P, A=out.A, state=out.state), out.be
    return Response(P=out.P, A=out.A, state=out.state, dP_dpred=out.dP_dpred,
                    dstate_df=out.dstate_df, dstate_dpred=out.dstate_dpred), out.be


def respond_deferred(law: FiniteLaw, f: np.ndarray, s_pred: np.ndarray, beta: float,
                     be_start=None) -> tuple[Response, object, object]:
    """:func:`respond_warm` with the tangent deferred: (Response with A None, b_e for the next
    call, a function returning A — the same array :func:`respond` gives). Inputs above one
    block (:func:`_block_size`) run as :func:`respond` (A computed, the function returns it)."""
    prepare()
    f, s_pred, beta = _check(law, f, s_pred, beta)
    if f.shape[0] > _block_size(law):
        r = respond(law, f, s_pred, beta)
        return r, None, lambda: r.A
    if be_start is not None and np.shape(be_start[0]) != (law.n_branches, f.shape[0]):
        be_start = None
    return respond_and_be(law, f, s_pred, beta, False, be_start, deferred=True)


def zz_response(law: FiniteLaw, f, s_pred, beta, y0=None):
    """(P_zz, ∂P_zz/∂F_zz, the branches' b_e or None) at n points of checked input: what the
    plane-stress Newton on F_zz needs — one tangent direction of five, no state or blocks.

    Elastic parts: P_zz = τ_zz/F_zz, ∂P_zz/∂F_zz = (dτ_zz/dF_zz − P_zz)/F_zz; dashpot:
    P_zz = F_zz S_zz, ∂P_zz/∂F_zz = coef (λ/E + 2μ/E) F_zz² + S_zz.
    """
    geo = _Geometry(f)
    F, iz = geo.F, geo.Finv[4]
    z = F[4]
    nb = law.n_branches
    tzz = dtzz = be = None
    if nb:
        pred = [np.ascontiguousarray(s_pred[:, k:4 * nb:4].T) for k in range(4)]
        Fb = [np.repeat(c[None], nb, axis=0) for c in F]
        st = _stack(law, f.shape[0], beta)
        btr = kern.elastic_b(Fb, pred)[1]
        y, LU = _local_solve(st, btr, beta, y0) if beta > 0.0 else (btr, None)
        be = y
        tau, T = tan.kirchhoff_tangent(y, st.mu, st.lam, st.wm, st.mr)
        rhs = (None, None, (2.0 * Fb[4]) * pred[2], None)
        dt = tan.apply(T, rhs if LU is None else kern.lu_solve(LU, rhs))
        tzz, dtzz = _branch_sum(tau[2]), _branch_sum(dt[2])
    if law.model.spring > 0.0:
        lam1, mu1 = law.lame_per_modulus
        Es = law.model.spring
        ts, Ts = tan.kirchhoff_tangent(kern.left_cauchy_green(F), mu1 * Es, lam1 * Es,
                                       law.stiffening.w * mu1 * Es, law.stiffening.mooney_rivlin)
        ds = tan.apply(Ts, (None, None, 2.0 * z, None))[2]
        tzz, dtzz = (ts[2], ds) if tzz is None else (tzz + ts[2], dtzz + ds)
    if tzz is None:
        Pzz, Azz = np.zeros_like(z), np.zeros_like(z)
    else:
        Pzz = tzz * iz
        Azz = (dtzz - Pzz) * iz
    if law.has_dashpot and beta > 0.0:
        lam1, mu1 = law.lame_per_modulus
        coef = law.model.dashpot / beta
        a, b, c, d, _ = F
        e = [s_pred[:, 4 * nb + k] for k in range(3)]
        tr = (0.5 * (a * a + c * c - 1.0) - e[0] + 0.5 * (b * b + d * d - 1.0) - e[1]
              + 0.5 * (z * z - 1.0) - e[2])
        Szz = coef * (lam1 * tr + 2.0 * mu1 * (0.5 * (z * z - 1.0) - e[2]))
        Pzz = Pzz + z * Szz
        Azz = Azz + (coef * (lam1 + 2.0 * mu1)) * z * z + Szz
    return Pzz, Azz, be
