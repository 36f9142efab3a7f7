"""Analytic partial derivatives of the finite-strain law (:mod:`rheosim.physics.finite_strain`).

Real-arithmetic companions of the complex-analytic kernels in
:mod:`rheosim.physics._finite_kernels`, used for the consistent tangent and the sensitivities.
Layouts as there: F = (xx, xy, yx, yy, zz), symmetric tensors (xx, yy, zz, xy) with tensor shear,
F⁻¹ passed as its in-plane entries row-major and then 1/F_zz. Components are arrays of any common
broadcastable shape; ``None`` stands for an exact zero (sparse right-hand sides cost nothing).
"""

from __future__ import annotations

import numpy as np

# ---------------------------------------------------------------------------------------------
# the elastic law: τ(b) and T = ∂τ/∂b


class _NeoHookeanT:
    """T = μ I + ½ λ 1 ⊗ ∂ln I₃/∂b (the neo-Hookean τ = μ (b − 1) + ½ λ ln I₃ 1)."""

    __slots__ = ("mu", "g")

    def __init__(self, mu, g):
        self.mu, self.g = mu, g


class _IsotropicT:
    """T = ∂τ/∂b of τ in its in-plane Cayley–Hamilton form (:func:`isotropic_parts`): with
    (t, d, z) = (tr b_in, det b_in, b_zz), τ_in = A b_in + B 1₂, τ_zz = Z, the derivative in a
    direction x is T x = b_in dA + dB 1₂ + A x_in, (T x)_zz = dZ, where dA = A_t dt + A_d dd +
    A_z dz and dt = x_xx + x_yy, dd = b_yy x_xx + b_xx x_yy − 2 b_xy x_xy, dz = x_zz."""

    __slots__ = ("b", "A", "dA", "dB", "dZ")

    def __init__(self, b, A, dA, dB, dZ):
        self.b, self.A, self.dA, self.dB, self.dZ = b, A, dA, dB, dZ


def isotropic_parts(b, mu, lam, wm):
    """The Mooney–Rivlin τ(b) as three scalar functions of the invariants and their partials.

    In-plane, b_in² = t b_in − d 1₂ (Cayley–Hamilton, t = tr b_in, d = det b_in), so the
    τ = α b + β₂ b² + γ₀ 1 of :func:`kirchhoff_tangent` is τ_in = A b_in + B 1₂, τ_zz = Z with

        A = α + β₂ t,   B = γ₀ − β₂ d,   Z = α z + β₂ z² + γ₀,

    functions of (t, d, z) only (I₁ = t + z, I₂ = t z + d, ln I₃ = ln d + ln z; α, β₂, γ₀ as
    there). Returns (A, B, Z, (A_t, A_d, A_z), (B_t, B_d, B_z), (Z_t, Z_d, Z_z)). One T costs
    ~40 array operations this way instead of a (4, 4, …) array (the local Newton builds one
    per iteration)."""
    _, _, z, _ = b
    t, d, ell, wj1, wj2, I1, I2, alpha, gamma0 = _invariant_terms(b, mu, lam, wm)
    beta2 = -wj2
    # ∂/∂ln I₃ of α, β₂, γ₀ (∂J^{−2/3} = −⅓ J^{−2/3} ∂ln I₃, ∂J^{−4/3} = −⅔ J^{−4/3} ∂ln I₃);
    # ∂ln I₃/∂d = 1/d, ∂ln I₃/∂z = 1/z
    al = wj1 / 3.0 - (2.0 / 3.0) * wj2 * I1
    bl = (2.0 / 3.0) * wj2
    gl = 0.5 * lam + (4.0 / 9.0) * wj2 * I2 - wj1 * I1 / 9.0
    id_, iz = 1.0 / d, 1.0 / z
    a_d, a_z = al * id_, al * iz + wj2      # α_t = wj2 (∂I₁/∂t = ∂I₁/∂z = 1)
    b_d, b_z = bl * id_, bl * iz            # β₂_t = 0
    g_t = wj1 / 3.0 - (2.0 / 3.0) * wj2 * z   # ∂I₂ = (z, 1, t)
    g_d = gl * id_ - (2.0 / 3.0) * wj2
    g_z = gl * iz + wj1 / 3.0 - (2.0 / 3.0) * wj2 * t
    A = alpha + beta2 * t
    B = gamma0 - beta2 * d
    az = alpha + beta2 * z
    Z = az * z + gamma0
    dA = (wj2 + beta2, a_d + b_d * t, a_z + b_z * t)
    dB = (g_t, g_d - b_d * d - beta2, g_z - b_z * d)
    dZ = (wj2 * z + g_t, (a_d + b_d * z) * z + g_d, (a_z + b_z * z) * z + g_z + az + beta2 * z)
    return A, B, Z, dA, dB, dZ


def isotropic_values(b, mu, lam, wm):
    """(A, B, Z) of :func:`isotropic_parts` alone (τ_in = A b_in + B 1₂, τ_zz = Z): the stress
    without its partials, ~a third of the operations (a residual needs no more); the same
    arithmetic as there, so the values are equal to the last bit."""
    z = b[2]
    t, d, _, _, wj2, _, _, alpha, gamma0 = _invariant_terms(b, mu, lam, wm)
    return alpha - wj2 * t, gamma0 + wj2 * d, (alpha - wj2 * z) * z + gamma0


def _invariant_terms(b, mu, lam, wm):
    """(t, d, ln I₃, wm J^{−2/3}, wm J^{−4/3}, I₁, I₂, α, γ₀) at b = (xx, yy, zz, xy): what
    :func:`isotropic_parts` and :func:`isotropic_values` share."""
    u, v, z, m = b
    t = u + v
    d = u * v - m * m
    ell = np.log(d * z)
    j1 = np.exp(ell / -3.0)                 # J^{−2/3}
    wj1 = wm * j1
    wj2 = wm * (j1 * j1)                    # wm J^{−4/3}
    I1 = t + z
    I2 = t * z + d
    alpha = mu + wj2 * I1 - wj1
    gamma0 = (0.5 * lam) * ell - mu + wj1 * I1 / 3.0 - (2.0 / 3.0) * wj2 * I2
    return t, d, ell, wj1, wj2, I1, I2, alpha, gamma0


def invariant_increments(b, x):
    """(dt, dd, dz) of the invariants of :func:`isotropic_parts` in a direction x (``None`` = 0
    entries skipped; a None result is an exact zero)."""
    u, v, _, m = b
    xu, xv, xz, xm = x
    dt = _sum([xu, xv])
    dd = _sum([None if xu is None else v * xu, None if xv is None else u * xv,
               None if xm is None else (-2.0 * m) * xm])
    return dt, dd, xz


def _sum(terms):
    s = None
    for term in terms:
        if term is not None:
            s = term if s is None else s + term
    return s


def _along(grad, inc):
    """grad · inc for partials (f_t, f_d, f_z) and increments (dt, dd, dz), None = 0."""
    return _sum([None if i is None else g * i for g, i in zip(grad, inc, strict=True)])


def kirchhoff_tangent(b, mu, lam, wm, mr: bool):
    """(τ, T) at b = (xx, yy, zz, xy): the Kirchhoff stress of
    :func:`rheosim.physics._finite_kernels.kirchhoff` and its derivative T = ∂τ/∂b (b_k the
    stored component; k = xy moves both shear entries), in a compact form that
    :func:`apply` applies to directions.

    ∂ln I₃/∂b = (b_yy/det₂, b_xx/det₂, 1/b_zz, −2 b_xy/det₂). Neo-Hookean: T = μ I + ½ λ 1 ⊗
    ∂ln I₃/∂b (:class:`_NeoHookeanT`). Mooney–Rivlin (``mr``, wm = w μ): τ = α b + β₂ b² + γ₀ 1
    with α = μ + wm (J^{−4/3} I₁ − J^{−2/3}), β₂ = −wm J^{−4/3}, γ₀ = ½ λ ln I₃ − μ +
    wm (⅓ J^{−2/3} I₁ − ⅔ J^{−4/3} I₂), taken in its in-plane Cayley–Hamilton form
    (:func:`isotropic_parts`, :class:`_IsotropicT`).
    """
    u, v, zc, m = b
    if not mr:
        d2 = u * v - m * m
        vol = (0.5 * lam) * np.log(d2 * zc) - mu
        tau = [mu * u + vol, mu * v + vol, mu * zc + vol, mu * m]
        hl = (0.5 * lam) / d2
        return tau, _NeoHookeanT(mu, (hl * v, hl * u, (0.5 * lam) / zc, (-2.0 * m) * hl))
    return from_parts(b, isotropic_parts(b, mu, lam, wm))


def from_parts(b, parts):
    """(τ, T) of Mooney–Rivlin at b from its :func:`isotropic_parts` there."""
    u, v, _, m = b
    A, B, Z, dA, dB, dZ = parts
    return [A * u + B, A * v + B, Z, A * m], _IsotropicT(b, A, dA, dB, dZ)


def from_values(b, values):
    """τ of Mooney–Rivlin at b from its :func:`isotropic_values` there."""
    u, v, _, m = b
    A, B, Z = values
    return [A * u + B, A * v + B, Z, A * m]


def apply(T, x):
    """T x for a direction x (4 components, ``None`` = 0); always 4 arrays."""
    if isinstance(T, _NeoHookeanT):
        s = None
        for gk, xk in zip(T.g, x, strict=True):
            if xk is not None:
                s = gk * xk if s is None else s + gk * xk
        mu = T.mu
        out = [s if xk is None else mu * xk + s for xk in x[:3]]
        out.append(np.zeros_like(s) if x[3] is None else mu * x[3])
        return out
    if isinstance(T, _IsotropicT):
        inc = invariant_increments(T.b, x)
        dA, dB = _along(T.dA, inc), _along(T.dB, inc)
        u, v, _, m = T.b
        out = []
        for bk, xk in ((u, x[0]), (v, x[1])):
            e = _sum([None if dA is None else bk * dA, dB, None if xk is None else T.A * xk])
            out.append(np.zeros_like(T.A) if e is None else e)
        dZ = _along(T.dZ, inc)
        out.append(np.zeros_like(T.A) if dZ is None else dZ)
        e = _sum([None if dA is None else m * dA, None if x[3] is None else T.A * x[3]])
        out.append(np.zeros_like(T.A) if e is None else e)
        return out
    out = []
    for row in T:
        s = None
        for tk, xk in zip(row, x, strict=True):
            if xk is not None:
                s = tk * xk if s is None else s + tk * xk
        out.append(s)
    return out


def sym_product(A, B):
    """Symmetric part of A·B for symmetric A, B as (xx, yy, zz, xy) components."""
    return [A[0] * B[0] + A[3] * B[3], A[3] * B[3] + A[1] * B[1], A[2] * B[2],
            0.5 * (A[0] * B[3] + A[3] * B[1] + A[3] * B[0] + A[1] * B[3])]


# ---------------------------------------------------------------------------------------------
# kinematics


def piola(Fi, t):
    """P = τ F⁻ᵀ, (xx, xy, yx, yy, zz), from t = (xx, yy, zz, xy): P_ab = τ_ac (F⁻¹)_bc."""
    g00, g01, g10, g11, gz = Fi
    txx, tyy, tzz, txy = t
    return [txx * g00 + txy * g01, txx * g10 + txy * g11, txy * g00 + tyy * g01,
            txy * g10 + tyy * g11, tzz * gz]


def piola_tangent(Fi, P, dP):
    """A[a][j] = dP[j][a] − P_aq (F⁻¹)_bp for a = (a, b), j = (p, q): the derivative of
    P = τ F⁻ᵀ with dτ/dF_j already mapped (dP[j] = dτ_j F⁻ᵀ), by ∂F⁻¹ = −F⁻¹ E_j F⁻¹."""
    A = [[dP[j][a] for j in range(5)] for a in range(5)]
    for r in range(2):
        for s in range(2):
            for p in range(2):
                for q in range(2):
                    A[2 * r + s][2 * p + q] = A[2 * r + s][2 * p + q] - P[2 * r + q] * Fi[2 * s + p]
    A[4][4] = A[4][4] - P[4] * Fi[4]
    return A


def elastic_b_derivatives(F, x):
    """∂(F X Fᵀ)/∂F_j for the five components j of F, each as (xx, yy, zz, xy), None = 0.

    With W = X Fᵀ: ∂b_pq/∂F_ab = δ_pa W_bq + δ_qa W_bp, e.g. ∂b/∂F_xx = (2W_xx, 0, 0, W_xy)."""
    a, b, c, d, z = F
    x0, x1, x2, x3 = x
    wxx, wxy = x0 * a + x3 * b, x0 * c + x3 * d
    wyx, wyy = x3 * a + x1 * b, x3 * c + x1 * d
    return ((2.0 * wxx, None, None, wxy), (2.0 * wyx, None, None, wyy),
            (None, 2.0 * wxy, None, wxx), (None, 2.0 * wyy, None, wyx),
            (None, None, (2.0 * z) * x2, None))


def elastic_b_derivatives_identity(F):
    """∂(F Fᵀ)/∂F_j (X = 1 in :func:`elastic_b_derivatives`)."""
    a, b, c, d, z = F
    return ((2.0 * a, None, None, c), (2.0 * b, None, None, d), (None, 2.0 * c, None, a),
            (None, 2.0 * d, None, b), (None, None, 2.0 * z, None))


def push_forward_units(F):
    """F E_k Fᵀ for the unit symmetric tensors E_k (xx, yy, zz, xy): ∂b_tr/∂s_pred,k."""
    a, b, c, d, z = F
    return ((a * a, c * c, None, a * c), (b * b, d * d, None, b * d), (None, None, z * z, None),
            (2.0 * a * b, 2.0 * c * d, None, a * d + b * c))


def times_symmetric(Fi, y):
    """V = F⁻¹ Y for a symmetric Y: (V_xx, V_xy, V_yx, V_yy, V_zz)."""
    g00, g01, g10, g11, gz = Fi
    u, v, zc, m = y
    return (g00 * u + g01 * m, g00 * m + g01 * v, g10 * u + g11 * m, g10 * m + g11 * v, gz * zc)


def minus_sym_unit_product(dy, j, V):
    """dy − (E_j V + (E_j V)ᵀ), E_j the unit of F_j = F_pq (E_j V has row q of V in row p).

    With V = F⁻¹ b_e and dy = db_e/dF_j, F⁻¹ (result) F⁻ᵀ is dC_v⁻¹/dF_j of C_v⁻¹ = F⁻¹ b_e F⁻ᵀ
    (∂F⁻¹/∂F_j = −F⁻¹ E_j F⁻¹)."""
    xx, yy, zz, xy = dy
    if j == 4:
        return [xx, yy, zz - 2.0 * V[4], xy]
    p, q = divmod(j, 2)
    if p == 0:
        return [xx - 2.0 * V[2 * q], yy, zz, xy - V[2 * q + 1]]
    return [xx, yy - 2.0 * V[2 * q + 1], zz, xy - V[2 * q]]


def green_derivatives(F):
    """∂E/∂F_j of the Green–Lagrange strain E = ½(FᵀF − 1) = sym(Fᵀ E_j), None = 0."""
    a, b, c, d, z = F
    return ((a, None, None, 0.5 * b), (None, b, None, 0.5 * a), (c, None, None, 0.5 * d),
            (None, d, None, 0.5 * c), (None, None, z, None))


def unit_stress(k, coef, lam1, mu1):
    """coef · C1:e_k as (xx, yy, zz, xy) scalars (C1 = λ/E 1⊗1 + 2 μ/E I)."""
    if k == 3:
        return (0.0, 0.0, 0.0, 2.0 * mu1 * coef)
    S = [lam1 * coef] * 3 + [0.0]
    S[k] += 2.0 * mu1 * coef
    return tuple(S)


def times_f(F, S):
    """F S (xx, xy, yx, yy, zz) for a symmetric S = (xx, yy, zz, xy)."""
    a, b, c, d, z = F
    Sxx, Syy, Szz, Sxy = S
    return (a * Sxx + b * Sxy, a * Sxy + b * Syy, c * Sxx + d * Sxy, c * Sxy + d * Syy, z * Szz)


def mooney_rivlin_term(b, wm):
    """The Mooney–Rivlin part of τ, wm [J^{−4/3}(I₁ b − b² − ⅔ I₂ 1) − J^{−2/3}(b − ⅓ I₁ 1)]
    (wm = w μ; with wm = μ it is ∂τ/∂w)."""
    u, v, zc, m = b
    lnI3 = np.log((u * v - m * m) * zc)
    sq = (u * u + m * m, v * v + m * m, zc * zc, m * (u + v))
    I1 = u + v + zc
    I2 = 0.5 * (I1 * I1 - (sq[0] + sq[1] + sq[2]))
    j13 = np.exp(-lnI3 / 3.0)
    j23 = j13 * j13
    cb = wm * (j23 * I1 - j13)
    cs = -wm * j23
    c1 = wm * (j13 * I1 / 3.0 - (2.0 / 3.0) * j23 * I2)
    return [cb * u + cs * sq[0] + c1, cb * v + cs * sq[1] + c1, cb * zc + cs * sq[2] + c1,
            cb * m + cs * sq[3]]


def dashpot_response(F, e_pred, coef, lam1, mu1):
    """(P_d, A_d[a][j]) of the dashpot P_d = F S_d, S_d = coef C1:(E(F) − E_pred).

    ∂P_d/∂F_j = E_j S_d + F ∂S_d/∂F_j, ∂S_d = coef C1:∂E with ∂E/∂F_j from
    :func:`green_derivatives` (tr ∂E/∂F_pq = F_pq); E_j S_d puts row q of S_d into row p."""
    a, b, c, d, z = F
    cl, cm = coef * lam1, 2.0 * coef * mu1
    dxx = 0.5 * (a * a + c * c - 1.0) - e_pred[0]
    dyy = 0.5 * (b * b + d * d - 1.0) - e_pred[1]
    dzz = 0.5 * (z * z - 1.0) - e_pred[2]
    dxy = 0.5 * (a * b + c * d) - e_pred[3]
    tr = cl * (dxx + dyy + dzz)
    S = (tr + cm * dxx, tr + cm * dyy, tr + cm * dzz, cm * dxy)      # (xx, yy, zz, xy)
    P = list(times_f(F, S))
    clm = cl + cm
    A = [[None] * 5 for _ in range(5)]
    hb, ha, hd, hc = (0.5 * cm) * b, (0.5 * cm) * a, (0.5 * cm) * d, (0.5 * cm) * c
    # coef C1:∂E/∂F_j as (xx, yy, zz, xy) for j = xx, xy, yx, yy
    dS = (((clm * a), cl * a, cl * a, hb), (cl * b, clm * b, cl * b, ha),
          (clm * c, cl * c, cl * c, hd), (cl * d, clm * d, cl * d, hc))
    for j in range(4):
        col = times_f(F, dS[j])
        for i in range(5):
            A[i][j] = col[i]
    # E_j S for F_j = F_pq puts row q of S into row p of P (in-plane S rows (xx, xy), (xy, yy))
    rows = ((S[0], S[3]), (S[3], S[1]))
    for j in range(4):
        p, q = divmod(j, 2)
        A[2 * p][j] = A[2 * p][j] + rows[q][0]
        A[2 * p + 1][j] = A[2 * p + 1][j] + rows[q][1]
    # F_zz: ∂E_zz = z, so ∂S_d = z (cl, cl, clm, 0); P_zz = z S_zz
    cz = cl * z
    A[0][4], A[1][4], A[2][4], A[3][4] = a * cz, b * cz, c * cz, d * cz
    A[4][4] = (clm * z) * z + S[2]
    return P, A
