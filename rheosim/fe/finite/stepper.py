"""Adaptive L-stable stepping of one phase of the finite-strain body (the scheme of
rheosim.fe.integrate, with a Newton solve per step).

Scheme. BDF2 on the state y = (u, v, s): u_{n+1} = u_pred + β v_{n+1}, M v̇ = −f_int + λ,
s_{n+1} = s_pred + β ṡ(s_{n+1}), with y_pred = (4y_n − y_{n−1})/3 and β = 2h/3 (L-stable,
second order). Every phase (where the plate velocity jumps) restarts with two start steps of
backward Euler, each taken as two sub-steps BE(h/2)² with the error estimate BE(h/2)² − BE(h)
(the first-order error, conservative), so the BDF2 history lies after the jump.

Error control. The local error of a BDF2 step is (2/11)(y_{n+1} − y_p), y_p the quadratic
extrapolation of the last three points (BDF2's error constant −2/9 against the extrapolation's
1). It is measured on u (m) against atol + rtol·max|u| and on the internal variables' departure
from the relaxed state, s − s₀, against atol/H + rtol·max|s − s₀| (s is strain-like, so atol/H
is its displacement tolerance per unit height); the velocity is excluded (its inertial
transients are the fast modes the steps damp, not resolve). Steps lie on the ladder D·2^(−j)
(D the phase or piece duration): a rejected step is retried with h·2^(−k) (2^(−k) ≤ the
controller's factor 0.9 ε^(−1/3), or ε^(−1/2) for a start step), and h doubles when
0.9·max(ε_n, ε_{n−1})^(−1/3) ≥ 2 and the phase time is a multiple of 2h, using the stored
points at t − 2h and t − 4h; halving takes y(t − h/2) from the quadratic through the last three
points. A step whose Newton solve fails is retried with h/2. No error-driven step goes below
the wave-damping floor WAVE_DAMPING/ω_min (rheosim.fe.integrate); one there is accepted
(``counts.floored`` when ε > 1). With a fixed dt every step is accepted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from math import ceil, log2

import numpy as np

from rheosim.errors import ProtocolError
from rheosim.fe.finite.contact import ContactState, settle_anchors
from rheosim.fe.finite.material import PointMaterial
from rheosim.fe.finite.sensitivity import Sensitivities
from rheosim.fe.finite.system import FiniteSystem, StepInput, StepSolution
from rheosim.fe.integrate import LTE_BDF2, SAFETY, StepCounts

#: steps below D·2^(−MAX_HALVINGS) mean the phase cannot be integrated (raised, not looped)
MAX_HALVINGS = 40


@dataclass(frozen=True)
class Point:
    """An accepted (or interpolated) state: time t (s), u and v (n_dof,), s (n_el, S), the
    contact status, the balance residual R (n_dof, N; None when interpolated) and the plate
    displacement d in m (NaN once the plate is gone)."""

    t: float
    u: np.ndarray
    v: np.ndarray
    s: np.ndarray
    contact: ContactState
    R: np.ndarray | None = None
    d: float = 0.0
    sens: Sensitivities | None = None  # d/dθ of the state (direct differentiation)


@dataclass(frozen=True)
class PhaseSpec:
    """One phase (or piece of a phase) to integrate: [t0, t1] in s, the plate displacement
    d(t) in m (None under force control), whether the plate is there, the material, and the
    plate force in N of a force-controlled phase (None otherwise); the stepping controls: fixed
    steps n_fixed (None: adaptive with rtol, atol in m), the first step h0 and the wave floor
    h_floor in s, the body height in m (scale of the state tolerance) and s0, the relaxed
    internal variables (n_el, S)."""

    t0: float
    t1: float
    plate: Callable[[float], float] | None
    attached: bool
    material: PointMaterial
    force: float | None
    n_fixed: int | None
    rtol: float
    atol: float
    h0: float
    h_floor: float
    height: float
    s0: np.ndarray
    sensitivities: bool = False  # carry d/dθ of the state (rheosim.fe.finite.sensitivity)


def interpolate(points: list[Point], t: float) -> Point:
    """The quadratic (or linear, with two points) through the last points at t (dense output;
    the contact status is the last point's)."""
    pts = points[-3:]
    ts = np.array([p.t for p in pts])
    w = np.ones(ts.size)
    for i in range(ts.size):
        for j in range(ts.size):
            if j != i:
                w[i] *= (t - ts[j]) / (ts[i] - ts[j])

    def mix(get):
        return sum(wi * get(p) for wi, p in zip(w, pts, strict=True))

    sens = (Sensitivities.mix(w, [p.sens for p in pts])
            if all(p.sens is not None for p in pts) else None)
    return Point(t, mix(lambda p: p.u), mix(lambda p: p.v), mix(lambda p: p.s), pts[-1].contact,
                 None, float(mix(lambda p: p.d)), sens)


def state_rate(points: list[Point], t: float) -> np.ndarray:
    """ds/dt at t of the same quadratic (or linear) through the last points as
    :func:`interpolate`: at an accepted step's own time, the rate its BDF2 (or backward Euler)
    formula used, (s − s_pred)/β."""
    pts = points[-3:]
    ts = np.array([p.t for p in pts])
    rate = np.zeros_like(pts[-1].s)
    for i in range(ts.size):
        wi = 0.0
        for k in range(ts.size):
            if k == i:
                continue
            term = 1.0 / (ts[i] - ts[k])
            for j in range(ts.size):
                if j not in (i, k):
                    term *= (t - ts[j]) / (ts[i] - ts[j])
            wi += term
        rate += wi * pts[i].s
    return rate


class PhaseStepper:
    """Integrates one :class:`PhaseSpec` from a start point (module docstring), calling
    ``on_accept(points, solution)`` after every accepted step (``points`` the phase's recent
    accepted points, the new one last)."""

    def __init__(self, system: FiniteSystem, spec: PhaseSpec, start: Point, counts: StepCounts,
                 on_accept: Callable[[list[Point], StepSolution], None]) -> None:
        self.system, self.spec, self.counts, self.on_accept = system, spec, counts, on_accept
        self.points = [start]
        self.eps_prev = 0.0

    # ----------------------------------------------------------------- single steps
    def _solve(self, base: Point, u_pred, v_pred, s_pred, beta: float, t: float,  # noqa: PLR0913
               guess: np.ndarray, d_guess: float, sens_pred: Sensitivities | None = None
               ) -> StepSolution | None:
        spec = self.spec
        if not spec.attached:
            d = 0.0
        else:
            d = d_guess if spec.plate is None else spec.plate(t)
        inp = StepInput(u_pred, v_pred, s_pred, beta, d, spec.attached, base.contact, guess,
                        spec.force)
        sol = self.system.solve(inp, spec.material)
        if sol is not None:
            self.counts.factorizations += sol.factorizations
            if spec.sensitivities and sens_pred is not None:
                sol = replace(sol, sens=self.system.sensitivity(inp, sol, spec.material,
                                                                sens_pred, base.contact))
        return sol

    def _point(self, t: float, sol: StepSolution) -> Point:
        contact = settle_anchors(self.system.cand, sol.contact, sol.u)
        return Point(t, sol.u, sol.v, sol.s, contact, sol.R,
                     sol.d if self.spec.attached else float("nan"), sol.sens)

    def _backward_euler(self, p: Point, h: float, sens: bool = True
                        ) -> tuple[Point, StepSolution] | None:
        sol = self._solve(p, p.u, p.v, p.s, h, p.t + h, p.u + h * p.v, p.d,
                          p.sens if sens else None)
        return None if sol is None else (self._point(p.t + h, sol), sol)

    def _start_step(self, h: float) -> tuple[Point, StepSolution, float] | None:
        """BE(h/2)² and its error estimate against BE(h): (point, solution, ε)."""
        p = self.points[-1]
        half = self._backward_euler(p, h / 2)
        if half is None:
            return None
        two = self._backward_euler(half[0], h / 2)
        if two is None:
            return None
        if self.spec.n_fixed is not None:
            return two[0], two[1], 0.0
        one = self._backward_euler(p, h, sens=False)  # the error estimate's only
        eps = 0.0 if one is None else self._eps(two[0].u - one[0].u, two[0].s - one[0].s,
                                                 two[0])
        return two[0], two[1], eps

    def _bdf2_step(self, h: float) -> tuple[Point, StepSolution, float] | None:
        p2, p1, p0 = self.points[-3], self.points[-2], self.points[-1]
        u_pred, v_pred = (4 * p0.u - p1.u) / 3, (4 * p0.v - p1.v) / 3
        s_pred = (4 * p0.s - p1.s) / 3
        sens_pred = (Sensitivities.mix((4 / 3, -1 / 3), [p0.sens, p1.sens])
                     if p0.sens is not None and p1.sens is not None else None)
        t = p0.t + h
        # quadratic extrapolation through the three points (equal spacing h): 3y0 − 3y1 + y2
        u_x = 3 * p0.u - 3 * p1.u + p2.u
        sol = self._solve(p0, u_pred, v_pred, s_pred, 2 * h / 3, t, u_x,
                          3 * p0.d - 3 * p1.d + p2.d, sens_pred)
        if sol is None:
            return None
        new = self._point(t, sol)
        if self.spec.n_fixed is not None:
            return new, sol, 0.0
        s_x = 3 * p0.s - 3 * p1.s + p2.s
        eps = self._eps(LTE_BDF2 * (new.u - u_x), LTE_BDF2 * (new.s - s_x), new)
        return new, sol, eps

    def _eps(self, e_u: np.ndarray, e_s: np.ndarray, y: Point) -> float:
        """ε = max over (u, s − s₀) of max|e| / (tolerance) (module docstring)."""
        spec = self.spec
        eu = float(np.abs(e_u).max()) / (spec.atol + spec.rtol * float(np.abs(y.u).max()))
        if e_s.size == 0:
            return eu
        ds = float(np.abs(y.s - spec.s0).max())
        es = float(np.abs(e_s).max()) / (spec.atol / spec.height + spec.rtol * ds)
        return max(eu, es)

    # ----------------------------------------------------------------- the phase
    def run(self) -> Point:
        spec = self.spec
        D = spec.t1 - spec.t0
        if spec.n_fixed is not None:
            h = D / spec.n_fixed
        else:  # no first step below the wave floor (its error would stay there, > 1)
            h = spec.h0
            while h < spec.h_floor and 2 * h <= D / 4 * (1 + 1e-9):
                h *= 2
        h_min = D * 2.0**-MAX_HALVINGS
        starts_done = 0
        while self.points[-1].t < spec.t1 - 1e-9 * h:
            if h < h_min:
                raise ProtocolError(
                    f"finite strain: the step at t = {self.points[-1].t:.6g} s fell below "
                    f"{h_min:.3g} s (Newton does not converge: elements inverting or contact "
                    "not settling); try a finer mesh or a slower plate")
            start = starts_done < 2
            step = self._start_step(h) if start else self._bdf2_step(h)
            if step is None:  # Newton failed: h/2
                h = self._halve(h, start)
                starts_done = 0 if start else starts_done
                self.counts.rejected += 1
                continue
            new, sol, eps = step
            if eps > 1.0 and spec.n_fixed is None:
                factor = SAFETY * eps ** (-0.5 if start else -1.0 / 3.0)
                k = max(1, ceil(-log2(max(factor, 1e-12))))
                h_new = max(h * 2.0**-k, self._floor_step(h))
                if h_new < h:  # rejected: retry on the ladder
                    while h > h_new * (1 + 1e-9):
                        h = self._halve(h, start)
                    starts_done = 0 if start else starts_done
                    self.counts.rejected += 1
                    continue
                self.counts.floored += 1  # at the wave-damping floor: accepted
            self.counts.accepted += 1
            self._snap(new, spec.t1)
            new = self.points[-1]
            self.on_accept(self.points, sol)
            if start:
                starts_done += 1
            elif spec.n_fixed is None:
                h = self._maybe_double(h, eps)
            self.eps_prev = eps
            if len(self.points) > 5:
                del self.points[0]
        return self.points[-1]

    def _snap(self, new: Point, t1: float) -> None:
        if abs(new.t - t1) <= 1e-9 * (t1 - self.spec.t0):
            new = replace(new, t=t1)
        self.points.append(new)

    def _floor_step(self, h: float) -> float:
        """The smallest ladder step h·2^(−k) not below the wave floor (h itself if none)."""
        floor = self.spec.h_floor
        if floor <= 0:
            return 0.0
        while h / 2 >= floor:
            h /= 2
        return h

    def _halve(self, h: float, start: bool) -> float:
        """h/2, with the BDF2 history re-sampled at the new spacing (y(t − h/2) by the
        quadratic); a start phase restarts from its last point."""
        if start or len(self.points) < 3:
            self.points = self.points[-1:]
            return h / 2
        mid = interpolate(self.points, self.points[-1].t - h / 2)
        self.points = [self.points[-2], mid, self.points[-1]]
        return h / 2

    def _maybe_double(self, h: float, eps: float) -> float:
        spec = self.spec
        factor = SAFETY * max(eps, self.eps_prev, 1e-12) ** (-1.0 / 3.0)
        pts = self.points
        if factor < 2 or len(pts) < 5 or 2 * h > (spec.t1 - spec.t0) / 4 * (1 + 1e-9):
            return h
        t = pts[-1].t - spec.t0
        if abs(t / (2 * h) - round(t / (2 * h))) > 1e-6:
            return h
        ts = np.array([p.t for p in pts[-5:]])
        if np.abs(np.diff(ts) - h).max() > 1e-6 * h:
            return h
        self.points = [pts[-5], pts[-3], pts[-1]]
        return 2 * h
