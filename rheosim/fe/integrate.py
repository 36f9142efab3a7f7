"""Stepping one phase in time: fixed-step or error-controlled BDF2, with dense output.

Scheme. BDF2, y_{n+1} = (4 y_n − y_{n−1})/3 + (2h/3) f(y_{n+1}), is L-stable and second order
with one linear solve per step; the parallel dashpot and the Maxwell layers seen through the
mass (kHz elastic waves at ρ = 1200-1800 kg/m³) create modes far faster than any useful step,
which it damps within a step or two (the trapezoidal rule and generalized-α leave them ringing
near −1). Each phase starts (the prescribed velocity jumps) with two one-step steps of size h
(three when adaptive), each an extrapolated backward Euler y = 2·BE(h/6)⁶ − BE(h/3)³: local
error O(h³), stiff amplification 2/(1 − z/6)⁶ − 1/(1 − z/3)³ ~ 27/z³ → 0, so the BDF2 history
points lie after the jump and no transient is left. Why BDF2 rather than TR-BDF2 or an ESDIRK
pair: the same order and L-stability with one solve per step instead of two or more, and one
matrix (β = 2h/3) per step size, where TR-BDF2's two stages need two (γh/2 and the BDF2 stage).

Step sizes. Steps are b·2^(−j) (b: the duration of the first phase with the same constraints and
viscosities if it divides this phase's duration D, else D; so push and hold share their
factorizations) and change by factors of two: β = 2h/3
(and h/3, h/6 for the start sub-steps) then takes few distinct values whose factorizations
:class:`~rheosim.fe.stepping.SystemLadder` keeps. The history is kept at the step's spacing
("quasi-constant step", as in scipy's BDF): doubling uses y(t_n − 2h), a stored point, and is
allowed only where the phase time is a multiple of 2h, so every phase ends exactly at its end
time; halving takes y(t_n − h/2) from the quadratic through the last three points (O(h³)).

Error control. The local error of a BDF2 step is estimated from the predictor, the quadratic
extrapolation y_p of the last three points: LTE ≈ (2/11)(y_{n+1} − y_p) (BDF2's error +2/9 h³y‴
against the extrapolation's −h³y‴: LTE_BDF2); that of a start step by BE(h/6)⁶ − BE(h/3)³, the
error of the first-order part (conservative: small steps at phase starts). The error is measured on
the displacement u (m) and on every layer force F_i (and S) converted to displacement units by
1/(E_i·diag M_γ) (its elastic displacement image, m); the velocity is excluded, because its
inertial transients are the fast modes the L-stable steps damp, not resolve. A step is accepted
when, in every field, max |LTE| ≤ atol + rtol·max |value| (the field's largest current magnitude).
Step control on the ladder: f = 0.9·max(ε_n, ε_{n−1})^(−1/3) (the elementary controller on the
larger of the last two errors, so one lucky step does not double h); h doubles when f ≥ 2, i.e.
when the doubled step's error, 8ε, is expected below 0.73; a rejected step is retried with
h·2^(−k), 2^(−k) <= f. (A PI controller's smoothing, e.g. Gustafsson's, needs continuous step
ratios: on a ladder of doublings it only delays them.)

Wave-damping floor. The elastic waves (kHz for ρ = 1200-1800 kg/m³) are damped by the steps,
not resolved: a step far above their period (|λh| ≫ 1) damps them by ~1/|λh| (BDF2) or 27/|λh|³
(start step). Error control alone would, at tight tolerances or when a phase starts from rest
(every field ~0, so the tolerance is tiny), shrink the steps into the resolving regime, where the
nearly undamped waves then keep the estimate high: thousands of µs steps. No step goes below
WAVE_DAMPING/ω_min (ω_min the slowest wave, :func:`slowest_wave`); a step there is accepted
(``counts.floored``): its error is the inertial transient, ~1e-4 of the quasi-static response.

Dense output: between accepted points the state is the quadratic through the last three
points, the interpolant of the BDF2 history.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from math import ceil, log2

import numpy as np

from rheosim.errors import ProtocolError
from rheosim.fe.stepping import PhaseSystem, StepKernel, SystemLadder
from rheosim.physics.models import ParallelModel

#: default relative tolerance of the local error, per field (displacement, layer forces)
DEFAULT_RTOL = 1e-5
#: default absolute tolerance of the local error in m (displacement and layer-force images)
DEFAULT_ATOL = 1e-9
SAFETY = 0.9
#: BDF2's local error ≈ LTE_BDF2 · (y_{n+1} − the quadratic extrapolation of the last three
#: points), equal steps: on y = t³ (y‴ constant, both errors exact) BDF2 errs by +(2/9)h³y‴
#: and the extrapolation by −h³y‴ (opposite signs), so their difference is (11/9)h³y‴ and the
#: error 2/11 of it (Milne's device; the 2/7 used before took the signs as equal: errors
#: 11/7 × too large, steps (7/11)^(1/3) = 0.86 × too small). Test: tests/fe/test_adaptive.py.
LTE_BDF2 = 2.0 / 11.0


#: smallest |λh| of the slowest elastic wave a step may take (damping floor, see below)
WAVE_DAMPING = 8.0


@dataclass
class StepCounts:
    """Accepted and rejected steps (start steps included), factorizations, and steps accepted
    at the wave-damping floor with ε > 1 (``floored``)."""

    accepted: int = 0
    rejected: int = 0
    factorizations: int = 0
    floored: int = 0


def slowest_wave(system: PhaseSystem, instantaneous_modulus: float, iterations: int = 25) -> float:
    """Angular frequency of the slowest elastic wave of the free dofs, rad/s (an estimate).

    ω² = E·μ_min with μ_min the smallest eigenvalue of M_γ x = μ M x (E the instantaneous
    modulus Σ E_i + E_s). Power iteration on (s M + M_γ)⁻¹ M, whose largest eigenvalue is
    1/(μ_min + s), with an already factorized step system; Rayleigh quotient at the end
    (a factor-of-two estimate suffices for the damping floor).
    """
    o = system.order
    nf = o.nf
    if nf == 0 or instantaneous_modulus <= 0:
        return 0.0

    def mass(x):
        return o.m[:nf] * x if o.M_ff is None else o.M_ff @ x

    x = np.random.default_rng(0).standard_normal(nf)
    for _ in range(iterations):
        x = system.factor.solve(mass(x) * system.scale)
        x /= np.linalg.norm(x)
    mu = float(x @ (o.Mg_ff @ x)) / float(x @ mass(x))
    return float(np.sqrt(instantaneous_modulus * max(mu, 0.0)))


#: A step that ends within this fraction of itself from the phase end ends at the end.
SNAP = 1e-6


def initial_step(model: ParallelModel, duration: float, base: float, rtol: float) -> float:
    """First step of a phase, base·2^(−j) <= 0.5·√rtol·τ_min and <= D/4 (start steps are first
    order in their error estimate, ε ~ (h/τ)², so this is near the accepted size)."""
    tau = [float(t) for m in (model.loading(), model.unloading()) for t in m.relaxation_times]
    guess = min(0.5 * np.sqrt(rtol) * min(tau) if tau else duration / 64, duration / 4)
    j = max(0, ceil(np.log2(base / guess)))
    return base * 2.0**-j


def lagrange_weights(nodes: np.ndarray, t: float) -> np.ndarray:
    """Weights w with p(t) = Σ w_i y_i for the polynomial through (nodes_i, y_i), shape (k,)."""
    k = nodes.size
    w = np.ones(k)
    for i in range(k):
        for j in range(k):
            if j != i:
                w[i] *= (t - nodes[j]) / (nodes[i] - nodes[j])
    return w


class ErrorNorm:
    """ε = max over fields of max |e| / (atol + rtol·max |y|) (module docstring).

    Parameters
    ----------
    to_displacement : (n_blocks − 1, N) factors converting rows [u, F_1.., (S)] to m (1 for u,
        1/(E_i·diag M_γ) for the force rows, 1/(E_s·diag M_γ) for S).
    rtol : relative tolerance (-); atol : absolute tolerance, m.
    """

    def __init__(self, to_displacement: np.ndarray, rtol: float, atol: float) -> None:
        self.to_displacement, self.rtol, self.atol = to_displacement, rtol, atol
        self.tmp = np.empty_like(to_displacement)

    def __call__(self, err: np.ndarray, y: np.ndarray) -> float:
        """ε for the error rows err and state rows y, both (n_blocks − 1, N)."""
        tmp = self.tmp
        np.multiply(err, self.to_displacement, out=tmp)
        e = np.abs(tmp, out=tmp).max(axis=1)
        np.multiply(y, self.to_displacement, out=tmp)
        scale = self.atol + self.rtol * np.abs(tmp, out=tmp).max(axis=1)
        return float(np.max(e / scale))


class PhaseIntegrator:
    """Steps one phase from y0 at t0 to t0 + duration, keeping the last three points.

    ``on_accept(self, t_prev, t_new, force)`` is called for every accepted point (time s, plate
    force N) once the points it needs for dense output (:meth:`interpolate`) exist.
    """

    def __init__(self, kernel: StepKernel, ladder: SystemLadder, y0: np.ndarray, t0: float,
                 duration: float, counts: StepCounts,
                 on_accept: Callable[[PhaseIntegrator, float, float, float], None]) -> None:
        self.kernel, self.ladder, self.counts, self.on_accept = kernel, ladder, counts, on_accept
        self.t0, self.duration = t0, duration
        nb, N = y0.shape
        self.n_blocks = nb
        self.slots = np.zeros((4, nb, N))  # three points and the one being computed
        self.flat = self.slots.reshape(4, -1)
        self.slot_time = np.zeros(4)
        self.slots[0] = y0
        self.slot_time[0] = t0
        self.points = [0]  # slot indices, oldest first
        self.be_fine, self.be_coarse = np.zeros((nb, N)), np.zeros((nb, N))
        self.hat_flat = kernel.hat.reshape(-1)
        self.h_floor = 0.0  # smallest adaptive step, s (run_adaptive)
        self.coef = np.zeros(4)

    # ------------------------------------------------------------------------ points, output
    @property
    def spare(self) -> int:
        return next(i for i in range(4) if i not in self.points)

    @property
    def current(self) -> np.ndarray:
        """The newest point's state, shape (n_blocks, N)."""
        return self.slots[self.points[-1]]

    def _weights(self, t: float) -> np.ndarray:
        """Weights over the four slots of the polynomial through the points, at t."""
        w = np.zeros(4)
        w[self.points] = lagrange_weights(self.slot_time[self.points], t)
        return w

    def interpolate(self, t: float, rows: int) -> np.ndarray:
        """Dense output: rows 0..rows−1 of the state at t (within the last points), (rows, N)."""
        w = self._weights(t)
        return (w @ self.flat[:, : rows * self.slots.shape[2]]).reshape(rows, -1)

    def _accept(self, t: float) -> int:
        slot = self.spare
        self.slot_time[slot] = t
        self.points.append(slot)
        if len(self.points) > 3:
            self.points.pop(0)
        self.counts.accepted += 1
        return slot

    # ------------------------------------------------------------------------------ the steps
    def _backward_euler(self, y: np.ndarray, h_sub: float, n_sub: int, out: np.ndarray) -> float:
        system = self.ladder.get(h_sub)  # BE: y⁺ = y + h f(y⁺), β = h
        hat = self.kernel.hat
        hat[:] = y
        force = 0.0
        for i in range(n_sub):
            force = self.kernel.step(system, out)
            if i + 1 < n_sub:
                hat[:] = out
        return force

    def start_step(self, h: float) -> tuple[float, np.ndarray]:
        """Extrapolated BE step of size h from the newest point into the spare slot.

        Returns (plate force, error estimate rows BE(h/6)⁶ − BE(h/3)³, (n_blocks−1, N)).
        """
        y, out = self.current, self.slots[self.spare]
        f_fine = self._backward_euler(y, h / 6.0, 6, self.be_fine)
        f_coarse = self._backward_euler(y, h / 3.0, 3, self.be_coarse)
        np.multiply(self.be_fine, 2.0, out=out)
        out -= self.be_coarse
        self.be_fine -= self.be_coarse
        return 2.0 * f_fine - f_coarse, self.be_fine[:-1]

    def bdf2_step(self, h: float) -> float:
        """BDF2 step of size h from the newest point into the spare slot; the plate force.

        ŷ = (4 y_n − y(t_n − h))/3 with y(t_n − h) from the points (a point itself, or their
        quadratic after a step reduction): one product over the slots.
        """
        t_n = self.slot_time[self.points[-1]]
        w = self._weights(t_n - h)
        coef = self.coef
        np.multiply(w, -1.0 / 3.0, out=coef)
        coef[self.points[-1]] += 4.0 / 3.0
        np.dot(coef, self.flat, out=self.hat_flat)
        return self.kernel.step(self.ladder.get(2.0 * h / 3.0), self.slots[self.spare])

    # ------------------------------------------------------------------------------- drivers
    def _start(self, h: float, count: int, norm: ErrorNorm | None) -> float:
        """``count`` start steps of h (fewer if the phase is shorter); returns the last ε.

        With three, y0 (before the jump) leaves the points: neither the predictor nor the dense
        output then spans t0, where the slow solution may jump (the elastic recovery at a
        release happens within the fast transient that the L-stable steps damp).
        """
        accepted, eps = [], 0.0
        tried: dict[float, float] = {}  # step -> ε of this start step's attempts
        while len(accepted) < count and self._fraction(h) <= 1.0 + 1e-12:
            force, err = self.start_step(h)
            if norm is not None:
                eps = norm(err, self.slots[self.spare][:-1])
                if eps > 1.0:
                    h_next = self._retry_start(h, eps, tried)
                    if h_next is not None:
                        h = h_next
                        continue
                tried.clear()
            t_prev = self.slot_time[self.points[-1]]
            t_new = self.t0 + self.duration * min(1.0, self._fraction(h))
            self._accept(t_new)
            accepted.append((t_prev, t_new, force))
        for t_prev, t_new, force in accepted:  # now the points for dense output exist
            self.on_accept(self, t_prev, t_new, force)
        return eps

    def _retry_start(self, h: float, eps: float, tried: dict[float, float]) -> float | None:
        """Next start step after a rejected one (ε > 1), or None to accept this one.

        Smooth error: BE's ε ∝ h², so h shrinks by 2^k. Stiff error: if a smaller step gave a
        larger ε, the estimate is the fast transient (elastic waves after a release) that the
        steps are meant to damp, not resolve, and damping needs |λh| ≫ 1: the step grows
        instead, up to D/4; if no step passes, the one with the smallest ε is taken.
        """
        self.counts.rejected += 1
        tried[h] = eps
        smaller = [e for step, e in tried.items() if step < h]
        larger = [step for step in tried if step > h]
        stiff = bool(smaller) and min(smaller) > eps or bool(larger) and min(
            tried[step] for step in larger) < eps
        if not stiff:
            h_next = h * 0.5 ** max(1, ceil(0.5 * log2(eps / SAFETY**2)))  # BE error ∝ h²
            if h_next < self.h_floor:
                self.counts.floored += 1
                return None
            self._check_step(h_next)
            return h_next if h_next not in tried else None
        h_next = 2.0 * max(tried)
        if h_next <= self.duration / 4 * (1 + 1e-12) and self._fraction(h_next) <= 1.0:
            return h_next
        best = min(tried, key=tried.get)
        if best == h:
            return None
        tried.clear()
        tried[best] = 0.0  # retake it and accept (the transient is damped, not resolved)
        return best

    def _fraction(self, h: float) -> float:
        """Fraction of the phase done after a step of h from the newest point."""
        return (self.slot_time[self.points[-1]] - self.t0 + h) / self.duration

    def _check_step(self, h: float) -> None:
        if h < 1e-12 * self.duration:
            raise ProtocolError(f"adaptive stepping failed: step {h:.3g} s below 1e-12 of the "
                                f"phase ({self.duration:g} s); loosen solver.rtol/atol")

    def run_fixed(self, n: int, due: Callable[[np.ndarray, np.ndarray], np.ndarray],
                  on_output: Callable[[PhaseIntegrator, float, float, int], None],
                  ) -> tuple[np.ndarray, np.ndarray]:
        """n steps of h = duration/n: two start steps (through ``on_accept``), then BDF2 with
        one factorization in a tight loop. ``due(t_prev, t_new)`` (arrays) marks the steps that
        need ``on_output`` (dense output); returns the BDF2 steps' (times, plate forces)."""
        h = self.duration / n
        self._start(h, 2, None)
        self.ladder.keep_only(2.0 * h / 3.0)  # drop the start systems before BDF2's (memory)
        i0 = len(self.points)
        times = self.t0 + self.duration * (np.arange(i0 - 1, n + 1) / n)
        forces = np.empty(n + 1 - i0)
        if i0 > n:
            return times[1:], forces
        system = self.ladder.get(2.0 * h / 3.0)
        # slots cycle: at step k the newest point is cycle[(2+k)%4], the previous one
        # cycle[(1+k)%4], and the new state goes to cycle[(3+k)%4]
        cycle = [*self.points, self.spare]
        coefs = np.zeros((4, 4))
        for r in range(4):
            coefs[r, cycle[(2 + r) % 4]] = 4.0 / 3.0
            coefs[r, cycle[(1 + r) % 4]] = -1.0 / 3.0
        targets = [self.slots[cycle[(3 + r) % 4]] for r in range(4)]
        notify = due(times[:-1], times[1:])
        step, flat, hat = self.kernel.step, self.flat, self.hat_flat
        for k in range(n + 1 - i0):
            r = k % 4
            np.dot(coefs[r], flat, out=hat)
            forces[k] = step(system, targets[r])
            if notify[k]:
                self._set_points(cycle, k, times[k + 1], h)
                on_output(self, times[k], times[k + 1], k)
        self._set_points(cycle, n - i0, times[-1], h)
        self.counts.accepted += n + 1 - i0
        return times[1:], forces

    def _set_points(self, cycle: list[int], k: int, t_newest: float, h: float) -> None:
        """Points after fixed step k: the three newest slots of the cycle, h apart."""
        self.points[:] = [cycle[(k + 1 + j) % 4] for j in range(3)]
        for j, slot in enumerate(self.points):
            self.slot_time[slot] = t_newest - (2 - j) * h

    def run_adaptive(self, h0: float, norm: ErrorNorm, h_floor: float = 0.0) -> None:
        """Error-controlled steps D·2^(−j) to the phase end (module docstring).

        h0 : first step, on the ladder. h_floor : no step below it (s; the wave-damping floor
            WAVE_DAMPING/ω_min: smaller steps would start to resolve the elastic waves, which
            are undamped physically, instead of damping them; steps there are accepted and
            counted in ``counts.floored``).
        """
        D = self.duration
        self.h_floor = h_floor
        while h0 < h_floor and 2 * h0 <= D / 4 * (1 + 1e-12):
            h0 *= 2.0
        eps_prev = self._start(h0, 3, norm)
        pts = self.points
        h = self.slot_time[pts[-1]] - self.slot_time[pts[-2]]
        nb = self.n_blocks
        rows = nb - 1
        predicted = np.empty((rows, self.slots.shape[2]))
        err = np.empty_like(predicted)
        flat_rows = self.flat[:, : predicted.size]
        while self.slot_time[pts[-1]] < self.t0 + D:
            t_n = self.slot_time[pts[-1]]
            done = (t_n - self.t0) / D
            while done + h / D > 1.0 + SNAP * h / D:
                # never past the phase end: after start steps that grew (a stiff transient)
                # the time done can be an odd multiple of the step; halving stays on the ladder
                h *= 0.5
            force = self.bdf2_step(h)
            new = self.slots[self.spare]
            np.dot(self._weights(t_n + h), flat_rows, out=predicted.reshape(-1))
            np.subtract(new[:rows], predicted, out=err)
            err *= LTE_BDF2
            eps = max(norm(err, new[:rows]), 1e-10)
            factor = SAFETY * max(eps, eps_prev) ** (-1.0 / 3.0)
            if eps > 1.0 and h * 0.5 >= self.h_floor:
                self.counts.rejected += 1
                h *= 0.5 ** max(1, ceil(-log2(min(factor, 0.5))))
                while h < self.h_floor:
                    h *= 2.0
                self._check_step(h)
                continue
            self.counts.floored += eps > 1.0
            eps_prev = eps
            frac = done + h / D
            # a step ending within SNAP·h of the end ends there (the times are sums of
            # ladder steps, exact only up to rounding: no 1e-12 s step is left over)
            self._accept(self.t0 + D if frac >= 1.0 - SNAP * h / D else self.t0 + D * frac)
            self.on_accept(self, t_n, self.slot_time[pts[-1]], force)
            if factor >= 2.0 and self._may_double(h, frac):
                h *= 2.0

    def _may_double(self, h: float, frac: float) -> bool:
        """2h fits the ladder: three points h apart, the phase time done and the duration D
        multiples of 2h (the phase then ends exactly), 2h ≤ D/4."""
        t = self.slot_time[self.points]
        if len(t) < 3 or 2.0 * h > self.duration / 4 * (1 + 1e-12):
            return False
        whole = self.duration / (2.0 * h)
        if abs(whole - round(whole)) > 1e-9 * whole:
            return False
        if not np.allclose(np.diff(t), h, rtol=1e-9, atol=0.0):
            return False
        m = frac * self.duration / (2.0 * h)
        return abs(m - round(m)) < 1e-9
