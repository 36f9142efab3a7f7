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
from rheosim.physics import _finite_kernels as kern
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
# complex-step plumbing on component arrays ("structure of arrays": one (D, n) array per
# component, D the number of derivative directions; a loop over the 1–3 branches, never points)

def _seed(values, first: int, n_dir: int):
    """Components (arrays (n,)) as complex (n_dir, n) arrays, component k carrying i h in
    direction first + k."""
    out = []
    for k, v in enumerate(values):
        c = np.empty((n_dir,) + np.shape(v), dtype=complex)
        c[:] = v
        c[first + k] += 1j * _H
        out.append(c)
    return out


def _along(values, tangents):
    """Complex components values + i h · tangents (tangents (D, n) real per component)."""
    return [v + (1j * _H) * t for v, t in zip(values, tangents, strict=True)]


def _value(c):
    return [ck.real[0] for ck in c]


def _deriv(c):
    return [ck.imag / _H for ck in c]


def _stack(comps):
    """List of m arrays (D, n) → (n, m, D)."""
    return np.ascontiguousarray(np.stack(comps, axis=0).transpose(2, 0, 1))


class _Branch:
    """Constants of one Maxwell branch: μ, λ in Pa, 1/c in 1/(Pa·s), relaxation rate E/c in 1/s."""

    def __init__(self, law: FiniteLaw, i: int) -> None:
        lam1, mu1 = law.lame_per_modulus
        E, c = law.model.E[i], law.model.c[i]
        self.mu, self.lam, self.inv_c, self.rate = mu1 * E, lam1 * E, 1.0 / c, E / c
        self.w, self.mr, self.gamma = law.stiffening.w, law.stiffening.mooney_rivlin, law.poisson

    def flow(self, y, mu=None, lam=None, w=None, inv_c=None):
        return kern.flow(y, self.mu if mu is None else mu, self.lam if lam is None else lam,
                         self.w if w is None else w, self.mr,
                         self.inv_c if inv_c is None else inv_c, self.gamma)

    def jacobian(self, y, beta):
        """(h(y), J = ∂R/∂y = I + 2β ∂h/∂y as nested lists of (n,) arrays)."""
        hc = self.flow(_seed(y, 0, 4))
        hy = _deriv(hc)
        J = [[2.0 * beta * hy[m][k] + (1.0 if m == k else 0.0) for k in range(4)]
             for m in range(4)]
        return _value(hc), J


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
    every NumPy operation: on the development machine a 1600-point call was ~5× slower (see
    benchmarks/bench_finite_law.py).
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
        Mooney–Rivlin: by complex step, one direction at a time.
        """
        if self.mr:
            yc = [yk.astype(complex) for yk in y]
            cols = []
            for k in range(4):
                yk = list(yc)
                yk[k] = y[k] + 1j * _H
                out = kern.flow(yk, self.mu_c, self.lam_c, self.w, True, self.inv_c, self.gamma)
                cols.append(_deriv1(out))
            h = [o.real for o in out]
            return h, [[cols[k][i] for k in range(4)] for i in range(4)]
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


def _deriv1(c):
    return [ck.imag / _H for ck in c]


def _local_solve(st: _Stack, btr, beta):
    """b_e from R(b_e) = b_e − b_tr + 2β h(b_e) = 0 by Newton (F·r·Fᵀ of the C_v⁻¹ residual,
    r = C_v⁻¹ − s_pred − β d/dt C_v⁻¹), all branches at once.

    Starts from the small-strain closed form b_e − 1 = (b_tr − 1)/(1 + β E/c). Returns b_e and the
    LU factors of ∂R/∂b_e at the last iterate (within ~1e-13 of the solution, so the tangent built
    on them is exact to that order).
    """
    q = beta * st.rate
    y = [(bk + q * ik) / (1.0 + q) for bk, ik in zip(btr, (1.0, 1.0, 1.0, 0.0), strict=True)]
    for _ in range(_NEWTON_MAX):
        h, dh = st.flow_jacobian(y)
        J = [[2.0 * beta * dh[i][k] + (1.0 if i == k else 0.0) for k in range(4)]
             for i in range(4)]
        LU = kern.lu_factor(J)
        dy = kern.lu_solve(LU, [btr[i] - y[i] - 2.0 * beta * h[i] for i in range(4)])
        size = max(float(np.max(np.abs(d))) for d in dy)
        if not isfinite(size):
            break
        y = [yk + dk for yk, dk in zip(y, dy, strict=True)]
        if size <= _NEWTON_TOL * max(1.0, max(float(np.max(np.abs(yk))) for yk in y)):
            return y, LU
    raise LocalUpdateError(
        f"the local flow update of the Maxwell branches did not converge in {_NEWTON_MAX} Newton "
        f"iterations (beta = {beta!r} s, max E/c = {float(np.max(st.rate))!r} 1/s); reduce the "
        "time step")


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

    predc = [p.astype(complex) for p in pred]
    for j in range(5):
        Fc = list(Fbc)
        Fc[j] = Fb[j] + 1j * _H
        dy = solve(_deriv1(kern.elastic_b(Fc, predc)[1]))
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
    for k in range(4):
        unit = [one if m == k else zero for m in range(4)]
        dy = solve(list(kern.elastic_b(Fb, unit)[1]))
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
            for j in range(5):
                Fc = list(Fc0)
                Fc[j] = F[j] + 1j * _H
                Pc = kern.dashpot(Fc, e_pred, coef, lam1, mu1)
                out.A[:, :, j] += np.stack(_deriv1(Pc), axis=1)
                if sensitivities:
                    out.dstate_df[:, sl, j] = np.stack(_deriv1(kern.green(Fc)), axis=1)
            out.P += np.stack([p.real for p in Pc], axis=1)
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
    db_e/dθ = −J⁻¹ 2β ∂h/∂θ; then P(F, b_e(θ); θ) and C_v⁻¹ = F⁻¹ b_e F⁻ᵀ by the complex-step
    chain rule. θ in :func:`parameter_names` order (E_i in Pa, c_i in Pa·s, the spring in Pa, the
    dashpot in Pa·s, w dimensionless). ``response`` is respond's at (f, s_pred, beta).
    """
    f, s_pred, beta = _check(law, f, s_pred, beta)
    names = parameter_names(law)
    col = {name: j for j, name in enumerate(names)}
    n, nb = f.shape[0], law.n_branches
    F = list(np.ascontiguousarray(f.T))
    xT = np.ascontiguousarray(response.state.T)
    lam1, mu1 = law.lame_per_modulus
    mr = law.stiffening.mooney_rivlin
    dP = np.zeros((n, 5, len(names)))
    ds = np.zeros((n, law.state_size, len(names)))
    seed = 1j * _H * np.eye(3)[:, :, None]          # directions E, c, w as (3, 3, 1)
    for i in range(nb):
        br = _Branch(law, i)
        sl = slice(4 * i, 4 * i + 4)
        E = law.model.E[i] + seed[0]
        inv_c = 1.0 / (law.model.c[i] + seed[1])
        w = br.w + seed[2]
        y = list(kern.elastic_b(F, list(xT[sl]))[1])
        if beta > 0.0:
            h_th = _deriv(br.flow(y, mu1 * E, lam1 * E, w, inv_c))
            _, J = br.jacobian(y, beta)
            dy = kern.solve(J, [-2.0 * beta * hk for hk in h_th])
        else:
            dy = [np.zeros((3, n)) for _ in range(4)]
        yc = _along(y, dy)
        dPi = np.stack(_deriv(kern.piola(F, kern.kirchhoff(yc, mu1 * E, lam1 * E, w, mr))))
        dxi = np.stack(_deriv(kern.pull_back(F, yc)))           # (4, 3, n)
        for j, name in enumerate((f"E_{i + 1}", f"c_{i + 1}")):
            dP[:, :, col[name]] = dPi[:, j].T
            ds[:, sl, col[name]] = dxi[:, j].T
        if mr:
            dP[:, :, col["w"]] += dPi[:, 2].T
            ds[:, sl, col["w"]] = dxi[:, 2].T
    if law.model.spring > 0.0:
        Es = law.model.spring + seed[0, :2]
        ws = law.stiffening.w + seed[1, :2]
        dPs = np.stack(_deriv(kern.spring(F, mu1 * Es, lam1 * Es, ws, mr)))   # (5, 2, n)
        dP[:, :, col["spring"]] = dPs[:, 0].T
        if mr:
            dP[:, :, col["w"]] += dPs[:, 1].T
    if law.has_dashpot and beta > 0.0:
        sl = slice(4 * nb, 4 * nb + 4)
        # P_d is linear in c_d: its derivative is P_d at c_d = 1
        Pd = kern.dashpot(F, list(s_pred[:, sl].T), 1.0 / beta, lam1, mu1)
        dP[:, :, col["dashpot"]] = np.stack(Pd, axis=1)
    return dP, ds


# ---------------------------------------------------------------------------------------------
# energy, dissipation, output

def _branch_b(law, f, state, i):
    F = list(np.asarray(f, dtype=float).T)
    return kern.elastic_b(F, list(np.asarray(state, dtype=float)[:, 4 * i:4 * i + 4].T))[1]


def stored_energy(law: FiniteLaw, f: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(n,) elastic energy of all branches and the spring, J/m³ of reference volume.

    W = Σ_i W_i(b_e,i) + W_s(F Fᵀ) (the dashpot stores nothing); P = ∂W/∂F at fixed state.
    """
    f = np.asarray(f, dtype=float)
    W = np.zeros(f.shape[0])
    for i in range(law.n_branches):
        br = _Branch(law, i)
        W += kern.energy(_branch_b(law, f, state, i), br.mu, br.lam, br.w, br.mr)
    if law.model.spring > 0.0:
        lam1, mu1 = law.lame_per_modulus
        Es = law.model.spring
        W += kern.energy(kern.left_cauchy_green(list(f.T)), mu1 * Es, lam1 * Es,
                         law.stiffening.w, law.stiffening.mooney_rivlin)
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
    for i in range(law.n_branches):
        br = _Branch(law, i)
        txx, tyy, tzz, txy = kern.kirchhoff(_branch_b(law, f, state, i), br.mu, br.lam, br.w,
                                            br.mr)
        tt = txx**2 + tyy**2 + tzz**2 + 2 * txy**2
        D += br.inv_c * ((1 + g) * tt - g * (txx + tyy + tzz) ** 2)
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
