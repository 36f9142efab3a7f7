"""Direct differentiation of the finite-strain steps: d(state)/dθ for the law's parameters θ.

A converged step (rheosim.fe.finite.system) solves, on its free dofs, the balance

    T R(u; u_pred, v_pred, s_pred, θ) = 0,
    R = M (u − u_pred)/β² − M v_pred/β + f_int(f(u), s_pred; θ),

with the held dofs at their values (floor 0, the plate's y, a sticking node's x at its anchor)
and T = 1 + C the friction rows of the sliding nodes (R_x + μσ R_y). Differentiating at the
converged point with respect to one parameter θ_j (the predictors are linear combinations of
earlier points, so their derivatives are the same combinations of those points' derivatives):

    J du = −T [ −M du_pred/β² − M dv_pred/β + Σ_e V_e Gᵀ (∂P/∂s_pred ds_pred + ∂P/∂θ_j) ]
           (free rows; du on the held dofs: 0, or a sticking node's anchor derivative),
    J = T (M/β² + K),   K = Σ_e V_e Gᵀ A G,

then dv = (du − du_pred)/β, ds = ∂s/∂f G du_e + ∂s/∂s_pred ds_pred + ∂s/∂θ_j (the law's
sensitivity blocks, rheosim.physics.finite_strain), and the reactions' derivative dR (the
plate force's: −Σ dR_y over the nodes in contact). J_ff is solved with the factors Newton made
in its last iteration, at the previous iterate, plus one step of iterative refinement with the
exact J_ff at the converged point, so each parameter costs two back-substitutions per step; the
derivative is that of the discrete scheme for the step sequence taken (the active set and the
step sizes held). Under force control (creep) the plate position d is an unknown: the contact
nodes' y are tied to it (u_y = H − d − Y), the unknowns are z = (u_free, d) with u = u_held + Tz,
and the equations Tᵀ R̃ = (0, F) — the last the plate's balance −Σ R_y = F, free of θ — so
dz solves the step's own Newton matrix Tᵀ (1 + C)(M/β² + K) T, and dd/dθ = dz's last entry
is the plate position's sensitivity (the creep record's observable). References: Kleiber,
Antúnez, Hien & Kowalczyk, Parameter Sensitivity in Nonlinear Mechanics (1997), ch. 4
(direct differentiation of path-dependent problems); Michaleris, Tortorelli & Vidal, IJNME 37
(1994) 2471.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

import rheosim.fe.finite.contact as ct
from rheosim.fe.finite.kinematics import Kinematics, deformation_gradient, tangent

#: iterative refinement of the sensitivity solves (refined_solve): the residual relative to the
#: right-hand side's, and the most refinement steps before J is factorized itself
REFINE_RTOL = 1e-10
REFINE_STEPS = 4


@dataclass(frozen=True)
class Sensitivities:
    """d/dθ_j of a point's state for k parameters: du, dv (k, n_dof) in m/θ and m/(s θ),
    ds (k, n_el, S), dR (k, n_dof) the reactions' (N/θ; None for a predictor), danchor (k, n_cand)
    the sticking nodes' anchors' (m/θ)."""

    du: np.ndarray
    dv: np.ndarray
    ds: np.ndarray
    dR: np.ndarray | None
    danchor: np.ndarray
    dd: np.ndarray | None = None  # (k,) the plate position's, m/θ (force-controlled steps)

    @classmethod
    def zeros(cls, k: int, n_dof: int, state_shape: tuple, n_cand: int) -> Sensitivities:
        return cls(np.zeros((k, n_dof)), np.zeros((k, n_dof)), np.zeros((k, *state_shape)),
                   np.zeros((k, n_dof)), np.zeros((k, n_cand)))

    @staticmethod
    def mix(weights, items: list[Sensitivities]) -> Sensitivities:
        """Σ w_i items_i (a predictor or an interpolated point); the anchors are the last's."""
        def comb(get):
            return sum(w * get(s) for w, s in zip(weights, items, strict=True))

        return Sensitivities(comb(lambda s: s.du), comb(lambda s: s.dv), comb(lambda s: s.ds),
                             None, items[-1].danchor)


@dataclass(frozen=True)
class MaterialSensitivity:
    """The law's blocks at a converged point (n_el points, 5 components, S variables, k
    parameters): A (n,5,5), dP_dpred (n,5,S), dstate_df (n,S,5), dstate_dpred (n,S,S),
    dP_dth (n,5,k), dstate_dth (n,S,k). Plane stress: condensed on P_zz = 0 (zz row zero)."""

    A: np.ndarray
    dP_dpred: np.ndarray
    dstate_df: np.ndarray
    dstate_dpred: np.ndarray
    dP_dth: np.ndarray
    dstate_dth: np.ndarray


def law_sensitivity(law, section: str, f: np.ndarray, s_pred: np.ndarray, beta: float,
                    f_zz: np.ndarray | None = None, be_start=None) -> MaterialSensitivity:
    """The blocks of a FiniteLaw at f (n, 5) (plane stress: F_zz = ``f_zz``, the solved one,
    and the blocks statically condensed by dF_zz = −(A_zi df_i + ∂P_z/∂s ds + ∂P_z/∂θ)/A_zz).
    ``be_start``: the branches' b_e at the converged point (Newton's last law call), which
    starts the local solve at its root (one local iteration instead of ~3)."""
    from rheosim.physics.finite_strain import parameter_sensitivity, respond_warm

    f = np.array(f, dtype=float)
    if section == "plane-stress":
        f[:, 4] = f_zz
    r = respond_warm(law, f, s_pred, beta, be_start, sensitivities=True)[0]
    dP_dth, ds_dth = parameter_sensitivity(law, f, s_pred, beta, r)
    A, dPp, dsf, dsp = r.A.copy(), r.dP_dpred.copy(), r.dstate_df.copy(), r.dstate_dpred.copy()
    if section == "plane-stress":
        azz = A[:, 4, 4][:, None]
        a_iz, a_zi = A[:, :, 4].copy(), A[:, 4, :].copy()  # (n, 5)
        pz_pred, pz_th = r.dP_dpred[:, 4, :] / azz, dP_dth[:, 4, :] / azz  # −dF_zz per unit
        z_state = dsf[:, :, 4].copy()  # (n, S): ∂s/∂F_zz
        dPp = dPp - a_iz[:, :, None] * pz_pred[:, None, :]
        dP_dth = dP_dth - a_iz[:, :, None] * pz_th[:, None, :]
        dsp = dsp - z_state[:, :, None] * pz_pred[:, None, :]
        ds_dth = ds_dth - z_state[:, :, None] * pz_th[:, None, :]
        dsf = dsf - z_state[:, :, None] * (a_zi / azz)[:, None, :]
        A = A - a_iz[:, :, None] * (a_zi / azz)[:, None, :]
        for X in (A, dPp, dP_dth):
            X[:, 4, :] = 0.0
        A[:, :, 4] = 0.0
        dsf[:, :, 4] = 0.0
    return MaterialSensitivity(A, dPp, dsf, dsp, dP_dth, ds_dth)


def _batched(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """out[k, n] = A[n] @ X[k, n] for A (n, p, q) and X (k, n, q): one matrix per point applied
    to every parameter's column — np.einsum("npq,knq->knp") as a batched matmul, 3–5× faster
    at these sizes (einsum loops over the k·n small products itself)."""
    return np.matmul(A, X.transpose(1, 2, 0)).transpose(2, 0, 1)


def _element_force(kin: Kinematics, P_like: np.ndarray) -> np.ndarray:
    """Σ_e V_e Gᵀ X for per-element stress-like X (k, n_el, 5) → (k, n_dof)."""
    fe = _batched(kin.G.transpose(0, 2, 1), P_like * kin.volume[None, :, None])
    k = P_like.shape[0]
    out = np.zeros((k, kin.n_dof))
    for j in range(k):  # k parameters (a handful), each one bincount over the elements
        out[j] = np.bincount(kin.dofs.ravel(), weights=fe[j].ravel(), minlength=kin.n_dof)
    return out


def step_sensitivity(  # noqa: PLR0913 -- the step's converged data, one each
        kin: Kinematics, M: sp.csr_matrix, held: tuple, lu, free: np.ndarray,
                     friction: tuple, blocks: MaterialSensitivity, beta: float,
                     pred: Sensitivities, cand: ct.Candidates, contact: ct.ContactState,
                     previous: ct.ContactState,
                     on_factorized: Callable[[object, sp.spmatrix], None] | None = None,
                     tied: np.ndarray | None = None) -> Sensitivities:
    """The sensitivities of a converged step (module docstring).

    held : (dofs, kind) of the held dofs: kind 0 fixed value, 1 a sticking node's x (its
    candidate index in ``held_cand``) — given as (dofs, anchor_candidate or −1) arrays;
    lu : the factorization of J_ff; free : the free dofs; friction : (x dofs, y dofs, μσ) of
    the sliding nodes; blocks : the law's blocks at the converged point; pred : the
    predictors' sensitivities (du_pred, dv_pred, ds_pred); contact, previous : the step's
    contact status and the previous point's (nodes that touched in this step anchor where they
    are: their anchor's derivative is their du_x); on_factorized : receives J_ff's own factors
    when :func:`refined_solve` makes them; tied : under force control, the y dofs of the
    contact nodes, tied to the plate (u_y = H − d − Y): the unknowns are then z = (u_free, d),
    u = u_held + T z (T's d column −1 on the tied dofs), and the sensitivities solve the
    Newton matrix's system Tᵀ K̃ T dz = −Tᵀ (K̃ du_held + rhs̃) (K̃, rhs̃ with the friction
    rows; the plate's balance −Σ R_y = F, its last row, has no θ in it), ``lu`` the
    factorization of Tᵀ K̃ T; the result's ``dd`` is d's.
    """
    k = pred.du.shape[0]
    h_dofs, h_anchor = held
    Mb = M / beta**2
    # explicit part of dR: −M du_pred/β² − M dv_pred/β + Σ V Gᵀ (∂P/∂s ds_pred + ∂P/∂θ)
    dP = (_batched(blocks.dP_dpred, pred.ds)
          + np.moveaxis(blocks.dP_dth, 2, 0))
    rhs = _element_force(kin, dP) - (Mb @ pred.du.T).T - (M @ pred.dv.T).T / beta
    K = tangent(kin, blocks.A) + Mb  # the full tangent at the converged point
    du = np.zeros((k, kin.n_dof))
    stick = h_anchor >= 0
    du[:, h_dofs[stick]] = pred.danchor[:, h_anchor[stick]]
    # T (K du_h + rhs) on the free rows
    res = (K @ du.T).T + rhs
    xs, ys, coef = friction
    tres = res.copy()
    if xs.size:
        tres[:, xs] += coef[None, :] * res[:, ys]
    dd = None
    if tied is not None:
        TK = K if not xs.size else (K + sp.csr_matrix((coef, (xs, ys)), shape=K.shape) @ K)
        nf = free.size
        T = sp.csr_matrix((np.concatenate([np.ones(nf), -np.ones(tied.size)]),
                           (np.concatenate([free, tied]),
                            np.concatenate([np.arange(nf), np.full(tied.size, nf)]))),
                          shape=(kin.n_dof, nf + 1))
        Tt = T.T.tocsr()
        Jz = (Tt @ TK.tocsr() @ T).tocsr()
        b = np.ascontiguousarray(-(Tt @ tres.T))
        if lu is None:
            from rheosim.fe.finite.newton import factorize

            lu = factorize(Jz)
        dz = refined_solve(lu, Jz, b)
        dz = dz if dz.ndim == 2 else dz[:, None]
        du = du + (T @ dz).T
        dd = dz[nf].copy()
    elif lu is not None and free.size:
        TK = K if not xs.size else (K + sp.csr_matrix((coef, (xs, ys)), shape=K.shape) @ K)
        J = TK.tocsr()[free][:, free]
        sol = refined_solve(lu, J, np.ascontiguousarray(-tres[:, free].T), on_factorized)
        du[:, free] = sol.T if sol.ndim == 2 else sol[None, :]
    dR = (K @ du.T).T + rhs
    dv = (du - pred.du) / beta
    df = _batched(kin.G, du[:, kin.dofs])  # (k, n_el, 5)
    ds = (_batched(blocks.dstate_df, df)
          + _batched(blocks.dstate_dpred, pred.ds)
          + np.moveaxis(blocks.dstate_dth, 2, 0))
    danchor = pred.danchor.copy()
    new = contact.active & ~previous.active  # touched in this step: anchored where they are
    slide = contact.active & contact.sliding  # a sliding node's anchor follows it
    moved = new | slide
    if moved.any():
        danchor[:, moved] = du[:, cand.x_dofs[moved]]
    return Sensitivities(du, dv, ds, dR, danchor, dd)


def refined_solve(lu, J: sp.csr_matrix, b: np.ndarray,
                  on_factorized: Callable[[object, sp.spmatrix], None] | None = None) -> np.ndarray:
    """J x = b with the factors ``lu`` of a nearby matrix, by iterative refinement.

    lu factorizes J at Newton's previous iterate, or (chord steps, rheosim.fe.finite.newton)
    at an earlier iterate or step whose J Newton found within CHORD_RATE: each refinement step
    multiplies the error by ‖I − lu⁻¹ J‖ (≤ ~0.1, ~1e-4 and below right after a Newton step).
    Refined until the residual is REFINE_RTOL of b's, within REFINE_STEPS steps; J itself is
    factorized as soon as the rate of the first step shows the rest would not get there (a
    chord rate of 0.1 needs 10 steps for 1e-10: refining on would cost more solves than the
    factorization), and those factors (with J) are passed to ``on_factorized`` (the Newton
    solve of the next step starts from them: they are J's at the converged point)."""
    scale = float(np.abs(b).max(initial=0.0))
    target = REFINE_RTOL * scale
    x = lu.solve(b)
    res_prev = None
    for k in range(REFINE_STEPS):
        res = b - J @ x
        size = float(np.abs(res).max(initial=0.0))
        if size <= target:
            return x
        if res_prev is not None and size > 0.0:
            rate = size / res_prev
            left = REFINE_STEPS - k
            if rate >= 1.0 or size * rate**left > target:
                break
        res_prev = size
        x = x + lu.solve(res)
    else:
        if float(np.abs(b - J @ x).max(initial=0.0)) <= target:
            return x
    from rheosim.fe.finite.newton import factorize

    fresh = factorize(J)
    if on_factorized is not None:
        on_factorized(fresh, J)
    return fresh.solve(b)


def held_anchors(cand: ct.Candidates, contact: ct.ContactState, tang: ct.Tangential,
                 n_floor: int) -> np.ndarray:
    """For every held dof in the order of ``FiniteSystem.held`` (floor, then the contact's:
    the y of every contact node, then the x of every sticking node): the candidate index of a
    sticking node's x, −1 elsewhere."""
    a = contact.active
    parts = [np.full(n_floor, -1), np.full(int(a.sum()), -1)]
    if tang.kind != "slip":
        stick = a & ~contact.sliding
        parts.append(np.flatnonzero(stick))
    return np.concatenate(parts).astype(np.int64)


__all__ = ["MaterialSensitivity", "Sensitivities", "deformation_gradient", "held_anchors",
           "law_sensitivity", "step_sensitivity"]
