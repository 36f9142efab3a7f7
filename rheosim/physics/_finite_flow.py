"""The local problem of :mod:`rheosim.physics.finite_strain`: the Maxwell branches' flow update.

R(b_e) = b_e − b_tr + 2β h(b_e) = 0 per branch and point (the push-forward F r Fᵀ of the C_v⁻¹
residual r = C_v⁻¹ − s_pred − β d/dt C_v⁻¹), h = (V⁻¹:τ_e) b_e, solved by Newton with analytic
Jacobians (neo-Hookean and Mooney–Rivlin), all branches stacked along a leading axis.
"""

from __future__ import annotations

from functools import lru_cache
from math import isfinite

import numpy as np

from rheosim.physics import _finite_kernels as kern
from rheosim.physics import _finite_tangent as tan
from rheosim.physics._finite_law import FiniteLaw, LocalUpdateError

_NEWTON_TOL = 1e-13             # relative update size at which the local Newton stops
#: a relative update this small is taken and the solve stops: quadratic convergence leaves
#: ~1e-18 after it (below _NEWTON_TOL), and only τ's invariant parts are rebuilt there — the
#: Jacobian's factors stay those at the iterate before, 1e-9 away (the tangent's relative
#: error), which saves a Jacobian, its factorization and a solve per call
_ACCEPT_TOL = 1e-9
_NEWTON_MAX = 40
#: chord iterations (:func:`_local_solve_chord`) contracting slower than this per step, or more
#: than CHORD_MAX of them, give way to Newton
CHORD_RATE = 0.05
CHORD_MAX = 6

class _Stack:
    """The Maxwell branches stacked along a leading axis, constants as full (nb, n) arrays;
    with β the neo-Hookean Newton constants pre-scaled by 2β."""

    def __init__(self, law: FiniteLaw, n: int, beta: float = 0.0) -> None:
        lam1, mu1 = law.lame_per_modulus
        one = np.ones((1, n))
        E = np.asarray(law.model.E, dtype=float)[:, None] * one
        c = np.asarray(law.model.c, dtype=float)[:, None] * one
        self.mu, self.lam, self.inv_c, self.rate = mu1 * E, lam1 * E, 1.0 / c, E / c
        self.gamma, self.w, self.mr = law.poisson, law.stiffening.w, law.stiffening.mooney_rivlin
        self.wm = self.w * self.mu
        self._k, self._g = (1.0 + self.gamma) * self.inv_c, self.gamma * self.inv_c
        self.beta = beta
        self._k2, self._g2 = (2.0 * beta) * self._k, (2.0 * beta) * self._g
        if not self.mr:
            # 2β h = kμ b² + (s − 1) b with s = a ln I₃ + c₀ − a₂ tr b (flow_jacobian's s·2β + 1)
            g, ic2 = self.gamma, (2.0 * beta) * self.inv_c
            self._kmu = (1.0 + g) * ic2 * self.mu
            self._a1h = 0.5 * (1.0 - 2.0 * g) * ic2 * self.lam
            self._c0 = (2.0 * g - 1.0) * ic2 * self.mu + 1.0
            self._a2 = g * ic2 * self.mu

    def flow_jacobian(self, y):
        """h(b_e) and ∂h/∂b_e (nested 4×4 lists of (nb, n) arrays).

        Neo-Hookean, analytically: h = kμ b² + s b (in-plane b² by components), k = (1+γ)/c,
        s = λ(1−2γ)/c ln J + μ(2γ−1)/c − γμ/c tr b, so ∂h_i/∂b_k = kμ ∂(b²)_i/∂b_k + b_i ∂s/∂b_k
        + s δ_ik with ∂ln J/∂b = ½ b⁻¹ (components (b_yy, b_xx, ·, −2 b_xy)/(2 det₂) in-plane).
        Mooney–Rivlin: in the invariants' closed form of :meth:`_mooney_rivlin_jacobian`.
        """
        if self.mr:
            return self._mooney_rivlin_jacobian(y)[:2]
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
        J = [[ds[k] * y[i] for k in range(4)] for i in range(4)]
        for i, k, e in ((0, 0, 2.0 * kmu * u + s), (1, 1, 2.0 * kmu * v + s),
                        (2, 2, 2.0 * kmu * zc + s), (3, 3, kmu * (u + v) + s),
                        (0, 3, 2.0 * kmu * m), (1, 3, 2.0 * kmu * m), (3, 0, kmu * m),
                        (3, 1, kmu * m)):
            J[i][k] = J[i][k] + e
        return h, J

    def _mooney_rivlin_jacobian(self, y, scale=1.0):
        """scale·h, scale·∂h/∂b_e (nested 4×4 lists) and τ's invariant parts (for τ and T at
        y: :func:`rheosim.physics._finite_tangent.from_parts`) for Mooney–Rivlin, in closed form.

        With τ_in = A b_in + B 1₂, τ_zz = Z (functions of t = tr b_in, d = det b_in, z = b_zz:
        :func:`rheosim.physics._finite_tangent.isotropic_parts`), G = V⁻¹:τ = k τ − (γ/c) tr τ 1 is
        G_in = kA b_in + (kB − γ/c S) 1₂ (S = tr τ = A t + 2B + Z), so by Cayley–Hamilton again
        h = G b_e is h_in = p b_in + q 1₂, h_zz = r with

            p = kA t + kB − (γ/c) S,   q = −kA d,   r = (kZ − (γ/c) S) z,

        and ∂h_i/∂b_k = b_i ∂p/∂b_k + δ_i∈{xx,yy} ∂q/∂b_k + p δ_ik (in-plane i), ∂h_zz/∂b_k =
        ∂r/∂b_k, with ∂f/∂b = (f_t + f_d b_yy, f_t + f_d b_xx, f_z, −2 b_xy f_d). ``scale`` (2β in
        the Newton system) is folded into k and γ/c.
        """
        u, v, z, m = y
        parts = tan.isotropic_parts(y, self.mu, self.lam, self.wm)
        A, B, Z, dA, dB, dZ = parts
        k = self._k if scale == 1.0 else scale * self._k
        g = self._g if scale == 1.0 else scale * self._g
        t = u + v
        d = u * v - m * m
        kA = k * A
        S = A * t + 2.0 * B + Z
        zr = k * Z - g * S
        p = kA * t + k * B - g * S
        h = [p * u - kA * d, p * v - kA * d, zr * z, p * m]
        grads = []
        for x in range(3):                 # x = t, d, z
            Sx = dA[x] * t + 2.0 * dB[x] + dZ[x]
            px = k * (dA[x] * t + dB[x]) - g * Sx
            qx = (-k * dA[x]) * d
            rx = (k * dZ[x] - g * Sx) * z
            if x == 0:                     # the explicit t in S, p
                Sxx = g * A
                px = px + kA - Sxx
                rx = rx - Sxx * z
            elif x == 1:                   # the explicit d in q
                qx = qx - kA
            else:                          # the explicit z in r
                rx = rx + zr
            grads.append((px, qx, rx))
        (pt, qt, rt), (pd, qd, rd), (pz, qz, rz) = grads
        gp = (pt + pd * v, pt + pd * u, pz, (-2.0 * m) * pd)
        gq = (qt + qd * v, qt + qd * u, qz, (-2.0 * m) * qd)
        J = [[u * gp[c] + gq[c] for c in range(4)], [v * gp[c] + gq[c] for c in range(4)],
             [rt + rd * v, rt + rd * u, rz, (-2.0 * m) * rd], [m * gp[c] for c in range(4)]]
        J[0][0] = J[0][0] + p
        J[1][1] = J[1][1] + p
        J[3][3] = J[3][3] + p
        return h, J, parts

    def residual(self, btr, y):
        """R = b_tr − b_e − 2β h(b_e) alone, and τ's values (A, B, Z) at y (Mooney–Rivlin;
        None for the neo-Hookean): :meth:`newton_system` without the Jacobian, for the chord
        iterations of :func:`_local_solve_chord`."""
        if not self.mr:
            u, v, zc, m = y
            kmu, a1h, a2 = self._kmu, self._a1h, self._a2
            s = a1h * np.log((u * v - m * m) * zc) + (self._c0 - a2 * (u + v + zc))
            mm = m * m
            return [btr[0] - (kmu * (u * u + mm) + s * u), btr[1] - (kmu * (v * v + mm) + s * v),
                    btr[2] - (kmu * zc + s) * zc, btr[3] - (kmu * (u + v) + s) * m], None
        u, v, z, m = y
        A, B, Z = values = tan.isotropic_values(y, self.mu, self.lam, self.wm)
        k, g = self._k2, self._g2
        t = u + v
        kAd = (k * A) * (u * v - m * m)
        S = A * t + 2.0 * B + Z
        p = (k * A) * t + k * B - g * S
        return [btr[0] - y[0] - (p * u - kAd), btr[1] - y[1] - (p * v - kAd),
                btr[2] - y[2] - (k * Z - g * S) * z, btr[3] - y[3] - p * m], values

    def parts(self, y):
        """τ's invariant parts at y (Mooney–Rivlin; None for the neo-Hookean)."""
        return tan.isotropic_parts(y, self.mu, self.lam, self.wm) if self.mr else None

    def values(self, y):
        """τ's values (A, B, Z) at y (Mooney–Rivlin; None for the neo-Hookean)."""
        return tan.isotropic_values(y, self.mu, self.lam, self.wm) if self.mr else None

    def newton_system(self, btr, y):
        """R = b_tr − b_e − 2β h(b_e), ∂(−R)/∂b_e = 1 + 2β ∂h/∂b_e (nested 4×4 lists), and
        τ's invariant parts at y (Mooney–Rivlin; None for the neo-Hookean, whose T is cheap)."""
        if self.mr:
            h, J, parts = self._mooney_rivlin_jacobian(y, 2.0 * self.beta)
            R = [btr[i] - y[i] - h[i] for i in range(4)]
            for i in range(4):
                J[i][i] = J[i][i] + 1.0
            return R, J, parts
        u, v, zc, m = y
        kmu, a1h, a2 = self._kmu, self._a1h, self._a2
        d2 = u * v - m * m
        s = a1h * np.log(d2 * zc) + (self._c0 - a2 * (u + v + zc))
        mm = m * m
        kuv = kmu * (u + v)
        R = [btr[0] - (kmu * (u * u + mm) + s * u), btr[1] - (kmu * (v * v + mm) + s * v),
             btr[2] - (kmu * zc + s) * zc, btr[3] - (kuv + s) * m]
        half = a1h / d2
        ds = (half * v - a2, half * u - a2, a1h / zc - a2, (-2.0 * m) * half)
        J = [[ds[k] * y[i] for k in range(4)] for i in range(4)]
        k2 = 2.0 * kmu
        km = kmu * m
        J[0][0] += k2 * u + s
        J[1][1] += k2 * v + s
        J[2][2] += k2 * zc + s
        J[3][3] += kuv + s
        J[0][3] += 2.0 * km
        J[1][3] += 2.0 * km
        J[3][0] += km
        J[3][1] += km
        return R, J, None


@lru_cache(maxsize=16)
def _stack(law: FiniteLaw, n: int, beta: float) -> _Stack:
    """:class:`_Stack` cached per (law, n, β): the engine calls respond with the same three
    over and over; its arrays are made read-only, so a cached one cannot be changed)."""
    st = _Stack(law, n, beta)
    for value in vars(st).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return st


def _max_abs(comps):
    return np.maximum.reduce([np.abs(c) for c in comps])


class LocalStart(list):
    """A start for the local solve (:func:`_local_solve`): the branches' b_e (the list itself,
    4 × (nb, n)) of a solved nearby call with the same s_pred and β, with its b_tr and the LU
    factors of its ∂R/∂b_e there. The start is then the Newton step from it,
    b_e + (∂R/∂b_e)⁻¹ (b_tr − b_tr,prev) (R(b_e) = 0 at b_tr,prev and ∂R/∂b_tr = 1), whose error
    is O(|Δb_tr|²): the global Newton's chord iterates move b_tr by ~1e-6, so the local solve
    converges at its first check."""

    def __init__(self, y, btr, LU) -> None:
        super().__init__(y)
        self.btr, self.LU = btr, LU


def _start(st: _Stack, btr, beta, y0):
    """The local Newton's first iterate (:func:`_local_solve`)."""
    if y0 is None:
        q = beta * st.rate
        iq = 1.0 / (1.0 + q)
        return [(btr[0] + q) * iq, (btr[1] + q) * iq, (btr[2] + q) * iq, btr[3] * iq]
    y = list(y0)
    if isinstance(y0, LocalStart) and y0.LU is not None and np.shape(y0.btr[0]) == np.shape(y[0]):
        dy = kern.lu_solve(y0.LU, [b - p for b, p in zip(btr, y0.btr, strict=True)])
        y = _positive_step(y, dy)        # a far start is halved back into the cone
    return y


def _local_solve(st: _Stack, btr, beta, y0=None):
    """(b_e, LU factors of ∂R/∂b_e there) of :func:`_local_solve_parts`."""
    return _local_solve_parts(st, btr, beta, y0)[:2]


def _local_solve_parts(st: _Stack, btr, beta, y0=None):
    """b_e from R(b_e) = b_e − b_tr + 2β h(b_e) = 0 by Newton (F·r·Fᵀ of the C_v⁻¹ residual,
    r = C_v⁻¹ − s_pred − β d/dt C_v⁻¹), all branches at once.

    Starts from the small-strain closed form b_e − 1 = (b_tr − 1)/(1 + β E/c). Globalised per
    point: the step is halved while it leaves the positive-definite cone (:func:`_positive_step`)
    or does not decrease max|R| (Armijo, factor 1 − 1e-4 α; strongly auxetic γ ≈ −0.9 with
    β E/c ≳ 1 made plain Newton cycle). Near the solution α = 1, so convergence stays quadratic
    and the line search is skipped (steps ≤ 1e-6). Returns the last iterate b_e, whose Newton
    correction is below 1e-13 (its distance to the solution) — or, when the correction is below
    1e-9, the iterate after it (~1e-18 away, by quadratic convergence) —, the LU factors of
    ∂R/∂b_e at the last iterate factorized (the returned b_e, or 1e-9 from it: the tangent's
    relative error) and τ's invariant parts (Mooney–Rivlin, else None) at the returned b_e, so
    the stress is exactly that of the returned state. ``y0``: a start instead (b_e at a nearby F, or
    a :class:`LocalStart`).
    """
    y = _start(st, btr, beta, y0)
    # b_e entries stay O(|b_tr|): the scale of the relative stopping test
    scale = max(1.0, max(float(np.abs(yk).max()) for yk in y))
    R, J, parts = st.newton_system(btr, y)
    for _ in range(_NEWTON_MAX):
        LU = kern.lu_factor(J)
        dy = kern.lu_solve(LU, R)
        size = max(float(np.abs(d).max()) for d in dy)
        if not isfinite(size):
            break
        if size <= _NEWTON_TOL * scale:
            return y, LU, parts
        if size <= _ACCEPT_TOL * scale:
            y = [yk + dk for yk, dk in zip(y, dy, strict=True)]
            return y, LU, st.parts(y)
        if size <= 1e-6 * scale:            # quadratic regime: full steps, no line search
            y = [yk + dk for yk, dk in zip(y, dy, strict=True)]
            R, J, parts = st.newton_system(btr, y)
            continue
        rn = _max_abs(R)
        floor = 1e-12 * (1.0 + _max_abs(btr))        # round-off of R
        alpha = np.ones_like(rn)
        for _ in range(30):
            trial = _positive_step(y, [alpha * d for d in dy])
            R_t, J_t, parts_t = st.newton_system(btr, trial)
            rn_t = _max_abs(R_t)
            worse = (rn_t > (1.0 - 1e-4 * alpha) * rn) & (rn > floor)
            if not worse.any():
                break
            alpha = np.where(worse, 0.5 * alpha, alpha)
        y, R, J, parts = trial, R_t, J_t, parts_t
    raise LocalUpdateError(
        f"the local flow update of the Maxwell branches did not converge in {_NEWTON_MAX} Newton "
        f"iterations (beta = {beta!r} s, max E/c = {float(np.max(st.rate))!r} 1/s); reduce the "
        "time step")


def _local_solve_chord(st: _Stack, btr, beta, y0):
    """(b_e, None, τ's values (A, B, Z) or None) of the local problem by chord iterations on
    the factors of a :class:`LocalStart` — a warm start's own ∂R/∂b_e, not the one at the
    returned b_e (hence None: a caller that needs J(b_e)'s factors or τ's partials builds them
    there, and only the iterates whose tangent is used do). A chord step costs the residual
    alone (no Jacobian, no factorization: ~a quarter of a Newton system). The iterates contract
    by ρ ≈ |b_e − b_e,start| (the factors' error), ~1e-3 for a global Newton iterate's move;
    the solve stops when the correction is below 1e-13 (as :func:`_local_solve_parts`) or when
    the error after taking it, ρ·|correction| with ρ the last observed ratio, is; a contraction
    slower than CHORD_RATE, a correction above 1e-2, or CHORD_MAX steps fall back to
    :func:`_local_solve_parts` from the last iterate (Newton, exact factors). Returns None when
    ``y0`` carries no factors."""
    if not (isinstance(y0, LocalStart) and y0.LU is not None
            and np.shape(y0.btr[0]) == np.shape(btr[0])):
        return None
    LU = y0.LU
    y = _start(st, btr, beta, y0)
    scale = max(1.0, max(float(np.abs(yk).max()) for yk in y))
    last = None
    for _ in range(CHORD_MAX):
        R, values = st.residual(btr, y)
        dy = kern.lu_solve(LU, R)
        size = max(float(np.abs(d).max()) for d in dy)
        if not isfinite(size) or size > 1e-2 * scale or \
                (last is not None and size > CHORD_RATE * last):
            break
        if size <= _NEWTON_TOL * scale:
            return y, None, values
        y = ([yk + dk for yk, dk in zip(y, dy, strict=True)] if size <= 1e-6 * scale
             else _positive_step(y, dy))     # a far iterate is halved back into the cone
        if last is not None and (size / last) * size <= _NEWTON_TOL * scale:
            return y, None, st.values(y)
        last = size
    return _local_solve_parts(st, btr, beta, y)


def _positive_step(y, dy):
    """y + α dy with α = 1, ½, ¼, … per point until b_e stays positive definite (det₂ > 0,
    b_zz > 0, b_xx > 0): a full Newton step from far away can leave the cone where ln J_e exists.
    Near the solution α = 1, so quadratic convergence is untouched."""
    alpha = np.ones_like(y[0])
    for _ in range(60):
        t = [yk + alpha * dk for yk, dk in zip(y, dy, strict=True)]
        bad = ~((t[0] * t[1] - t[3] * t[3] > 0.0) & (t[2] > 0.0) & (t[0] > 0.0))
        if not bad.any():
            return t
        alpha = np.where(bad, 0.5 * alpha, alpha)
    return t
