"""One implicit step of the finite-strain body: the balance residual, its tangent, the solve.

Semi-discrete balance (dofs interleaved, all nodes): M v̇ = −f_int(u, s) + λ, u̇ = v, with λ
the reactions of the held dofs (floor, plate). A step of either scheme of the stepper (BDF2:
β = 2h/3 and y_pred = (4y_n − y_{n−1})/3; backward Euler: β = h, y_pred = y_n) makes u_{n+1}
the unknown, with

    v_{n+1} = (u_{n+1} − u_pred)/β,
    R(u) = M (v_{n+1} − v_pred)/β + f_int(u, s(u)) = λ,
    s(u) = s_pred + β ṡ(s(u))   (solved by the material at the points),
    dR/du = M/β² + K,   K = Σ V Gᵀ A G (A the material's consistent tangent; the dashpot
    parts of the law enter A through β).

λ vanishes on the free dofs (R_f = 0, or R_x + μσR_y = 0 on sliding Coulomb nodes,
rheosim.fe.finite.contact) and is read off R on the held ones: the plate force is −Σ R_y over
the nodes in contact (N, positive compressing; V and M already carry the thickness or 2πR̄).
The contact active set is iterated around the Newton solve until it no longer changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

import rheosim.fe.finite.contact as ct
from rheosim.fe.finite.kinematics import (
    IDENTITY,
    Kinematics,
    deformation_gradient,
    free_block,
    internal_force,
    on_pattern,
    tangent,
    tangent_data,
)
from rheosim.fe.finite.material import PointMaterial
from rheosim.fe.finite.newton import Evaluation, Factors, NewtonOptions, newton

#: the Newton force floor as a fraction of the unit-strain element force (elastic_tangent):
#: with residual_rtol 1e-10 the residual is then converged to the force of a 1e-13 strain
UNIT_FLOOR = 1e-3
#: free-dof sets whose K[free][:, free] maps are kept (LRU): a contact set and its neighbours
FREE_SETS = 8
#: active-set passes per step before the step counts as failed (retried with h/2)
MAX_SET_PASSES = 40


@dataclass(frozen=True)
class StepInput:
    """What one implicit step needs: predictors u_pred, v_pred (n_dof,), s_pred (n_el, S),
    β in s, the plate displacement d in m at the new time (its guess under force control),
    whether the plate is there, the contact status to start from, the Newton guess (n_dof,),
    and the plate force in N of a force-controlled step (None: d prescribed)."""

    u_pred: np.ndarray
    v_pred: np.ndarray
    s_pred: np.ndarray
    beta: float
    d: float
    attached: bool
    contact: ct.ContactState
    guess: np.ndarray
    force: float | None = None


@dataclass(frozen=True)
class StepSolution:
    """A converged step: u, v (n_dof,), s (n_el, S), R (n_dof,) the balance residual (the
    reactions on the held dofs, N), the contact status, Newton iterations over all
    active-set passes, the residual norms of the last pass, LU factorizations, and the plate
    displacement d in m (solved under force control)."""

    u: np.ndarray
    v: np.ndarray
    s: np.ndarray
    R: np.ndarray
    contact: ct.ContactState
    iterations: int
    residuals: list
    factorizations: int
    d: float
    lu: object = None          # the last pass's factorization of J_ff (sensitivities)
    free: np.ndarray | None = None
    held_dofs: np.ndarray | None = None
    friction: tuple | None = None
    sens: object = None        # rheosim.fe.finite.sensitivity.Sensitivities, when asked
    tied: np.ndarray | None = None  # force control: the y dofs tied to the plate (u_y = H − d − Y)
    held_keep: np.ndarray | None = None  # force control: which of held()'s dofs are held_dofs


class FiniteSystem:
    """The discretised body's step problem (module docstring).

    Parameters
    ----------
    kin : the body's kinematics; M : mass matrix, kg (CSR); floor : dofs held at 0 in every
    phase; cand : plate contact candidates; tang : tangential law; unilateral : True for
    unilateral contact of every candidate (else the plate nodes stay attached until the
    release); force_floor : the smallest force scale of the Newton test, N.
    """

    def __init__(self, kin: Kinematics, M: sp.csr_matrix, floor: np.ndarray,
                 cand: ct.Candidates, tang: ct.Tangential, unilateral: bool,
                 force_floor: float, newton_options: NewtonOptions | None = None) -> None:
        self.kin, self.M, self.floor, self.cand, self.tang = kin, M, floor, cand, tang
        self.unilateral, self.force_floor = unilateral, force_floor
        self.newton_options = newton_options if newton_options is not None else NewtonOptions()
        self.mass_data = on_pattern(kin, M)  # M on K's pattern: K + M/β² adds data arrays
        self._blocks: dict = {}
        self._factors: dict = {}  # newton.Factors of the last solve per free set (FREE_SETS)

    def _block(self, free: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """free_block of a free set, kept for the FREE_SETS most recent sets."""
        key = free.tobytes()
        if key in self._blocks:
            self._blocks[key] = self._blocks.pop(key)  # most recent last
        else:
            if len(self._blocks) >= FREE_SETS:
                del self._blocks[next(iter(self._blocks))]
            self._blocks[key] = free_block(self.kin, free)
        return self._blocks[key]

    def held(self, contact: ct.ContactState, d: float, attached: bool
             ) -> tuple[np.ndarray, np.ndarray]:
        """(dofs, values) of every held dof: the floor at 0 and the contact's."""
        if not attached:
            return self.floor, np.zeros(self.floor.size)
        dofs, vals = ct.prescribed_dofs(self.cand, contact, self.tang, d)
        return np.concatenate([self.floor, dofs]), np.concatenate([np.zeros(self.floor.size),
                                                                   vals])

    def balance(self, u: np.ndarray, inp: StepInput, material: PointMaterial
                ) -> tuple[np.ndarray, np.ndarray, object, float]:
        """(R, v, response, force scale in N) at u (module docstring); the scale is the
        largest of the element nodal forces and the inertial forces, the terms whose
        round-off R carries."""
        v = (u - inp.u_pred) / inp.beta
        resp = material.respond(deformation_gradient(self.kin, u), inp.s_pred, inp.beta)
        inertia = self.M @ ((v - inp.v_pred) / inp.beta)
        f_int, scale = internal_force(self.kin, resp.P)
        scale = max(scale, float(np.abs(inertia).max()), self.force_floor)
        return inertia + f_int, v, resp, scale

    def solve(self, inp: StepInput, material: PointMaterial) -> StepSolution | None:
        """The converged step, or None (Newton or the active set failed: retry with h/2)."""
        contact, guess, d = inp.contact, inp.guess.copy(), inp.d
        iterations = factorizations = 0
        for _ in range(MAX_SET_PASSES):
            held = None
            if inp.force is not None:
                if not contact.active.any():
                    return None  # no node to carry the force: a smaller step may touch one
                result, held = self._newton_force(inp, material, contact, guess, d)
            else:
                result, held = self._newton(inp, material, contact, guess)
            iterations += result.iterations
            factorizations += result.factorizations
            if not result.converged:
                return None
            u, R, v, s = result.last.data[:4]
            if inp.force is not None:
                d = float(result.x[-1])
            contact, changed = ct.update(self.cand, contact, self.tang, u, R, d,
                                         inp.attached, self.unilateral)
            if not changed:
                return StepSolution(u, v, s, R, contact, iterations, result.residuals,
                                    factorizations, d, result.lu,
                                    *(held if held is not None else (None, None, None)))
            guess = u
        return None

    def _newton(self, inp: StepInput, material: PointMaterial, contact: ct.ContactState,
                guess: np.ndarray):
        dofs, vals = self.held(contact, inp.d, inp.attached)
        n = self.kin.n_dof
        free_mask = np.ones(n, dtype=bool)
        free_mask[dofs] = False
        free = np.flatnonzero(free_mask)
        base = guess.copy()
        base[dofs] = vals
        xs, ys, coef = (ct.friction_rows(self.cand, contact, self.tang) if inp.attached
                        else (np.zeros(0, np.int64),) * 2 + (np.zeros(0),))
        C = sp.csr_matrix((coef, (xs, ys)), shape=(n, n)) if xs.size else None
        Mb = self.M / inp.beta**2

        def evaluate(x: np.ndarray) -> Evaluation:
            u = base.copy()
            u[free] = x
            R, v, resp, scale = self.balance(u, inp, material)
            r = R.copy()
            if C is not None:
                r[xs] += coef * R[ys]

            def jacobian():
                if C is None:  # the fast path: data on the cached free block (CSC)
                    data = tangent_data(self.kin, resp.A) + self.mass_data / inp.beta**2
                    indptr, indices, take = self._block(free)
                    return sp.csc_matrix((data[take], indices, indptr),
                                         shape=(free.size, free.size))
                K = (tangent(self.kin, resp.A) + Mb).tocsr()
                K = (K + C @ K).tocsr()
                return K[free][:, free]

            return Evaluation(r[free], scale, jacobian, (u, R, v, resp.state))

        # the last factors of this free set start the solve (chord steps while they contract)
        key = free.tobytes()
        result = newton(evaluate, base[free], self.newton_options, self._factors.pop(key, None))
        if result.factors is not None:
            if len(self._factors) >= FREE_SETS:
                del self._factors[next(iter(self._factors))]
            self._factors[key] = result.factors
        return result, (free, dofs, (xs, ys, coef))


    def _newton_force(self, inp: StepInput, material: PointMaterial, contact: ct.ContactState,
                      guess: np.ndarray, d0: float):
        """Newton under force control: unknowns z = (free u, d); the contact nodes' y are tied
        to the plate, u_y = H − d − Y, i.e. u = base + T z with T's d column −1 on them; the
        equations are Tᵀ R̃ = (0, F) (R̃ with the friction rows), the last one the plate's
        balance −Σ R_y = F; tangent Tᵀ K̃ T."""
        n = self.kin.n_dof
        dofs, vals = self.held(contact, 0.0, True)
        cand, a = self.cand, contact.active
        tied = cand.y_dofs[a]
        keep = ~np.isin(dofs, tied)
        dofs, vals = dofs[keep], vals[keep]
        free_mask = np.ones(n, dtype=bool)
        free_mask[dofs] = False
        free_mask[tied] = False
        free = np.flatnonzero(free_mask)
        nf = free.size
        base = guess.copy()
        base[free] = 0.0  # T z carries them
        base[dofs] = vals
        base[tied] = cand.top - cand.Y[a]
        T = sp.csr_matrix((np.concatenate([np.ones(nf), -np.ones(tied.size)]),
                           (np.concatenate([free, tied]),
                            np.concatenate([np.arange(nf), np.full(tied.size, nf)]))),
                          shape=(n, nf + 1))
        Tt = T.T.tocsr()
        xs, ys, coef = ct.friction_rows(cand, contact, self.tang)
        C = sp.csr_matrix((coef, (xs, ys)), shape=(n, n)) if xs.size else None
        Mb = self.M / inp.beta**2
        target = float(inp.force)

        def evaluate(z: np.ndarray) -> Evaluation:
            u = base + T @ z
            R, v, resp, scale = self.balance(u, inp, material)
            r = R.copy()
            if C is not None:
                r[xs] += coef * R[ys]
            rz = Tt @ r
            rz[-1] -= target

            def jacobian():
                K = (tangent(self.kin, resp.A) + Mb).tocsr()
                if C is not None:
                    K = (K + C @ K).tocsr()
                return Tt @ K @ T

            return Evaluation(rz, max(scale, abs(target)), jacobian, (u, R, v, resp.state))

        z0 = np.append(guess[free], d0)
        # (free, held dofs, friction rows) as _newton's, then the sensitivities' extras: the
        # tied dofs and which of held()'s dofs stay held (field order of StepSolution)
        return newton(evaluate, z0, self.newton_options), (free, dofs, (xs, ys, coef), None,
                                                           tied, keep)


    def sensitivity(self, inp: StepInput, sol: StepSolution, material, pred, previous):
        """The direct-differentiation sensitivities of a converged displacement-controlled step
        (rheosim.fe.finite.sensitivity) from its predictors' ``pred``; ``previous`` the contact
        status the step started from."""
        import rheosim.fe.finite.sensitivity as sv
        from rheosim.errors import ModelError

        law = getattr(material, "law", None)
        if law is None:
            raise ModelError("sensitivities need a FiniteLaw material (rheosim.fe.finite.law)")
        if sol.free is None:
            raise ModelError("sensitivities of this step are not available: its solution "
                             "carries no free set")
        section = material.section
        f = deformation_gradient(self.kin, sol.u)
        fzz = None
        if section == "plane-stress":
            from rheosim.physics.finite_strain import plane_stress_response

            fzz = plane_stress_response(law, f[:, :4], inp.s_pred, inp.beta)[1]
        # a material with a law is a LawMaterial: its last b_e starts the local solve
        blocks = sv.law_sensitivity(law, section, f, inp.s_pred, inp.beta, fzz,
                                    material.last_be(inp.s_pred, inp.beta))
        n_floor = self.floor.size
        anchors = (sv.held_anchors(self.cand, sol.contact, self.tang, n_floor) if inp.attached
                   else np.full(n_floor, -1, dtype=np.int64))
        if sol.tied is not None:  # force control: the tied y dofs are unknowns through d
            anchors = anchors[sol.held_keep]
        key = sol.free.tobytes()

        def keep(lu, J) -> None:  # J_ff's factors at the converged point start the next solve
            old = self._factors.pop(key, None)
            if old is None and len(self._factors) >= FREE_SETS:
                del self._factors[next(iter(self._factors))]
            stiffness = float(np.abs(J.diagonal()).max(initial=0.0))
            self._factors[key] = Factors(lu, max(stiffness, old.stiffness if old else 0.0))

        if sol.tied is not None:  # the Newton matrix is Tᵀ K̃ T, not J_ff: its own factors
            keep = None
        return sv.step_sensitivity(self.kin, self.M, (sol.held_dofs, anchors), sol.lu,
                                   sol.free, sol.friction, blocks, inp.beta, pred, self.cand,
                                   sol.contact, previous, keep, sol.tied)


def elastic_tangent(kin: Kinematics, material: PointMaterial) -> tuple[sp.csr_matrix, float]:
    """K at the undeformed, relaxed body with the state frozen (β = 0): the instantaneous
    elastic stiffness, N/m (for the slowest elastic wave), and the largest element nodal force
    of a unit strain, max_e V_e·max|G_e|·max|A_e| in N: the round-off of f_int is ~1e-16 of it
    whatever the stress, so the Newton test's force scale is never below UNIT_FLOOR of it."""
    n = kin.n_elements
    resp = material.respond(np.tile(IDENTITY, (n, 1)), material.initial_state(n), 0.0)
    unit = float(np.max(kin.volume * np.abs(kin.G).max(axis=(1, 2))
                        * np.abs(resp.A).max(axis=(1, 2))))
    return tangent(kin, resp.A), unit
