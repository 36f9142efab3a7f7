"""The paper's estimation steps in order, for one push-hold-release experiment (§IV-B, §V).

1. :func:`~rheosim.fit.shape.fit_shape` without a recovery model: γ from the held shape (and g
   at γ̂), the measured residual depth s_m, the uncorrected Σc (Eq. 34).
2. Free force fit (Table I, first set) with g(γ̂): E_i and c_i (loading viscosities).
3. Σc-constrained force fit (Table I, second set). When the final shape was measured a finite
   time after release, Σc is corrected with the recovery curve of the model that honours it:
   start with the free fit's model, then iterate "correct Σc with the current constrained model
   → refit with that Σc" until Σc changes by less than ``rtol`` (it converges in a few steps,
   because the correction depends only weakly on how Σc is split among the layers).
4. Optionally the dual-moduli fit (Table II) from the free fit and s_m.

Uncertainties carried between the steps: g's SE (from γ̂) into both force fits; the shape fit's
Σc SE — marker, γ̂ and force noise plus the finite-time correction's SE through the free fit's
covariance (``rheosim.fit.shape``) — into the Σc-constrained fit's SEs. The mesh check of g
(systematic, not in the SEs) and its warnings are copied into the force fits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rheosim.errors import FitError
from rheosim.fe.protocol import Protocol
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fit.dual import DualFit, fit_dual
from rheosim.fit.force import ForceFit, fit_force
from rheosim.fit.markers import MarkerData, MarkerProjection
from rheosim.fit.options import FitOptions, ForceErrors, ShapeOptions
from rheosim.fit.shape import ShapeFit, correct_viscosity_sum, fit_shape

#: Relative difference between the shape fit's Σc and the one fit-force settles on, above which
#: the force fit warns.
SUM_CHANGE_WARN = 1e-3
#: Most force fits of the finite-time Σc iteration.
MAX_ITER = 20
#: Relative change of Σc below which the finite-time Σc iteration stops.
SUM_RTOL = 1e-6


@dataclass(frozen=True)
class ExperimentFit:
    """All steps' results: shape (corrected), free and Σc-constrained force fits, dual fit."""

    shape: ShapeFit
    free: ForceFit
    constrained: ForceFit
    dual: DualFit | None
    n_iterations: int

    def to_dict(self) -> dict:
        return {
            "shape": self.shape.to_dict(),
            "free": self.free.to_dict(),
            "constrained": self.constrained.to_dict(),
            "dual": None if self.dual is None else self.dual.to_dict(),
            "n_iterations": int(self.n_iterations),
        }


def fit_experiment(
    quasi: QuasiStatic,
    markers: MarkerData,
    time: np.ndarray,
    force: np.ndarray,
    protocol: Protocol,
    options: FitOptions = FitOptions(),
    dual: bool = False,
    shape_options: ShapeOptions = ShapeOptions(),
) -> ExperimentFit:
    """Run steps 1-4 of the module docstring: :func:`shape_with_correction` (what ``rheosim
    fit-shape`` runs), :func:`fit_force_with_shape` (``rheosim fit-force`` with a shape fit) and
    the dual-moduli fit (``--dual-moduli``). Arguments as in fit_shape and fit_force; the
    protocol must be push-hold."""
    protocol.require_push_hold("the paper's fit pipeline")
    shape, free = shape_with_correction(quasi, markers, time, force, protocol, shape_options,
                                        options)
    constrained, shape, n_iter = _iterate_sum(time, force, shape, protocol, options)
    d = fit_dual(free, shape.residual_depth_measured, markers.final_time) if dual else None
    return ExperimentFit(shape=shape, free=free, constrained=constrained, dual=d,
                         n_iterations=n_iter)


def shape_with_correction(  # noqa: PLR0913 -- fit_shape's inputs and the force options
    quasi: QuasiStatic,
    markers: MarkerData,
    time: np.ndarray,
    force: np.ndarray,
    protocol: Protocol,
    shape_options: ShapeOptions = ShapeOptions(),
    options: FitOptions = FitOptions(),
    progress: Callable[[float], None] | None = None,
    projection: MarkerProjection | None = None,
) -> tuple[ShapeFit, ForceFit]:
    """Steps 1-2: the shape fit and the free force fit whose recovery curve corrects Σc for the
    finite measurement time (``rheosim fit-shape``). Returns (corrected ShapeFit, free ForceFit).

    The free fit carries g's SE (from γ̂) in its standard errors. ``progress`` (optional)
    receives the completed fraction after each step; ``projection`` as in fit_shape.
    """
    shape = fit_shape(quasi, markers, time, force, protocol, shape_options,
                      progress=None if progress is None else lambda f: progress(0.6 * f),
                      projection=projection)
    if progress is not None:
        progress(0.6)
    free = fit_force(time, force, shape.g, protocol, options, shape=shape,
                     errors=ForceErrors(g_se=shape.g_se))
    if progress is not None:
        progress(0.9)
    if markers.final_time is not None:
        # The free fit's recovery curve and covariance give the first Σc and its SE.
        shape = correct_viscosity_sum(shape, free.model, protocol, recovery_fit=free)
    return shape, free


def _iterate_sum(time, force, shape: ShapeFit, protocol: Protocol, options: FitOptions):
    """Σc-fixed fit, re-correcting Σc with the constrained model until it settles.

    Σc's SE stays the one of ``shape`` (its correction SE comes from the free fit's covariance,
    the constrained fit's own covariance does not describe the free recovery curve).
    Returns (ForceFit, the ShapeFit with the final Σc, number of fits).
    """
    se = float(shape.viscosity_sum_se)
    current, n_iter = shape, 0
    for _ in range(MAX_ITER):
        n_iter += 1
        errors = ForceErrors(g_se=shape.g_se,
                             viscosity_sum_se=se * current.viscosity_sum / shape.viscosity_sum)
        fit = fit_force(time, force, shape.g, protocol, options, current.viscosity_sum,
                        shape=shape, errors=errors)
        if shape.final_time is None:
            break
        again = correct_viscosity_sum(current, fit.model, protocol)
        if abs(again.viscosity_sum / current.viscosity_sum - 1.0) < SUM_RTOL:
            break
        current = again
    else:
        raise FitError(f"the finite-time Σc correction did not settle in {MAX_ITER} iterations")
    current = replace(current, viscosity_sum_se=se * current.viscosity_sum / shape.viscosity_sum,
                      correction_se=shape.correction_se)
    warn = list(fit.warnings)
    change = current.viscosity_sum / shape.viscosity_sum - 1.0
    if abs(change) > SUM_CHANGE_WARN:
        warn.append(
            f"Σc was re-corrected for the finite measurement time with the constrained model: "
            f"{current.viscosity_sum:.5g} Pa·s used instead of the shape fit's "
            f"{shape.viscosity_sum:.5g} Pa·s ({100 * change:+.2f}%)")
    fit = replace(fit, viscosity_sum_shape=float(shape.viscosity_sum), warnings=tuple(warn))
    return fit, current, n_iter


def fit_force_with_shape(
    time: np.ndarray,
    force: np.ndarray,
    shape: ShapeFit,
    protocol: Protocol,
    options: FitOptions = FitOptions(),
) -> ForceFit:
    """Σc-fixed force fit (Table I, second set) from a shape fit, as ``rheosim fit-force`` does.

    Uses the shape fit's g, g_se, Σc and Σc's SE (already corrected for the finite measurement
    time with a free fit's recovery curve, e.g. by ``rheosim fit-shape``). When the final shape
    was measured at a finite time, Σc is re-corrected with the constrained model's recovery
    curve and refitted until it changes by less than ``SUM_RTOL`` (at most ``MAX_ITER`` fits);
    the result then reports the Σc used (``viscosity_sum``) and the shape fit's
    (``viscosity_sum_shape``), with a warning when they differ by more than
    ``SUM_CHANGE_WARN``. Other arguments as in :func:`fit_force`.
    """
    protocol.require_push_hold("the Σc-constrained force fit")
    return _iterate_sum(time, force, shape, protocol, options)[0]
