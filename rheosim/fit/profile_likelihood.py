"""Profile-likelihood 95 % intervals for the constants the data determine weakly.

The delta-method (Wald) interval exp(log θ̂ ± q·SE(log θ̂)) (``rheosim.fit.stats.log_interval``)
takes the misfit S = Σr² to be quadratic in log θ over the whole interval. For a weakly
determined constant it is not: a layer much faster than the test (τ = c/E → 0, a dashpot) or
much slower (τ → ∞, a spring) leaves S nearly flat on one side, and the Wald interval,
symmetric in log θ, can exclude the truth while looking tight. The profile-likelihood interval
assumes no shape: with s² = S(θ̂)/(N − p) and q the 95 % Student-t quantile of N − p degrees,

    θ_j's interval = {v : S_j(v) ≤ S(θ̂) + q² s²},   S_j(v) = min over θ with θ_j = v of S(θ),

every other coordinate re-optimised at each v (Venzon & Moolgavkar 1988; Bates & Watts 1988,
§6.1). Where S is exactly quadratic in log θ it is the Wald interval; the SEs stay the
delta-method ones (a profile gives an interval, not an SE).

How each end is found (:func:`profile_constant`): from the Wald end, step outward in log θ_j
geometrically (× 1.25 to 4, guided by the secant of √ΔS, which is linear in log θ_j for a
quadratic misfit) until ΔS ≥ q² s² brackets the end, then interpolate √ΔS = q in the bracket
on a power law (at most ``REFINE`` more points). Each point is an LM refit of the other
coordinates (the fit's own ``levenberg_marquardt``), warm-started on the path (the tangent at
the optimum, then linear through the nearest points), its Jacobian carried along the path and
Broyden-updated (an iteration costs one residual; the exact Jacobian at the end must confirm
the minimum), with an active set on the fit's box. The held constant's layer keeps its rank
among the relaxation times (E1 is the slowest layer's modulus; a path on which that layer
turned fast would measure another layer's). An end is open (0 or ∞, with a note saying which
constant and why, in the user's terms) when

* the profile reaches the fit's search box (a relaxation time at a bound of its search, a
  modulus at the edge of its box) and the box, not the data, holds the misfit up: the refit
  with those bounds widened by a factor 100 gives back more than ``BOX_SHARE`` of q² s², and
  leaves ΔS < q² s² (a layer as fast as the sampling allows, i.e. a dashpot, or as slow as
  the search allows, i.e. a spring, fits as well);
* the fit's optimum itself sits on such a bound (the data prefer beyond it): a layer's c is
  open above with τ at the top of the search, its E with τ at the bottom; the bounds the
  optimum sits on are part of the fit for the other constants' profiles; or
* log θ_j has moved ``CAP`` (a factor 10⁴) from the value with ΔS < q² s².

Cost: only constants whose delta-method SE of log θ exceeds ``PROFILE_LOG_SE`` (0.05) are
profiled. Evidence: on an exponential decay whose profile is exact on a grid, the Wald ends of
log τ are off by 3 % of the half-width at SE 0.04, 6 % at 0.07, 10 % at 0.12 (the module's
tests); over the fit audit's 167 profiled constants (SE 0.05-0.1: median 5 %, SE 0.1-0.2: median
18 % off), the large differences near the threshold were fits whose optimum leans on the τ
box, where the Wald intervals are too wide (profiling every constant of three such fits: 0.4-1
of the Wald half-widths below SE 0.05). Each side costs 2-5 refits.

A profile point with a lower misfit than the fit's end point (by more than ``BETTER`` noise
units²) shows that the fit was not at its minimum; the profile stops and returns that point,
and the caller restarts its fit there (at most ``RESTARTS`` times, then a note says so).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rheosim.fit.force_model import LMSettings, gauss_newton_within, levenberg_marquardt

#: Constants whose delta-method SE of log θ exceeds this are profiled (the others keep the
#: Wald interval, which the profile reproduces there).
PROFILE_LOG_SE = 0.05
#: The profile of log θ stops this factor either side of the value (the interval is then open).
CAP = 1e4
#: The first profile point: the Wald end, but at most this far from the value in log θ.
FIRST_STEP = 2.0
#: Geometric growth of the outward steps (the secant's prediction clipped to this range).
GROW = (1.25, 4.0)
#: Where a refit ends on the fit's box, it is redone with those bounds widened by WIDEN in
#: log (a factor 100: a relaxation time 100 × below the sample spacing or above the search);
#: the box holds the misfit up when that gives back more than BOX_SHARE of q² s².
WIDEN, BOX_SHARE = float(np.log(100.0)), 0.1
#: The bracket is refined until one of its ends has √ΔS within END_TOL·q of q (at most REFINE
#: steps); the end is then interpolated between them.
END_TOL, REFINE = 0.1, 4
#: LM iterations per profile point; it stops once its Gauss-Newton step predicts less than
#: STOP_SE² s² more (the profile's misfit to 1 % of a noise unit²). The exact Jacobian at its
#: end must confirm that the rest is below CONFIRM s², which is then subtracted.
POINT_ITER, STOP_SE, CONFIRM = 10, 0.1, 0.1
#: A held constant's layer leaving its rank among the relaxation times costs this many noise
#: units per unit of log τ (a penalty residual: the profile keeps the layer's identity).
RANK_WEIGHT = 1e3
#: ... and keeps them this far apart in log τ (1 %, or half their distance at the optimum):
#: two equal relaxation times make the 1D model's free-recovery modes degenerate, and 1 %
#: apart the layers are merged to the data
RANK_GAP = 0.01
#: A profile point this many noise units² below the fit's misfit: the fit was not at its minimum.
BETTER = 0.1
#: Restarts of a fit from such a point (each followed by the profile again).
RESTARTS = 2


@dataclass(frozen=True)
class Coordinate:
    """A reported constant in the fit's coordinates x: log θ = ``weights`` · x. While θ is held,
    the coordinate ``eliminated`` (weights[eliminated] ≠ 0) is solved from the others, so that
    the relaxation times stay free coordinates within their search bounds. ``branch``: the
    row of ``Misfit.log_tau`` of its layer (its rank among the relaxation times is kept
    while it is held), None for c_d and E_s; ``kind`` "E" or "c" for a layer's modulus or
    viscosity (a layer whose τ sits at the top of the search at the optimum has c open above,
    one at the bottom E open above: the data prefer a spring, a dashpot)."""

    name: str
    weights: np.ndarray
    eliminated: int
    branch: int | None = None
    kind: str = ""


@dataclass(frozen=True, eq=False)
class Misfit:
    """The fit's least-squares problem in its coordinates x within the box [``lo``, ``hi``].

    ``residual(x)`` (N,) residuals; ``jacobian(x)`` their Jacobian (N, p) in x when there is
    an analytic one (called right after ``residual`` at the same x, so it may reuse its
    work), otherwise forward differences of step ``fd_step`` in the free coordinates.
    ``limit(k, side)`` → (where, meaning): the phrases of the notes for coordinate k at its
    lower (side −1) or upper (+1) bound, e.g. ("with τ2 = c2/E2 at the bottom of the
    relaxation-time search (0.002 s, …)", "the data do not exclude a layer as fast as that,
    i.e. a dashpot (…)"). ``log_tau``: (branches, p), the branches' log τ = log_tau @ x
    (for the rank of a held constant's layer; None: no layers)."""

    residual: Callable[[np.ndarray], np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    limit: Callable[[int, int], tuple[str, str]]
    jacobian: Callable[[np.ndarray], np.ndarray] | None = None
    fd_step: float = 1e-6
    log_tau: np.ndarray | None = None


@dataclass(frozen=True)
class End:
    """One end of a profile interval: ``value`` (0 or inf when open), the misfit's rise there
    in noise units² (``rise``; below q² when open), ``why`` (open: (where, meaning) of the
    limit reached, or None)."""

    value: float
    rise: float
    why: tuple[str, str] | None = None


@dataclass(frozen=True, eq=False)
class Profile:
    """The profile interval of one constant (``low``, ``high``: :class:`End`), or ``better``: a
    point x with a misfit below the fit's (then the ends are None); ``points`` (refits) and
    ``evaluations`` (residuals) it cost."""

    name: str
    low: End | None
    high: End | None
    better: np.ndarray | None = None
    points: int = 0
    evaluations: int = 0


@dataclass(frozen=True, eq=False)
class Intervals:
    """The 95 % intervals after profiling: ``low``/``high`` per constant, ``profiled`` names,
    ``notes`` (one per open side, in the user's terms), ``points`` (profile refits) and
    ``evaluations`` (residuals), ``better`` (see :class:`Profile`; then the intervals are the
    ones given)."""

    low: np.ndarray
    high: np.ndarray
    profiled: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    points: int = 0
    evaluations: int = 0
    better: np.ndarray | None = field(default=None)


@dataclass(frozen=True, eq=False)
class _Point:
    delta: float          # |log θ_j − log θ̂_j|
    rise: float           # (S − S(θ̂))/s² in the fit's box
    effective: float      # the rise the search goes by: the box widened where it holds S up
    held: bool            # the box holds S up (by > BOX_SHARE q² s²)
    y: np.ndarray         # the free coordinates (of the widened refit where ``held``)
    limits: tuple         # (coordinate, side) at their bounds


class _Path:
    """The refits of one constant: x(y, v) with log θ_j = v, and the LM on y."""

    def __init__(self, misfit: Misfit, x_hat, J_hat, coord: Coordinate, cost: float, dof: int,
                 q: float):
        self.m, self.coord, self.cost, self.dof = misfit, coord, cost, max(int(dof), 1)
        self.s2, self.thr = max(cost / self.dof, 1e-300), q * q
        self.x_hat = np.asarray(x_hat, dtype=float)
        a = coord.eliminated
        self.free = np.array([k for k in range(self.x_hat.size) if k != a], dtype=int)
        w = np.asarray(coord.weights, dtype=float)
        self.ta, self.tf = float(w[a]), w[self.free]
        self.v0 = float(w @ self.x_hat)
        self.points = self.evaluations = 0
        # per side: the bounds (as index tuples) the box was found not to hold the misfit up
        # on, and the farthest |Δ log θ_j| where that was seen
        self.free_of: dict = {}
        lo, hi = misfit.lo[self.free], misfit.hi[self.free]
        span = 1e-9 * np.maximum(np.abs(hi - lo), 1.0)
        y_hat = self.x_hat[self.free]
        self.binding = (y_hat <= lo + span, y_hat >= hi - span)     # on the box at the optimum
        # the held constant's layer keeps its rank among the relaxation times (E1 is the
        # slowest layer's modulus: a path on which that layer turns fast measures another
        # constant): rows (log τ_j − log τ_k) · sign at the optimum, penalised when < 0
        self.rank = None
        if misfit.log_tau is not None and coord.branch is not None:
            L = np.asarray(misfit.log_tau, dtype=float)
            others = [j for j in range(L.shape[0]) if j != coord.branch]
            if others:
                T = L[others] - L[coord.branch]
                gap = T @ self.x_hat
                sign = np.where(gap >= 0.0, 1.0, -1.0)
                self.rank = (T, sign, RANK_WEIGHT * np.sqrt(self.s2),
                             np.minimum(RANK_GAP, 0.5 * np.abs(gap)))
        # the profile path's tangent at the optimum: dy/dv = −J_y⁺ J_v (J_v = ∂r/∂v at fixed y)
        J_hat = np.asarray(J_hat, dtype=float)
        if self.rank is not None:
            J_hat = np.vstack([J_hat, np.zeros((self.rank[0].shape[0], J_hat.shape[1]))])
        Jy, Jv = self._split(J_hat)
        # (column-scaled, directions the data do not see dropped: the tangent would be
        # huge along them, e.g. a spring-like layer's E·τ = c at fixed E)
        norm = np.linalg.norm(Jy, axis=0)
        norm[norm == 0.0] = 1.0
        self.tangent = -np.linalg.lstsq(Jy / norm, Jv, rcond=1e-6)[0] / norm
        # the Jacobian in y of the path's latest point (the next refit's first estimate)
        self.jac_hat = self.jac_path = Jy

    def residual(self, x: np.ndarray) -> np.ndarray:
        """The misfit's residuals and the rank penalty (zero while the held constant's layer
        keeps its place in the order of the relaxation times)."""
        r = self.m.residual(x)
        if self.rank is None:
            return r
        T, sign, weight, margin = self.rank
        gap = sign * (T @ x) - margin         # ≥ 0 while the order holds
        return np.concatenate([r, weight * np.minimum(gap, 0.0)])

    def jacobian_x(self, x: np.ndarray) -> np.ndarray:
        J = self.m.jacobian(x)
        if self.rank is None:
            return J
        T, sign, weight, margin = self.rank
        gap = sign * (T @ x) - margin
        return np.vstack([J, weight * np.where(gap[:, None] < 0.0, sign[:, None] * T, 0.0)])

    def _split(self, J):
        a = self.coord.eliminated
        Ja = J[:, a] / self.ta
        return J[:, self.free] - np.outer(Ja, self.tf), Ja

    def x(self, y, v):
        z = np.empty(self.x_hat.size)
        z[self.free] = y
        z[self.coord.eliminated] = (v - self.tf @ y) / self.ta
        return z

    def solve(self, v: float, y0: np.ndarray, delta: float) -> _Point:
        """The profile point at log θ_j = v: the refit in the fit's box and, where it ends
        on the box, again with those bounds widened by WIDEN (the box holds S up when that
        lowers it by more than BOX_SHARE q² s²)."""
        m, a = self.m, self.coord.eliminated
        lo, hi = m.lo[self.free], m.hi[self.free]
        self.points += 1
        # a point clearly outside (its misfit less the Gauss-Newton gain left ≥ 2 q² s²)
        # need not be refitted to the end: it only brackets the end
        y, cost, _ = self._refit(v, y0, lo, hi, outside=self.cost + 2.0 * self.thr * self.s2)
        rise = (cost - self.cost) / self.s2
        span = np.maximum(np.abs(hi - lo), 1.0)
        low, high = y <= lo + 1e-9 * span, y >= hi - 1e-9 * span
        limits = [(int(self.free[k]), -1) for k in np.flatnonzero(low)]
        limits += [(int(self.free[k]), 1) for k in np.flatnonzero(high)]
        za = self.x(y, v)[a]
        if za < m.lo[a] or za > m.hi[a]:       # the held constant took the other past its box
            return _Point(delta, rise, rise, True, y, ((a, -1 if za < m.lo[a] else 1),))
        if not limits or rise < self.thr:
            # inside the interval either way (a held box shows further out, as ΔS ≥ q² s²)
            return _Point(delta, rise, rise, False, y, tuple(limits))
        # bounds on which the fit's optimum itself sits are part of the fit (the data prefer
        # beyond them: a spring-like layer at the top): only the others are widened
        low, high = low & ~self.binding[0], high & ~self.binding[1]
        key = (tuple(np.flatnonzero(low)), tuple(np.flatnonzero(high)))
        if not (low.any() or high.any()) or delta < self.free_of.get(key, -1.0):
            # (closer in than a point with these bounds that the box did not hold up)
            return _Point(delta, rise, rise, False, y, tuple(limits))
        wlo, whi = np.where(low, lo - WIDEN, lo), np.where(high, hi + WIDEN, hi)
        # the widened refit may stop once it shows the box holding S up and S below q² s²;
        # it starts from the better of the in-box end and the path's own extrapolation
        target = self.cost + self.s2 * min(self.thr, rise - BOX_SHARE * self.thr)
        y1 = np.clip(y0, wlo, whi)
        r1 = self.residual(self.x(y1, v))
        self.evaluations += 1
        wide = self._refit(v, y1 if float(r1 @ r1) < cost else y, wlo, whi, target)
        lifted = min((wide[1] - self.cost) / self.s2, rise)
        held = rise - lifted > BOX_SHARE * self.thr
        if not held:
            self.free_of[key] = max(self.free_of.get(key, -1.0), delta)
        return _Point(delta, rise, lifted if held else rise, held, wide[0] if held else y,
                      tuple(limits))

    def _refit(self, v: float, y0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               target: float = -np.inf, outside: float = np.inf):
        """LM on the free coordinates at log θ_j = v within [lo, hi]. Returns (y, cost, r);
        it returns as soon as the misfit is ≤ ``target`` or, less the Gauss-Newton gain its
        Jacobian predicts, ≥ ``outside``.

        Active set: a coordinate on a bound stays there while its gradient points out of the
        box (LM's clipped steps would otherwise aim the others wrong and crawl) and is
        released when it points in. Each pass's LM starts from the Jacobian of the path's
        previous point (the path is smooth) and updates it by Broyden's rank-one rule, so an
        iteration costs one residual; the exact Jacobian at its end (forward differences:
        p − 1 residuals) must then confirm the minimum — its Gauss-Newton step predicts less
        than STOP_SE² s² — or another pass starts from it (not needed far from the end:
        :meth:`_far`)."""
        tol = 1e-9 * np.maximum(np.abs(hi - lo), 1.0)
        y = np.clip(np.asarray(y0, dtype=float), lo, hi)
        on = (y <= lo + tol) | (y >= hi - tol)
        J, released, left = self.jac_path, np.zeros(y.size, dtype=bool), 0.0
        for _ in range(5):
            sub = np.flatnonzero(~on)
            if sub.size:
                res = self._lm(v, y, sub, lo, hi, J[:, sub], (target, outside))
                y[sub], r = res.x, res.r
                if res.cost <= target or self._far(res, on | (y <= lo + tol) | (y >= hi - tol)):
                    return y, float(res.cost), r
            else:
                r = self.residual(self.x(y, v))
                self.evaluations += 1
            J = self.jac_path = self._jacobian(v, y, r)
            now = (y <= lo + tol) | (y >= hi - tol)
            step, gain = _gauss_newton(r, J[:, ~now])
            left = gain / self.s2
            if float(r @ r) - gain >= outside:
                return y, float(r @ r) - gain, r
            if left > CONFIRM:
                y, r, now, jumped = self._to_bounds(v, y, r, now, step, lo, hi)
                left = 0.0 if jumped else left
                on = on | now
                continue
            # a coordinate on a bound is released (once) when moving it inward, by at most 1
            # in log, gains more than STOP_SE² s² by itself
            col, g = np.sum(J * J, axis=0), J.T @ r
            t = np.minimum(np.abs(g) / np.where(col > 0, col, np.inf), 1.0)
            gain = (2.0 * np.abs(g) * t - col * t * t) / self.s2
            inward = np.where(y <= lo + tol, g < 0.0, g > 0.0)
            release = on & ~released & inward & (gain > STOP_SE**2)
            nxt = (on & ~release) | now
            if np.array_equal(nxt, on):
                break
            released |= release
            on = nxt
        # the rest of the way to the minimum, by the Gauss-Newton step (< CONFIRM s²)
        return y, float(r @ r) - min(left, CONFIRM) * self.s2, r

    def _far(self, res, on: np.ndarray) -> bool:
        """Whether a forward-difference problem's LM end (Broyden Jacobian) may stand without
        the exact Jacobian's confirmation: off the box, stopped by its own rule, and well
        inside the interval (√ΔS < q/2: its misfit, an upper bound of the profile's, only
        shows that the end lies further out; it brackets nothing wrongly)."""
        if self.m.jacobian is not None or on.any() or res.reason not in ("stop rule", "cost"):
            return False
        rise = (float(res.cost) - self.cost) / self.s2
        return rise < 0.25 * self.thr

    def _to_bounds(self, v, y, r, on, step, lo, hi):
        """The coordinates off the bounds (``~on``) whose Gauss-Newton ``step`` leaves the box
        moved to their bounds (LM would crawl there along a flat direction, its steps
        clipped), if that lowers the misfit: (y, r, on, moved)."""
        z = y.copy()
        z[~on] += step
        out = ~on & ((z < lo) | (z > hi))
        if not out.any():
            return y, r, on, False
        z = np.where(out, np.clip(z, lo, hi), y)
        rz = self.residual(self.x(z, v))
        self.evaluations += 1
        if float(rz @ rz) >= float(r @ r):
            return y, r, on, False
        return z, rz, on | out, True

    def _lm(self, v: float, y: np.ndarray, sub: np.ndarray, lo, hi, J0: np.ndarray,
            limits: tuple[float, float]):
        """LM on the coordinates ``sub`` of y (the others held), from the Jacobian estimate
        J0, Broyden-updated at accepted points (exact when the misfit has an analytic one);
        it stops too at a misfit ≤ ``limits[0]`` or, less its Gauss-Newton gain,
        ≥ ``limits[1]``."""
        target, outside = limits
        m, base, state = self.m, np.array(y, dtype=float), {}

        def full(z):
            w = base.copy()
            w[sub] = z
            return w

        def fun(z):
            return self.residual(self.x(full(z), v))

        lo_s, hi_s = lo[sub], hi[sub]
        tol = 1e-9 * np.maximum(np.abs(hi_s - lo_s), 1.0)

        def jac(z, r):
            state["hit"] = bool(np.any((z <= lo_s + tol) | (z >= hi_s - tol)))
            if m.jacobian is not None:
                return self._split(self.jacobian_x(self.x(full(z), v)))[0][:, sub]
            J = J0
            if "z" in state:
                dz, dr, Jp = z - state["z"], r - state["r"], state["J"]
                nz = float(dz @ dz)
                J = Jp + np.outer(dr - Jp @ dz, dz) / nz if nz > 0 else Jp
            state.update(z=np.array(z), r=np.array(r), J=J)
            return J

        near = gauss_newton_within(STOP_SE)

        def stop(r, J):
            # (a coordinate reaching a bound ends the pass: the active set takes it from there)
            cost = float(r @ r)
            return (cost <= target or state.get("hit", False) or near(r, J)
                    or (cost >= outside and cost - _gauss_newton(r, J)[1] >= outside))

        res = levenberg_marquardt(fun, y[sub], lo_s, hi_s,
                                  LMSettings(1e-3 / self.dof, POINT_ITER, mu0=1e-3),
                                  jacobian=jac, stop=stop)
        self.evaluations += res.n_eval
        return res

    def _jacobian(self, v: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The exact Jacobian in y at (y, v), r the residual there."""
        m = self.m
        if m.jacobian is not None:
            return self._split(self.jacobian_x(self.x(y, v)))[0]
        h, cols = m.fd_step, []
        for k in range(y.size):
            yk = np.array(y, dtype=float)
            yk[k] += h
            cols.append((self.residual(self.x(yk, v)) - r) / h)
        self.evaluations += y.size
        return np.column_stack(cols)


def _gauss_newton(r: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, float]:
    """The Gauss-Newton step δ = −J⁺ r and the decrease of Σr² it predicts, ‖J δ‖²."""
    if J.shape[1] == 0:
        return np.zeros(0), 0.0
    step = np.linalg.lstsq(J, -r, rcond=None)[0]
    return step, float(np.sum((J @ step) ** 2))


def profile_constant(misfit: Misfit, x_hat: np.ndarray, J_hat: np.ndarray, coord: Coordinate,
                     se_log: float, dof: int, q: float) -> Profile:
    """Both ends of the profile interval of one constant (module docstring).

    x_hat : the fit's end point (coordinates x); J_hat : the residual Jacobian there (N, p);
    coord : the constant; se_log : its delta-method SE of log θ (the first step); dof : N − p
    (s² = S(x̂)/dof); q : the 95 % t quantile (the ends: ΔS = q² s²).
    """
    r_hat = misfit.residual(np.asarray(x_hat, dtype=float))
    path = _Path(misfit, x_hat, J_hat, coord, float(r_hat @ r_hat), dof, q)
    ends = []
    for side in (-1, 1):
        path.jac_path, path.free_of = path.jac_hat, {}
        end = _at_the_bound(path) if side > 0 else None
        end = _side(path, side, se_log, q) if end is None else end
        if isinstance(end, np.ndarray):
            return Profile(coord.name, None, None, end, path.points, path.evaluations)
        ends.append(end)
    return Profile(coord.name, ends[0], ends[1], None, path.points, path.evaluations)


def _at_the_bound(path: _Path) -> End | None:
    """The upper End, open, of a layer's c whose τ sits at the top of the search at the
    optimum, or of its E when τ sits at the bottom (the fit's optimum already leans on the
    bound: a spring, a dashpot); None otherwise."""
    c, m = path.coord, path.m
    if c.branch is None or m.log_tau is None or c.kind not in ("E", "c"):
        return None
    row = np.asarray(m.log_tau, dtype=float)[c.branch]
    for k in np.flatnonzero(row):
        if k == c.eliminated or k not in path.free:
            continue
        i = int(np.flatnonzero(path.free == k)[0])
        for on, side in ((path.binding[0][i], -1), (path.binding[1][i], 1)):
            top = side * row[k] > 0                # that bound is τ's top
            if on and ((top and c.kind == "c") or (not top and c.kind == "E")):
                return End(np.inf, 0.0, m.limit(int(k), side))
    return None


def _side(path: _Path, side: int, se_log: float, q: float):
    """One end (:class:`End`) of the profile interval, or the x of a profile point below the
    fit's misfit. Steps outward from the Wald end until ΔS ≥ q² s² brackets the end, then
    interpolates √ΔS = q within the bracket (module docstring)."""
    thr, cap = q * q, float(np.log(CAP))
    first = q * se_log if np.isfinite(se_log) and se_log > 0 else FIRST_STEP
    delta = float(min(first, FIRST_STEP, cap))
    inner = _Point(0.0, 0.0, 0.0, False, path.x_hat[path.free], ())
    points, outer = [inner], None
    while outer is None:
        p = path.solve(path.v0 + side * delta, _warm(path, points, side, delta), delta)
        points.append(p)
        if p.rise < -BETTER:
            return path.x(p.y, path.v0 + side * delta)
        if p.effective >= thr:
            outer = p
        elif p.held:
            return _open(path, side, p)
        elif delta >= cap:
            return End(0.0 if side < 0 else np.inf, p.effective,
                       (f"at {CAP:.0e} × its fitted value" if side > 0 else
                        f"at 1/{CAP:.0e} of its fitted value",
                        "the data do not bound it on that side"))
        else:
            inner = p
            grow = np.clip(1.1 * q / np.sqrt(max(p.effective, 1e-12)), *GROW)
            delta = float(min(delta * grow, cap))
    kept = []
    for _ in range(REFINE):
        if min(-_excess(inner, q), _excess(outer, q)) <= END_TOL * q:
            break
        span = outer.delta - inner.delta
        # the interpolated crossing, kept 5 % inside the bracket; bisection when the same
        # end has stayed three times (the interpolation stalls)
        d = (inner.delta + 0.5 * span if kept[-3:] in (["inner"] * 3, ["outer"] * 3)
             else float(np.clip(_crossing(inner, outer, q), inner.delta + 0.05 * span,
                                outer.delta - 0.05 * span)))
        m = path.solve(path.v0 + side * d, _warm(path, points, side, d), d)
        if m.effective > outer.effective:
            # above the point further out: the refit found another valley (a flat direction,
            # e.g. a spring-like layer's τ); again from that point's coordinates
            again = path.solve(path.v0 + side * d, outer.y, d)
            m = again if again.effective < m.effective else m
        points.append(m)
        if m.rise < -BETTER:
            return path.x(m.y, path.v0 + side * d)
        if m.effective >= thr:
            outer = m
            kept.append("inner")
        elif m.held:
            return _open(path, side, m)
        else:
            inner = m
            kept.append("outer")
    d = float(np.clip(_crossing(inner, outer, q), inner.delta, outer.delta))
    return End(float(np.exp(path.v0 + side * d)), thr, None)


def _warm(path: _Path, points: list, side: int, d: float) -> np.ndarray:
    """The warm start at |log θ_j − log θ̂_j| = d: linear in d through the two solved points
    nearest to it (those off the box first: a point on it bends the path), the path's
    tangent at the optimum when it is the only one; no coordinate moves more than
    3 |d − d_nearest| + 0.5 from the nearest point (an extrapolation along a direction the
    data hardly see would leave the region where the model is meaningful)."""
    clean = [p for p in points if not p.limits] or points
    near = sorted(clean, key=lambda p: abs(p.delta - d))
    a = near[0]
    if len(near) == 1:
        y = a.y + side * (d - a.delta) * path.tangent
    else:
        b = near[1]
        y = a.y + (b.y - a.y) * (d - a.delta) / (b.delta - a.delta)
    reach = 3.0 * abs(d - a.delta) + 0.5
    return np.clip(y, a.y - reach, a.y + reach)


def _crossing(inner: _Point, outer: _Point, q: float) -> float:
    """Where √ΔS reaches q between the bracket's ends: on the power law w = a dᵏ through them
    (√ΔS is ∝ d for a quadratic misfit and steepens where a bound bends the path), or on the
    straight line when the inner end is the optimum."""
    wi, wo = np.sqrt(max(inner.effective, 0.0)), np.sqrt(max(outer.effective, 0.0))
    di, do = inner.delta, outer.delta
    if di > 0 and wi > 0 and wo > wi:
        k = np.log(wo / wi) / np.log(do / di)
        return float(di * (q / wi) ** (1.0 / k))
    return float(di + (q - wi) * (do - di) / (wo - wi)) if wo > wi else 0.5 * (di + do)


def _excess(p: _Point, q: float) -> float:
    """√ΔS − q at a profile point (linear in log θ_j for a quadratic misfit)."""
    return float(np.sqrt(max(p.effective, 0.0)) - q)


def _open(path: _Path, side: int, p: _Point) -> End:
    """The open End at a point where the box holds the misfit up. Its note names the bound
    of the held constant's own coordinates first (its layer's τ: c1 open above with τ1 at
    the top), then any other."""
    own = np.abs(np.asarray(path.coord.weights, dtype=float)) > 0
    if path.m.log_tau is not None and path.coord.branch is not None:
        own |= np.abs(np.asarray(path.m.log_tau, dtype=float)[path.coord.branch]) > 0
    k, s = min(p.limits, key=lambda lim: not own[lim[0]])
    return End(0.0 if side < 0 else np.inf, max(p.effective, 0.0), path.m.limit(k, s))


@dataclass(frozen=True, eq=False)
class Wald:
    """A fit's delta-method statistics: ``values`` and ``se`` (natural units), the Wald 95 %
    ends ``low``, ``high``, ``dof`` = N − p and ``q`` its 95 % t quantile."""

    values: np.ndarray
    se: np.ndarray
    low: np.ndarray
    high: np.ndarray
    dof: int
    q: float


def profiled_intervals(misfit: Misfit, x_hat, J_hat, coords, wald: Wald,
                       extra_var=None) -> Intervals:
    """The 95 % intervals with the weakly determined constants profiled.

    x_hat, J_hat : the fit's end point (coordinates x) and its residual Jacobian (N, p);
    coords : one :class:`Coordinate` per reported constant, in the order of ``wald.values``.
    Constants whose SE of log θ exceeds PROFILE_LOG_SE get the profile interval, each side's
    log half-width h combined as √(h² + q² u_j²) with ``extra_var`` u_j² (the variance of
    log θ_j from fixed inputs the misfit does not see, e.g. g; None = 0). The others keep the
    Wald interval.
    """
    values, se, dof, q = (np.asarray(wald.values, dtype=float),
                          np.asarray(wald.se, dtype=float), wald.dof, wald.q)
    low, high = np.array(wald.low, dtype=float), np.array(wald.high, dtype=float)
    extra = np.zeros(values.size) if extra_var is None else np.asarray(extra_var, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        se_log = np.where(values > 0, se / values, np.inf)
    names, notes, points, evaluations = [], [], 0, 0
    for j, coord in enumerate(coords):
        if not (values[j] > 0) or se_log[j] <= PROFILE_LOG_SE:
            continue
        prof = profile_constant(misfit, x_hat, J_hat, coord, float(se_log[j]), dof, q)
        points, evaluations = points + prof.points, evaluations + prof.evaluations
        if prof.better is not None:
            return Intervals(low, high, tuple(names), tuple(notes), points, evaluations,
                             prof.better)
        names.append(coord.name)
        lv = float(np.log(values[j]))
        for end, k in ((prof.low, 0), (prof.high, 1)):
            if end.why is not None:
                notes.append(_note(coord.name, k, end, q))
            h = abs(np.log(end.value) - lv) if 0.0 < end.value < np.inf else np.inf
            h = float(np.hypot(h, q * np.sqrt(max(extra[j], 0.0))))
            if k == 0:
                low[j] = np.exp(lv - h) if np.isfinite(h) else 0.0
            else:
                high[j] = np.exp(lv + h) if np.isfinite(h) else np.inf
    return Intervals(low, high, tuple(names), tuple(notes), points, evaluations)


def _note(name: str, k: int, end: End, q: float) -> str:
    where, meaning = end.why
    side, other = ("below", "above") if k == 0 else ("above", "below")
    return (f"{name} is bounded only from {other}: {where} the misfit rises by only "
            f"{end.rise:.2g} noise units² (< the 95 % quantile² {q * q:.3g}), so {meaning}; "
            f"{name}'s interval is open {side} (profile likelihood)")


def relaxation_limit(layer: int, tau_side: int, tau: float, sampling: bool) -> tuple[str, str]:
    """The notes' phrases for layer ``layer``'s relaxation time τ at the bottom (``tau_side``
    −1; ``sampling``: the bound is the sample spacing) or the top (+1) of its search (s)."""
    i = layer
    if tau_side > 0:
        return (f"with τ{i} = c{i}/E{i} at the top of the relaxation-time search ({tau:.4g} s, "
                "nearly a spring)", "the data do not exclude a layer as slow as that (a longer "
                "hold or the recovery would measure it)")
    spacing = ", the sample spacing" if sampling else ""
    return (f"with τ{i} = c{i}/E{i} at the bottom of the relaxation-time search ({tau:.3g} s"
            f"{spacing}, nearly a pure dashpot)", "the data do not exclude a layer as fast as "
            "that, i.e. a dashpot (faster sampling or a faster push would measure it)")


def box_limit(name: str) -> tuple[str, str]:
    """The notes' phrases for a constant at the edge of its search box."""
    return (f"with {name} at the edge of its search box", "the data do not bound it there")


def not_minimum_note() -> str:
    """The note of a fit whose profile still finds a lower misfit after RESTARTS restarts."""
    return ("the profile likelihood found a lower misfit than the fit's end point after "
            f"{RESTARTS} restarts from such points: the fit may not be at its minimum (its "
            "intervals are the delta-method ones)")
