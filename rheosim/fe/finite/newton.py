"""Newton's method with the consistent tangent and a backtracking line search.

Each step of the finite-strain engine solves r(x) = 0 for the free displacements x (m). One
iteration: J Δx = −r (sparse LU, scipy.sparse.linalg.splu: the tangent of a viscoelastic law
with friction rows is not symmetric in general), then x ← x + α Δx with α = 1, 1/2, 1/4, ...
until ‖r(x + αΔx)‖ ≤ (1 − 10⁻⁴ α)‖r(x)‖ (Armijo on the residual norm, Dennis & Schnabel 1996
§6.3) — robust at 50-75 % strain, where a full step may invert elements (the material then
raises ModelError, which counts as a failed trial). With the exact tangent and α = 1 near the
solution the residual falls quadratically: ‖r_{k+1}‖ ~ C‖r_k‖².

Converged at an iterate x when both
    ‖r(x)‖_∞ ≤ residual_rtol · (force scale)          (reactions and internal forces, N)
    ‖Δx‖_∞ ≤ increment_rtol · ‖x‖_∞ + increment_atol   (m), Δx = −J(x)⁻¹ r(x)
so neither a tiny residual at a still-moving solution nor a small correction alone passes; Δx
is the correction that would follow, i.e. the error of x itself (quadratically small near the
root), so x is kept with the state and reactions evaluated there (one material evaluation
fewer than testing the step taken into x). After the first iteration Δx is first estimated
with the previous factors, J(x) − J(x_prev) = O(‖Δx_prev‖) (a relative error of the estimate,
not of x): when that passes, no new tangent is factorized. Without ``reuse`` every Newton step
itself uses the tangent at its own iterate, so the iteration stays quadratic.

Chord steps (``NewtonOptions.reuse``, the error-controlled steps): the factors are kept —
across iterations, and across solves with the same free dofs (the caller passes them back:
the next time step, the next active-set pass) — and x ← x + Δx with the kept factors'
correction Δx is taken while they contract: ‖Δx‖ ≤ CHORD_RATE·(the step before), or the first
step of a solve started from kept factors, and the residual decreases (Armijo at α = 1);
otherwise J is built and factorized at x and the step is a Newton step. The convergence test
is the same, so the solution is the same within the Newton tolerances; only the path there
differs (linear convergence at rate ≤ CHORD_RATE instead of quadratic). On
configs/tpa_large.yaml 40 × 20 (rtol 5e-4): 1315 → 252 factorizations for 12 % more
material evaluations, which defer their tangent (rheosim.fe.finite.material.PointResponse)
and so cost the stress alone unless J is built (Brown & Hindmarsh's modified Newton in
DAE codes: Brenan, Campbell & Petzold 1996 §5.2; Hindmarsh et al. 2005 §2.1).
The force scale is the largest of the caller's (the terms R is summed from) and
max|diag J|·‖x‖_∞, the force of the whole displacement at the current stiffness: R's round-off
grows with it (the inertia M/β² and dashpot c/β terms at small steps), and a residual at
residual_rtol of it is a displacement error of ~residual_rtol·‖x‖.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from rheosim.errors import ModelError

#: the Newton increment's share of a step's relative error tolerance (for_step_tolerance)
INCREMENT_SHARE = 0.1
#: the Newton residual's share of it (force scale): the reactions carry it into the force —
#: 10× tighter than the increment; 1e-3 cost 13 % more material evaluations on configs/
#: tpa_large.yaml 40 × 20 for a force within 3e-4 N (the time error: 2.4e-3 N)
RESIDUAL_SHARE = 1e-2
#: a chord step (kept factors) is taken while its correction is at most this fraction of the
#: step before: the kept J is then close enough that the iteration contracts at least 10×
CHORD_RATE = 0.1


@dataclass(frozen=True)
class NewtonOptions:
    """residual_rtol (-) against the force scale; increment_rtol (-) and increment_atol (m);
    max_iterations; max_backtracks (line-search halvings); reuse: take chord steps with kept
    factors while they contract (error-controlled steps), else every step is a Newton step."""

    residual_rtol: float = 1e-10
    increment_rtol: float = 1e-7
    increment_atol: float = 1e-13
    max_iterations: int = 20
    max_backtracks: int = 8
    reuse: bool = False  # chord steps with kept factors (module docstring); False: full Newton

    @classmethod
    def for_step_tolerance(cls, rtol: float) -> NewtonOptions:
        """The Newton test of error-controlled steps of relative tolerance ``rtol``: the
        iteration error a fraction of the error each step may make, as ODE codes set it
        (CVODE's nonlinear test is 0.1 of its local-error norm, Hindmarsh et al. 2005 §2.1):
        increment ≤ INCREMENT_SHARE·rtol·‖x‖, residual ≤ RESIDUAL_SHARE·rtol of the force
        scale (the reactions, i.e. the plate force, carry the residual's error directly, so
        it is held 10× tighter than the increment), never tighter than the defaults (fixed
        steps and rtol ≤ 1e-6 keep them); with chord steps (``reuse``), which the same tests
        stop. Measured: on a two-bite TPA at 30 % strain
        (tests/fe/finite/test_newton.py, rtol 1e-3) the plate force moves by 0.006·rtol of
        its peak (RMS; 0.0008·rtol with a 1e-3 residual share) against the defaults — the
        time steps' own error is ~0.5·rtol —, with 16 × fewer LU factorizations;
        configs/tpa_large.yaml 40 × 20 at rtol 5e-4: 2,380 → 2,074 material evaluations
        against the 1e-3 share, the force within 3e-4 N RMS of it (its time error 2.4e-3 N)."""
        return cls(residual_rtol=max(cls.residual_rtol, RESIDUAL_SHARE * rtol),
                   increment_rtol=max(cls.increment_rtol, INCREMENT_SHARE * rtol), reuse=True)


class Evaluation:
    """What ``evaluate(x)`` returns: the residual r (N) of the free dofs, its force scale (N),
    and the tangent J = dr/dx (N/m) built on demand (``jacobian()``); ``data`` anything the
    caller needs from the converged point."""

    def __init__(self, r: np.ndarray, scale: float, jacobian: Callable[[], sp.spmatrix],
                 data: object = None) -> None:
        self.r, self.scale, self._jacobian, self.data = r, scale, jacobian, data

    def jacobian(self) -> sp.spmatrix:
        return self._jacobian()


@dataclass
class NewtonResult:
    """x (m), converged, iterations, the residual norms ‖r_k‖_∞ of every iterate (N), the last
    evaluation, and the number of LU factorizations."""

    x: np.ndarray
    converged: bool
    iterations: int
    residuals: list = field(default_factory=list)
    last: Evaluation | None = None
    factorizations: int = 0
    lu: object = None  # the last factorization of J (direct-differentiation sensitivities)
    chord_steps: int = 0  # steps taken with kept factors
    factors: Factors | None = None  # the last factors, to start the next solve with (reuse)


def factorize(J: sp.spmatrix, exact: bool = True):
    """Factors of J with a ``solve(b)``: the sparse LU of J (SuperLU: minimum degree on the
    structure of J + Jᵀ, the FE graph, half COLAMD's fill here); or, not ``exact``, the banded
    Cholesky of J's symmetric part where J is nearly symmetric and that part positive definite
    (rheosim.fe.linsys.symmetric_part_factor: an approximate inverse, a relative error of the
    order of J's asymmetry, for chord-step Newton and refined solves; the LU otherwise)."""
    if not exact:
        from rheosim.fe.linsys import symmetric_part_factor

        factors = symmetric_part_factor(J)
        if factors is not None:
            return factors
    return splu(sp.csc_matrix(J), permc_spec="MMD_AT_PLUS_A")


@dataclass(frozen=True)
class Factors:
    """An LU of J kept for chord steps (``lu``, scipy SuperLU) and max|diag J| in N/m there (the
    force scale's stiffness term)."""

    lu: object
    stiffness: float


def _try(evaluate: Callable[[np.ndarray], Evaluation], x: np.ndarray) -> Evaluation | None:
    try:
        ev = evaluate(x)
    except ModelError:  # an inverted element or a failed local update: a rejected trial
        return None
    return ev if np.all(np.isfinite(ev.r)) else None


def _chord(evaluate: Callable[[np.ndarray], Evaluation], x: np.ndarray, dx: np.ndarray,
           norm: float, step_prev: float | None, first: bool) -> Evaluation | None:
    """The chord step x + dx (dx from kept factors) if the factors contract — dx at most
    CHORD_RATE of the step before, or the first step of a solve started from kept factors — and
    the full step decreases the residual (Armijo, α = 1); else None (a Newton step instead)."""
    size = float(np.abs(dx).max())
    contracts = step_prev is not None and size <= CHORD_RATE * step_prev
    if not (contracts or first and step_prev is None):
        return None
    trial = _try(evaluate, x + dx)
    if trial is None or float(np.abs(trial.r).max()) > (1 - 1e-4) * norm:
        return None
    return trial


def _line_search(evaluate: Callable[[np.ndarray], Evaluation], x: np.ndarray, dx: np.ndarray,
                 norm: float, options: NewtonOptions, stiffness: float
                 ) -> tuple[float, Evaluation | None]:
    """(α, evaluation at x + α dx) for the first α = 1, ½, ¼, ... with Armijo's decrease
    (module docstring) or a residual already converged; (α, None) if none."""
    alpha = 1.0
    for _ in range(options.max_backtracks + 1):
        trial = _try(evaluate, x + alpha * dx)
        if trial is not None and float(np.abs(trial.r).max()) <= (1 - 1e-4 * alpha) * norm:
            return alpha, trial
        if trial is not None and float(np.abs(trial.r).max()) <= (
                options.residual_rtol * _scale(trial, stiffness, x + alpha * dx)):
            return alpha, trial  # already converged: round-off may not decrease further
        alpha *= 0.5
    return alpha, None


def _scale(ev: Evaluation, stiffness: float, x: np.ndarray) -> float:
    return max(ev.scale, stiffness * float(np.abs(x).max(initial=0.0)))


def newton(evaluate: Callable[[np.ndarray], Evaluation], x0: np.ndarray,
           options: NewtonOptions = NewtonOptions(), factors: Factors | None = None
           ) -> NewtonResult:
    """Solve r(x) = 0 from x0 (module docstring). A failure (no convergence within the
    iterations, or a line search that finds no decrease) is reported, not raised: the stepper
    retries the step with h/2. ``factors``: the factors of a previous solve with the same
    unknowns, the first chord step's (``options.reuse``)."""
    x = np.array(x0, dtype=float)
    ev = _try(evaluate, x)
    out = NewtonResult(x, False, 0)
    if ev is None:
        return out
    out.residuals.append(float(np.abs(ev.r).max(initial=0.0)))
    if x.size == 0:
        out.converged, out.last = True, ev
        return out
    kept = factors if options.reuse else None
    stiffness, lu = (kept.stiffness, kept.lu) if kept is not None else (0.0, None)
    step_prev = None  # ‖Δx‖ of the step that led to x (None: none yet, or refused)

    def converged(norm: float, dx: np.ndarray) -> bool:
        return (norm <= options.residual_rtol * _scale(ev, stiffness, x)
                and float(np.abs(dx).max()) <= options.increment_rtol * float(np.abs(x).max())
                + options.increment_atol)

    for k in range(options.max_iterations + 1):
        norm = out.residuals[-1]
        dx = None
        if lu is not None:
            # the correction with the last factors (J changed by O(‖Δx‖) since): when it
            # already passes, neither J(x) nor its factors are needed
            dx = -lu.solve(ev.r)
            if norm <= options.residual_rtol * _scale(ev, stiffness, x) and converged(norm, dx):
                out.x, out.converged, out.iterations, out.last = x, True, k, ev
                out.lu, out.factors = lu, Factors(lu, stiffness)
                return out
            trial = (_chord(evaluate, x, dx, norm, step_prev, k == 0)
                     if options.reuse and k < options.max_iterations else None)
            if trial is not None:  # a chord step: no new tangent
                step_prev = float(np.abs(dx).max())
                x, ev = x + dx, trial
                out.residuals.append(float(np.abs(ev.r).max()))
                out.chord_steps += 1
                continue
        J = sp.csc_matrix(ev.jacobian())
        stiffness = max(stiffness, float(np.abs(J.diagonal()).max()))
        # with chord steps the factors are approximate anyway: J's symmetric part will do
        lu = factorize(J, exact=not options.reuse)
        out.factorizations += 1
        out.lu = lu
        dx = -lu.solve(ev.r)
        # converged at x: its residual is small and so is the correction that would follow
        # (the error of x itself, ~C‖Δx_prev‖² near the root): x, its state and R stand
        if converged(norm, dx):
            out.x, out.converged, out.iterations, out.last = x, True, k, ev
            out.factors = Factors(lu, stiffness)
            return out
        if k == options.max_iterations:
            break
        alpha, trial = _line_search(evaluate, x, dx, norm, options, stiffness)
        if trial is None:
            out.x, out.iterations, out.last = x, k, ev
            return out
        step_prev = alpha * float(np.abs(dx).max()) if alpha == 1.0 else None
        x = x + alpha * dx
        ev = trial
        out.residuals.append(float(np.abs(ev.r).max()))
    out.x, out.iterations, out.last = x, options.max_iterations, ev
    return out
