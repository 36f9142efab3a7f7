"""Finite-strain parallel rheological model at a material point (issue 20 §2), vectorised.

Kinematics (total Lagrangian, one point = one deformation gradient F, F_ij = ∂x_i/∂X_j): the
2D sections carry ``f = (F_xx, F_xy, F_yx, F_yy, F_zz)`` with "z" out of plane (plane strain
F_zz = 1; axisymmetric "zz" = hoop; plane stress F_zz from P_zz = 0, :func:`plane_stress_response`).
Stresses are first Piola–Kirchhoff ``P`` in the same order; symmetric tensors are stored as
``(xx, yy, zz, xy)`` (tensor, not engineering, shear).

The model is :class:`rheosim.physics.models.ParallelModel` at finite strain:

* **Maxwell branch i** — multiplicative split F = F_e F_v (Reese & Govindjee 1998, IJSS 35:3455),
  internal variable C_v⁻¹ (symmetric, initially I), elastic left Cauchy–Green tensor
  b_e = F C_v⁻¹ Fᵀ. Elastic energy: compressible neo-Hookean (Bonet & Wood 2008, Eq. 6.28)

      W(b_e) = μ/2 (I₁ − 3 − 2 ln J_e) + λ/2 (ln J_e)²,   τ_e = μ (b_e − 1) + λ ln J_e 1,

  μ_i = E_i/(2(1+γ)), λ_i = E_i γ/((1+γ)(1−2γ)) with the body's Poisson ratio γ.
  Viscous flow, linear in the branch's Kirchhoff stress with the paper's λ/μ split:

      −½ (L_v b_e) b_e⁻¹ = V⁻¹:τ_e := (1/c_i) [(1+γ) τ_e − γ tr(τ_e) 1],

  i.e. R&G's η_D = c_i/(2(1+γ)), η_V = c_i/(3(1−2γ)). With L_v b_e = F (d/dt C_v⁻¹) Fᵀ and
  b_e F⁻ᵀ = F C_v⁻¹ this is the ODE integrated here:

      d/dt C_v⁻¹ = g(F, C_v⁻¹) = −2 F⁻¹ (V⁻¹:τ_e) F C_v⁻¹.

  Small-strain limit: b_e ≈ 1 + 2ε_e, τ_e ≈ σ = E C1:ε_e and −½(L_v b_e)b_e⁻¹ ≈ ε̇_v; since
  (1+γ)σ − γ tr(σ) 1 = E ε_e (isotropic compliance), ε̇_v = (E/c) ε_e, so
  σ̇ = E C1:(ε̇ − ε̇_v) = E C1:ε̇ − (E/c) σ — the paper's Eq. 29 layer, per component, with
  C1(γ) the unit-modulus isotropic tensor (λ/E, μ/E above; plane strain keeps the 3D λ as
  rheosim's small-strain engine does).
* **spring E_s** — the same hyperelastic law on b = F Fᵀ, no flow (an equilibrium branch).
* **dashpot c_d** — S_d = c_d C1:Ė with E = ½(FᵀF − 1) the Green–Lagrange strain (objective);
  E is its internal variable, so Ė = (E_new − E_pred)/β in the discrete update.
* **stiffening** (:class:`Stiffening`, one shared w for every elastic part) — Mooney–Rivlin in
  the isochoric invariants Ī₁ = J^{−2/3} I₁, Ī₂ = J^{−4/3} I₂ added to the neo-Hookean:

      W_MR = W_NH + w μ/2 [(Ī₂ − 3) − (Ī₁ − 3)]
           = μ/2 [(1−w)(Ī₁−3) + w(Ī₂−3)] + U(J, Ī₁),

  U = μ/2 [(J^{2/3} − 1) Ī₁ − 2 ln J] + λ/2 (ln J)² (the neo-Hookean's volumetric remainder).
  Ī₂ − Ī₁ = O(ε³), so the small-strain limit is E, γ for every w ∈ [0, 1), and w = 0 is the
  neo-Hookean exactly. τ = 2 b ∂W/∂b: the MR term adds
  w μ [J^{−4/3}(I₁ b − b² − ⅔ I₂ 1) − J^{−2/3}(b − ⅓ I₁ 1)]. It stiffens in compression and
  softens in tension relative to the neo-Hookean of the same shear modulus (Holzapfel 2000 §6.5).

Time discretisation (rheosim's convention for every internal variable s, flat per point):
s_new = s_pred + β ṡ(s_new); BDF2: s_pred = (4 s_n − s_{n−1})/3, β = 2h/3; backward Euler:
s_pred = s_n, β = h; β = 0 is the elastic response with the state frozen (s_new = s_pred, no
dashpot stress). The branch update solves r(x) = x − s_pred − β g(F, x) = 0 by Newton per point
(vectorised), from the small-strain closed form x₀ = (s_pred + β r_i C⁻¹)/(1 + β r_i),
r_i = E_i/c_i.

Derivatives are by complex-step differentiation (Squire & Trapp 1998; Martins et al. 2003):
every kernel below is complex-analytic (log of a determinant, no abs/eigh), so
∂φ/∂p = Im φ(p + i h)/h with h = 1e-30 is exact to round-off. The consistent tangent and the
sensitivity blocks follow from the implicit-function theorem on r:
dx/df = (1 − β g_x)⁻¹ β g_f, dx/ds_pred = (1 − β g_x)⁻¹, A = P_f + P_x dx/df (Simo & Hughes 1998
§9.2 for the algorithmic tangent of the multiplicative split).

The state of a point is ``[C_v⁻¹ of branch 1 (4), …, C_v⁻¹ of branch n (4), E of the dashpot (4)]``
(the dashpot's block only when ``dashpot > 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import isfinite

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics.models import ParallelModel

_H = 1e-30                      # complex step: no subtraction, so any tiny h is exact
_NEWTON_TOL = 1e-13             # relative update size at which the local Newton stops
_NEWTON_MAX = 40
_IDENTITY = np.array([1.0, 1.0, 1.0, 0.0])     # (xx, yy, zz, xy)
LAWS = ("neo-hookean", "mooney-rivlin")


class LocalUpdateError(ModelError):
    """The local flow update of a Maxwell branch did not converge (step too large or F extreme)."""


@dataclass(frozen=True)
class Stiffening:
    """The elastic law of every branch and the spring.

    Parameters
    ----------
    law : "neo-hookean" (default) or "mooney-rivlin".
    w : fraction of the shear modulus on the Ī₂ term of Mooney–Rivlin, 0 ≤ w < 1 (dimensionless);
        must be 0 for "neo-hookean".
    """

    law: str = "neo-hookean"
    w: float = 0.0

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ModelError(f"stiffening law must be one of {LAWS}, got {self.law!r}")
        w = float(self.w)
        if not isfinite(w) or not 0.0 <= w < 1.0:
            raise ModelError(f"Mooney-Rivlin fraction w must lie in [0, 1), got {self.w!r}")
        if self.law == "neo-hookean" and w != 0.0:
            raise ModelError(f"w = {w!r} applies only to law 'mooney-rivlin' "
                             "(neo-hookean has w = 0)")
        object.__setattr__(self, "w", w)

    @property
    def mooney_rivlin(self) -> bool:
        return self.law == "mooney-rivlin"


@dataclass(frozen=True)
class FiniteLaw:
    """A parallel model at finite strain.

    Parameters
    ----------
    model : the (single-phase) parallel model; for dual moduli pass ``model.loading()`` or
        ``model.unloading()``.
    poisson : the body's Poisson ratio γ, −1 < γ < 0.5 (dimensionless).
    stiffening : the elastic law (:class:`Stiffening`).
    """

    model: ParallelModel
    poisson: float
    stiffening: Stiffening = Stiffening()

    def __post_init__(self) -> None:
        if not isinstance(self.model, ParallelModel):
            raise ModelError("a finite-strain law needs a ParallelModel, got "
                             f"{type(self.model).__name__}")
        if self.model.is_dual_moduli:
            raise ModelError("a finite-strain law takes one phase of a dual-moduli model: pass "
                             "model.loading() or model.unloading()")
        g = float(self.poisson)
        if not isfinite(g) or not -1.0 < g < 0.5:
            raise ModelError(f"Poisson's ratio must lie in (-1, 0.5), got {self.poisson!r}")
        if not isinstance(self.stiffening, Stiffening):
            raise ModelError(f"stiffening must be a Stiffening, got {self.stiffening!r}")
        object.__setattr__(self, "poisson", g)

    @property
    def n_branches(self) -> int:
        return self.model.n

    @property
    def has_dashpot(self) -> bool:
        return self.model.dashpot > 0.0

    @property
    def state_size(self) -> int:
        """S = 4 per Maxwell branch + 4 for the dashpot's Green–Lagrange strain."""
        return 4 * self.model.n + (4 if self.has_dashpot else 0)

    @property
    def lame_per_modulus(self) -> tuple[float, float]:
        """(λ/E, μ/E) of the 3D isotropic tensor C1(γ)."""
        g = self.poisson
        return g / ((1 + g) * (1 - 2 * g)), 1.0 / (2 * (1 + g))


@dataclass(frozen=True)
class Response:
    """The update at n points.

    P : (n, 5) first Piola–Kirchhoff stress, Pa. A : (n, 5, 5) consistent tangent dP/df at fixed
    s_pred, Pa. state : (n, S) updated internal variables. dP_dpred (n, 5, S), dstate_df
    (n, S, 5), dstate_dpred (n, S, S): sensitivity blocks (None unless asked for).
    """

    P: np.ndarray
    A: np.ndarray
    state: np.ndarray
    dP_dpred: np.ndarray | None = None
    dstate_df: np.ndarray | None = None
    dstate_dpred: np.ndarray | None = None


def initial_state(law: FiniteLaw, n: int) -> np.ndarray:
    """(n, S): C_v⁻¹ = I in every branch, dashpot strain 0."""
    blocks = [np.tile(_IDENTITY, (n, law.n_branches))]
    if law.has_dashpot:
        blocks.append(np.zeros((n, 4)))
    return np.concatenate(blocks, axis=1)


# ---------------------------------------------------------------------------------------------
# complex-analytic kernels

def _log(z):
    """ln z for real z or a complex-step number z = a + i b (|b| ≪ a): ln a + i b/a.

    The dropped terms are O(b²) ~ h² = 1e-60, so the derivative carried by Im is exact; NumPy's
    complex log is ~100× slower than this.
    """
    if np.iscomplexobj(z):
        re = z.real
        return np.log(re) + 1j * (z.imag / re)
    return np.log(z)


def _exp(z):
    """exp z for real z or a complex-step number (same first-order rule as :func:`_log`)."""
    if np.iscomplexobj(z):
        e = np.exp(z.real)
        return e + 1j * (e * z.imag)
    return np.exp(z)


# ---------------------------------------------------------------------------------------------
# kernels on component arrays (any broadcastable shapes)

def _kirchhoff(b, mu, lam, w, mr: bool):
    """τ = 2 b ∂W/∂b of the neo-Hookean (+ Mooney–Rivlin term) for b = (xx, yy, zz, xy)."""
    bxx, byy, bzz, bxy = b
    lnI3 = _log((bxx * byy - bxy * bxy) * bzz)
    vol = lam * (0.5 * lnI3) - mu
    txx, tyy, tzz, txy = mu * bxx + vol, mu * byy + vol, mu * bzz + vol, mu * bxy
    if mr:
        sxx, syy, szz = bxx * bxx + bxy * bxy, byy * byy + bxy * bxy, bzz * bzz
        sxy = bxy * (bxx + byy)
        I1 = bxx + byy + bzz
        I2 = 0.5 * (I1 * I1 - (sxx + syy + szz))
        j13 = _exp(-lnI3 / 3.0)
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


def _energy(b, mu, lam, w, mr: bool):
    """W(b) in J/m³ of the reference volume."""
    bxx, byy, bzz, bxy = b
    lnI3 = _log((bxx * byy - bxy * bxy) * bzz)
    I1 = bxx + byy + bzz
    W = 0.5 * mu * (I1 - 3.0 - lnI3) + 0.125 * lam * lnI3 * lnI3
    if mr:
        I2 = 0.5 * (I1 * I1 - (bxx * bxx + byy * byy + bzz * bzz + 2 * bxy * bxy))
        j13 = _exp(-lnI3 / 3.0)
        W = W + 0.5 * w * mu * (j13 * j13 * I2 - j13 * I1)
    return W


def _piola(F, t):
    """P = τ F⁻ᵀ for F = (xx, xy, yx, yy, zz), τ = (xx, yy, zz, xy)."""
    a, b, c, d, z = F
    txx, tyy, tzz, txy = t
    det = a * d - b * c
    return ((txx * d - txy * b) / det, (txy * a - txx * c) / det,
            (txy * d - tyy * b) / det, (tyy * a - txy * c) / det, tzz / z)


def _elastic_b(F, x):
    """FX = F C_v⁻¹ (2×2 in-plane) and b_e = F C_v⁻¹ Fᵀ = (xx, yy, zz, xy)."""
    a, b, c, d, z = F
    x0, x1, x2, x3 = x
    p00, p01 = a * x0 + b * x3, a * x3 + b * x1
    p10, p11 = c * x0 + d * x3, c * x3 + d * x1
    be = (p00 * a + p01 * b, p10 * c + p11 * d, z * z * x2, p00 * c + p01 * d)
    return (p00, p01, p10, p11), be


def _branch(F, x, mu, lam, w, mr, inv_c, gamma):
    """(g = d/dt C_v⁻¹, P) of one Maxwell branch; see the module docstring."""
    a, b, c, d, z = F
    (p00, p01, p10, p11), be = _elastic_b(F, x)
    t = _kirchhoff(be, mu, lam, w, mr)
    txx, tyy, tzz, txy = t
    tr = gamma * (txx + tyy + tzz)
    k = inv_c * (1.0 + gamma)
    gxx, gyy = k * txx - inv_c * tr, k * tyy - inv_c * tr
    gzz, gxy = k * tzz - inv_c * tr, k * txy
    m00, m01 = gxx * p00 + gxy * p10, gxx * p01 + gxy * p11
    m10, m11 = gxy * p00 + gyy * p10, gxy * p01 + gyy * p11
    s = -2.0 / (a * d - b * c)
    g = (s * (d * m00 - b * m10), s * (a * m11 - c * m01), -2.0 * gzz * x[2],
         0.5 * s * (d * m01 - b * m11 + a * m10 - c * m00))
    return g, _piola(F, t)


def _green(F):
    a, b, c, d, z = F
    return (0.5 * (a * a + c * c - 1.0), 0.5 * (b * b + d * d - 1.0), 0.5 * (z * z - 1.0),
            0.5 * (a * b + c * d))


def _dashpot(F, e_pred, coef, lam1, mu1):
    """P_d = F S_d, S_d = coef C1:(E(F) − E_pred), coef = c_d/β."""
    a, b, c, d, z = F
    E = _green(F)
    dE = [Ek - Pk for Ek, Pk in zip(E, e_pred, strict=True)]
    tr = lam1 * (dE[0] + dE[1] + dE[2])
    Sxx, Syy = coef * (tr + 2 * mu1 * dE[0]), coef * (tr + 2 * mu1 * dE[1])
    Szz, Sxy = coef * (tr + 2 * mu1 * dE[2]), coef * (2 * mu1 * dE[3])
    return (a * Sxx + b * Sxy, a * Sxy + b * Syy, c * Sxx + d * Sxy, c * Sxy + d * Syy, z * Szz)


def _spring_P(F, mu, lam, w, mr):
    a, b, c, d, z = F
    bb = (a * a + b * b, c * c + d * d, z * z, a * c + b * d)
    return _piola(F, _kirchhoff(bb, mu, lam, w, mr))


# ---------------------------------------------------------------------------------------------

def _perturbed(values, first: int, n_dir: int):
    """Components of ``values`` (..., m) as complex arrays (..., n_dir), component k carrying
    i h in direction first + k (directions outside [first, first+m) unperturbed)."""
    m = values.shape[-1]
    seed = np.zeros((m, n_dir))
    seed[np.arange(m), first + np.arange(m)] = _H
    return [values[..., k, None] + 1j * seed[k] for k in range(m)]


def _split(out):
    """Stack complex-step outputs (list of (..., D)) into (value (..., m), jac (..., m, D))."""
    arr = np.stack(out, axis=-2)
    return arr[..., 0].real.copy(), arr.imag / _H


class _Consts:
    """Per-branch constants as arrays (n_branches, 1) for broadcasting over (n, nb, D)."""

    def __init__(self, law: FiniteLaw) -> None:
        lam1, mu1 = law.lame_per_modulus
        E = np.asarray(law.model.E, dtype=float)[:, None]
        self.lam1, self.mu1 = lam1, mu1
        self.mu, self.lam = mu1 * E, lam1 * E
        self.inv_c = 1.0 / np.asarray(law.model.c, dtype=float)[:, None]
        self.rate = (E / np.asarray(law.model.c, dtype=float)[:, None])[:, 0]
        self.w = law.stiffening.w
        self.mr = law.stiffening.mooney_rivlin
        self.gamma = law.poisson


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


def _solve_branches(k: _Consts, f, pred, beta):
    """Newton on r(x) = x − pred − β g(f, x) for every branch; pred (n, nb, 4)."""
    Fr = [f[:, j, None, None] for j in range(5)]
    a, b, c, d, z = (f[:, j] for j in range(5))
    det = a * d - b * c
    # small-strain closed form of the update toward C⁻¹ (full relaxation) as a first guess
    cinv = np.stack([(b * b + d * d) / det**2, (a * a + c * c) / det**2, 1.0 / (z * z),
                     -(a * b + c * d) / det**2], axis=-1)
    q = (beta * k.rate)[None, :, None]
    x = (pred + q * cinv[:, None, :]) / (1.0 + q)
    eye = np.eye(4)
    for _ in range(_NEWTON_MAX):
        g, gx = _split(_branch(Fr, _perturbed(x, 0, 4), k.mu, k.lam, k.w, k.mr, k.inv_c,
                               k.gamma)[0])
        r = x - pred - beta * g
        dx = np.linalg.solve(eye - beta * gx, -r[..., None])[..., 0]
        if not np.all(np.isfinite(dx)):
            break
        x = x + dx
        if np.max(np.abs(dx)) <= _NEWTON_TOL * max(1.0, np.max(np.abs(x))):
            return x
    raise LocalUpdateError(
        f"the local flow update of the Maxwell branches did not converge in {_NEWTON_MAX} Newton "
        f"iterations (beta = {beta!r} s); reduce the time step")


def _branch_blocks(k: _Consts, f, x, beta):
    """At the solution x (n, nb, 4): P (n, nb, 5), P_f (n,nb,5,5), P_x (n,nb,5,4), and the
    implicit-function blocks dx_df (n,nb,4,5), dx_dpred (n,nb,4,4)."""
    Fc = _perturbed(f[:, None, :], 4, 9)
    xc = _perturbed(x, 0, 9)
    g_out, P_out = _branch(Fc, xc, k.mu, k.lam, k.w, k.mr, k.inv_c, k.gamma)
    _, gj = _split(g_out)
    P, Pj = _split(P_out)
    if beta == 0.0:
        dx_dpred = np.broadcast_to(np.eye(4), gj.shape[:-2] + (4, 4))
        dx_df = np.zeros(gj.shape[:-2] + (4, 5))
    else:
        dx_dpred = np.linalg.inv(np.eye(4) - beta * gj[..., :4])
        dx_df = dx_dpred @ (beta * gj[..., 4:])
    return P, Pj[..., 4:], Pj[..., :4], dx_df, dx_dpred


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
    n, nb, S = f.shape[0], law.n_branches, law.state_size
    k = _Consts(law)
    P = np.zeros((n, 5))
    A = np.zeros((n, 5, 5))
    state = s_pred.copy()
    if sensitivities:
        dP_dpred = np.zeros((n, 5, S))
        ds_df = np.zeros((n, S, 5))
        ds_dpred = np.zeros((n, S, S))
    if nb:
        pred = s_pred[:, :4 * nb].reshape(n, nb, 4)
        x = _solve_branches(k, f, pred, beta) if beta > 0.0 else pred
        Pb, Pf, Px, dx_df, dx_dpred = _branch_blocks(k, f, x, beta)
        P += Pb.sum(axis=1)
        A += (Pf + Px @ dx_df).sum(axis=1)
        state[:, :4 * nb] = x.reshape(n, 4 * nb)
        if sensitivities:
            for i in range(nb):                       # nb is 1–3: a loop over branches, not points
                sl = slice(4 * i, 4 * i + 4)
                dP_dpred[:, :, sl] = Px[:, i] @ dx_dpred[:, i]
                ds_df[:, sl] = dx_df[:, i]
                ds_dpred[:, sl, sl] = dx_dpred[:, i]
    if law.model.spring > 0.0:
        E = law.model.spring
        Ps, As = _split(_spring_P(_perturbed(f, 0, 5), k.mu1 * E, k.lam1 * E, k.w, k.mr))
        P += Ps
        A += As
    if law.has_dashpot:
        sl = slice(4 * nb, 4 * nb + 4)
        if beta > 0.0:
            coef = law.model.dashpot / beta
            Fc = _perturbed(np.concatenate([f, s_pred[:, sl]], axis=1), 0, 9)
            Pd, Pdj = _split(_dashpot(Fc[:5], Fc[5:], coef, k.lam1, k.mu1))
            P += Pd
            A += Pdj[..., :5]
            Ec, Ej = _split(_green(_perturbed(f, 0, 5)))
            state[:, sl] = Ec
            if sensitivities:
                dP_dpred[:, :, sl] = Pdj[..., 5:]
                ds_df[:, sl] = Ej
        elif sensitivities:
            ds_dpred[:, sl, sl] = np.eye(4)
    if not sensitivities:
        return Response(P=P, A=A, state=state)
    return Response(P=P, A=A, state=state, dP_dpred=dP_dpred, dstate_df=ds_df,
                    dstate_dpred=ds_dpred)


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
    """dP/dθ (n, 5, k) in Pa per unit θ and dstate/dθ (n, S, k) at fixed f and s_pred.

    By the implicit-function theorem on the branch residual, dx/dθ = (1 − β g_x)⁻¹ β g_θ and
    dP/dθ = P_θ + P_x dx/dθ; θ in :func:`parameter_names` order (E_i in Pa, c_i in Pa·s, the
    spring in Pa, the dashpot in Pa·s, w dimensionless). ``response`` is respond's at (f, s_pred,
    beta) (its state is the solution x).
    """
    f, s_pred, beta = _check(law, f, s_pred, beta)
    names = parameter_names(law)
    n, nb, S = f.shape[0], law.n_branches, law.state_size
    col = {name: j for j, name in enumerate(names)}
    dP = np.zeros((n, 5, len(names)))
    ds = np.zeros((n, S, len(names)))
    k = _Consts(law)
    mr = k.mr
    if nb:
        x = response.state[:, :4 * nb].reshape(n, nb, 4)
        seed = np.zeros(7)
        E = np.asarray(law.model.E)[:, None] + 1j * _H * (np.arange(7) == 4)
        c = np.asarray(law.model.c)[:, None] + 1j * _H * (np.arange(7) == 5)
        w = k.w + 1j * _H * (np.arange(7) == 6) + 0 * seed
        Fc = [np.broadcast_to(f[:, j, None, None], (n, nb, 7)) for j in range(5)]
        g_out, P_out = _branch(Fc, _perturbed(x, 0, 7), k.mu1 * E, k.lam1 * E, w, mr, 1.0 / c,
                               k.gamma)
        _, gj = _split(g_out)
        _, Pj = _split(P_out)
        if beta > 0.0:
            dx_dth = np.linalg.solve(np.eye(4) - beta * gj[..., :4], beta * gj[..., 4:])
        else:
            dx_dth = np.zeros(gj.shape[:-2] + (4, 3))
        dP_dth = Pj[..., 4:] + Pj[..., :4] @ dx_dth            # (n, nb, 5, 3)
        for i in range(nb):                                     # 1–3 branches
            sl = slice(4 * i, 4 * i + 4)
            for j, name in enumerate((f"E_{i + 1}", f"c_{i + 1}")):
                dP[:, :, col[name]] = dP_dth[:, i, :, j]
                ds[:, sl, col[name]] = dx_dth[:, i, :, j]
            if mr:
                dP[:, :, col["w"]] += dP_dth[:, i, :, 2]
                ds[:, sl, col["w"]] = dx_dth[:, i, :, 2]
    if law.model.spring > 0.0:
        Es = law.model.spring
        ws = k.w + 1j * _H * np.array([0.0, 1.0])
        Ec = Es + 1j * _H * np.array([1.0, 0.0])
        Fc = [np.broadcast_to(f[:, j, None], (n, 2)) for j in range(5)]
        _, Psj = _split(_spring_P(Fc, k.mu1 * Ec, k.lam1 * Ec, ws, mr))
        dP[:, :, col["spring"]] = Psj[..., 0]
        if mr:
            dP[:, :, col["w"]] += Psj[..., 1]
    if law.has_dashpot and beta > 0.0:
        sl = slice(4 * nb, 4 * nb + 4)
        Pd = _dashpot([f[:, j] for j in range(5)], [s_pred[:, sl][:, j] for j in range(4)],
                      1.0 / beta, k.lam1, k.mu1)                # P_d per unit c_d: linear in c_d
        dP[:, :, col["dashpot"]] = np.stack(Pd, axis=-1)
    return dP, ds


# ---------------------------------------------------------------------------------------------
# energy, dissipation, output

def _branch_b(f, state, nb):
    n = f.shape[0]
    x = state[:, :4 * nb].reshape(n, nb, 4)
    F = [f[:, j, None] for j in range(5)]
    return _elastic_b(F, [x[..., j] for j in range(4)])[1]


def stored_energy(law: FiniteLaw, f: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(n,) elastic energy of all branches and the spring, J/m³ of reference volume.

    W = Σ_i W_i(b_e,i) + W_s(F Fᵀ) (the dashpot stores nothing); P = ∂W/∂F at fixed state.
    """
    f = np.asarray(f, dtype=float)
    state = np.asarray(state, dtype=float)
    k = _Consts(law)
    W = np.zeros(f.shape[0])
    if law.n_branches:
        be = _branch_b(f, state, law.n_branches)
        W += _energy(be, k.mu[:, 0], k.lam[:, 0], k.w, k.mr).sum(axis=1)
    if law.model.spring > 0.0:
        a, b, c, d, z = (f[:, j] for j in range(5))
        bb = (a * a + b * b, c * c + d * d, z * z, a * c + b * d)
        Es = law.model.spring
        W += _energy(bb, k.mu1 * Es, k.lam1 * Es, k.w, k.mr)
    return W


def dissipation_rate(law: FiniteLaw, f: np.ndarray, state: np.ndarray,
                     f_dot: np.ndarray | None = None) -> np.ndarray:
    """(n,) dissipation rate D ≥ 0, W/m³ of reference volume.

    Branches: D_i = τ_e : V⁻¹ : τ_e = (1/c_i)[(1+γ) τ_e:τ_e − γ (tr τ_e)²]
    (= (1+γ)|dev τ|² + 3(1−2γ) p² over c_i, ≥ 0 for −1 < γ < 0.5; Reese & Govindjee 1998 Eq. 29).
    Dashpot (needs ``f_dot`` (n, 5), the rate of f in 1/s): D_d = S_d:Ė = c_d Ė:C1:Ė with
    Ė = sym(Fᵀ Ḟ).
    """
    f = np.asarray(f, dtype=float)
    state = np.asarray(state, dtype=float)
    k = _Consts(law)
    g = law.poisson
    D = np.zeros(f.shape[0])
    if law.n_branches:
        be = _branch_b(f, state, law.n_branches)
        txx, tyy, tzz, txy = _kirchhoff(be, k.mu[:, 0], k.lam[:, 0], k.w, k.mr)
        tt = txx**2 + tyy**2 + tzz**2 + 2 * txy**2
        D += (k.inv_c[:, 0] * ((1 + g) * tt - g * (txx + tyy + tzz) ** 2)).sum(axis=1)
    if law.has_dashpot:
        if f_dot is None:
            raise ModelError("the dashpot's dissipation needs f_dot, the rate of F")
        fd = np.asarray(f_dot, dtype=float)
        a, b, c, d, z = (f[:, j] for j in range(5))
        ad, bd, cd, dd, zd = (fd[:, j] for j in range(5))
        Ed = (a * ad + c * cd, b * bd + d * dd, z * zd, 0.5 * (a * bd + ad * b + c * dd + cd * d))
        tr = Ed[0] + Ed[1] + Ed[2]
        D += law.model.dashpot * (k.lam1 * tr**2 + 2 * k.mu1 * (Ed[0]**2 + Ed[1]**2 + Ed[2]**2
                                                                 + 2 * Ed[3]**2))
    return D


def cauchy_stress(f: np.ndarray, P: np.ndarray) -> np.ndarray:
    """σ = P Fᵀ / J as (n, 4) symmetric components (xx, yy, zz, xy), Pa."""
    f = np.asarray(f, dtype=float)
    P = np.asarray(P, dtype=float)
    a, b, c, d, z = (f[:, j] for j in range(5))
    pxx, pxy, pyx, pyy, pzz = (P[:, j] for j in range(5))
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
        fzz = np.array(fzz_guess, dtype=float)
    f = np.concatenate([f_in, fzz[:, None]], axis=1)
    for _ in range(_NEWTON_MAX):
        r = respond(law, f, s_pred, beta)
        step = -r.P[:, 4] / r.A[:, 4, 4]
        # keep F_zz > 0: at most halve it per iteration
        step = np.maximum(step, -0.5 * f[:, 4])
        f[:, 4] += step
        if np.max(np.abs(step) / f[:, 4]) <= 1e-14:
            break
    else:
        raise LocalUpdateError(f"plane stress: P_zz = 0 not reached in {_NEWTON_MAX} iterations")
    r = respond(law, f, s_pred, beta, sensitivities)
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
