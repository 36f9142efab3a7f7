"""Point kernels of the finite-strain law (:mod:`rheosim.physics.finite_strain`).

Every kernel takes tensor *components* — sequences of arrays of any common (broadcastable) shape —
and is complex-analytic, so that a complex-step number p + i h·dp (h = 1e-30) carries the exact
directional derivative through it (Squire & Trapp 1998, SIAM Rev. 40:110; Martins, Sturdza &
Alonso 2003, ACM TOMS 29:245). The component layouts are rheosim's: F = (xx, xy, yx, yy, zz)
(F_ij = ∂x_i/∂X_j, "z" out of plane, block diagonal: a 2×2 in-plane block and F_zz), symmetric
tensors = (xx, yy, zz, xy) with tensor shear. The module knows nothing of meshes.

NumPy's complex log and exp are ~100× slower than a real one; :func:`clog`/:func:`cexp` apply
the first-order rule ln(a + i b) = ln a + i b/a, exact for complex-step numbers (the dropped
terms are O(h²) = 1e-60).
"""

from __future__ import annotations

import numpy as np


def clog(z):
    """ln z for real z or a complex-step number (exact derivative in Im)."""
    if np.iscomplexobj(z):
        re = z.real
        return np.log(re) + 1j * (z.imag / re)
    return np.log(z)


def cexp(z):
    """exp z for real z or a complex-step number."""
    if np.iscomplexobj(z):
        e = np.exp(z.real)
        return e + 1j * (e * z.imag)
    return np.exp(z)


def kirchhoff(b, mu, lam, w, mr: bool):
    """Kirchhoff stress τ = 2 b ∂W/∂b of the elastic law at b = (xx, yy, zz, xy).

    Neo-Hookean (Bonet & Wood 2008 Eq. 6.28): τ = μ (b − 1) + λ ln J 1, ln J = ½ ln det b.
    Mooney–Rivlin term (w > 0, ``mr``): + w μ [J^{−4/3}(I₁ b − b² − ⅔ I₂ 1) − J^{−2/3}(b − ⅓ I₁ 1)],
    the derivative of w μ/2 (Ī₂ − Ī₁) (Holzapfel 2000 Eqs. 6.98–6.101 for the invariant
    derivatives ∂I₁/∂b = 1, ∂I₂/∂b = I₁ 1 − b, ∂J/∂b = ½ J b⁻¹).
    """
    bxx, byy, bzz, bxy = b
    lnI3 = clog((bxx * byy - bxy * bxy) * bzz)
    vol = lam * (0.5 * lnI3) - mu
    txx, tyy, tzz, txy = mu * bxx + vol, mu * byy + vol, mu * bzz + vol, mu * bxy
    if mr:
        sxx, syy, szz = bxx * bxx + bxy * bxy, byy * byy + bxy * bxy, bzz * bzz
        sxy = bxy * (bxx + byy)
        I1 = bxx + byy + bzz
        I2 = 0.5 * (I1 * I1 - (sxx + syy + szz))
        j13 = cexp(-lnI3 / 3.0)
        j23 = j13 * j13
        wm = w * mu
        cb = wm * (j23 * I1 - j13)
        cs = -wm * j23
        c1 = wm * (j13 * I1 / 3.0 - (2.0 / 3.0) * j23 * I2)
        txx = txx + cb * bxx + cs * sxx + c1
        tyy = tyy + cb * byy + cs * syy + c1
        tzz = tzz + cb * bzz + cs * szz + c1
        txy = txy + cb * bxy + cs * sxy
    return txx, tyy, tzz, txy


def energy(b, mu, lam, w, mr: bool):
    """W(b) in J/m³ of reference volume: μ/2 (I₁ − 3 − 2 ln J) + λ/2 (ln J)² [+ w μ/2 (Ī₂ − Ī₁)]."""
    bxx, byy, bzz, bxy = b
    lnI3 = clog((bxx * byy - bxy * bxy) * bzz)
    I1 = bxx + byy + bzz
    W = 0.5 * mu * (I1 - 3.0 - lnI3) + 0.125 * lam * lnI3 * lnI3
    if mr:
        I2 = 0.5 * (I1 * I1 - (bxx * bxx + byy * byy + bzz * bzz + 2 * bxy * bxy))
        j13 = cexp(-lnI3 / 3.0)
        W = W + 0.5 * w * mu * (j13 * j13 * I2 - j13 * I1)
    return W


def flow(b, mu, lam, w, mr: bool, inv_c, gamma):
    """h(b_e) = (V⁻¹:τ_e) b_e, the spatial viscous rate: −½ L_v b_e = h (symmetric because τ_e
    and b_e are coaxial), with V⁻¹:τ = (1/c)[(1+γ) τ − γ tr(τ) 1]."""
    txx, tyy, tzz, txy = kirchhoff(b, mu, lam, w, mr)
    bxx, byy, bzz, bxy = b
    tr = (gamma * inv_c) * (txx + tyy + tzz)
    k = (1.0 + gamma) * inv_c
    gxx, gyy, gzz, gxy = k * txx - tr, k * tyy - tr, k * tzz - tr, k * txy
    return (gxx * bxx + gxy * bxy, gxy * bxy + gyy * byy, gzz * bzz,
            0.5 * (gxx * bxy + gxy * byy + gxy * bxx + gyy * bxy))


def cv_rate(F, x, mu, lam, w, mr: bool, inv_c, gamma):
    """The brief's material form: d/dt C_v⁻¹ = −2 F⁻¹ (V⁻¹:τ_e) b_e F⁻ᵀ at x = C_v⁻¹.

    Equal to −2 F⁻¹ h(b_e) F⁻ᵀ; kept as its own formula (through F C_v⁻¹, not b_e F⁻ᵀ) so a test
    can check that the spatial residual that :func:`rheosim.physics.finite_strain.respond`
    solves is this one.
    """
    a, b, c, d, z = F
    (p00, p01, p10, p11), be = elastic_b(F, x)
    txx, tyy, tzz, txy = kirchhoff(be, mu, lam, w, mr)
    tr = gamma * (txx + tyy + tzz)
    k = inv_c * (1.0 + gamma)
    gxx, gyy = k * txx - inv_c * tr, k * tyy - inv_c * tr
    gzz, gxy = k * tzz - inv_c * tr, k * txy
    m00, m01 = gxx * p00 + gxy * p10, gxx * p01 + gxy * p11      # (V⁻¹:τ) F C_v⁻¹
    m10, m11 = gxy * p00 + gyy * p10, gxy * p01 + gyy * p11
    s = -2.0 / (a * d - b * c)
    return (s * (d * m00 - b * m10), s * (a * m11 - c * m01), -2.0 * gzz * x[2],
            0.5 * s * (d * m01 - b * m11 + a * m10 - c * m00))


def piola(F, t):
    """P = τ F⁻ᵀ, (xx, xy, yx, yy, zz), from the Kirchhoff stress t = (xx, yy, zz, xy)."""
    a, b, c, d, z = F
    txx, tyy, tzz, txy = t
    det = a * d - b * c
    return ((txx * d - txy * b) / det, (txy * a - txx * c) / det,
            (txy * d - tyy * b) / det, (tyy * a - txy * c) / det, tzz / z)


def elastic_b(F, x):
    """(F X as its 2×2 in-plane entries, F X Fᵀ as (xx, yy, zz, xy)) for a symmetric X."""
    a, b, c, d, z = F
    x0, x1, x2, x3 = x
    p00, p01 = a * x0 + b * x3, a * x3 + b * x1
    p10, p11 = c * x0 + d * x3, c * x3 + d * x1
    return (p00, p01, p10, p11), (p00 * a + p01 * b, p10 * c + p11 * d, z * z * x2,
                                  0.5 * (p00 * c + p01 * d + p10 * a + p11 * b))


def push_forward_units(F):
    """F E_k Fᵀ for the unit symmetric tensors E_k (xx, yy, zz, xy): ∂b_tr/∂s_pred,k."""
    a, b, c, d, z = F
    return ([a * a, c * c, 0.0, a * c], [b * b, d * d, 0.0, b * d], [0.0, 0.0, z * z, 0.0],
            [2.0 * a * b, 2.0 * c * d, 0.0, a * d + b * c])


def pull_back(F, y):
    """F⁻¹ Y F⁻ᵀ for a symmetric Y (C_v⁻¹ = F⁻¹ b_e F⁻ᵀ)."""
    a, b, c, d, z = F
    det = a * d - b * c
    inv = (d / det, -b / det, -c / det, a / det)
    return elastic_b(inv + (1.0 / z,), y)[1]


def green(F):
    """Green–Lagrange strain E = ½(FᵀF − 1), (xx, yy, zz, xy)."""
    a, b, c, d, z = F
    return (0.5 * (a * a + c * c - 1.0), 0.5 * (b * b + d * d - 1.0), 0.5 * (z * z - 1.0),
            0.5 * (a * b + c * d))


def dashpot(F, e_pred, coef, lam1, mu1):
    """P_d = F S_d with S_d = coef · C1:(E(F) − E_pred), coef = c_d/β; C1 = λ/E 1⊗1 + 2 μ/E I."""
    a, b, c, d, z = F
    dE = [Ek - Pk for Ek, Pk in zip(green(F), e_pred, strict=True)]
    tr = lam1 * (dE[0] + dE[1] + dE[2])
    Sxx, Syy = coef * (tr + 2 * mu1 * dE[0]), coef * (tr + 2 * mu1 * dE[1])
    Szz, Sxy = coef * (tr + 2 * mu1 * dE[2]), coef * (2 * mu1 * dE[3])
    return (a * Sxx + b * Sxy, a * Sxy + b * Syy, c * Sxx + d * Sxy, c * Sxy + d * Syy, z * Szz)


def dashpot_tangent(F, e_pred, coef, lam1, mu1):
    """(P_d, [∂P_d/∂F_j for j = 0..4]) of :func:`dashpot`, analytically.

    ∂P_d/∂F_j = E_j S_d + F ∂S_d/∂F_j, ∂S_d = coef C1:∂E, ∂E/∂F_j = sym(Fᵀ E_j):
    (a, 0, 0, b/2), (0, b, 0, a/2), (c, 0, 0, d/2), (0, d, 0, c/2), (0, 0, z, 0) for
    F = (a, b, c, d, z)."""
    a, b, c, d, z = F

    def stress(dE):
        tr = lam1 * (dE[0] + dE[1] + dE[2])
        return (coef * (tr + 2 * mu1 * dE[0]), coef * (tr + 2 * mu1 * dE[1]),
                coef * (tr + 2 * mu1 * dE[2]), coef * (2 * mu1 * dE[3]))

    def times_f(S):
        Sxx, Syy, Szz, Sxy = S
        return [a * Sxx + b * Sxy, a * Sxy + b * Syy, c * Sxx + d * Sxy, c * Sxy + d * Syy,
                z * Szz]

    S = stress([Ek - Pk for Ek, Pk in zip(green(F), e_pred, strict=True)])
    Sxx, Syy, Szz, Sxy = S
    zero = 0.0 * a
    dEs = ((a, zero, zero, 0.5 * b), (zero, b, zero, 0.5 * a), (c, zero, zero, 0.5 * d),
           (zero, d, zero, 0.5 * c), (zero, zero, z, zero))
    # E_j S for F_j = F_pq puts row q of S into row p of P
    ES = ((Sxx, Sxy, zero, zero, zero), (Sxy, Syy, zero, zero, zero),
          (zero, zero, Sxx, Sxy, zero), (zero, zero, Sxy, Syy, zero),
          (zero, zero, zero, zero, Szz))
    dP = [[e + fs for e, fs in zip(ES[j], times_f(stress(dEs[j])), strict=True)]
          for j in range(5)]
    return times_f(S), dP


def left_cauchy_green(F):
    """b = F Fᵀ, (xx, yy, zz, xy)."""
    a, b, c, d, z = F
    return (a * a + b * b, c * c + d * d, z * z, a * c + b * d)


def spring(F, mu, lam, w, mr: bool):
    """P of the equilibrium spring: the elastic law on b = F Fᵀ."""
    return piola(F, kirchhoff(left_cauchy_green(F), mu, lam, w, mr))


def lu_factor(J):
    """LU factors (Doolittle, no pivoting) of m×m systems given as nested lists of arrays.

    No pivoting: the local Jacobians are I + 2β ∂h/∂b_e, which at small strain is (1 + β E/c) I
    and stays diagonally dominant at the strains of interest; a zero or NaN pivot shows up as a
    non-finite solution, which the caller treats as a failed update.
    """
    m = len(J)
    LU = [list(row) for row in J]
    for p in range(m):
        inv = 1.0 / LU[p][p]
        for i in range(p + 1, m):
            factor = LU[i][p] * inv
            LU[i][p] = factor
            for j in range(p + 1, m):
                LU[i][j] = LU[i][j] - factor * LU[p][j]
    return LU


def lu_solve(LU, rhs):
    """Solve with :func:`lu_factor`'s factors; rhs: m arrays (any shape broadcasting with LU's),
    ``None`` for an exact zero (skipped: the sparse right-hand sides of the tangent)."""
    m = len(rhs)
    z = list(rhs)
    for i in range(1, m):
        for j in range(i):
            if z[j] is not None:
                t = LU[i][j] * z[j]
                z[i] = -t if z[i] is None else z[i] - t
    x: list = [None] * m
    for i in range(m - 1, -1, -1):
        s = z[i]
        for j in range(i + 1, m):
            if x[j] is not None:
                t = LU[i][j] * x[j]
                s = -t if s is None else s - t
        x[i] = None if s is None else s / LU[i][i]
    return x


def solve(J, rhs):
    """Solve J x = rhs (nested lists of arrays) by :func:`lu_factor` and :func:`lu_solve`."""
    return lu_solve(lu_factor(J), rhs)
