"""Shape fit: Poisson's ratio γ from the held shape, Σc from the residual shape (§IV-B, Eq. 34).

Order of steps (the paper's, with the finite-measurement-time correction added):

1. γ: bounded 1D minimisation of the RMS marker distance between the measured held shape and
   the simulated one. The held shape depends on γ alone (FE notes): held displacement =
   push depth (V t_p) × unit push field v̂(γ), one quasi-static elastic solve per evaluation.
2. Residual depth: the final marker displacements are fitted, by linear least squares over the
   markers, as s_m · v̂(γ̂) (the whole recovery stays in the pattern v̂: see
   ``rheosim.fe.quasistatic``). s_m is the residual plate depth at the measurement time, m.
3. Finite measurement time: a final shape measured τ_m after release is not yet the limit.
   With a model's stress-free recovery curve ε(T + τ) (``physics.ramp_hold.recovery_strain``),
   κ = ε(T + τ_m)/ε(∞) ≥ 1 and s_∞ = s_m/κ. The recovery curve needs the relaxation rates,
   i.e. a force fit: call :func:`fit_shape` first without a model (κ = 1), fit the force, then
   :func:`correct_viscosity_sum` with the fitted model (cheap: no new FE solve). The curve
   depends on the individual c_i, so for the Σc-constrained story iterate fit-force(Σc) ↔
   correction until Σc settles (``rheosim.fit.pipeline.fit_experiment`` does this).
4. Σc from Eq. 34: s_∞ = ∫_0^T F dt / (Σc · g), so Σc = ∫F dt / (g s_∞), with ∫F dt from the
   measured force by the trapezoid rule (F(0) = 0 assumed if the first sample is later).

Mesh discretization of g (systematic, not in any SE). Every fitted modulus and Σc scales as 1/g
(the force fit's model is linear in g·c), and g converges only to first order in the element
size on a stick plate (plate-edge singularity). The fit answers for the FE model on the given
mesh; to say how far that is from the continuum, g is solved once more on the uniformly refined
mesh (:func:`rheosim.fe.refine.refine_uniform`, same discrete plate) at γ̂:
``g_mesh_change`` = g_refined/g − 1, ``g_extrapolated`` = 2 g_refined − g (first-order
Richardson) and ``mesh_systematic_rel`` = |g/g_extrapolated − 1|, the implied systematic relative
uncertainty of every modulus and of Σc. It is reported beside the statistical SEs, not in them
(they describe the noise only), with a warning when |g_mesh_change| > ``MESH_WARN``.

Finite-time correction uncertainty. κ depends on the recovery model's rates and modulus ratios;
its SE is the delta method through the recovery (free) fit's covariance of log E_i, log c_i
(``correction_se``, gradient by central differences of the analytic recovery curve); it is added
in quadrature to the marker/γ/force SE of Σc (``viscosity_sum_se_uncorrected``).

Standard error of γ (curvature based). The objective is S(γ) = Σ_k r_k(γ)², k over the N = 2m
marker coordinates. For least squares S'' = 2(JᵀJ + Σ_k r_k r_k''); at a good fit the residuals
are zero-mean noise and the second term is negligible, so JᵀJ ≈ S''/2 and the usual
Var(γ̂) = σ² (JᵀJ)⁻¹ becomes Var(γ̂) ≈ 2σ²/S'', with σ² estimated by S(γ̂)/(N − 1). S'' comes from
a central second difference at γ̂ (two extra solves).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import ndtri

from rheosim.errors import DataError, FitError
from rheosim.fe.extrapolate import ORDERS, SAFETY, ContinuumPush, RefinementLevels, richardson
from rheosim.fe.protocol import Protocol
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fit import stats
from rheosim.fit.estimate import Estimate, parameter_unit
from rheosim.fit.markers import (
    GROSS_FRACTION,
    TOLERANCE_NOISE_FACTOR,
    WARN_NOISE_FACTOR,
    MarkerData,
    MarkerProjection,
    marker_noise,
    marker_operator,
    project_markers,
    rms_distance,
)
from rheosim.fit.options import ShapeOptions
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain, residual_strain

#: Step of the central second difference of S(γ) used for the standard error of γ.
CURVATURE_STEP = 2e-3
#: |g_refined/g − 1| above which the result warns that the mesh is too coarse.
MESH_WARN = 0.01
#: Start of the warning issued when the correction's SE exceeds half of it (and 1%).
CORRECTION_WARNING = "the finite-time correction of Σc"
#: Step in log θ of the central differences of log κ (delta method of the correction's SE).
KAPPA_STEP = 1e-4
#: What the constants answer for: the continuum (default), or the FE model on the given mesh
#: (with or without the single-refinement check of g).
MESH_MODES = ("continuum", "as-given", "as-given-unchecked")
#: The continuum correction of v̂ and g is computed at the current γ̂ and held fixed while γ is
#: refitted; it is recomputed at the new γ̂ if γ̂ moved by more than this (it varies slowly with γ).
CONTINUUM_REEVALUATE = 0.01
#: At most this many continuum evaluations (each: one solve per mesh level).
CONTINUUM_MAX_EVALUATIONS = 3
#: Chance that pure marker noise triggers the projection warning.
WARN_PROBABILITY = 0.01
#: γ's mesh uncertainty above this (and above its SE from the markers) warns that the mesh
#: dominates it; above POISSON_MESH_POOR the fit is poor (γ ± 0.04 at 95 % from the mesh alone
#: says little of a material whose γ lies in [0, 0.5))
POISSON_MESH_WARN = 0.005
POISSON_MESH_POOR = 0.02
#: Observed orders of g outside this range warn that the levels are not yet asymptotic.
ORDER_RANGE = (0.3, 2.5)


@dataclass(frozen=True)
class ShapeFit:
    """Result of :func:`fit_shape`. Lengths in m, viscous moduli in Pa·s.

    ``residual_depth_measured`` is s_m (plate residual depth at the measurement time),
    ``residual_depth`` the limit s_∞ = s_m/κ; ``recovery_fraction`` is κ = ε(T+τ_m)/ε(∞) (1 when
    the final shape was measured after complete recovery or no model was given), and
    ``correction`` = Σc/Σc_uncorrected − 1 the relative change of Σc it causes.
    ``g_se`` and ``viscosity_sum_se`` include the propagated uncertainty of γ̂ (g(γ) and the push
    pattern change with γ); ``viscosity_sum_se`` also has the marker noise on s_m, the force
    integral's noise and the finite-time correction's SE ``correction_se`` (in quadrature with
    ``viscosity_sum_se_uncorrected``). ``g_refined``, ``g_mesh_change``, ``g_extrapolated``,
    ``mesh_systematic_rel`` and ``warnings``: the mesh discretization check of the module
    docstring (None when skipped).
    """

    poisson: float
    poisson_se: float
    g: float
    g_se: float
    force_integral: float
    viscosity_sum: float
    viscosity_sum_se: float
    viscosity_sum_uncorrected: float
    residual_depth: float
    residual_depth_measured: float
    recovery_fraction: float
    correction: float
    final_time: float | None
    held_rms: float
    final_rms: float
    n_markers: int
    n_evaluations: int
    wall_time: float
    viscosity_sum_se_uncorrected: float | None = None
    correction_se: float = 0.0
    g_refined: float | None = None
    g_mesh_change: float | None = None
    g_extrapolated: float | None = None
    mesh_systematic_rel: float | None = None
    warnings: tuple[str, ...] = ()
    mesh: str = "as-given"
    poisson_mesh_se: float = 0.0
    g_mesh_se: float = 0.0
    viscosity_sum_mesh_se: float = 0.0
    g_given_mesh: float | None = None
    poisson_given_mesh: float | None = None
    g_levels: tuple[float, ...] = ()
    g_order: float | None = None
    marker_noise: float | None = None
    marker_tolerance: float | None = None
    marker_tolerance_source: str | None = None
    n_projected: int = 0
    max_projection_distance: float = 0.0

    def __post_init__(self) -> None:
        # A ShapeFit rebuilt from its YAML (lists) keeps the tuple type (hashable, immutable).
        object.__setattr__(self, "warnings", tuple(str(w) for w in self.warnings))
        object.__setattr__(self, "g_levels", tuple(float(v) for v in self.g_levels))
        if self.viscosity_sum_se_uncorrected is None:
            object.__setattr__(self, "viscosity_sum_se_uncorrected", self.viscosity_sum_se)

    def to_dict(self) -> dict:
        """Plain floats for YAML output."""
        out = {k: (float(v) if isinstance(v, float | np.floating) else v)
               for k, v in self.__dict__.items()}
        out["n_markers"] = int(self.n_markers)
        out["n_evaluations"] = int(self.n_evaluations)
        out["n_projected"] = int(self.n_projected)
        out["warnings"] = list(self.warnings)
        out["g_levels"] = [float(v) for v in self.g_levels]
        return out

    @property
    def estimates(self) -> dict[str, Estimate]:
        """γ (``poisson``), Σc (``viscosity_sum``) and ``g`` as estimates (SI) with their 95 %
        intervals by :meth:`~rheosim.fit.estimate.Estimate.normal` (SE and mesh uncertainty
        in quadrature)."""
        return {name: Estimate.normal(getattr(self, name), getattr(self, f"{name}_se"),
                                      getattr(self, f"{name}_mesh_se"), parameter_unit(name))
                for name in ("poisson", "viscosity_sum", "g")}

    def interval(self, name: str) -> tuple[float, float]:
        """95 % interval of ``poisson``, ``viscosity_sum`` or ``g`` with the mesh uncertainty.

        Rule: value ± 1.96·√(SE² + u_mesh²), the statistical SE and the mesh's standard
        uncertainty (module docstring of ``rheosim.fe.extrapolate``) combined in quadrature.
        """
        ci = self.estimates[name].ci95
        return (float("nan"), float("nan")) if ci is None else ci


def mesh_check(quasi: QuasiStatic, poisson: float, g: float) -> dict:
    """g on the uniformly refined mesh at ``poisson`` and the implied systematic uncertainty.

    The refined mesh carries the same discrete plate (the x-extent of the plate nodes), contact,
    floor and thickness. Returns the ShapeFit fields ``g_refined`` (m), ``g_mesh_change``,
    ``g_extrapolated`` (m), ``mesh_systematic_rel`` and ``warnings`` (module docstring).
    """
    fine = quasi.refined()
    g_ref = float(fine.plate_force_factor(poisson))
    change = g_ref / g - 1.0
    g_ext = 2.0 * g_ref - g
    warn = []
    if abs(change) > MESH_WARN:
        warn.append(f"refine the mesh: g changes by {100 * change:+.2f}% under uniform refinement "
                    f"(moduli and Σc scale as 1/g; estimated mesh bias "
                    f"{100 * abs(g / g_ext - 1):.1f}%)")
    return {"g_refined": g_ref, "g_mesh_change": change, "g_extrapolated": g_ext,
            "mesh_systematic_rel": abs(g / g_ext - 1.0), "warnings": tuple(warn)}


def force_integral(time: np.ndarray, force: np.ndarray, release_time: float,
                   return_se: bool = False) -> float | tuple[float, float]:
    """∫_0^T F dt in N·s by the trapezoid rule over samples with 0 ≤ t ≤ T (F(0) = 0 prepended).

    With ``return_se`` also its standard error from the force noise: σ_F is estimated without a
    model from the second differences of the samples (white noise gives Var(Δ²F) = 6σ_F²; the
    median absolute deviation ignores the few kinks of the signal), and Var(∫F) = σ_F² Σ w_k²
    with the trapezoid weights w_k.

    Raises DataError when fewer than 2 samples lie in [0, T] or they do not reach T.
    """
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise DataError("time and force must be 1-D arrays of equal length, got "
                        f"{t.shape} and {f.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))):
        raise DataError("time and force must be finite (found NaN or inf)")
    keep = (t >= 0.0) & (t <= release_time * (1 + 1e-12))
    t, f = t[keep], f[keep]
    if t.size < 2 or t[-1] < release_time * (1 - 1e-3):
        raise DataError(
            f"the force samples must cover 0 <= t <= t_p + t_h = {release_time:g} s for Eq. 34; "
            f"they end at {t[-1] if t.size else float('nan'):g} s"
        )
    noisy_f = f
    if t[0] > 0.0:
        t, f = np.concatenate([[0.0], t]), np.concatenate([[0.0], f])
    value = float(np.trapezoid(f, t))
    if not return_se:
        return value
    d2 = np.diff(noisy_f, 2)
    sigma = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / np.sqrt(6.0) if d2.size else 0.0
    w = np.zeros(t.size)
    w[:-1] += 0.5 * np.diff(t)
    w[1:] += 0.5 * np.diff(t)
    if t.size > noisy_f.size:
        w = w[1:]  # the prepended F(0) = 0 is exact
    return value, sigma * float(np.sqrt(np.sum(w * w)))


def recovery_fraction(model: ParallelModel, push_time: float, hold_time: float,
                      final_time: float | None) -> float:
    """κ = ε(T + τ_m)/ε(∞) of the model's stress-free recovery (1 for τ_m = None)."""
    if final_time is None:
        return 1.0
    limit = residual_strain(model, 1.0, push_time, hold_time)
    if limit <= 0.0:
        raise FitError("the recovery model recovers completely (ε(∞) = 0); it cannot explain a "
                       "residual shape — give a model without a parallel spring")
    return float(recovery_strain(model, 1.0, push_time, hold_time, final_time)) / limit


@dataclass(frozen=True)
class _HeldModel:
    """The held-shape model of step 1: held displacement = V t_p · (v̂_mesh(γ) + offset).

    ``offset`` (m, 2) is the continuum correction of v̂ at the markers (0 on the given mesh);
    ``g_ratio`` the continuum correction of g (g = g_ratio · g_mesh(γ)).
    """

    offset: np.ndarray | float = 0.0
    g_ratio: float = 1.0


def _continuum_models(levels: RefinementLevels, gamma: float, points: np.ndarray
                      ) -> tuple[_HeldModel, _HeldModel, ContinuumPush]:
    """Two-term (best) and first-order (for the uncertainty) continuum models at γ."""
    cp = levels.push(gamma, points)
    base_f, base_g = cp.field_levels[0], cp.g_levels[0]
    first_f = richardson(cp.field_levels, ORDERS[:1])
    first_g = float(richardson(np.asarray(cp.g_levels), ORDERS[:1]))
    return (_HeldModel(cp.field - base_f, cp.g / base_g),
            _HeldModel(first_f - base_f, first_g / base_g), cp)


def _check_shape_inputs(options: ShapeOptions, speed, push_time, hold_time):
    """FitError for bad shape-fit options or protocol numbers; γ's search interval."""
    lo, hi = (float(b) for b in options.poisson_bounds)
    if not (-1.0 < lo < hi < 0.5):
        raise FitError("poisson_bounds must satisfy -1 < lower < upper < 0.5, got "
                       f"{options.poisson_bounds}")
    if not (np.isfinite(speed) and speed > 0 and push_time > 0 and hold_time >= 0):
        raise FitError("speed and push_time must be > 0 and hold_time >= 0")
    if options.mesh not in MESH_MODES:
        raise FitError(f"mesh must be one of {MESH_MODES}, got {options.mesh!r}")
    return lo, hi


def _projected_markers(quasi: QuasiStatic, markers: MarkerData, tolerance, size: float,
                       projection: MarkerProjection | None = None) -> MarkerProjection:
    """The markers' initial positions projected onto the body (``projection`` if the caller
    made it already), grossly-outside ones refused."""
    proj = project_markers(quasi.mesh, markers.initial) if projection is None else projection
    if proj.points.shape != markers.initial.shape:
        raise FitError(f"the marker projection has {proj.points.shape[0]} markers, the data "
                       f"{markers.initial.shape[0]}: a projection of other markers")
    if tolerance is not None:
        proj.check(float(tolerance), "experiment.marker_tolerance")
    else:
        proj.check(GROSS_FRACTION * size, f"{GROSS_FRACTION:g} of the body's smaller side, "
                   "before the marker noise is known")
    return proj


def _no_progress(fraction: float) -> None:
    """The progress callback of a fit run without one."""


def _continuum_gamma(levels: RefinementLevels, gamma: float, points, fit_gamma):
    """Refit γ on the continuum models until it moves less than CONTINUUM_REEVALUATE:
    (γ, best model, alternative model, ContinuumPush)."""
    for _ in range(CONTINUUM_MAX_EVALUATIONS):
        best, alt, cp = _continuum_models(levels, gamma, points)
        new = fit_gamma(best)
        moved = abs(new - gamma)
        gamma = new
        if moved < CONTINUUM_REEVALUATE:
            break
    return gamma, best, alt, cp


def fit_shape(  # noqa: PLR0913 -- the data, the test, the options; progress for the CLI bar
    quasi: QuasiStatic,
    markers: MarkerData,
    time: np.ndarray,
    force: np.ndarray,
    protocol: Protocol,
    options: ShapeOptions = ShapeOptions(),
    recovery_model: ParallelModel | None = None,
    recovery_fit=None,
    progress=None,
    projection: MarkerProjection | None = None,
) -> ShapeFit:
    """Fit γ to the held shape and Σc to the residual shape (module docstring, steps 1-4).

    Parameters
    ----------
    quasi : quasi-static solver of the mesh and plate geometry (``QuasiStatic.build``).
    markers : measured marker positions (m) and the final-shape measurement time.
    time, force : (N,) plate force samples, s and N (for ∫F dt of Eq. 34).
    protocol : the test (:class:`rheosim.fe.protocol.Protocol`); must be push-hold (V, t_p and
        t_h enter Eq. 34), else ProtocolError.
    options : poisson_bounds, xatol, mesh, marker_tolerance, levels (:class:`ShapeOptions`).
    recovery_model : model whose recovery curve corrects a final shape measured at a finite time
        (``markers.final_time``); None = no correction (κ = 1).
    recovery_fit : the ForceFit whose model is ``recovery_model`` (its covariance gives
        ``correction_se``); None = correction treated as exact.
    progress : optional callback receiving the completed fraction: after γ on the given mesh,
        after the refinement levels' solves and after γ on them (continuum), at the end.
    projection : the markers' initial positions projected onto ``quasi``'s mesh
        (:func:`rheosim.fit.markers.project_markers`) when the caller has made it; None: made here.

    The fields of ``options``:

    poisson_bounds : search interval of γ. xatol : absolute tolerance on γ.
    mesh : "continuum" (default): γ, g and Σc of the continuum, with the mesh error removed by
        nested refinement and Richardson extrapolation and its remainder estimated (module
        docstring); "as-given": of the FE model on the given mesh (the paper's Tables I-II), with
        g's change under one uniform refinement reported; "as-given-unchecked": the same without
        the refined solve.
    marker_tolerance : how far (m) a marker's initial position may lie outside the body and be
        taken as the nearest boundary point; None = ``TOLERANCE_NOISE_FACTOR`` × the marker
        noise estimated from the held-shape residuals (``rheosim.fit.markers``).
    levels : the refinement levels of ``quasi`` (built here when None; pass them to reuse).

    Returns
    -------
    ShapeFit (γ and its curvature standard error, g at γ̂ with the standard error γ̂ gives it,
    Σc with its standard error from marker noise, γ̂ and force noise, residual depths, correction
    size, RMS shape errors, mesh uncertainties, marker projection).
    """
    t0 = _time.perf_counter()
    protocol.require_push_hold("the shape fit")
    speed, push_time, hold_time = protocol.speed, protocol.push_time, protocol.hold_time
    lo, hi = _check_shape_inputs(options, speed, push_time, hold_time)
    xatol, mesh, marker_tolerance = options.xatol, options.mesh, options.marker_tolerance
    x0, y0, x1, y1 = quasi.mesh.bounding_box
    size = min(x1 - x0, y1 - y0)
    proj = _projected_markers(quasi, markers, marker_tolerance, size, projection)
    W = marker_operator(quasi.mesh, proj.points)
    depth = speed * push_time
    held_disp = markers.held - markers.initial
    n_eval = 0

    def unit_field(gamma: float, model: _HeldModel) -> np.ndarray:
        nonlocal n_eval
        n_eval += 1
        return W @ quasi.push_velocity(gamma, 1.0) + model.offset

    def sse(gamma: float, model: _HeldModel) -> float:
        r = held_disp - depth * unit_field(gamma, model)
        return float(np.sum(r * r))

    def fit_gamma(model: _HeldModel) -> float:
        opt = minimize_scalar(sse, bounds=(lo, hi), args=(model,), method="bounded",
                              options={"xatol": xatol})
        return float(opt.x)

    best = alt = _HeldModel()
    gamma = fit_gamma(best)
    gamma_given = gamma  # the given mesh's γ (its move to the continuum bounds the mesh error)
    cp = None
    tick = progress if progress is not None else _no_progress
    if mesh == "continuum":
        tick(0.15)
        levels = options.levels if options.levels is not None else RefinementLevels.build(quasi)
        tick(0.4)
        gamma, best, alt, cp = _continuum_gamma(levels, gamma, proj.points, fit_gamma)
    tick(0.8)
    s_min = sse(gamma, best)
    h = min(CURVATURE_STEP, 0.5 * (gamma - lo), 0.5 * (hi - gamma))
    curv = (sse(gamma + h, best) - 2.0 * s_min + sse(gamma - h, best)) / h**2
    n_obs = 2 * markers.n
    sigma2 = s_min / max(n_obs - 1, 1)
    gamma_se = float(np.sqrt(2.0 * sigma2 / curv)) if curv > 0 else float("inf")

    w = unit_field(gamma, best)
    g = best.g_ratio * float(quasi.plate_force_factor(gamma))
    final_disp = markers.final - markers.initial

    def depth_of(wk: np.ndarray) -> float:
        return float(np.sum(final_disp * wk)) / float(np.sum(wk * wk))

    ww = float(np.sum(w * w))
    s_m = depth_of(w)
    if s_m <= 0.0:
        raise FitError("the final shape shows no residual deformation along the push pattern "
                       f"(fitted residual depth {s_m:.3g} m); Σc (Eq. 34) needs a residual shape")
    r_final = final_disp - s_m * w
    s_m_se = float(np.sqrt(np.sum(r_final**2) / max(n_obs - 1, 1) / ww))
    # γ's uncertainty reaches g and, through the push pattern, s_m: propagate it (the same
    # γ̂ ± h solves as the curvature, cached by the quasi-static solver).
    g_p = best.g_ratio * quasi.plate_force_factor(gamma + h)
    g_n = best.g_ratio * quasi.plate_force_factor(gamma - h)
    g_se = abs(g_p - g_n) / (2 * h) * gamma_se
    dlog_gs = (np.log(g_p * depth_of(unit_field(gamma + h, best)))
               - np.log(g_n * depth_of(unit_field(gamma - h, best)))) / (2 * h)
    # δlog Σc = −(k δγ + a), a = wᵀ(e_f − e_0)/(wᵀw s_m) the direct marker noise of s_m. The
    # initial-position noise e_0 enters both δγ and a, so Cov(δγ, a) = σ_0² J_γᵀw /(J_γᵀJ_γ wᵀw s_m)
    # with J_γ = V t_p ∂w/∂γ and σ_0² = half the residual variance (equal noise in every shape).
    J_g = depth * (unit_field(gamma + h, best) - unit_field(gamma - h, best)) / (2 * h)
    cov_ga = 0.5 * sigma2 * float(np.sum(J_g * w)) / (float(np.sum(J_g * J_g)) * ww * s_m)
    var = (s_m_se / s_m) ** 2 + (dlog_gs * gamma_se) ** 2 + 2 * dlog_gs * cov_ga
    sum_rel_se = float(np.sqrt(max(var, (s_m_se / s_m) ** 2 * 1e-4)))
    F_int, F_int_se = force_integral(time, force, push_time + hold_time, return_se=True)
    sum_rel_se = float(np.hypot(sum_rel_se, F_int_se / F_int))
    sum_unc = F_int / (g * s_m)
    noise = marker_noise(held_disp - depth * w)
    fit = ShapeFit(
        poisson=gamma, poisson_se=gamma_se, g=g, g_se=float(g_se), force_integral=F_int,
        viscosity_sum=sum_unc, viscosity_sum_se=sum_unc * sum_rel_se,
        viscosity_sum_uncorrected=sum_unc, residual_depth=s_m, residual_depth_measured=s_m,
        recovery_fraction=1.0, correction=0.0, final_time=markers.final_time,
        held_rms=rms_distance(markers.held, markers.initial + depth * w),
        final_rms=rms_distance(markers.final, markers.initial + s_m * w),
        n_markers=markers.n, n_evaluations=n_eval, wall_time=0.0,
        viscosity_sum_se_uncorrected=sum_unc * sum_rel_se, mesh=mesh,
        marker_noise=noise, **_projection_fields(proj, marker_tolerance, noise, size),
    )
    if cp is not None:
        gamma_alt = fit_gamma(alt)
        g_alt = alt.g_ratio * float(quasi.plate_force_factor(gamma_alt))
        sum_alt = F_int / (g_alt * depth_of(unit_field(gamma_alt, alt)))
        fit = replace(fit, **_continuum_fields(fit, cp, gamma_alt, g_alt, sum_alt,
                                               float(quasi.plate_force_factor(gamma)),
                                               gamma_given))
    elif mesh == "as-given":
        check = mesh_check(quasi, gamma, g)
        fit = replace(fit, **{**check, "warnings": fit.warnings + check["warnings"]})
    if recovery_model is not None:
        fit = correct_viscosity_sum(fit, recovery_model, protocol, recovery_fit)
    return replace(fit, wall_time=_time.perf_counter() - t0)


def _projection_fields(proj: MarkerProjection, tolerance: float | None, noise: float,
                       size: float) -> dict:
    """Projection tolerance (given or from the noise), its check, and the ShapeFit fields."""
    if tolerance is None:
        tol = max(TOLERANCE_NOISE_FACTOR * noise, 1e-6 * size)
        source = f"{TOLERANCE_NOISE_FACTOR:g} × the marker noise estimated from the held shape"
        proj.check(tol, source)
    else:
        tol, source = float(tolerance), "experiment.marker_tolerance"
    warn = ()
    # Under pure noise the farthest of m outside distances exceeds z·σ with probability ≈
    # 2m(1 − Φ(z)); warn at the z of WARN_PROBABILITY (z ≈ 3.6 for 37 markers).
    z = max(WARN_NOISE_FACTOR, -float(ndtri(WARN_PROBABILITY / (2 * max(proj.distance.size, 1)))))
    if proj.n_projected and proj.max_distance > z * noise:
        warn = (f"{proj.n_projected} markers lay outside the body and were projected onto it, "
                f"the farthest by {proj.max_distance:.3g} m = "
                f"{proj.max_distance / max(noise, 1e-300):.1f} × the marker noise "
                f"({noise:.3g} m): check those markers' positions",)
    return {"n_projected": proj.n_projected, "max_projection_distance": proj.max_distance,
            "marker_tolerance": tol, "marker_tolerance_source": source, "warnings": warn}


def _continuum_fields(fit: ShapeFit, cp: ContinuumPush, gamma_alt: float, g_alt: float,
                      sum_alt: float, g_given: float, gamma_given: float) -> dict:
    """Mesh uncertainties and the levels' figures. g's: SAFETY × (two-term − first-order
    extrapolation), which tests/fit/test_continuum.py bounds against references 4-16 × finer.
    γ's: that and the whole move of γ from the given mesh to the continuum in quadrature. The
    marker field converges far less regularly than g: on a 3 × 20 mesh of the clay block (cells
    13 × 1 mm) the three levels look asymptotic (observed orders 1.1 for v̂ and 1.0 for g), yet
    the extrapolation moved γ from 0.314 to 0.358, away from the continuum's 0.290, with a
    two-term spread of 0.001; with the move as its uncertainty the interval holds the
    continuum's γ on every mesh from 3 to 40 cells across (tests/fit/test_shape_coarse.py),
    and on a mesh fine enough the move is small anyway (0.007 on 20 × 20)."""
    g_mesh = SAFETY * abs(fit.g - g_alt)
    poisson_mesh = float(np.hypot(SAFETY * abs(fit.poisson - gamma_alt),
                                  fit.poisson - gamma_given))
    order = cp.g_order
    warn = list(fit.warnings)
    if poisson_mesh > POISSON_MESH_WARN and poisson_mesh > fit.poisson_se:
        warn.append("the mesh dominates γ's uncertainty: γ moved by "
                    f"{fit.poisson - gamma_given:+.3f} from the given mesh to the continuum "
                    "(γ's SE from the markers "
                    f"{fit.poisson_se:.2g}); refine the config's mesh")
    if g_mesh > MESH_WARN * fit.g:
        warn.append(f"the continuum extrapolation of g is uncertain by {100 * g_mesh / fit.g:.1f}%"
                    " (moduli and Σc scale as 1/g): refine the config's mesh")
    if not (ORDER_RANGE[0] <= order <= ORDER_RANGE[1]):
        warn.append(f"g's observed convergence order over the mesh levels is {order:.2f}, "
                    f"outside [{ORDER_RANGE[0]}, {ORDER_RANGE[1]}]: the mesh may be too coarse "
                    "for the extrapolation; refine the config's mesh")
    return {"poisson_mesh_se": poisson_mesh, "poisson_given_mesh": gamma_given,
            "g_mesh_se": g_mesh,
            "viscosity_sum_mesh_se": SAFETY * abs(fit.viscosity_sum - sum_alt),
            "mesh_systematic_rel": g_mesh / fit.g, "g_given_mesh": g_given,
            "g_levels": cp.g_levels, "g_order": order,
            "g_refined": g_given * cp.g_levels[1] / cp.g_levels[0],
            "g_mesh_change": cp.g_levels[1] / cp.g_levels[0] - 1.0,
            "g_extrapolated": fit.g, "warnings": tuple(warn)}


def correct_viscosity_sum(fit: ShapeFit, recovery_model: ParallelModel, protocol: Protocol,
                          recovery_fit=None) -> ShapeFit:
    """Apply the finite-measurement-time correction of step 3 with ``recovery_model``.

    ``protocol``: the push-hold test (its t_p and t_h; ProtocolError for other protocols).

    Recomputes κ, s_∞ = s_m/κ and Σc = ∫F dt/(g s_∞) from the uncorrected values (so it can be
    called repeatedly in an iteration); no FE solve. With ``recovery_fit`` (a ForceFit whose
    ``model`` is ``recovery_model``) the correction's SE is propagated from its covariance
    (module docstring) into ``correction_se`` and ``viscosity_sum_se``.
    """
    protocol.require_push_hold("the finite-time correction of Σc")
    push_time, hold_time = protocol.push_time, protocol.hold_time
    kappa = recovery_fraction(recovery_model, push_time, hold_time, fit.final_time)
    s_inf = fit.residual_depth_measured / kappa
    vsum = fit.force_integral / (fit.g * s_inf)
    rel_unc = fit.viscosity_sum_se_uncorrected / fit.viscosity_sum_uncorrected
    rel_kappa = 0.0
    if recovery_fit is not None and fit.final_time is not None:
        rel_kappa = kappa_log_se(recovery_fit, push_time, hold_time, fit.final_time)
    correction = vsum / fit.viscosity_sum_uncorrected - 1.0
    warn = [w for w in fit.warnings if not w.startswith(CORRECTION_WARNING)]
    if kappa * rel_kappa > 0.5 * abs(correction) and kappa * rel_kappa > 0.01:
        warn.append(f"{CORRECTION_WARNING} is poorly determined: {100 * correction:+.1f}% ± "
                    f"{100 * kappa * rel_kappa:.1f}% (the recovery fit's slow layer is uncertain;"
                    " measure the final shape later, hold longer, or give a recovery history)")
    mesh_rel = fit.viscosity_sum_mesh_se / fit.viscosity_sum
    return replace(fit, residual_depth=s_inf, recovery_fraction=kappa, viscosity_sum=vsum,
                   viscosity_sum_se=vsum * float(np.hypot(rel_unc, rel_kappa)),
                   viscosity_sum_mesh_se=vsum * mesh_rel,
                   correction=correction, correction_se=kappa * rel_kappa, warnings=tuple(warn))


def kappa_log_se(recovery_fit, push_time: float, hold_time: float, final_time: float) -> float:
    """SE of log κ (κ = ε(T+τ_m)/ε(∞)) by the delta method through a ForceFit's covariance.

    Parameters
    ----------
    recovery_fit : ForceFit (``values`` = E_1..E_n, c_1..c_n[, c_d] in its canonical order,
        ``standard_errors`` and ``correlation`` give Cov(θ)).
    push_time, hold_time, final_time : t_p, t_h and τ_m in s.

    Returns
    -------
    SE of log κ (dimensionless); Σc ∝ κ, so this is also the correction's relative share of
    Σc's relative SE. Gradient ∂log κ/∂log θ by central differences (step ``KAPPA_STEP``).
    """
    values = np.asarray(recovery_fit.values, dtype=float)
    se = np.asarray(recovery_fit.standard_errors, dtype=float)
    if not np.all(np.isfinite(se)):
        return float("inf")
    n = recovery_fit.model.n
    dashpot = "c_d" in recovery_fit.parameter_names
    base = recovery_fit.model

    def log_kappa(logv: np.ndarray) -> float:
        v = np.exp(logv)
        m = ParallelModel(E=tuple(v[:n]), c=tuple(v[n:2 * n]),
                          dashpot=float(v[2 * n]) if dashpot else 0.0, spring=base.spring)
        return float(np.log(recovery_fraction(m, push_time, hold_time, final_time)))

    lv = np.log(values)
    grad = np.empty(values.size)
    for k in range(values.size):
        step = np.zeros(values.size)
        step[k] = KAPPA_STEP
        grad[k] = (log_kappa(lv + step) - log_kappa(lv - step)) / (2 * KAPPA_STEP)
    rel = se / values
    cov_log = stats.covariance_from(recovery_fit.correlation, rel)
    return float(np.sqrt(max(float(stats.linear_covariance(grad, cov_log)[0, 0]), 0.0)))
