"""Joint fit (beyond the paper): one objective for the force and the residual shape (§III-D).

For a linear parallel model both the force amplitude and the residual depth are governed by the
c_i (Eqs. 20-21 vs Eq. 27), so honouring both is a compromise. The joint objective, with the
stated weight λ ∈ [0, 1], is

    J(θ) = (1 − λ) · (1/N) Σ_k ((F(t_k; θ) − f_k) / f_peak)²  +  λ · ((s(τ_m; θ) − s_m) / s_m)²,

the mean squared force error relative to the peak force plus the squared relative error of the
residual depth s at the measurement time τ_m (``ShapeFit.residual_depth_measured``; s(τ_m; θ)
from the exact stress-free recovery, or Eq. 27 when the recovery was complete). Using the
residual depth is not a loss against using every marker: with the final marker displacements d
and the unit push field w at the markers, Σ‖d − s w‖² = Σ‖d − s_m w‖² + ‖w‖²(s − s_m)², so the
marker objective is the depth objective plus a constant. λ = 0 is the free force fit, λ → 1 the
Σc-constrained one; :func:`joint_tradeoff` sweeps λ and shows the compromise.

Standard errors of the joint fit (sandwich form; the weights are not inverse variances). With
u = (log E_i, log c_i[, log c_d]) and the stacked, weighted residuals

    ρ(u) = A (m(u) − y),  m = (F(t_1; u), …, F(t_N; u), s(τ_m; u)),  y = (f_1, …, f_N, s_m),
    A = diag(√((1 − λ)/N)/f_peak · 1_N,  √λ/s_m),

û solves ∇J = 2 Kᵀρ = 0 with the joint Jacobian K = ∂ρ/∂u ((N + 1) × p). Perturbing the data
by δy and log g by δ (the force is proportional to g; the depth does not depend on it), the
implicit-function theorem gives H δu = Kᵀ(A' δy − b δ), where H = ∂(Kᵀρ)/∂u = KᵀK + Σ_k ρ_k
∇²ρ_k (the full Hessian of J/2: the compromise leaves residuals that are not small), b =
∂ρ/∂log g = A (F(t; u), 0) and A' = −∂ρ/∂y (A, except ∂ρ_s/∂s_m = −√λ s/s_m² because s_m
also normalises its residual). Hence

    Cov(û) = H⁻¹ Kᵀ (A' Σ_y A' + σ_{log g}² b bᵀ) K H⁻¹,   Σ_y = diag(σ_F² 1_N, σ_s²),

with σ_F the force noise (default: the free force fit's s = √(e(θ)/(N − p))), σ_s the SE of
the measured residual depth and σ_{log g} = SE(g)/g, all independent (the correlation of g and
s_m through γ̂ is neglected). K is analytic in the force rows (Eqs. 31-32) and a central
difference (step ``DEPTH_STEP``) in the depth row; H is a central difference (step
``HESS_STEP``) of Kᵀρ. Cov(θ) = diag(θ) Cov(û) diag(θ) (delta method); intervals in log space.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from rheosim.errors import FitError
from rheosim.fit import stats
from rheosim.fit.estimate import Estimate, from_arrays, to_block
from rheosim.fit.force import ForceFit, force_basis, surrogate_force
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain, residual_strain

#: Step in log θ of the central difference of the residual depth (row of K).
DEPTH_STEP = 1e-4
#: Step in log θ of the central difference of Kᵀρ (the Hessian H).
HESS_STEP = 1e-4


@dataclass(frozen=True)
class JointFit:
    """Joint fit result: both errors are reported (force in N², N; shape as a relative error).

    ``parameter_names``, ``values`` (Pa, Pa·s), ``standard_errors``, ``ci95_low``/``ci95_high``
    (log space) and ``correlation`` as in ``ForceFit``, from the joint covariance of the module
    docstring; ``force_noise`` (N), ``residual_depth_se`` (m) and ``g_se`` (m) are the data
    uncertainties it used. ``r_squared`` of the force, ``n_samples`` force samples.
    """

    model: ParallelModel
    weight: float
    force_cost: float
    force_rmse: float
    residual_depth_model: float
    residual_depth_target: float
    residual_depth_error: float
    objective: float
    parameter_names: tuple[str, ...] = ()
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    standard_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ci95_low: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ci95_high: np.ndarray = field(default_factory=lambda: np.zeros(0))
    correlation: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    r_squared: float = float("nan")
    n_samples: int = 0
    force_noise: float = 0.0
    residual_depth_se: float = 0.0
    g_se: float = 0.0

    @property
    def estimates(self) -> dict[str, Estimate]:
        """name → :class:`~rheosim.fit.estimate.Estimate` (SI, log-space 95 % intervals)."""
        return from_arrays(self.parameter_names, self.values, self.standard_errors,
                           self.ci95_low, self.ci95_high)

    def to_dict(self) -> dict:
        return {
            "E": [float(v) for v in self.model.E],
            "c": [float(v) for v in self.model.c],
            "dashpot": float(self.model.dashpot),
            "weight": float(self.weight),
            "force_cost_N2": float(self.force_cost),
            "force_rmse_N": float(self.force_rmse),
            "r_squared": float(self.r_squared),
            "n_samples": int(self.n_samples),
            "residual_depth_model_m": float(self.residual_depth_model),
            "residual_depth_target_m": float(self.residual_depth_target),
            "residual_depth_error": float(self.residual_depth_error),
            "objective": float(self.objective),
            "parameters": to_block(self.estimates),
            "correlation": np.asarray(self.correlation, dtype=float).tolist(),
            "ci95_method": "log-space",
            "se_method": "sandwich H^-1 K^T (A S_y A + s_log_g^2 b b^T) K H^-1 of the joint "
                         "Jacobian K (force and residual-depth rows with their weights)",
            "force_noise_N": float(self.force_noise),
            "residual_depth_se_m": float(self.residual_depth_se),
            "g_se_m": float(self.g_se),
        }


@dataclass(frozen=True)
class JointErrors:
    """Uncertainties of the joint fit's data: residual_depth_se (m) and g_se (m), 0 = exact;
    force_noise σ_F in N, None = the force fit's √(e(θ)/(N − p))."""

    residual_depth_se: float = 0.0
    g_se: float = 0.0
    force_noise: float | None = None


def _depth(model: ParallelModel, speed, tp, th, final_time) -> float:
    if final_time is None:
        return residual_strain(model, speed, tp, th)
    return float(recovery_strain(model, speed, tp, th, final_time))


def fit_joint(
    force_fit: ForceFit,
    time: np.ndarray,
    force: np.ndarray,
    residual_depth: float,
    final_time: float | None = None,
    weight: float = 0.5,
    start: ParallelModel | None = None,
    errors: JointErrors = JointErrors(),
) -> JointFit:
    """Minimise the joint objective of the module docstring over log E_i, log c_i (log c_d).

    Parameters
    ----------
    force_fit : a force fit of the data (start point; gives g, speed, t_p, t_h, layer count).
    time, force : (N,) force samples, s and N (samples with t ≤ t_p + t_h are used).
    residual_depth : measured residual depth s_m in m at ``final_time`` (s after release; None =
        complete recovery). weight : λ in [0, 1]. start : optional start model (default the
        force fit's model).
    errors : the data's uncertainties (:class:`JointErrors`): residual_depth_se, SE of s_m in m
        (0 = exact); g_se, SE of g in m (0 = exact); force_noise, σ_F in N, default the force
        fit's √(e(θ)/(N − p)) (noise of a fit that is not pulled by the shape).

    Returns
    -------
    JointFit with the standard errors of the module docstring.
    """
    residual_depth_se, g_se, force_noise = (errors.residual_depth_se, errors.g_se,
                                            errors.force_noise)
    if not 0.0 <= weight <= 1.0:
        raise FitError(f"weight must lie in [0, 1], got {weight!r}")
    if not (np.isfinite(residual_depth) and residual_depth > 0):
        raise FitError(f"residual_depth must be a positive depth in m, got {residual_depth!r}")
    g, V, tp, th = force_fit.g, force_fit.speed, force_fit.push_time, force_fit.hold_time
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    keep = (t >= 0) & (t <= (tp + th) * (1 + 1e-12))
    t, f = t[keep], f[keep]
    peak = float(np.max(np.abs(f)))
    m0 = (start or force_fit.model).loading()
    n, has_d = m0.n, m0.dashpot > 0
    x0 = np.log(np.concatenate([m0.E, m0.c, [m0.dashpot] if has_d else []]))
    wf, ws = np.sqrt((1.0 - weight) / t.size), np.sqrt(weight)

    # Bounds: each log parameter within ±40 of its start (a factor e^40 ≈ 2e17), clipped before
    # exp() so that no trial point (or finite-difference step) can overflow.
    lb, ub = x0 - 40.0, x0 + 40.0

    def model_of(x):
        e = np.exp(np.clip(x, lb, ub))
        return ParallelModel(E=tuple(e[:n]), c=tuple(e[n:2 * n]),
                             dashpot=e[2 * n] if has_d else 0.0)

    def residuals(x):
        m = model_of(x)
        rf = (surrogate_force(m, t, g, V, tp) - f) / peak
        rs = (_depth(m, V, tp, th, final_time) - residual_depth) / residual_depth
        return np.append(wf * rf, ws * rs)

    res = least_squares(residuals, x0, method="trf", bounds=(lb, ub), x_scale=1.0, ftol=1e-12,
                        xtol=1e-12, gtol=1e-12, max_nfev=200 * x0.size)
    m = model_of(res.x)
    r = surrogate_force(m, t, g, V, tp) - f
    s = _depth(m, V, tp, th, final_time)
    if force_noise is None:
        force_noise = float(np.sqrt(force_fit.cost / max(force_fit.n_samples - force_fit.n_free,
                                                         1)))
    x = np.clip(res.x, lb, ub)
    cov_log = joint_covariance(x, lambda u: residuals(u), lambda u: _joint_jacobian(
        model_of(u), t, (g, V, tp, th), final_time, (wf / peak, ws / residual_depth), has_d),
        np.append(np.full(t.size, wf / peak * force_noise),
                  ws * s / residual_depth**2 * float(residual_depth_se)),
        np.append(wf / peak * surrogate_force(m, t, g, V, tp), 0.0), float(g_se) / g)
    # Canonical layer order (slowest first, as ForceFit): permute parameters and covariance.
    order = np.argsort(np.exp(x[:n] - x[n:2 * n]))
    perm = np.concatenate([order, n + order, np.arange(2 * n, x.size)])
    x, cov_log = x[perm], cov_log[np.ix_(perm, perm)]
    m = _model(x, n, has_d)
    values = np.exp(x)
    se = np.sqrt(np.clip(np.diag(cov_log), 0.0, None)) * values
    lo_ci, hi_ci = stats.log_interval(values, se, stats.t_quantile(max(t.size - x.size, 1)))
    names = tuple([f"E{i + 1}" for i in range(n)] + [f"c{i + 1}" for i in range(n)]
                  + (["c_d"] if has_d else []))
    sst = float(np.sum((f - f.mean()) ** 2))
    return JointFit(
        model=m, weight=float(weight), force_cost=float(r @ r),
        force_rmse=stats.rmse(r), residual_depth_model=s,
        residual_depth_target=float(residual_depth),
        residual_depth_error=(s - residual_depth) / residual_depth, objective=2.0 * res.cost,
        parameter_names=names, values=values, standard_errors=se, ci95_low=lo_ci,
        ci95_high=hi_ci, correlation=stats.correlation(stats.natural_covariance(values, cov_log)),
        r_squared=1.0 - float(r @ r) / sst if sst > 0 else float("nan"), n_samples=int(t.size),
        force_noise=float(force_noise), residual_depth_se=float(residual_depth_se),
        g_se=float(g_se),
    )


def _joint_jacobian(model, t, test: tuple, final_time, scales: tuple, has_d) -> np.ndarray:
    """K = ∂ρ/∂(log E, log c[, log c_d]): analytic force rows (Eqs. 31-32), depth row by central
    differences (``DEPTH_STEP``). (N + 1, p). test = (g, V, t_p, t_h); scales = (a_f, a_s)."""
    g, V, tp, th = test
    a_f, a_s = scales
    n = model.n
    c = np.asarray(model.c, dtype=float)
    phi, dphi = force_basis(t, model.relaxation_rates, tp)
    dE = g * V * dphi * c
    cols = [dE, g * V * phi * c - dE]
    if has_d:
        cols.append(g * V * model.dashpot * ((t > 0) & (t <= tp)).astype(float)[:, None])
    Kf = a_f * np.column_stack(cols)
    u = np.log(np.concatenate([model.E, c, [model.dashpot] if has_d else []]))
    row = np.empty(u.size)
    for j in range(u.size):
        d = np.zeros(u.size)
        d[j] = DEPTH_STEP
        hi, lo = (_depth(_model(u + sg * d, n, has_d), V, tp, th, final_time) for sg in (1, -1))
        row[j] = a_s * (hi - lo) / (2 * DEPTH_STEP)
    return np.vstack([Kf, row])


def _model(u: np.ndarray, n: int, has_d: bool) -> ParallelModel:
    e = np.exp(u)
    return ParallelModel(E=tuple(e[:n]), c=tuple(e[n:2 * n]), dashpot=e[2 * n] if has_d else 0.0)


def joint_covariance(u, residuals, jacobian, data_sd, g_column, g_rel_se) -> np.ndarray:
    """Cov(û) = H⁻¹ Kᵀ (diag(data_sd²) + g_rel_se² b bᵀ) K H⁻¹ (module docstring).

    Parameters
    ----------
    u : (p,) optimum in log parameters. residuals, jacobian : ρ(u) (M,) and K(u) (M, p).
    data_sd : (M,) standard deviation of each weighted residual from its datum (A' σ_y).
    g_column : (M,) b = ∂ρ/∂log g. g_rel_se : SE(g)/g.

    Returns
    -------
    (p, p) covariance of the log parameters (pseudo-inverse of H for unidentified directions).
    """
    K = jacobian(u)

    def grad(v):
        return jacobian(v).T @ residuals(v)

    H = np.empty((u.size, u.size))
    for j in range(u.size):
        d = np.zeros(u.size)
        d[j] = HESS_STEP
        H[:, j] = (grad(u + d) - grad(u - d)) / (2 * HESS_STEP)
    H = 0.5 * (H + H.T)
    Hinv = np.linalg.pinv(H, rcond=1e-13, hermitian=True)
    Kd = K.T * data_sd  # Kᵀ A' Σ_y^½
    kb = K.T @ g_column
    middle = Kd @ Kd.T + g_rel_se**2 * np.outer(kb, kb)
    return Hinv @ middle @ Hinv


def joint_tradeoff(
    force_fit: ForceFit,
    time: np.ndarray,
    force: np.ndarray,
    residual_depth: float,
    final_time: float | None = None,
    weights: tuple[float, ...] = (0.0, 0.1, 0.5, 0.9, 0.99),
) -> tuple[JointFit, ...]:
    """Joint fits over a sweep of weights λ (each warm-started from the previous): the trade-off
    curve between force error and residual-shape error."""
    out, start = [], None
    for w in weights:
        jf = fit_joint(force_fit, time, force, residual_depth, final_time, w, start)
        out.append(jf)
        start = jf.model
    return tuple(out)
