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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.errors import FitError
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fit.dual import DualFit, fit_dual
from rheosim.fit.force import ForceFit, fit_force
from rheosim.fit.markers import MarkerData
from rheosim.fit.shape import ShapeFit, correct_viscosity_sum, fit_shape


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
    speed: float,
    push_time: float,
    hold_time: float,
    n_layers: int = 2,
    dashpot: bool = False,
    dual: bool = False,
    seed: int = 0,
    n_starts: int = 8,
    max_iter: int = 20,
    rtol: float = 1e-6,
) -> ExperimentFit:
    """Run steps 1-4 of the module docstring (arguments as in fit_shape and fit_force)."""
    shape0 = fit_shape(quasi, markers, time, force, speed, push_time, hold_time)
    kw = dict(n_layers=n_layers, dashpot=dashpot, seed=seed, n_starts=n_starts,
              g_se=shape0.g_se)
    free = fit_force(time, force, shape0.g, speed, push_time, hold_time, **kw)
    shape, model, n_iter = shape0, free.model, 0
    constrained = None
    for _ in range(max_iter):
        n_iter += 1
        if markers.final_time is not None:
            shape = correct_viscosity_sum(shape0, model, push_time, hold_time)
        constrained = fit_force(time, force, shape0.g, speed, push_time, hold_time,
                                viscosity_sum=shape.viscosity_sum, **kw)
        model = constrained.model
        if markers.final_time is None:
            break
        again = correct_viscosity_sum(shape0, model, push_time, hold_time)
        if abs(again.viscosity_sum / shape.viscosity_sum - 1.0) < rtol:
            shape = again
            break
    else:
        raise FitError(f"the finite-time Σc correction did not settle in {max_iter} iterations")
    d = fit_dual(free, shape0.residual_depth_measured, markers.final_time) if dual else None
    return ExperimentFit(shape=shape, free=free, constrained=constrained, dual=d,
                         n_iterations=n_iter)
