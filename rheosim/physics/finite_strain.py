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

      d/dt C_v⁻¹ = g(F, C_v⁻¹) = −2 F⁻¹ (V⁻¹:τ_e) b_e F⁻ᵀ = −2 F⁻¹ (V⁻¹:τ_e) F C_v⁻¹.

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
dashpot stress). The branch update r(x) = x − s_pred − β g(F, x) = 0 (x = C_v⁻¹) is solved in
its push-forward F r Fᵀ: R(b_e) = b_e − b_tr + 2β (V⁻¹:τ_e) b_e = 0 with b_tr = F s_pred Fᵀ, an
isotropic equation in b_e alone, by Newton per point (vectorised, analytic Jacobians, a step
halving that keeps b_e positive definite), from the small-strain closed form
b_e − 1 = (b_tr − 1)/(1 + β E_i/c_i); then C_v⁻¹ = F⁻¹ b_e F⁻ᵀ. No eigen-decomposition.

Tangent and sensitivities by the implicit-function theorem on R (∂R/∂b_tr = −1):
db_e/d· = J⁻¹ ∂b_tr/∂·, J = 1 + 2β ∂h/∂b_e, A = ∂P/∂f + ∂P/∂b_e db_e/df (the algorithmic
tangent, Simo & Hughes 1998 §9.2). All partials are analytic (rheosim.physics._finite_tangent):
with T = ∂τ/∂b_e, the Kirchhoff stresses of all branches and the spring are summed before the one
Piola map P = τ F⁻ᵀ, so A_j = (Σ_i T_i J_i⁻¹ ∂b_tr,i/∂F_j + T_s ∂b/∂F_j) F⁻ᵀ − P E_jᵀ F⁻ᵀ +
∂P_d/∂F_j. The kernels stay complex-analytic (log of a determinant, no abs/eigh): the tests check
the analytic derivatives against the complex-step chain rule (Squire & Trapp 1998; Martins et
al. 2003) they replaced. Details, limits and figures: docs/finite_strain.md.

The state of a point is ``[C_v⁻¹ of branch 1 (4), …, C_v⁻¹ of branch n (4), E of the dashpot (4)]``
(the dashpot's block only when ``dashpot > 0``).
"""

from rheosim.physics._finite_derived import (
    cauchy_stress,
    dissipation_rate,
    parameter_names,
    parameter_sensitivity,
    plane_stress_response,
    stored_energy,
)
from rheosim.physics._finite_law import (
    LAWS,
    FiniteLaw,
    LocalUpdateError,
    Response,
    Stiffening,
    initial_state,
)
from rheosim.physics._finite_update import respond, respond_deferred, respond_warm

__all__ = [
    "LAWS", "FiniteLaw", "LocalUpdateError", "Response", "Stiffening", "cauchy_stress",
    "dissipation_rate", "initial_state", "parameter_names", "parameter_sensitivity",
    "plane_stress_response", "respond", "respond_deferred", "respond_warm", "stored_energy",
]
