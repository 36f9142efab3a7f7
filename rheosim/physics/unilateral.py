"""A parallel model under a rigid plate with unilateral contact: lift-off, free recovery,
re-contact and force control, integrated exactly (1D, no mesh).

The body's top displacement e(t) (m, positive down) and the stresses s_i of its Maxwell
branches (Eq. 15) obey, with the parallel dashpot c_d and equilibrium spring E_s,

    σ = E_s e + c_d ė + Σ_i s_i,          ṡ_i = E_i ė − s_i / τ_i,   τ_i = c_i / E_i,

and the plate (displacement p(t), positive down) meets the body in one of three ways:

* **contact** (plate displacement-controlled, in touch): e = p, σ ≥ 0. The plate lifts off
  where σ would turn tensile (σ = 0 located exactly).
* **free** (the plate above the body, p < e, or taken away): σ = 0, and the body recovers by
  itself. It meets a displacement-controlled plate again where e = p (located exactly).
* **force** (a creep step, plate force prescribed): σ = q(t) = F(t)/g, the plate following the
  body (p = e).

In the free and force modes the state x = (s_1..s_n, e) solves a linear system
ẋ = A x + b₀ + b₁ τ (A the same in both; b from q and q̇). Without a dashpot the constraint
E_s e + Σ s_i = q is differentiated, (E_s + ΣE_i) ė = q̇ + Σ s_i/τ_i, and a jump of the load
(the plate taken away, a force step) moves e at once by Δe = Δq/(E_s + ΣE_i) (the springs'
instantaneous response). A is diagonalised once per model (a network of springs and dashpots
has real, non-positive eigenvalues), so every sample is a closed form:
z_j(τ) = e^{λ_j τ} z_j(0) + τ φ₁(λ_j τ) β₀_j + τ² φ₂(λ_j τ) β₁_j (z = V⁻¹x), φ₁(x) = (eˣ−1)/x,
φ₂(x) = (eˣ−1−x)/x². In contact each branch is the exact Maxwell update of
:mod:`rheosim.physics.response`. Events are bracketed on the samples and a fixed grid of each
segment and refined by Brent's method to ~1e-13 of the segment.

Why this is the FE model's plate force (``rheosim.fit``): quasi-statically, with one Poisson
ratio for every branch, the FE field is one elastic shape times a scalar (Eq. 30's v̂ times
e(t)), and the plate force is g·σ(e) — with lift-off and re-contact too, since the whole contact
set changes at once. Inertia and the mesh are what the FE re-simulation checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.errors import ModelError, ProtocolError
from rheosim.physics.models import ParallelModel

#: Kinds of a :class:`PlateSegment`.
MOVE, FORCE, FREE = "move", "force", "free"
#: Uniform points per segment (besides the samples) on which events are bracketed.
EVENT_GRID = 48
#: Events within one segment before the integration gives up (chattering contact).
MAX_EVENTS = 64
#: Successive events at one instant after which the contact is taken as grazing (kept).
GRAZING_EVENTS = 3


@dataclass(frozen=True)
class PlateSegment:
    """One piece of a plate history, ``duration`` s long.

    kind MOVE: the plate displacement-controlled, moving at ``rate`` m/s (positive down) from
    ``start`` (absolute displacement, m; None: from where the plate is); kind FORCE: plate
    stress q = F/g prescribed, ``load`` (Pa·m) at the start and ``load_rate`` per s; kind FREE:
    the plate taken away (the body recovers by itself, for good).
    """

    duration: float
    kind: str
    rate: float = 0.0
    start: float | None = None
    load: float = 0.0
    load_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in (MOVE, FORCE, FREE):
            raise ProtocolError(f"plate segment kind must be move, force or free, got "
                                f"{self.kind!r}")
        if not (np.isfinite(self.duration) and self.duration > 0.0):
            raise ProtocolError(f"plate segment duration must be > 0 s, got {self.duration!r}")


@dataclass(frozen=True, eq=False)
class UnilateralResponse:
    """Samples of :func:`unilateral_response` at ``time`` (s): ``stress`` σ (Pa·m; the plate
    force is g·σ, 0 while free), ``body`` e (m), ``plate`` p (m, NaN once the plate is taken
    away), ``contact`` (bool), and the event times ``lift_offs`` / ``re_contacts`` (s)."""

    time: np.ndarray
    stress: np.ndarray
    body: np.ndarray
    plate: np.ndarray
    contact: np.ndarray
    lift_offs: tuple[float, ...]
    re_contacts: tuple[float, ...]


class _Modes:
    """The free/force dynamics in the scaled state x = (y_1..y_n, e), y_i = s_i/E_i the branch
    springs' strains (m, so that the eigenvectors are well scaled):

        ė = aᵀy + a_e e + k_q q + k_q̇ q̇,      ẏ = 1 ė − y/τ.

    Without a dashpot or without an equilibrium spring a_e = 0: the y-system B = 1aᵀ − diag(1/τ)
    is diagonalised (its eigenvalue 0 without any spring is simple, eigenvector τ) and e is its
    exact integral. With both, e feeds back and the (n+1)-system is diagonalised. Either way a
    network of springs and dashpots has real, non-positive eigenvalues."""

    def __init__(self, model: ParallelModel):
        E = np.asarray(model.E, dtype=float)
        tau = np.asarray(model.c, dtype=float) / E
        n = E.size
        self.E, self.tau, self.c = E, tau, np.asarray(model.c, dtype=float)
        self.spring, self.dashpot = float(model.spring), float(model.dashpot)
        self.stiffness = self.spring + float(E.sum())   # instantaneous modulus without c_d
        if self.dashpot > 0.0:
            a, a_e = -E / self.dashpot, -self.spring / self.dashpot
            self.k_q, self.k_qd = 1.0 / self.dashpot, 0.0
        else:
            a, a_e = E / (tau * self.stiffness), 0.0
            self.k_q, self.k_qd = 0.0, 1.0 / self.stiffness
        self.a = a
        self.coupled = a_e != 0.0
        m = n + 1 if self.coupled else n
        A = np.zeros((m, m))
        A[:n, :n] = np.outer(np.ones(n), a) - np.diag(1.0 / tau)
        if self.coupled:
            A[:n, n] = a_e
            A[n, :n], A[n, n] = a, a_e
        lam, V = np.linalg.eig(A)
        if np.max(np.abs(lam.imag)) > 1e-9 * max(np.max(np.abs(lam.real)), 1e-300):
            raise ModelError("the free-recovery dynamics has complex eigenvalues (not a "
                             "spring-dashpot network?)")
        lam, V = lam.real, V.real
        cond = np.linalg.cond(V)
        if not np.isfinite(cond) or cond > 1e8:
            raise _Degenerate                           # equal relaxation times
        self.lam, self.V, self.Vinv = lam, V, np.linalg.inv(V)
        self.ones = self.Vinv @ np.ones(m)              # the load direction, modal

    def evolve(self, x0: np.ndarray, tau: np.ndarray, q0: float, qdot: float) -> np.ndarray:
        """x(τ) (len(τ), n+1) from x0 under the load q(τ) = q0 + qdot τ (exact)."""
        c0, c1 = self.k_q * q0 + self.k_qd * qdot, self.k_q * qdot
        lt = np.multiply.outer(tau, self.lam)
        t = tau[:, None]
        kmax = 1 + int(c0 != 0.0 or c1 != 0.0) + int(c1 != 0.0 and not self.coupled)
        phi = _phis(lt, kmax)
        grow = np.exp(lt)
        if self.coupled:
            z = grow * (self.Vinv @ x0)
            if kmax > 1:
                z += (t * phi[0] * c0 + t * t * phi[1] * c1) * self.ones
            return z @ self.V.T
        z0 = self.Vinv @ x0[:-1]
        z = grow * z0
        integral = t * phi[0] * z0
        if kmax > 1:
            z += (t * phi[0] * c0 + t * t * phi[1] * c1) * self.ones
            integral += t * t * phi[1] * c0 * self.ones
            if c1 != 0.0:
                integral += t ** 3 * phi[2] * c1 * self.ones
        e = x0[-1] + (integral @ self.V.T) @ self.a + c0 * tau + 0.5 * c1 * tau * tau
        return np.column_stack([z @ self.V.T, e])

    def state(self, s: np.ndarray, e: float) -> np.ndarray:
        return np.append(s / self.E, e)

    def stresses(self, x: np.ndarray) -> np.ndarray:
        return x[..., :-1] * self.E

    def jump_to(self, x: np.ndarray, q: float) -> np.ndarray:
        """Without a dashpot: the springs' instantaneous response that makes σ = q (every
        spring strain and e move by the same Δe)."""
        if self.dashpot > 0.0:
            return x
        n = self.E.size
        sigma = self.spring * x[n] + float(self.E @ x[:n])
        return x + (q - sigma) / self.stiffness


class _Degenerate(ArithmeticError):
    """The free-recovery modes are numerically degenerate (equal relaxation times, or moduli
    so far apart that the eigenvectors are ill-conditioned). An ArithmeticError: a fit's
    residual treats such a model as one the 1D run cannot take."""


_SERIES_TERMS = 10
_INV_FACTORIAL = 1.0 / np.cumprod(np.r_[1.0, np.arange(1.0, _SERIES_TERMS + 4)])


def _phis(x: np.ndarray, kmax: int) -> list[np.ndarray]:
    """[φ₁, .., φ_kmax](x), φ_k(x) = (eˣ − Σ_{j<k} x^j/j!)/x^k. φ₁ = expm1(x)/x is accurate for
    every x ≠ 0 (φ₁(0) = 1); φ₂, φ₃ by the recursion φ_k = (φ_{k−1} − 1/(k−1)!)/x for
    |x| >= 0.1 (relative error < 1e-13) and by the Taylor series Σ_j x^j/(j+k)! in Horner form
    below (10 terms: < 1e-16)."""
    zero = x == 0.0
    safe = np.where(zero, 1.0, x)
    p1 = np.where(zero, 1.0, np.expm1(safe) / safe)
    out = [p1]
    if kmax == 1:
        return out
    small = np.abs(x) < 0.1
    for k in range(2, kmax + 1):
        rec = np.where(small, 0.0, (out[-1] - _INV_FACTORIAL[k - 1]) / np.where(small, 1.0, x))
        if small.any():
            xs = x[small]
            acc = np.full(xs.shape, _INV_FACTORIAL[_SERIES_TERMS - 1 + k])
            for j in range(_SERIES_TERMS - 2, -1, -1):
                acc *= xs
                acc += _INV_FACTORIAL[j + k]
            rec[small] = acc
        out.append(rec)
    return out


def _modes(model: ParallelModel) -> _Modes:
    try:
        return _Modes(model)
    except _Degenerate:
        pass
    # Two equal relaxation times make A defective; 1e-7 apart changes the response by ~1e-7.
    c = np.asarray(model.c, dtype=float) * (1.0 + 1e-7 * np.arange(len(model.c)))
    try:
        return _Modes(ParallelModel(E=model.E, c=tuple(c), dashpot=model.dashpot,
                                    spring=model.spring))
    except _Degenerate:
        # still ill-conditioned: moduli ~1e12 apart (a fit's trial point at the edge of its
        # search, E = 1e15 Pa beside 1.6 kPa), not a network this integration can resolve
        raise ModelError(f"the 1D dynamics of E = {model.E} Pa, c = {model.c} Pa·s is "
                         "numerically degenerate (moduli or relaxation times too far apart "
                         "for its modal form)") from None


def _root(fun, a: float, b: float, fa: float) -> float:
    """The first root of ``fun`` (vectorised over τ) in [a, b], fun(a) = fa > 0 >= fun(b):
    the bracket is narrowed four times on 33 points (to (b − a)/32⁴ ≈ 1e-6 of it), then the
    root is interpolated linearly (error ~ width² f''/f', ~1e-12 of the segment): four array
    calls instead of a scalar root finder's dozen."""
    if fa <= 0.0:
        return a
    fb = float(fun(np.array([b]))[0])
    for _ in range(4):
        grid = np.linspace(a, b, 33)
        vals = fun(grid)
        j = int(np.argmax(vals <= 0.0))
        if vals[j] > 0.0:                       # no sign change left (rounding): take b
            return b
        a, b, fa, fb = float(grid[j - 1]), float(grid[j]), float(vals[j - 1]), float(vals[j])
        if j == 0:
            return a
    return a + (b - a) * fa / (fa - fb) if fa != fb else a


@dataclass
class _State:
    s: np.ndarray        # branch stresses, Pa·m
    e: float             # body top displacement, m
    p: float             # plate displacement, m (nan once taken away)
    contact: bool


class _Integrator:
    """Walks the segments, writing samples into the output arrays."""

    def __init__(self, model: ParallelModel, time: np.ndarray):
        self.m = _modes(model)
        self.t = time
        k = time.size
        self.stress, self.body = np.zeros(k), np.zeros(k)
        self.plate, self.contact = np.zeros(k), np.ones(k, dtype=bool)
        self.lift_offs: list[float] = []
        self.re_contacts: list[float] = []
        self.scale = 0.0                   # stress scale for the lift-off tolerance

    # -- samples of each mode on (t0, t0 + T] ------------------------------------------------
    def _slice(self, t0: float, t1: float) -> slice:
        a = int(np.searchsorted(self.t, t0, side="right"))
        b = int(np.searchsorted(self.t, t1, side="right"))
        return slice(a, b)

    def _contact_stress(self, st: _State, v: float, tau: np.ndarray):
        m = self.m
        decay = np.exp(-np.divide.outer(tau, m.tau))
        s = m.c * v + (st.s - m.c * v) * decay
        sigma = m.spring * (st.p + v * tau) + m.dashpot * v + s.sum(axis=1)
        return sigma, s

    def contact_run(self, st: _State, t0: float, t1: float, v: float,
                    hold: bool = False) -> float:
        """In contact from t0 to at most t1 (s); returns the time spent (< t1 − t0: lift-off).
        ``hold``: stay in contact to t1 (a grazing contact, see :meth:`move`)."""
        T = t1 - t0
        sl = self._slice(t0, t1)
        taus = np.union1d(self.t[sl] - t0, np.linspace(0.0, T, EVENT_GRID + 1)[1:])
        taus = taus[(taus > 0.0) & (taus <= T)]
        sigma, _ = self._contact_stress(st, v, taus)
        self.scale = max(self.scale, float(np.max(np.abs(sigma), initial=0.0)))
        tol = 1e-12 * self.scale
        bad = np.flatnonzero(sigma < -tol)
        end = T
        if bad.size and not hold:
            j = int(bad[0])
            a = float(taus[j - 1]) if j > 0 else 0.0
            fa = float(sigma[j - 1]) if j > 0 else float(self._contact_stress(
                st, v, np.array([0.0]))[0][0])

            def f(x):
                return self._contact_stress(st, v, x)[0]

            end = _root(f, a, float(taus[j]), fa)
        tt = self.t[sl] - t0
        sel = tt <= end if end < T else np.ones(tt.size, dtype=bool)
        idx = np.arange(sl.start, sl.stop)[sel]
        if idx.size:
            sig, _ = self._contact_stress(st, v, tt[sel])
            self.stress[idx] = np.maximum(sig, 0.0)
            self.body[idx] = st.p + v * tt[sel]
            self.plate[idx] = self.body[idx]
            self.contact[idx] = True
        _, s_end = self._contact_stress(st, v, np.array([end]))
        st.s, st.p = s_end[0], st.p + v * end
        st.e = st.p
        if end < T:
            st.contact = False
            self.lift_offs.append(t0 + end)
        return end

    def free_run(self, st: _State, t0: float, t1: float, v: float | None) -> float:
        """Free from t0 to at most t1 (s; plate moving at v, or gone if None); returns the
        time spent (< t1 − t0: re-contact)."""
        m = self.m
        T = t1 - t0
        x0 = m.jump_to(m.state(st.s, st.e), 0.0)
        end = T
        if v is not None:
            taus = np.union1d(self.t[self._slice(t0, t1)] - t0,
                              np.linspace(0.0, T, EVENT_GRID + 1)[1:])
            taus = taus[(taus > 0.0) & (taus <= T)]
            gap = m.evolve(x0, taus, 0.0, 0.0)[:, -1] - (st.p + v * taus)
            tol = 1e-13 * max(abs(st.e), abs(st.p), 1e-300)
            bad = np.flatnonzero(gap < -tol)
            if bad.size:
                j = int(bad[0])
                a = float(taus[j - 1]) if j > 0 else 0.0
                fa = float(gap[j - 1]) if j > 0 else float(x0[-1] - st.p)

                def f(x):
                    return m.evolve(x0, x, 0.0, 0.0)[:, -1] - (st.p + v * x)

                end = _root(f, a, float(taus[j]), max(fa, 0.0) if j > 0 else fa)
        sl = self._slice(t0, t1)
        tt = self.t[sl] - t0
        sel = tt <= end if end < T else np.ones(tt.size, dtype=bool)
        idx = np.arange(sl.start, sl.stop)[sel]
        if idx.size:
            x = m.evolve(x0, tt[sel], 0.0, 0.0)
            self.stress[idx] = 0.0
            self.body[idx] = x[:, -1]
            self.plate[idx] = np.nan if v is None else st.p + v * tt[sel]
            self.contact[idx] = False
        x = m.evolve(x0, np.array([end]), 0.0, 0.0)[0]
        st.s, st.e = m.stresses(x), float(x[-1])
        if v is not None:
            st.p = st.p + v * end
        if end < T:
            st.contact = True
            st.e = st.p
            self.re_contacts.append(t0 + end)
        return end

    def force_run(self, st: _State, t0: float, t1: float, q0: float, qdot: float) -> None:
        m = self.m
        T = t1 - t0
        x0 = m.jump_to(m.state(st.s, st.e), q0)
        sl = self._slice(t0, t1)
        tt = self.t[sl] - t0
        idx = np.arange(sl.start, sl.stop)
        if idx.size:
            x = m.evolve(x0, tt, q0, qdot)
            self.stress[idx] = q0 + qdot * tt
            self.body[idx] = x[:, -1]
            self.plate[idx] = x[:, -1]
            self.contact[idx] = True
        x = m.evolve(x0, np.array([T]), q0, qdot)[0]
        st.s, st.e = m.stresses(x), float(x[-1])
        st.p, st.contact = st.e, True
        self.scale = max(self.scale, abs(q0), abs(q0 + qdot * T))

    def move(self, st: _State, t0: float, seg: PlateSegment) -> None:
        if seg.start is not None and np.isfinite(seg.start):
            if st.contact:
                st.s = st.s + self.m.E * (seg.start - st.p)     # the springs follow a jump
                st.e = seg.start
            st.p = float(seg.start)
        elif not np.isfinite(st.p):
            raise ProtocolError("a displacement-controlled segment after the plate was taken "
                                "away needs an absolute start")
        # the clock runs in absolute time and a run that reaches the end sets it to t1 exactly:
        # sums of spans left ~1e-16 s short of t1 and looped on ever smaller remainders
        now, events, t1, idle = t0, 0, t0 + seg.duration, 0
        eps = 1e-12 * max(1.0, abs(t1))
        while now < t1 - eps:
            rest = t1 - now
            if idle >= GRAZING_EVENTS:
                # lift-off and re-contact at one instant, again and again: the body follows
                # the plate with σ ≈ 0 (grazing); it stays in contact, σ clipped at 0, to the
                # segment's end instead of chattering there
                st.contact = True
                spent = self.contact_run(st, now, t1, seg.rate, hold=True)
            elif st.contact:
                spent = self.contact_run(st, now, t1, seg.rate)
            else:
                spent = self.free_run(st, now, t1, seg.rate)
            idle = idle + 1 if spent <= 1e-9 * seg.duration else 0
            if spent < rest:
                now += spent
                events += 1
                if events > MAX_EVENTS:
                    raise ModelError(f"the contact switches more than {MAX_EVENTS} times "
                                     f"within one plate segment near t = {now:.6g} s "
                                     "(chattering contact)")
            else:
                now = t1


def unilateral_response(model: ParallelModel, segments, time) -> UnilateralResponse:
    """Sample the body under a plate history with unilateral contact (module docstring).

    Parameters
    ----------
    model : a linear ParallelModel (dual-moduli models: pass ``model.loading()``).
    segments : sequence of :class:`PlateSegment`, in time order from t = 0, where the body is
        at rest and the plate just touches it (e = p = 0).
    time : (N,) sample times, s, increasing, within [0, Σ durations].

    Returns
    -------
    UnilateralResponse at ``time``; a sample at a segment or event boundary takes the value of
    the interval ending there (left limit, as :func:`rheosim.physics.response.stress_response`).
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or (t.size > 1 and np.any(np.diff(t) < 0.0)):
        raise ProtocolError("sample times must be a 1-D increasing array (s)")
    if model.is_dual_moduli:
        raise ModelError("unilateral_response takes a linear model (use model.loading())")
    run = _Integrator(model, t)
    st = _State(np.zeros(len(model.E)), 0.0, 0.0, True)
    t0 = 0.0
    for seg in segments:
        if seg.kind == MOVE:
            run.move(st, t0, seg)
        elif seg.kind == FORCE:
            run.force_run(st, t0, t0 + seg.duration, seg.load, seg.load_rate)
        else:
            run.free_run(st, t0, t0 + seg.duration, None)
            st.p, st.contact = np.nan, False
        t0 += seg.duration
    at_zero = t <= 0.0
    run.stress[at_zero], run.body[at_zero], run.plate[at_zero] = 0.0, 0.0, 0.0
    return UnilateralResponse(t, run.stress, run.body, run.plate, run.contact,
                              tuple(run.lift_offs), tuple(run.re_contacts))
