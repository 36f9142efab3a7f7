"""The finite-strain law's complex-step tangent and sensitivities, frozen as an independent check.

This is rheosim.physics._finite_update / _finite_derived as they were before the analytic
derivatives (branch finite-law, commit a1b28da): the consistent tangent, the sensitivity blocks and
the parameter sensitivities by complex-step differentiation (Squire & Trapp 1998; Martins et al.
2003) through the complex-analytic kernels, the chain rule through the local solve applied one
direction at a time. The analytic derivatives of rheosim must agree with these to round-off
(tests/physics/test_finite_strain_analytic.py). The module keeps its own copy of the local
Newton solve, so it shares only the point kernels (_finite_kernels) with the library.
"""

from __future__ import annotations

from math import isfinite

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics import _finite_kernels as kern
from rheosim.physics import _finite_tangent as tan
from rheosim.physics import finite_strain as fs
from rheosim.physics._finite_law import FiniteLaw, LocalUpdateError, Response

_H = 1e-30                      # complex step: no subtraction, so any tiny h is exact
_NEWTON_TOL = 1e-13             # relative update size at which the local Newton stops
_NEWTON_MAX = 40


def _along(values, tangents):
    """Complex components values + i h · tangents (tangents (D, n) real per component)."""
    return [v + (1j * _H) * t for v, t in zip(values, tangents, strict=True)]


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
    """Points per block so that a stacked complex array (n_branches, block) stays ≤ ~56 kB.

    Larger arrays fall above glibc's dynamic mmap/trim thresholds and are mapped and unmapped at
    every NumPy operation: an earlier version that stacked 9 derivative directions in one array
    was ~5× slower on a 1600-point call for that reason alone.
    """
    return max(256, 3500 // max(1, law.n_branches))


class _Stack:
    """The Maxwell branches stacked along a leading axis, constants as full (nb, n) arrays
    (broadcasting a (nb, 1) constant against a complex array costs twice a same-shape op)."""

    def __init__(self, law: FiniteLaw, n: int) -> None:
        lam1, mu1 = law.lame_per_modulus
        E = np.asarray(law.model.E, dtype=float)[:, None] * np.ones((1, n))
        c = np.asarray(law.model.c, dtype=float)[:, None] * np.ones((1, n))
        self.mu, self.lam, self.inv_c, self.rate = mu1 * E, lam1 * E, 1.0 / c, E / c
        self.mu_c, self.lam_c = self.mu.astype(complex), self.lam.astype(complex)
        self.gamma, self.w, self.mr = law.poisson, law.stiffening.w, law.stiffening.mooney_rivlin

    def flow_jacobian(self, y):
        """h(b_e) and ∂h/∂b_e (nested 4×4 lists of (nb, n) arrays).

        Neo-Hookean, analytically: h = kμ b² + s b (in-plane b² by components), k = (1+γ)/c,
        s = λ(1−2γ)/c ln J + μ(2γ−1)/c − γμ/c tr b, so ∂h_i/∂b_k = kμ ∂(b²)_i/∂b_k + b_i ∂s/∂b_k
        + s δ_ik with ∂ln J/∂b = ½ b⁻¹ (components (b_yy, b_xx, ·, −2 b_xy)/(2 det₂) in-plane).
        Mooney–Rivlin: :meth:`_mooney_rivlin_jacobian`.
        """
        if self.mr:
            return self._mooney_rivlin_jacobian(y)
        u, v, zc, m = y
        g, mu, ic = self.gamma, self.mu, self.inv_c
        d2 = u * v - m * m
        lnJ = 0.5 * np.log(d2 * zc)
        kmu = (1.0 + g) * ic * mu
        a1 = self.lam * (1.0 - 2.0 * g) * ic
        a2 = g * mu * ic
        s = a1 * lnJ + (2.0 * g - 1.0) * mu * ic - a2 * (u + v + zc)
        h = [kmu * (u * u + m * m) + s * u, kmu * (v * v + m * m) + s * v,
             (kmu * zc + s) * zc, (kmu * (u + v) + s) * m]
        half = 0.5 * a1 / d2
        ds = [half * v - a2, half * u - a2, 0.5 * a1 / zc - a2, -2.0 * half * m]
        k2u, k2v, k2m = 2.0 * kmu * u, 2.0 * kmu * v, 2.0 * kmu * m
        kmm = kmu * m
        dsq = [[k2u, None, None, k2m], [None, k2v, None, k2m], [None, None, 2.0 * kmu * zc, None],
               [kmm, kmm, None, kmu * (u + v)]]
        J = [[None] * 4 for _ in range(4)]
        for i in range(4):
            for k in range(4):
                e = ds[k] * y[i]
                if dsq[i][k] is not None:
                    e = e + dsq[i][k]
                if i == k:
                    e = e + s
                J[i][k] = e
        return h, J


    def _mooney_rivlin_jacobian(self, y):
        """h and ∂h/∂b_e for Mooney–Rivlin, analytically, one direction e_k at a time.

        τ = α b + β₂ b² + γ₀ 1 with α = μ + wμ(J^{−4/3} I₁ − J^{−2/3}), β₂ = −wμ J^{−4/3},
        γ₀ = λ ln J − μ + wμ(⅓ J^{−2/3} I₁ − ⅔ J^{−4/3} I₂) (kernels.kirchhoff); with
        ∂I₁ = (1, 1, 1, 0), ∂I₂ = (I₁ − b_xx, I₁ − b_yy, I₁ − b_zz, −2 b_xy), ∂ln I₃ = b⁻¹
        components: dτ_k = α e_k + b ∂α_k + β₂ ∂(b²)_k + b² ∂β₂_k + ∂γ₀_k 1, then
        dG_k = k dτ_k − γ/c tr(dτ_k) 1 and dh_k = sym(dG_k b + G e_k).
        """
        u, v, zc, m = y
        g, mu, lam, ic, wm = self.gamma, self.mu, self.lam, self.inv_c, self.w * self.mu
        d2 = u * v - m * m
        lnI3 = np.log(d2 * zc)
        I1 = u + v + zc
        sq = (u * u + m * m, v * v + m * m, zc * zc, m * (u + v))
        I2 = 0.5 * (I1 * I1 - (sq[0] + sq[1] + sq[2]))          # tr b² = Σ (b²)_ii
        j13 = np.exp(-lnI3 / 3.0)
        j23 = j13 * j13
        alpha = mu + wm * (j23 * I1 - j13)
        beta2 = -wm * j23
        gamma0 = 0.5 * lam * lnI3 - mu + wm * (j13 * I1 / 3.0 - (2.0 / 3.0) * j23 * I2)
        tau = [alpha * y[i] + beta2 * sq[i] + (gamma0 if i < 3 else 0.0) for i in range(4)]
        k = (1.0 + g) * ic
        gic = g * ic
        tr = gic * (tau[0] + tau[1] + tau[2])
        G = [k * tau[0] - tr, k * tau[1] - tr, k * tau[2] - tr, k * tau[3]]
        h = _sym_product(G, y)
        dln = (v / d2, u / d2, 1.0 / zc, -2.0 * m / d2)
        dI1 = (1.0, 1.0, 1.0, 0.0)
        dI2 = (I1 - u, I1 - v, I1 - zc, -2.0 * m)
        dsq = ((2 * u, 0.0, 0.0, m), (0.0, 2 * v, 0.0, m), (0.0, 0.0, 2 * zc, 0.0),
               (2 * m, 2 * m, 0.0, u + v))                    # dsq[k][i] = ∂(b²)_i/∂b_k
        cols = []
        for kk in range(4):
            dj13 = (-1.0 / 3.0) * j13 * dln[kk]
            dj23 = (-2.0 / 3.0) * j23 * dln[kk]
            da = wm * (dj23 * I1 + j23 * dI1[kk] - dj13)
            db2 = -wm * dj23
            dg0 = (0.5 * lam * dln[kk]
                   + wm * ((dj13 * I1 + j13 * dI1[kk]) / 3.0
                           - (2.0 / 3.0) * (dj23 * I2 + j23 * dI2[kk])))
            dtau = [da * y[i] + beta2 * dsq[kk][i] + db2 * sq[i]
                    + (alpha if i == kk else 0.0) + (dg0 if i < 3 else 0.0) for i in range(4)]
            dtr = gic * (dtau[0] + dtau[1] + dtau[2])
            dG = [k * dtau[0] - dtr, k * dtau[1] - dtr, k * dtau[2] - dtr, k * dtau[3]]
            e = [1.0 if i == kk else 0.0 for i in range(4)]
            cols.append([a + b for a, b in zip(_sym_product(dG, y), _sym_product(G, e),
                                               strict=True)])
        return h, [[cols[kk][i] for kk in range(4)] for i in range(4)]


def _sym_product(A, B):
    """Symmetric part of A·B for symmetric A, B as (xx, yy, zz, xy) components."""
    return [A[0] * B[0] + A[3] * B[3], A[3] * B[3] + A[1] * B[1], A[2] * B[2],
            0.5 * (A[0] * B[3] + A[3] * B[1] + A[3] * B[0] + A[1] * B[3])]


def _deriv1(c):
    return [ck.imag / _H for ck in c]


def _local_solve(st: _Stack, btr, beta):
    """b_e from R(b_e) = b_e − b_tr + 2β h(b_e) = 0 by Newton (F·r·Fᵀ of the C_v⁻¹ residual,
    r = C_v⁻¹ − s_pred − β d/dt C_v⁻¹), all branches at once.

    Starts from the small-strain closed form b_e − 1 = (b_tr − 1)/(1 + β E/c). Globalised per
    point: the step is halved while it leaves the positive-definite cone (:func:`_positive_step`)
    or does not decrease max|R| (Armijo, factor 1 − 1e-4 α; strongly auxetic γ ≈ −0.9 with
    β E/c ≳ 1 made plain Newton cycle). Near the solution α = 1, so convergence stays quadratic.
    Returns b_e and the LU factors of ∂R/∂b_e at the last iterate (within ~1e-13 of the solution,
    so the tangent built on them is exact to that order).
    """
    q = beta * st.rate
    y = [(bk + q * ik) / (1.0 + q) for bk, ik in zip(btr, (1.0, 1.0, 1.0, 0.0), strict=True)]
    floor = 1e-12 * (1.0 + np.maximum.reduce([np.abs(b) for b in btr]))   # round-off of R

    def residual(y):
        h, dh = st.flow_jacobian(y)
        R = [btr[i] - y[i] - 2.0 * beta * h[i] for i in range(4)]
        return R, np.maximum.reduce([np.abs(r) for r in R]), dh

    R, rn, dh = residual(y)
    for _ in range(_NEWTON_MAX):
        LU = kern.lu_factor([[2.0 * beta * dh[i][k] + (1.0 if i == k else 0.0) for k in range(4)]
                             for i in range(4)])
        dy = kern.lu_solve(LU, R)
        size = max(float(np.max(np.abs(d))) for d in dy)
        if not isfinite(size):
            break
        scale = max(1.0, max(float(np.max(np.abs(yk))) for yk in y))
        if size <= _NEWTON_TOL * scale:
            return [yk + dk for yk, dk in zip(y, dy, strict=True)], LU
        if size <= 1e-6 * scale:            # quadratic regime: full steps, no line search
            y = [yk + dk for yk, dk in zip(y, dy, strict=True)]
            R, rn, dh = residual(y)
            continue
        alpha = np.ones_like(rn)
        for _ in range(30):
            trial = _positive_step(y, [alpha * d for d in dy])
            R_t, rn_t, dh_t = residual(trial)
            worse = (rn_t > (1.0 - 1e-4 * alpha) * rn) & (rn > floor)
            if not worse.any():
                break
            alpha = np.where(worse, 0.5 * alpha, alpha)
        y, R, rn, dh = trial, R_t, rn_t, dh_t
    raise LocalUpdateError(
        f"the local flow update of the Maxwell branches did not converge in {_NEWTON_MAX} Newton "
        f"iterations (beta = {beta!r} s, max E/c = {float(np.max(st.rate))!r} 1/s); reduce the "
        "time step")


def _positive_step(y, dy):
    """y + α dy with α = 1, ½, ¼, … per point until b_e stays positive definite (det₂ > 0,
    b_zz > 0, b_xx > 0): a full Newton step from far away can leave the cone where ln J_e exists.
    Near the solution α = 1, so quadratic convergence is untouched."""
    alpha = np.ones_like(y[0])
    for _ in range(60):
        t = [yk + alpha * dk for yk, dk in zip(y, dy, strict=True)]
        bad = ~((t[0] * t[1] - t[3] * t[3] > 0.0) & (t[2] > 0.0) & (t[0] > 0.0))
        if not bad.any():
            return t
        alpha = np.where(bad, 0.5 * alpha, alpha)
    return t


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
    f, s_pred, beta = _check(law, f, s_pred, beta)
    n, block = f.shape[0], _block_size(law)
    if n <= block:
        return _respond_block(law, f, s_pred, beta, sensitivities)
    parts = [_respond_block(law, f[j:j + block], s_pred[j:j + block], beta, sensitivities)
             for j in range(0, n, block)]
    fields = ("P", "A", "state") + (("dP_dpred", "dstate_df", "dstate_dpred")
                                    if sensitivities else ())
    return Response(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in fields})


def _branches(law, F, pred, beta, sensitivities, out):
    """All Maxwell branches at n points (F components (n,), pred (4 × (nb, n))); adds P and A
    into ``out`` and fills the branch rows of the state and sensitivity blocks.

    Tangent by the complex-step chain rule, one direction at a time: direction j perturbs
    F_j by i h and b_e by i h db_e/dF_j, db_e/dF_j = J⁻¹ ∂b_tr/∂F_j (R depends on F only through
    b_tr = F s_pred Fᵀ), so Im P/h and Im C_v⁻¹/h are total derivatives. For s_pred the maps are
    linear: db_e/ds_k = J⁻¹ b_tr(e_k), dC_v⁻¹/ds_k = F⁻¹ db_e F⁻ᵀ.
    """
    nb, n = pred[0].shape
    st = _Stack(law, n)
    Fb = [np.repeat(Fk[None], nb, axis=0) for Fk in F]
    Fbc = [Fk.astype(complex) for Fk in Fb]
    btr = kern.elastic_b(Fb, pred)[1]
    LU = None
    if beta > 0.0:
        y, LU = _local_solve(st, btr, beta)
    else:
        y = btr

    def solve(rhs):
        return rhs if LU is None else kern.lu_solve(LU, rhs)

    def stress(Fc, yc):
        return kern.piola(Fc, kern.kirchhoff(yc, st.mu_c, st.lam_c, st.w, st.mr))

    dB = [[0.0 if c is None else c for c in dj]  # the production ∂b/∂F_j, None = 0
          for dj in tan.elastic_b_derivatives(Fb, pred)]
    for j in range(5):
        Fc = list(Fbc)
        Fc[j] = Fb[j] + 1j * _H
        dy = solve([np.broadcast_to(d, (nb, n)) for d in dB[j]])
        yc = _along(y, dy)
        Pc = stress(Fc, yc)
        out.A[:, :, j] += np.stack([p.imag.sum(axis=0) for p in Pc], axis=1) / _H
        if sensitivities and beta > 0.0:
            dx = _deriv1(kern.pull_back(Fc, yc))
            for i in range(nb):
                out.dstate_df[:, 4 * i:4 * i + 4, j] = np.stack([d[i] for d in dx], axis=1)
    out.P += np.stack([p.real.sum(axis=0) for p in Pc], axis=1)
    x = kern.pull_back(Fb, y) if beta > 0.0 else pred
    for i in range(nb):
        out.state[:, 4 * i:4 * i + 4] = np.stack([xk[i] for xk in x], axis=1)
    if not sensitivities:
        return
    zero, one = np.zeros((nb, n)), np.ones((nb, n))
    dB = kern.push_forward_units(Fb)
    for k in range(4):
        unit = [one if m == k else zero for m in range(4)]
        dy = solve([np.broadcast_to(d, (nb, n)) for d in dB[k]])
        dP = _deriv1(stress(Fbc, _along(y, dy)))
        dx = kern.pull_back(Fb, dy) if beta > 0.0 else unit
        for i in range(nb):
            c = 4 * i + k
            out.dP_dpred[:, :, c] = np.stack([d[i] for d in dP], axis=1)
            out.dstate_dpred[:, 4 * i:4 * i + 4, c] = np.stack([d[i] for d in dx], axis=1)


class _Out:
    """Output arrays of one block, filled part by part."""

    def __init__(self, n: int, S: int, sensitivities: bool) -> None:
        self.P, self.A, self.state = np.zeros((n, 5)), np.zeros((n, 5, 5)), np.zeros((n, S))
        if sensitivities:
            self.dP_dpred = np.zeros((n, 5, S))
            self.dstate_df = np.zeros((n, S, 5))
            self.dstate_dpred = np.zeros((n, S, S))


def _respond_block(law: FiniteLaw, f, s_pred, beta, sensitivities) -> Response:
    """:func:`respond` on one block of points."""
    n, nb, S = f.shape[0], law.n_branches, law.state_size
    F = [np.ascontiguousarray(f[:, j]) for j in range(5)]
    out = _Out(n, S, sensitivities)
    lam1, mu1 = law.lame_per_modulus
    w, mr = law.stiffening.w, law.stiffening.mooney_rivlin
    if nb:
        pred = [np.ascontiguousarray(s_pred[:, k:4 * nb:4].T) for k in range(4)]   # (nb, n)
        _branches(law, F, pred, beta, sensitivities, out)
    Fc0 = [Fk.astype(complex) for Fk in F]
    if law.model.spring > 0.0:
        Es = law.model.spring
        for j in range(5):
            Fc = list(Fc0)
            Fc[j] = F[j] + 1j * _H
            Pc = kern.spring(Fc, mu1 * Es, lam1 * Es, w, mr)
            out.A[:, :, j] += np.stack(_deriv1(Pc), axis=1)
        out.P += np.stack([p.real for p in Pc], axis=1)
    if law.has_dashpot:
        sl = slice(4 * nb, 4 * nb + 4)
        e_pred = [np.ascontiguousarray(s_pred[:, 4 * nb + k]) for k in range(4)]
        if beta > 0.0:
            coef = law.model.dashpot / beta
            Pd, dPd = kern.dashpot_tangent(F, e_pred, coef, lam1, mu1)
            out.P += np.stack(Pd, axis=1)
            for j in range(5):
                out.A[:, :, j] += np.stack(dPd[j], axis=1)
                if sensitivities:
                    Fc = list(Fc0)
                    Fc[j] = F[j] + 1j * _H
                    out.dstate_df[:, sl, j] = np.stack(_deriv1(kern.green(Fc)), axis=1)
            out.state[:, sl] = np.stack(kern.green(F), axis=1)
            if sensitivities:
                # P_d is affine in E_pred and vanishes at E_pred = E(F):
                # dP_d/dE_pred,k = P_d(F; E_pred = E(F) + e_k)
                E, zero = kern.green(F), np.zeros(n)
                for k in range(4):
                    shifted = [E[m] + (1.0 if m == k else zero) for m in range(4)]
                    out.dP_dpred[:, :, 4 * nb + k] = np.stack(
                        kern.dashpot(F, shifted, coef, lam1, mu1), axis=1)
        else:
            out.state[:, sl] = s_pred[:, sl]
            if sensitivities:
                out.dstate_dpred[:, sl, sl] = np.eye(4)
    if not sensitivities:
        return Response(P=out.P, A=out.A, state=out.state)
    return Response(P=out.P, A=out.A, state=out.state, dP_dpred=out.dP_dpred,
                    dstate_df=out.dstate_df, dstate_dpred=out.dstate_dpred)


def parameter_sensitivity_cs(law: FiniteLaw, f: np.ndarray, s_pred: np.ndarray, beta: float,
                          response: Response) -> tuple[np.ndarray, np.ndarray]:
    """dP/dθ (n, 5, k) in Pa per unit θ and dstate/dθ (n, S, k), at fixed f and s_pred.

    By the implicit-function theorem on the branch residual R(b_e; θ) = b_e − b_tr + 2β h(b_e; θ):
    db_e/dθ = −J⁻¹ 2β ∂h/∂θ; then P(F, b_e(θ); θ) and C_v⁻¹ = F⁻¹ b_e F⁻ᵀ by the complex-step
    chain rule. θ in :func:`parameter_names` order (E_i in Pa, c_i in Pa·s, the spring in Pa, the
    dashpot in Pa·s, w dimensionless). ``response`` is respond's at (f, s_pred, beta).
    """
    f, s_pred, beta = _check(law, f, s_pred, beta)
    names = fs.parameter_names(law)
    col = {name: j for j, name in enumerate(names)}
    n, nb = f.shape[0], law.n_branches
    F = [np.ascontiguousarray(f[:, j]) for j in range(5)]
    lam1, mu1 = law.lame_per_modulus
    w, mr = law.stiffening.w, law.stiffening.mooney_rivlin
    dP = np.zeros((n, 5, len(names)))
    ds = np.zeros((n, law.state_size, len(names)))
    if nb:
        st = _Stack(law, n)
        Fb = [np.repeat(Fk[None], nb, axis=0) for Fk in F]
        x = [np.ascontiguousarray(response.state[:, k:4 * nb:4].T) for k in range(4)]
        y = list(kern.elastic_b(Fb, x)[1])
        E = np.asarray(law.model.E, dtype=float)[:, None] * np.ones((1, n))
        c = np.asarray(law.model.c, dtype=float)[:, None] * np.ones((1, n))
        if beta > 0.0:
            _, dh = st.flow_jacobian(y)
            LU = kern.lu_factor([[2.0 * beta * dh[i][k] + (1.0 if i == k else 0.0)
                                  for k in range(4)] for i in range(4)])
        # directions: every branch's E, every branch's c (each branch sees only its own), and w
        for key in ("E", "c", "w"):
            if key == "w" and not mr:
                continue
            Ec = E + 1j * _H if key == "E" else E.astype(complex)
            ic = 1.0 / (c + 1j * _H) if key == "c" else (1.0 / c).astype(complex)
            wc = w + 1j * _H if key == "w" else w
            if beta > 0.0:
                yc = [yk.astype(complex) for yk in y]
                h_th = _deriv1(kern.flow(yc, mu1 * Ec, lam1 * Ec, wc, mr, ic, st.gamma))
                dy = kern.lu_solve(LU, [-2.0 * beta * hk for hk in h_th])
            else:
                dy = [np.zeros((nb, n)) for _ in range(4)]
            yc = _along(y, dy)
            dPi = _deriv1(kern.piola([Fk.astype(complex) for Fk in Fb],
                                     kern.kirchhoff(yc, mu1 * Ec, lam1 * Ec, wc, mr)))
            dxi = kern.pull_back(Fb, dy)                    # C_v⁻¹ = F⁻¹ b_e F⁻ᵀ, linear in b_e
            for i in range(nb):
                name = "w" if key == "w" else f"{key}_{i + 1}"
                dP[:, :, col[name]] += np.stack([q[i] for q in dPi], axis=1)
                ds[:, 4 * i:4 * i + 4, col[name]] = np.stack([q[i] for q in dxi], axis=1)
    if law.model.spring > 0.0:
        Es = law.model.spring
        # P_s is linear in E_s; its w-derivative by complex step
        dP[:, :, col["spring"]] = np.stack(kern.spring(F, mu1, lam1, w, mr), axis=1)
        if mr:
            Pc = kern.spring([Fk.astype(complex) for Fk in F], mu1 * Es, lam1 * Es,
                             w + 1j * _H, mr)
            dP[:, :, col["w"]] += np.stack(_deriv1(Pc), axis=1)
    if law.has_dashpot and beta > 0.0:
        sl = slice(4 * nb, 4 * nb + 4)
        # P_d is linear in c_d: its derivative is P_d at c_d = 1
        Pd = kern.dashpot(F, list(s_pred[:, sl].T), 1.0 / beta, lam1, mu1)
        dP[:, :, col["dashpot"]] = np.stack(Pd, axis=1)
    return dP, ds
