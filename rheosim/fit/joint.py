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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from rheosim.errors import FitError
from rheosim.fit.force import ForceFit, surrogate_force
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain, residual_strain


@dataclass(frozen=True)
class JointFit:
    """Joint fit result: both errors are reported (force in N², N; shape as a relative error)."""

    model: ParallelModel
    weight: float
    force_cost: float
    force_rmse: float
    residual_depth_model: float
    residual_depth_target: float
    residual_depth_error: float
    objective: float

    def to_dict(self) -> dict:
        return {
            "E": [float(v) for v in self.model.E],
            "c": [float(v) for v in self.model.c],
            "dashpot": float(self.model.dashpot),
            "weight": float(self.weight),
            "force_cost_N2": float(self.force_cost),
            "force_rmse_N": float(self.force_rmse),
            "residual_depth_model_m": float(self.residual_depth_model),
            "residual_depth_target_m": float(self.residual_depth_target),
            "residual_depth_error": float(self.residual_depth_error),
            "objective": float(self.objective),
        }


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
) -> JointFit:
    """Minimise the joint objective of the module docstring over log E_i, log c_i (log c_d).

    Parameters
    ----------
    force_fit : a force fit of the data (start point; gives g, speed, t_p, t_h, layer count).
    time, force : (N,) force samples, s and N (samples with t ≤ t_p + t_h are used).
    residual_depth : measured residual depth s_m in m at ``final_time`` (s after release; None =
        complete recovery). weight : λ in [0, 1]. start : optional start model (default the
        force fit's model).
    """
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
    return JointFit(
        model=m, weight=float(weight), force_cost=float(r @ r),
        force_rmse=float(np.sqrt(np.mean(r * r))), residual_depth_model=s,
        residual_depth_target=float(residual_depth),
        residual_depth_error=(s - residual_depth) / residual_depth, objective=2.0 * res.cost,
    )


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
