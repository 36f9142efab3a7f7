"""Dual-moduli fit (§V-B, Table II): loading viscosities from the force, unloading from the shape.

A dual-moduli branch has viscosity c_i⁺ = c_i + α_i up to the end of holding and
c_i⁻ = c_i − α_i after it (Eqs. 35-37). The force up to release sees only c⁺, so the free force
fit fixes E_i and c_i⁺. After release the residual depth (plate residual displacement along the
push pattern v̂, see ``rheosim.fe.quasistatic``) is

    s(∞) = Σ_i c_i⁻ x_i / Σ_i c_i⁻,   x_i = (1/c_i⁺) ∫_0^T σ_i dt   (at strain rate V: m),

a weighted mean of the branch viscous displacements x_i with weights ∝ c_i⁻ (a parallel dashpot
joins with x_d = V t_p). Hence s(∞) must lie strictly between min x_i and max x_i (else FitError),
and for n ≥ 2 the final shape fixes only the ratios of the c_i⁻: a one-parameter (scale) family
for n = 2 and more freedom for larger n.

Rule that picks one member ("min-log-drop"): the smallest change in log-viscosity among the
members whose viscosities only drop after release,
    minimise Σ_i (log c_i⁻ − log c_i⁺)²  subject to  c_i⁻ ≤ c_i⁺ (α_i ≥ 0)
                                           and  s_model(τ_m) = s_measured,
where s_model(τ_m) is the model's residual depth at the time τ_m after release at which the final
shape was measured (``physics.ramp_hold.recovery_strain``, exact stress-free recovery), or s(∞)
when the recovery was complete. α_i ≥ 0 is the sign pattern of the paper's Table II (a viscosity
that drops on release, the physical reading of "dual moduli"); without it the minimal change
splits the needed change of the weight ratio symmetrically and so gives one branch c⁻ > c⁺
(α < 0) by construction. With α ≥ 0 only the branches on the wrong side of the target (whose
weight must shrink) change; for complete recovery and n = 2 that is one branch, in closed form.
Matching at τ_m rather than at ∞ accounts for a member that has not finished recovering; the
result reports how far its recovery still has to go.

``remaining_recovery`` = (s_model(τ_m) − s(∞))/s(∞) may be negative: at release the springs
unload at once to the E-weighted mean of the branch viscous strains, Σ E_i x_i/Σ E_i, and the
depth then creeps monotonically (n = 2: one exponential) to the c⁻-weighted mean s(∞). When the
springback undershoots s(∞), the depth still grows after τ_m (negative remaining recovery) —
a property of the model, not a sign slip (tests/fit/test_dual_unit.py checks both signs
against the modal solution).

When a recovery time history (residual depth s(τ_k) at several times after release) is given,
the c_i⁻ are instead fitted to it by least squares (log c_i⁻, bounded), starting from the rule's
member, and the rule is not used.

Standard errors (delta method through the residual constraint). The rule's member is a function
z(p) of the inputs p = (log E_i, log c_i⁺[, log c_d⁺], log s_m): the free force fit's
parameters and the measured residual depth. With Cov(p) = blockdiag(Cov(log θ) of the force fit,
(SE(s_m)/s_m)²) (independent: the force and the final shape are separate measurements; g's
share through γ̂ is in both and neglected), Cov(q) = G Cov(p) Gᵀ for q = (c_i⁻, α_i) with
G = ∂q/∂p by central differences (step ``SE_STEP``) of the rule re-solved at p ± h e_j
(c⁻ = c⁺ e^z, α = (c⁺ − c⁻)/2). This holds while the set of branches on the bound α_i = 0
stays the same; where it changes within the step, no SE is given. An α_i on the bound itself
(the rule keeps c_i⁻ = c_i⁺) has a one-sided distribution: no SE either. Each reason is stated
in ``se_note``. For n ≥ 2 the final shape fixes only the ratios of the c_i⁻, so these SEs are
those of the rule's member (how it moves with the data), not an identification of each α_i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize

from rheosim.errors import FitError
from rheosim.fit import stats
from rheosim.fit.estimate import Estimate, to_block
from rheosim.fit.force import ForceFit
from rheosim.fit.stats import rmse
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import hold_end_viscous_strains, recovery_strain, residual_strain

#: Bound on |log c_i⁻ − log c_i⁺| (a factor e^20 ≈ 5e8).
MAX_LOG_CHANGE = 20.0
#: Step in the log inputs of the central differences of the rule's member (standard errors).
SE_STEP = 1e-3
#: z_i = log(c_i⁻/c_i⁺) above −BOUND_TOL counts as on the bound α_i = 0.
BOUND_TOL = 1e-7
#: The rules that pick the unloading viscosities, as reported in ``DualFit.to_dict``.
RULES = {
    "min-log-drop": "smallest sum of (log c_i- - log c_i+)^2 subject to c_i- <= c_i+ "
                    "(alpha_i >= 0: viscosity only drops after release, Table II's signs) and "
                    "the residual depth at the final-shape time",
    "recovery-history": "least-squares fit of log c_i- to the recovery history (data decide, "
                        "no sign constraint), started from the min-log-drop member",
}


@dataclass(frozen=True)
class DualFit:
    """Dual-moduli parameters (Table II layout) and how the residual shape is met.

    model : ParallelModel with c = (c⁺ + c⁻)/2 and alpha = (c⁺ − c⁻)/2 (Pa·s).
    branch_depths : x_i in m (the residual depth a branch alone would leave).
    residual_depth_target / residual_depth_model : measured and modelled residual depth at
        ``final_time`` (s after release; None = complete recovery), m.
    residual_depth_limit : the model's s(∞), m; ``remaining_recovery`` = s_model(τ_m) − s(∞) as a
        fraction of s(∞) (≈ 0 when the member had finished recovering at τ_m).
    rule : "min-log-drop" (module docstring) or "recovery-history".
    unloading_c_se, alpha_se : SEs of c_i⁻ and α_i (Pa·s; branches then the dashpot, as
        ``unloading_c``), None where none can be given (an α_i on its bound 0: its c_i⁻ = c_i⁺
        keeps an SE); ``se_note`` says how or why not.
    """

    model: ParallelModel
    loading_c: np.ndarray
    unloading_c: np.ndarray
    branch_depths: np.ndarray
    residual_depth_target: float
    residual_depth_model: float
    residual_depth_limit: float
    remaining_recovery: float
    final_time: float | None
    rule: str
    history_rmse: float | None = None
    unloading_c_se: tuple[float | None, ...] = ()
    alpha_se: tuple[float | None, ...] = ()
    se_note: str = ""

    @property
    def estimates(self) -> dict[str, Estimate]:
        """α_i and the unloading viscosities c_i⁻ (``alpha1``…, ``unloading_c1``…; the
        dashpot's ``alpha_d``, ``unloading_c_d`` when the model has one), Pa·s, with the SEs
        of the delta method (None where none can be given, see ``se_note``); no intervals."""
        n = self.model.n
        names = [str(i) for i in range(1, n + 1)] + (["_d"] if self.unloading_c.size > n else [])
        alpha = [*self.model.alpha, self.model.dashpot_alpha][:len(names)]
        out = {}
        for prefix, values, ses in (("alpha", alpha, self.alpha_se),
                                    ("unloading_c", self.unloading_c, self.unloading_c_se)):
            ses = tuple(ses) or (None,) * len(names)
            for k, v, se in zip(names, values, ses, strict=False):
                out[prefix + k] = Estimate(float(v), None if se is None else float(se), None,
                                           "Pa·s")
        return out

    def to_dict(self) -> dict:
        return {
            "E": [float(v) for v in self.model.E],
            "c": [float(v) for v in self.model.c],
            "alpha": [float(v) for v in self.model.alpha],
            "dashpot": float(self.model.dashpot),
            "dashpot_alpha": float(self.model.dashpot_alpha),
            "loading_c": [float(v) for v in self.loading_c],
            "unloading_c": [float(v) for v in self.unloading_c],
            "branch_depths_m": [float(v) for v in self.branch_depths],
            "residual_depth_target_m": float(self.residual_depth_target),
            "residual_depth_model_m": float(self.residual_depth_model),
            "residual_depth_limit_m": float(self.residual_depth_limit),
            "remaining_recovery": float(self.remaining_recovery),
            "final_time_s": None if self.final_time is None else float(self.final_time),
            "rule": self.rule,
            "rule_description": RULES[self.rule],
            "history_rmse_m": None if self.history_rmse is None else float(self.history_rmse),
            "unloading_c_se": [None if v is None else float(v) for v in self.unloading_c_se],
            "alpha_se": [None if v is None else float(v) for v in self.alpha_se],
            "se_note": self.se_note,
            "parameters": to_block(self.estimates),
        }


def dual_model(loading: ParallelModel, unloading_c: np.ndarray) -> ParallelModel:
    """Dual-moduli model with loading viscosities of ``loading`` and unloading ``unloading_c``.

    ``unloading_c`` holds c_i⁻ for the n branches (and the dashpot's last, if ``loading`` has one).
    """
    cp = np.asarray(loading.c, dtype=float)
    cm = np.asarray(unloading_c, dtype=float)
    n = loading.n
    d_p, d_m = loading.dashpot, (float(cm[n]) if loading.dashpot > 0 else 0.0)
    return ParallelModel(E=loading.E, c=tuple((cp + cm[:n]) / 2), alpha=tuple((cp - cm[:n]) / 2),
                         dashpot=(d_p + d_m) / 2, dashpot_alpha=(d_p - d_m) / 2,
                         spring=loading.spring)


def fit_dual(
    force_fit: ForceFit,
    residual_depth: float,
    final_time: float | None = None,
    recovery_time: np.ndarray | None = None,
    recovery_depth: np.ndarray | None = None,
    residual_depth_se: float = 0.0,
) -> DualFit:
    """Choose the unloading viscosities c_i − α_i that reproduce the residual shape.

    Parameters
    ----------
    force_fit : the free force fit (gives E_i and c_i + α_i; its speed, t_p, t_h are used).
    residual_depth : measured residual depth s_m in m at ``final_time`` (``ShapeFit.
        residual_depth_measured``).
    final_time : s after release at which s_m was measured; None = complete recovery.
    recovery_time, recovery_depth : optional recovery history, s after release and residual depth
        in m; when given, the c_i⁻ are fitted to it (module docstring). Leave out τ = 0: the
        model's elastic spring-back at release is instantaneous, a measured one is not.
    residual_depth_se : SE of s_m in m (0 = exact); with the force fit's covariance it gives the
        standard errors of c_i⁻ and α_i (module docstring).

    Raises
    ------
    FitError when the residual depth cannot be reached by any choice of c⁻ (outside the range of
    the branch depths), or the model has a parallel spring (complete recovery).
    """
    lo = force_fit.model.loading()
    V, tp, th = force_fit.speed, force_fit.push_time, force_fit.hold_time
    s_target = float(residual_depth)
    z, x, cp, depth_at, model_of = _rule_member(lo, V, tp, th, s_target, final_time)
    rule, hist_rmse = "min-log-drop", None
    if recovery_time is not None or recovery_depth is not None:
        tau = np.asarray(recovery_time, dtype=float)
        obs = np.asarray(recovery_depth, dtype=float)
        if tau.shape != obs.shape or tau.ndim != 1 or tau.size < cp.size:
            raise FitError(f"recovery history needs >= {cp.size} (time, depth) pairs of equal "
                           f"length, got {tau.shape} and {obs.shape}")
        if np.any(tau < 0) or not np.all(np.isfinite(obs)):
            raise FitError("recovery history times must be >= 0 s after release and depths finite")
        scale = float(np.max(np.abs(obs)))
        fit = least_squares(lambda zz: (depth_at(zz, tau) - obs) / scale, z,
                            bounds=(-MAX_LOG_CHANGE, MAX_LOG_CHANGE), method="trf",
                            x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12)
        z, rule = fit.x, "recovery-history"
        hist_rmse = rmse(depth_at(z, tau), obs)  # RMSE_NAMES["recovery-history"]
    m = model_of(z)
    s_model = float(depth_at(z, final_time))
    s_inf = float(depth_at(z, None))
    if rule == "min-log-drop":
        c_se, a_se, note = _rule_standard_errors(force_fit, z, s_target, residual_depth_se,
                                                 final_time)
    else:
        c_se, a_se = (None,) * cp.size, (None,) * cp.size
        note = ("no standard errors for the recovery-history rule: the noise of the history "
                "is not propagated")
    return DualFit(
        model=m, loading_c=cp, unloading_c=cp * np.exp(z), branch_depths=x,
        residual_depth_target=s_target, residual_depth_model=s_model, residual_depth_limit=s_inf,
        remaining_recovery=(s_model - s_inf) / s_inf, final_time=final_time, rule=rule,
        history_rmse=hist_rmse, unloading_c_se=c_se, alpha_se=a_se, se_note=note,
    )


def _rule_member(lo: ParallelModel, V, tp, th, s_target: float, final_time, z_start=None):
    """The min-log-drop member z = log(c⁻/c⁺) for loading model ``lo`` and residual depth
    ``s_target`` (m): returns (z, branch depths x (m), c⁺ (Pa·s), depth_at(z, τ) (m) and
    model_of(z) (the dual-moduli model)). ``z_start``: optional start (else the closed form)."""
    if lo.spring > 0:
        raise FitError("a model with a parallel spring recovers completely; no dual-moduli "
                       "choice gives a residual shape")
    x = hold_end_viscous_strains(lo, V, tp, th)
    cp = np.asarray(lo.c, dtype=float)
    if lo.dashpot > 0:
        x, cp = np.append(x, V * tp), np.append(cp, lo.dashpot)
    if not np.isfinite(s_target) or s_target <= 0:
        raise FitError(f"residual_depth must be a positive depth in m, got {s_target!r}")
    if final_time is None and not (x.min() < s_target < x.max()):
        raise FitError(
            f"the residual depth {s_target:.4g} m is not reachable: a dual-moduli model's residual "
            f"is a weighted mean of the branch depths, which span {x.min():.4g}..{x.max():.4g} m "
            "(give more layers, or check the data)"
        )

    def model_of(z):
        return dual_model(lo, cp * np.exp(z))

    def depth_at(z, tau):
        m = model_of(z)
        if tau is None:
            return residual_strain(m, V, tp, th)
        return recovery_strain(m, V, tp, th, tau)

    # Rule start (closed form for complete recovery): Σ c⁺ e^{z} (x − s) = 0 with z = −b on
    # the side whose weight must shrink and 0 on the other (α ≥ 0: c⁻ ≤ c⁺).
    z0 = np.zeros(cp.size)
    above = x > s_target
    if 0 < above.sum() < above.size:
        pos = np.sum(cp[above] * (x[above] - s_target))
        neg = np.sum(cp[~above] * (s_target - x[~above]))
        b = np.log(neg / pos)  # > 0: shrink the branches below the target; < 0: above it
        z0 = np.where(above, min(b, 0.0), -max(b, 0.0))
    z0 = np.clip(z0 if z_start is None else z_start, -MAX_LOG_CHANGE, 0.0)
    bnd = [(-MAX_LOG_CHANGE, 0.0)] * cp.size
    cons = {"type": "eq", "fun": lambda z: np.atleast_1d(depth_at(z, final_time) / s_target - 1.0)}
    res = minimize(lambda z: float(z @ z), z0, jac=lambda z: 2 * z, constraints=[cons],
                   bounds=bnd, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    z = res.x
    if abs(depth_at(z, final_time) / s_target - 1.0) > 1e-6:
        raise FitError(
            f"no dual-moduli unloading viscosities reproduce the residual depth {s_target:.4g} m "
            f"at {final_time} s after release (branch depths {np.round(x, 9).tolist()} m)"
        )
    return z, x, cp, depth_at, model_of


def _rule_standard_errors(force_fit: ForceFit, z: np.ndarray, s_target: float, s_se: float,
                          final_time) -> tuple[tuple, tuple, str]:
    """SEs of c_i⁻ and α_i (Pa·s) by the delta method of the module docstring, and a note."""
    lo = force_fit.model.loading()
    V, tp, th = force_fit.speed, force_fit.push_time, force_fit.hold_time
    n, has_d = lo.n, "c_d" in force_fit.parameter_names
    none = (None,) * z.size
    values = np.asarray(force_fit.values, dtype=float)
    if np.any(values <= 0) or z.size != n + int(has_d):
        return none, none, ("no standard errors: a force-fit parameter is 0 (a vanished layer "
                            "or dashpot), on the boundary of its range")
    rel = np.asarray(force_fit.standard_errors, dtype=float) / values
    if not np.all(np.isfinite(rel)):
        return none, none, "no standard errors: the force fit's parameters have none (infinite)"
    p0 = np.append(np.log(values), np.log(s_target))
    cov_p = np.zeros((p0.size, p0.size))
    cov_p[:-1, :-1] = np.asarray(force_fit.correlation, dtype=float) * np.outer(rel, rel)
    cov_p[-1, -1] = (float(s_se) / s_target) ** 2
    on_bound = z > -BOUND_TOL

    def member(p):
        e = np.exp(p)
        m = ParallelModel(E=tuple(e[:n]), c=tuple(e[n:2 * n]),
                          dashpot=float(e[2 * n]) if has_d else 0.0)
        zz = _rule_member(m, V, tp, th, float(e[-1]), final_time, z_start=z)[0]
        if not np.array_equal(zz > -BOUND_TOL, on_bound):
            raise FitError("active set changed")
        c_plus = np.exp(p[n:-1])
        return np.concatenate([c_plus * np.exp(zz), 0.5 * c_plus * (1 - np.exp(zz))])

    G = np.empty((2 * z.size, p0.size))
    try:
        for j in range(p0.size):
            d = np.zeros(p0.size)
            d[j] = SE_STEP
            G[:, j] = (member(p0 + d) - member(p0 - d)) / (2 * SE_STEP)
    except FitError:
        return none, none, (
            "no standard errors: the set of branches on the bound alpha_i = 0 (or the "
            f"reachability of the residual depth) changes within a step of {SE_STEP:g} in the "
            "log inputs, so the rule's member is not differentiable there")
    se = np.sqrt(np.clip(np.diag(stats.linear_covariance(G, cov_p)), 0.0, None))
    c_se = tuple(float(v) for v in se[:z.size])  # c⁻ = c⁺ on the bound: smooth, SE valid
    a_se = tuple(None if b else float(v) for b, v in zip(on_bound, se[z.size:], strict=True))
    note = ("delta method through the residual constraint: Cov(c-, alpha) = G Cov(p) G^T, "
            "p = (log E_i, log c_i+, log s_m) with the force fit's covariance and "
            f"SE(s_m)/s_m = {float(s_se) / s_target:.3g}, G by central differences of the "
            "re-solved rule")
    if on_bound.any():
        note += ("; no SE for " + ", ".join(f"alpha_{i + 1}" if i < n else "the dashpot's "
                                            "alpha" for i in np.flatnonzero(on_bound))
                 + ": 0 on the bound alpha >= 0 (the rule keeps c- = c+), a one-sided "
                 "distribution")
    if z.size >= 2:
        note += ("; the final shape fixes only the ratios of the c_i- (n >= 2): these are the "
                 "SEs of the rule's member, not an identification of each alpha_i")
    return c_se, a_se, note
