"""What follows from the law and its update: parameter sensitivities, plane stress, energy,
dissipation and Cauchy stress (see :mod:`rheosim.physics.finite_strain`)."""

from __future__ import annotations

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics import _finite_kernels as kern
from rheosim.physics import _finite_tangent as tan
from rheosim.physics._finite_flow import _NEWTON_MAX, _Stack
from rheosim.physics._finite_heap import prepare
from rheosim.physics._finite_law import FiniteLaw, LocalUpdateError, Response
from rheosim.physics._finite_update import (
    _check,
    _Geometry,
    in_blocks,
    joined,
    respond_and_be,
    zz_response,
)

# ---------------------------------------------------------------------------------------------
# parameter sensitivities (direct differentiation for fits)

def parameter_names(law: FiniteLaw) -> tuple[str, ...]:
    """Names of the law's parameters in the order of :func:`parameter_sensitivity`'s last axis:
    E_1, c_1, …, E_n, c_n, then "spring" and "dashpot" when present, then "w" for Mooney–Rivlin."""
    names: list[str] = []
    for i in range(law.n_branches):
        names += [f"E_{i + 1}", f"c_{i + 1}"]
    if law.model.spring > 0.0:
        names.append("spring")
    if law.has_dashpot:
        names.append("dashpot")
    if law.stiffening.mooney_rivlin:
        names.append("w")
    return tuple(names)


def parameter_sensitivity(law: FiniteLaw, f: np.ndarray, s_pred: np.ndarray, beta: float,
                          response: Response) -> tuple[np.ndarray, np.ndarray]:
    """dP/dθ (n, 5, k) in Pa per unit θ and dstate/dθ (n, S, k), at fixed f and s_pred.

    By the implicit-function theorem on the branch residual R(b_e; θ) = b_e − b_tr + 2β h(b_e; θ):
    db_e/dθ = −J⁻¹ 2β ∂h/∂θ, dτ/dθ = ∂τ/∂θ + T db_e/dθ, dP = dτ F⁻ᵀ, dC_v⁻¹ = F⁻¹ db_e F⁻ᵀ, all
    analytic: τ and h are proportional to E_i (μ, λ, wμ ∝ E), h to 1/c_i, and ∂τ/∂w is the
    Mooney–Rivlin term at w = 1. θ in :func:`parameter_names` order (E_i in Pa, c_i in Pa·s, the
    spring in Pa, the dashpot in Pa·s, w dimensionless). ``response`` is respond's at
    (f, s_pred, beta).
    """
    f, s_pred, beta = _check(law, f, s_pred, beta)
    names = parameter_names(law)
    col = {name: j for j, name in enumerate(names)}
    n, nb = f.shape[0], law.n_branches
    geo = _Geometry(f)
    F, Fi = geo.F, geo.Finv
    lam1, mu1 = law.lame_per_modulus
    w, mr = law.stiffening.w, law.stiffening.mooney_rivlin
    dP = np.zeros((n, 5, len(names)))
    ds = np.zeros((n, law.state_size, len(names)))
    if nb:
        _branch_parameter_sensitivity(law, geo, response.state, beta, col, dP, ds)
    if law.model.spring > 0.0:
        # P_s is linear in E_s; ∂τ_s/∂w is the Mooney–Rivlin term at w = 1
        dP[:, :, col["spring"]] = np.stack(kern.spring(F, mu1, lam1, w, mr), axis=1)
        if mr:
            dPw = tan.piola(Fi, tan.mooney_rivlin_term(kern.left_cauchy_green(F),
                                                       mu1 * law.model.spring))
            for a in range(5):
                dP[:, a, col["w"]] += dPw[a]
    if law.has_dashpot and beta > 0.0:
        sl = slice(4 * nb, 4 * nb + 4)
        # P_d is linear in c_d: its derivative is P_d at c_d = 1
        Pd = kern.dashpot(F, list(s_pred[:, sl].T), 1.0 / beta, lam1, mu1)
        dP[:, :, col["dashpot"]] = np.stack(Pd, axis=1)
    return dP, ds


def _branch_parameter_sensitivity(law, geo, state, beta, col, dP, ds):
    """The E_i, c_i and w columns of the Maxwell branches (see :func:`parameter_sensitivity`)."""
    n, nb = state.shape[0], law.n_branches
    Fi = geo.Finv
    st = _Stack(law, n)
    x = [np.ascontiguousarray(state[:, k:4 * nb:4].T) for k in range(4)]
    y = kern.elastic_b(geo.F, x)[1]
    tau, T = tan.kirchhoff_tangent(y, st.mu, st.lam, st.wm, st.mr)
    E = np.asarray(law.model.E, dtype=float)[:, None]
    # (name, ∂τ/∂θ or None, ∂h/∂θ from h): τ ∝ E and h ∝ E/c per branch
    directions = [("E", [t / E for t in tau], lambda h: [hk / E for hk in h]),
                  ("c", None, lambda h: [-hk * st.inv_c for hk in h])]
    if st.mr:
        dtau_w = tan.mooney_rivlin_term(y, st.mu)
        k_, g_ = (1.0 + st.gamma) * st.inv_c, st.gamma * st.inv_c
        tr = g_ * (dtau_w[0] + dtau_w[1] + dtau_w[2])
        dG = [k_ * dtau_w[0] - tr, k_ * dtau_w[1] - tr, k_ * dtau_w[2] - tr, k_ * dtau_w[3]]
        directions.append(("w", dtau_w, lambda h: tan.sym_product(dG, y)))   # (V⁻¹:∂τ/∂w) b_e
    if beta > 0.0:
        h, dh = st.flow_jacobian(y)
        LU = kern.lu_factor([[2.0 * beta * dh[i][k] + (1.0 if i == k else 0.0)
                              for k in range(4)] for i in range(4)])
    for key, dtau, dh_dtheta in directions:
        dx = None
        if beta > 0.0:
            dy = kern.lu_solve(LU, [(-2.0 * beta) * d for d in dh_dtheta(h)])
            dT = tan.apply(T, dy)
            dtau = dT if dtau is None else [a + b for a, b in zip(dtau, dT, strict=True)]
            dx = kern.elastic_b(Fi, dy)[1]              # C_v⁻¹ = F⁻¹ b_e F⁻ᵀ, linear in b_e
        elif dtau is None:
            continue                                     # c_i acts only through the flow
        _put_branch_columns(key, nb, col, tan.piola(Fi, dtau), dx, dP, ds)


def _put_branch_columns(key, nb, col, dPi, dx, dP, ds):
    """Write one direction's (nb, n) derivatives: per-branch columns for E_i, c_i; the shared w
    column sums the branches' dP (each branch's own C_v⁻¹ rows)."""
    if key == "w":
        for a in range(5):
            dP[:, a, col["w"]] += dPi[a].sum(axis=0)
        if dx is not None:
            for k in range(4):
                ds[:, k:4 * nb:4, col["w"]] = dx[k].T
        return
    cols = [col[f"{key}_{i + 1}"] for i in range(nb)]
    for a in range(5):
        dP[:, a, cols] = dPi[a].T
    if dx is not None:
        for k in range(4):
            ds[:, range(k, 4 * nb, 4), cols] = dx[k].T


# ---------------------------------------------------------------------------------------------
# energy, dissipation, output

def _branch_parts(law: FiniteLaw, f, state):
    """(b_e of every branch as 4 × (nb, n), μ (nb, 1), λ (nb, 1), 1/c (nb, 1))."""
    nb = law.n_branches
    lam1, mu1 = law.lame_per_modulus
    Fb = [np.repeat(np.asarray(f, dtype=float)[None, :, j], nb, axis=0) for j in range(5)]
    x = [np.asarray(state, dtype=float)[:, k:4 * nb:4].T for k in range(4)]
    E = np.asarray(law.model.E, dtype=float)[:, None]
    return (kern.elastic_b(Fb, x)[1], mu1 * E, lam1 * E,
            1.0 / np.asarray(law.model.c, dtype=float)[:, None])


def stored_energy(law: FiniteLaw, f: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(n,) elastic energy of all branches and the spring, J/m³ of reference volume.

    W = Σ_i W_i(b_e,i) + W_s(F Fᵀ) (the dashpot stores nothing); P = ∂W/∂F at fixed state.
    """
    f = np.asarray(f, dtype=float)
    w, mr = law.stiffening.w, law.stiffening.mooney_rivlin
    W = np.zeros(f.shape[0])
    if law.n_branches:
        be, mu, lam, _ = _branch_parts(law, f, state)
        W += kern.energy(be, mu, lam, w, mr).sum(axis=0)
    if law.model.spring > 0.0:
        lam1, mu1 = law.lame_per_modulus
        Es = law.model.spring
        W += kern.energy(kern.left_cauchy_green(list(f.T)), mu1 * Es, lam1 * Es, w, mr)
    return W


def dissipation_rate(law: FiniteLaw, f: np.ndarray, state: np.ndarray,
                     f_dot: np.ndarray | None = None) -> np.ndarray:
    """(n,) dissipation rate D ≥ 0, W/m³ of reference volume.

    Branches: D_i = τ_e : V⁻¹ : τ_e = (1/c_i)[(1+γ) τ_e:τ_e − γ (tr τ_e)²]
    = ((1+γ)|dev τ_e|² + 3(1−2γ) p²)/c_i ≥ 0 for −1 < γ < 0.5 (Reese & Govindjee 1998 §3).
    Dashpot (needs ``f_dot`` (n, 5), the rate of f in 1/s): D_d = S_d:Ė = c_d Ė:C1:Ė,
    Ė = sym(Fᵀ Ḟ).
    """
    f = np.asarray(f, dtype=float)
    g = law.poisson
    D = np.zeros(f.shape[0])
    if law.n_branches:
        be, mu, lam, inv_c = _branch_parts(law, f, state)
        txx, tyy, tzz, txy = kern.kirchhoff(be, mu, lam, law.stiffening.w,
                                            law.stiffening.mooney_rivlin)
        tt = txx**2 + tyy**2 + tzz**2 + 2 * txy**2
        D += (inv_c * ((1 + g) * tt - g * (txx + tyy + tzz) ** 2)).sum(axis=0)
    if law.has_dashpot:
        if f_dot is None:
            raise ModelError("the dashpot's dissipation needs f_dot, the rate of F")
        lam1, mu1 = law.lame_per_modulus
        a, b, c, d, z = f.T
        ad, bd, cd, dd, zd = np.asarray(f_dot, dtype=float).T
        Ed = (a * ad + c * cd, b * bd + d * dd, z * zd, 0.5 * (a * bd + ad * b + c * dd + cd * d))
        tr = Ed[0] + Ed[1] + Ed[2]
        D += law.model.dashpot * (lam1 * tr**2 + 2 * mu1 * (Ed[0]**2 + Ed[1]**2 + Ed[2]**2
                                                              + 2 * Ed[3]**2))
    return D


def cauchy_stress(f: np.ndarray, P: np.ndarray) -> np.ndarray:
    """σ = P Fᵀ / J as (n, 4) symmetric components (xx, yy, zz, xy), Pa."""
    a, b, c, d, z = np.asarray(f, dtype=float).T
    pxx, pxy, pyx, pyy, pzz = np.asarray(P, dtype=float).T
    J = (a * d - b * c) * z
    return np.stack([(pxx * a + pxy * b) / J, (pyx * c + pyy * d) / J, pzz * z / J,
                     0.5 * ((pxx * c + pxy * d) + (pyx * a + pyy * b)) / J], axis=1)


# ---------------------------------------------------------------------------------------------
# plane stress

def plane_stress_response(law: FiniteLaw, f_in: np.ndarray, s_pred: np.ndarray, beta: float,
                          sensitivities: bool = False, fzz_guess: np.ndarray | None = None,
                          ) -> tuple[Response, np.ndarray]:
    """Plane stress: F_zz from P_zz(f, F_zz) = 0 per point (Newton), statically condensed.

    Parameters
    ----------
    f_in : (n, 4) in-plane deformation gradient (F_xx, F_xy, F_yx, F_yy).
    fzz_guess : (n,) starting F_zz (e.g. the previous step's); default the small-strain value
        det(F_2D)^{−γ/(1−γ)}.

    Returns
    -------
    (response, fzz): ``response`` with 4 in-plane components — P (n, 4), A (n, 4, 4) =
    A_ii − A_iz A_zi / A_zz, dP_dpred (n, 4, S), dstate_df (n, S, 4), dstate_dpred (n, S, S)
    (condensed by dF_zz = −(A_zi dF_i + ∂P_zz/∂s_pred ds_pred)/A_zz) — and F_zz (n,).
    """
    f_in = np.asarray(f_in, dtype=float)
    if f_in.ndim != 2 or f_in.shape[1] != 4:
        raise ModelError(f"f_in must have shape (n, 4), got {f_in.shape}")
    det2 = f_in[:, 0] * f_in[:, 3] - f_in[:, 1] * f_in[:, 2]
    if fzz_guess is None:
        g = law.poisson
        fzz = np.where(det2 > 0, np.abs(det2), 1.0) ** (-g / (1 - g))
    else:
        fzz = np.array(fzz_guess, dtype=float).reshape(f_in.shape[0])
    f = np.concatenate([f_in, fzz[:, None]], axis=1)
    f, s_pred, beta = _check(law, f, s_pred, beta)
    prepare()
    parts = in_blocks(law, f, s_pred,
                      lambda fb, sb: _plane_stress_block(law, fb, sb, beta, sensitivities))
    if len(parts) == 1:
        return parts[0]
    return joined([r for r, _ in parts], sensitivities), np.concatenate([z for _, z in parts])


def _plane_stress_block(law, f, s_pred, beta, sensitivities):
    """:func:`plane_stress_response` on one block of checked points (f's F_zz the start; it is
    updated in place). The Newton iterations evaluate only P_zz and A_zz
    (:func:`rheosim.physics._finite_update.zz_response`), each local solve starting from the
    previous iteration's b_e. The final response starts cold, so that it is respond's at the
    returned F_zz bit for bit (a warm start would agree only to the Newton tolerance)."""
    be = None
    for _ in range(_NEWTON_MAX):
        Pzz, Azz, be = zz_response(law, f, s_pred, beta, be)
        step = -Pzz / Azz
        # keep F_zz > 0: at most halve it per iteration
        step = np.maximum(step, -0.5 * f[:, 4])
        f[:, 4] += step
        # quadratic convergence: after a step of 1e-8 the error is ~1e-16, and the response at
        # the updated F_zz (computed next, with the tangent) is the converged one
        if np.max(np.abs(step) / f[:, 4]) <= 1e-8:
            break
    else:
        raise LocalUpdateError(f"plane stress: P_zz = 0 not reached in {_NEWTON_MAX} iterations")
    r, _ = respond_and_be(law, f, s_pred, beta, sensitivities)
    A = r.A
    Azz = A[:, 4, 4]
    dfz_df = -A[:, 4, :4] / Azz[:, None]
    A_red = A[:, :4, :4] + A[:, :4, 4, None] * dfz_df[:, None, :]
    if not sensitivities:
        return Response(P=r.P[:, :4], A=A_red, state=r.state), f[:, 4].copy()
    dfz_dpred = -r.dP_dpred[:, 4, :] / Azz[:, None]
    out = Response(
        P=r.P[:, :4], A=A_red, state=r.state,
        dP_dpred=r.dP_dpred[:, :4] + A[:, :4, 4, None] * dfz_dpred[:, None, :],
        dstate_df=r.dstate_df[:, :, :4] + r.dstate_df[:, :, 4, None] * dfz_df[:, None, :],
        dstate_dpred=r.dstate_dpred + r.dstate_df[:, :, 4, None] * dfz_dpred[:, None, :])
    return out, f[:, 4].copy()
