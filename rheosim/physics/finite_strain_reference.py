"""Independent reference for the finite-strain law: homogeneous uniaxial compression as an ODE.

A material point of :class:`rheosim.physics.finite_strain.FiniteLaw` under a prescribed axial
stretch λ_y(t), the lateral faces traction-free, integrated by ``scipy.integrate.solve_ivp``
(Radau, rtol 1e-10). It shares no code with :func:`rheosim.physics.finite_strain.respond`
(not its kernels, not its implicit C_v⁻¹ update): the FE engine's homogeneous compression test
and the material-point convergence tests compare against it.

Formulation (principal axes; F = diag(λ_x, λ_y, λ_z) and every tensor is diagonal):

* Elastic branch i: the spatial rate form of the flow (Reese & Govindjee 1998 Eq. 22),
  ḃ_e = l b_e + b_e lᵀ − 2 (V⁻¹:τ_e) b_e, in principal components with l = diag(λ̇_k/λ_k) reads
  d/dt ln b_e,k = 2 λ̇_k/λ_k − 2 G_k, G = V⁻¹:τ_e = (1/c)[(1+γ) τ_e − γ tr(τ_e) 1]. With the
  logarithmic viscous strains ε_v,k := ln λ_k − ½ ln b_e,k this is ε̇_v,k = G_k(τ_e(b_e)),
  b_e,k = λ_k² e^{−2 ε_v,k}: the total stretch rates drop out, so without a dashpot the lateral
  stretches are algebraic (a scalar or 2D root solve at each evaluation).
* Kirchhoff stress from the energy in principal invariants (I₁ = Σ b_k, I₂ = Σ_{k<m} b_k b_m,
  I₃ = Π b_k): τ_k = 2 b_k ∂W/∂b_k with W = μ/2 (I₁ − 3 − ln I₃) + λ/8 (ln I₃)² +
  w μ/2 (I₃^{−2/3} I₂ − I₃^{−1/3} I₁) (neo-Hookean + the Mooney–Rivlin correction).
* Spring: the same τ at b_k = λ_k². Dashpot: S_k = c_d [λ/E Σ_m Ė_m + 2 μ/E Ė_k],
  Ė_k = λ_k λ̇_k; then the traction-free conditions are linear in the lateral stretch rates, which
  become state variables (ln λ_lat) with rates from a linear solve.
* Nominal stress P_k = τ_k/λ_k + λ_k S_k (all branches summed); Cauchy σ_k = λ_k P_k / J.

Sections: "plane-strain" (λ_z = 1, P_xx = 0), "axisymmetric" (x = r, z = hoop, λ_r = λ_θ by
symmetry, P_rr = 0: the 3D uniaxial test), "plane-stress" (P_xx = P_zz = 0 solved as a 2D
system, not assuming the symmetry — the test checks it reproduces the axisymmetric curve).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from rheosim.errors import ModelError
from rheosim.physics.finite_strain import FiniteLaw

SECTIONS = ("plane-strain", "plane-stress", "axisymmetric")
RTOL = 1e-10


@dataclass(frozen=True)
class ReferenceCurve:
    """The reference's output at the requested times (arrays of shape (m,)).

    time in s; stretch_x, stretch_y, stretch_z the principal stretches (x lateral, y axial,
    z out of plane/hoop); P_yy the nominal (first Piola–Kirchhoff) axial stress in Pa; sigma_yy
    the Cauchy axial stress in Pa (negative in compression).
    """

    time: np.ndarray
    stretch_x: np.ndarray
    stretch_y: np.ndarray
    stretch_z: np.ndarray
    P_yy: np.ndarray
    sigma_yy: np.ndarray


def _tau(b, mu, lam, w):
    """Principal Kirchhoff stresses (3,) of the elastic law at principal b (3,)."""
    I1 = b.sum()
    I2 = b[0] * b[1] + b[1] * b[2] + b[2] * b[0]
    lnI3 = np.log(b).sum()
    t = mu * (b - 1.0) + 0.5 * lam * lnI3
    if w:
        j23, j13 = np.exp(-2.0 * lnI3 / 3.0), np.exp(-lnI3 / 3.0)
        t = t + w * mu * (b * j23 * (I1 - b) - (2.0 / 3.0) * j23 * I2 - j13 * b + j13 * I1 / 3.0)
    return t


class _Point:
    """The law's constants in principal form and the stress at a material point."""

    def __init__(self, law: FiniteLaw) -> None:
        g = law.poisson
        self.l1, self.m1 = g / ((1 + g) * (1 - 2 * g)), 1.0 / (2 * (1 + g))
        self.E = np.asarray(law.model.E, dtype=float)
        self.c = np.asarray(law.model.c, dtype=float)
        self.gamma, self.spring, self.dashpot = g, law.model.spring, law.model.dashpot
        self.w = law.stiffening.w

    def branch_tau(self, lam, ev):
        """(n_branches, 3) Kirchhoff stresses at stretches lam (3,), log viscous strains ev."""
        b = lam[None, :] ** 2 * np.exp(-2.0 * ev)
        return np.array([_tau(b[i], self.m1 * E, self.l1 * E, self.w)
                         for i, E in enumerate(self.E)]).reshape(len(self.E), 3)

    def nominal(self, lam, ev, rate=None):
        """P_k (3,) = Σ τ_k/λ_k + λ_k S_k; ``rate`` = λ̇ (3,) for the dashpot."""
        tau = self.branch_tau(lam, ev).sum(axis=0)
        if self.spring > 0.0:
            tau = tau + _tau(lam**2, self.m1 * self.spring, self.l1 * self.spring, self.w)
        P = tau / lam
        if self.dashpot > 0.0 and rate is not None:
            Ed = lam * rate
            P = P + lam * self.dashpot * (self.l1 * Ed.sum() + 2.0 * self.m1 * Ed)
        return P

    def viscous_rate(self, lam, ev):
        """ε̇_v (n_branches, 3) = (1/c)[(1+γ) τ − γ tr τ]."""
        tau = self.branch_tau(lam, ev)
        g = self.gamma
        return ((1 + g) * tau - g * tau.sum(axis=1, keepdims=True)) / self.c[:, None]


def _section_kind(section) -> str:
    kind = getattr(section, "kind", section)
    if kind not in SECTIONS:
        raise ModelError(f"section must be one of {SECTIONS}, got {section!r}")
    return kind


def _stretches(kind, lam_y, u):
    """(λ_x, λ_y, λ_z) from the axial stretch and the lateral unknowns u (ln λ)."""
    if kind == "plane-strain":
        return np.array([np.exp(u[0]), lam_y, 1.0])
    if kind == "axisymmetric":
        return np.array([np.exp(u[0]), lam_y, np.exp(u[0])])
    return np.array([np.exp(u[0]), lam_y, np.exp(u[1])])


def _free(kind):
    """Indices of the traction-free components (the equations) for each section."""
    return [0, 2] if kind == "plane-stress" else [0]


def uniaxial_compression(law: FiniteLaw, section, stretch: Callable[[float], float],
                         times: Sequence[float], stretch_rate: Callable[[float], float] | None
                         = None, breaks: Sequence[float] = ()) -> ReferenceCurve:
    """Homogeneous uniaxial compression (or tension) of a material point, lateral faces free.

    Parameters
    ----------
    law : the finite-strain law.
    section : "plane-strain", "plane-stress" or "axisymmetric" (or an object with ``.kind``).
    stretch : λ_y(t), the axial stretch (dimensionless, λ_y(times[0]) = 1).
    times : output times in s, increasing; the integration starts at times[0] from rest.
    stretch_rate : dλ_y/dt (1/s); needed only with a dashpot; default a complex-step derivative
        of ``stretch`` (if it accepts complex t) or a central difference.
    breaks : times where the stretch rate jumps (ramp ends): the integration restarts there.

    Returns
    -------
    :class:`ReferenceCurve`.
    """
    kind = _section_kind(section)
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
        raise ModelError("times must be an increasing 1D sequence of at least two times")
    if abs(float(stretch(times[0])) - 1.0) > 1e-12:
        raise ModelError(f"the reference starts from rest: stretch(times[0]) must be 1, got "
                         f"{float(stretch(times[0]))!r}")
    pb = _Problem(law, kind, stretch,
                  stretch_rate if stretch_rate is not None else _derivative(stretch))
    z0 = np.zeros(pb.size)
    edges = np.unique(np.concatenate([[times[0], times[-1]],
                                      [b for b in breaks if times[0] < b < times[-1]]]))
    out_t, out_z = [times[:1]], [z0[:, None]]
    for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
        wanted = times[(times > t0) & (times <= t1)]
        sol = solve_ivp(pb.rhs, (t0, t1), z0, method="Radau", t_eval=np.union1d(wanted, [t1]),
                        rtol=RTOL, atol=1e-12)
        if not sol.success:
            raise ModelError(f"reference ODE failed: {sol.message}")
        keep = np.isin(sol.t, wanted)
        out_t.append(sol.t[keep])
        out_z.append(sol.y[:, keep])
        z0 = sol.y[:, -1]
    t_all, z_all = np.concatenate(out_t), np.concatenate(out_z, axis=1)
    lam_all = np.empty((t_all.size, 3))
    P_yy = np.empty(t_all.size)
    for j, (t, z) in enumerate(zip(t_all, z_all.T, strict=True)):
        lam_all[j], P_yy[j] = pb.output(t, z)
    J = lam_all.prod(axis=1)
    return ReferenceCurve(time=t_all, stretch_x=lam_all[:, 0], stretch_y=lam_all[:, 1],
                          stretch_z=lam_all[:, 2], P_yy=P_yy,
                          sigma_yy=lam_all[:, 1] * P_yy / J)


class _Problem:
    """The ODE: state z = (ε_v of every branch (3 each), [ln λ_lat with a dashpot])."""

    def __init__(self, law, kind, stretch, rate_y) -> None:
        self.pt, self.kind, self.stretch, self.rate_y = _Point(law), kind, stretch, rate_y
        self.nb, self.eqs = law.n_branches, _free(kind)
        self.n_u = len(self.eqs)
        self.size = 3 * self.nb + (self.n_u if self.pt.dashpot > 0.0 else 0)
        self.u_guess = np.zeros(self.n_u)

    def lateral(self, lam_y, ev):
        """Without a dashpot: ln λ_lat from P_free(λ; ε_v) = 0 (bracketed scalar root or 2D
        Newton with a central-difference Jacobian), warm-started from the last solution."""
        def res(u):
            return self.pt.nominal(_stretches(self.kind, lam_y, u), ev)[self.eqs]
        u = self.u_guess.copy()
        if self.n_u == 1:
            def f(x):
                return res(np.array([x]))[0]
            lo, hi = u[0] - 0.05, u[0] + 0.05
            while f(lo) * f(hi) > 0:
                lo, hi = lo - 2 * (hi - lo), hi + 2 * (hi - lo)
            u = np.array([brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)])
        else:
            for _ in range(50):
                r = res(u)
                M = np.column_stack([(res(u + 1e-7 * e) - res(u - 1e-7 * e)) / 2e-7
                                     for e in np.eye(2)])
                du = np.linalg.solve(M, -r)
                u = u + du
                if np.max(np.abs(du)) < 1e-14:
                    break
            else:
                raise ModelError("plane-stress reference: lateral stretches not found")
        self.u_guess[:] = u
        return u

    def unpack(self, t, z):
        ev = z[:3 * self.nb].reshape(self.nb, 3)
        lam_y = float(self.stretch(t))
        u = z[3 * self.nb:] if self.pt.dashpot > 0.0 else self.lateral(lam_y, ev)
        return ev, _stretches(self.kind, lam_y, u)

    def rhs(self, t, z):
        ev, lam = self.unpack(t, z)
        dz = [self.pt.viscous_rate(lam, ev).ravel()]
        if self.pt.dashpot > 0.0:
            dz.append(_lateral_rates(self.pt, self.kind, self.eqs, lam, ev, float(self.rate_y(t))))
        return np.concatenate(dz)

    def output(self, t, z):
        """(λ (3,), P_yy) at (t, z)."""
        ev, lam = self.unpack(t, z)
        rate = None
        if self.pt.dashpot > 0.0:
            r_y = float(self.rate_y(t))
            d = _lateral_rates(self.pt, self.kind, self.eqs, lam, ev, r_y)
            rate = lam * _rate_vector(self.kind, d, r_y / lam[1])
        return lam, self.pt.nominal(lam, ev, rate)[1]


def _rate_vector(kind, d_lat, d_y):
    """Logarithmic stretch rates (3,) from the lateral unknowns and the axial one."""
    if kind == "plane-strain":
        return np.array([d_lat[0], d_y, 0.0])
    if kind == "axisymmetric":
        return np.array([d_lat[0], d_y, d_lat[0]])
    return np.array([d_lat[0], d_y, d_lat[1]])


def _lateral_rates(pt, kind, eqs, lam, ev, rate_y):
    """With a dashpot: d ln λ_lat/dt from P_free(λ, λ̇) = 0, linear in the rates (exact solve)."""
    d_y = rate_y / lam[1]
    n_u = len(eqs)

    def res(d):
        return pt.nominal(lam, ev, lam * _rate_vector(kind, d, d_y))[eqs]

    r0 = res(np.zeros(n_u))
    M = np.column_stack([res(e) - r0 for e in np.eye(n_u)])
    return np.linalg.solve(M, -r0)


def _derivative(fun):
    """dλ/dt by complex step when ``fun`` accepts complex t, else a central difference."""
    h = 1e-30
    try:
        probe = complex(fun(1.0 + 1j * h))
        complex_ok = probe.imag != 0.0 or complex(fun(0.5 + 1j * h)).imag != 0.0
    except (TypeError, ValueError):
        complex_ok = False
    if complex_ok:
        return lambda t: complex(fun(t + 1j * h)).imag / h
    return lambda t: (float(fun(t + 1e-6)) - float(fun(t - 1e-6))) / 2e-6
