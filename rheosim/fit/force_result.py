"""Result types of the force fit (Eq. 33): :class:`ForceFit` and :class:`LayerSelection`.

Kept apart from :mod:`rheosim.fit.force` (the fit driver and its statistics) for module size;
both are re-exported there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.fit.estimate import Estimate, from_arrays, to_block
from rheosim.fit.force_model import surrogate_force
from rheosim.fit.schedule import ContactCheck, DisplacementSchedule, schedule_force
from rheosim.physics.models import ParallelModel

__all__ = ["ForceFit", "LayerSelection"]

#: Relative tolerance on the cost within which a start counts as having reached the best fit.
REACH_RTOL = 1e-4


@dataclass(frozen=True)
class ForceFit:
    """Result of a force fit (Eq. 33). Natural parameters in SI units, canonical layer order.

    ``parameter_names`` lists E_1..E_n (Pa), c_1..c_n (Pa·s) and ``c_d`` (Pa·s, parallel dashpot)
    when fitted; ``values``, ``standard_errors``, ``ci95_low``/``ci95_high`` follow that order and
    ``correlation`` is (p, p). In the fixed-Σc mode the c's obey Σc = ``viscosity_sum`` exactly,
    so one of them is not free (``n_free`` counts the free parameters). ``start_costs`` are the
    starts' final costs in N² on all samples (each start is run on the subsample and its end
    point costed on all samples; ``cost`` ≤ their minimum after polishing); ``n_reached_best``
    counts those within ``REACH_RTOL`` of the best. ``ci95_low``/``ci95_high`` are built in log
    space (always positive). ``viscosity_sum_se``: SE of the fixed Σc, propagated into the SEs;
    ``viscosity_sum_shape``: the shape fit's Σc when fit-force iterated the finite-time
    correction to ``viscosity_sum``. ``g_mesh_change``, ``mesh_systematic_rel``, ``warnings``:
    the mesh check of the shape fit (``rheosim.fit.shape``), None/empty without one.
    ``route``: "analytic" (g · σ_1D over ``schedule``, the plate displacement history; for
    push-hold d = V t then held); ``contact``: the full-contact check of the fitted model over
    the schedule (``rheosim.fit.schedule.check_full_contact``), set by ``fit_force_schedule``.
    """

    model: ParallelModel
    mode: str
    viscosity_sum: float | None
    g: float
    speed: float
    push_time: float
    hold_time: float
    parameter_names: tuple[str, ...]
    values: np.ndarray
    standard_errors: np.ndarray
    ci95_low: np.ndarray
    ci95_high: np.ndarray
    correlation: np.ndarray
    cost: float
    rmse: float
    r_squared: float
    n_samples: int
    n_free: int
    aic: float
    bic: float
    n_starts: int
    n_reached_best: int
    start_costs: np.ndarray
    n_evaluations: int
    wall_time: float
    viscosity_sum_se: float = 0.0
    viscosity_sum_shape: float | None = None
    g_mesh_change: float | None = None
    mesh_systematic_rel: float | None = None
    warnings: tuple[str, ...] = ()
    mesh_rel_se: float = 0.0
    route: str = "analytic"
    schedule: DisplacementSchedule | None = None
    contact: ContactCheck | None = None
    #: what the data do not bound (sentences for the fit's warnings: a slow layer's c_i
    #: open above, ``rheosim.fit.force``)
    bound_notes: tuple[str, ...] = ()
    #: the constants whose 95 % interval is the profile-likelihood one (weakly determined;
    #: ``rheosim.fit.profile_likelihood``), the others' the delta-method one
    profiled: tuple[str, ...] = ()

    def predict(self, t: np.ndarray) -> np.ndarray:
        """Fitted plate force in N at times ``t`` (s, within the schedule: ≤ t_p + t_h for
        push-hold), g σ_1D(d(t)) over the fit's schedule (push-hold: Eqs. 31-32)."""
        if self.schedule is None:
            return surrogate_force(self.model, t, self.g, self.speed, self.push_time)
        return schedule_force(self.model, t, self.g, self.schedule)

    @property
    def estimates(self) -> dict[str, Estimate]:
        """name → :class:`~rheosim.fit.estimate.Estimate` (SI, log-space 95 % intervals)."""
        return from_arrays(self.parameter_names, self.values, self.standard_errors,
                           self.ci95_low, self.ci95_high)

    def to_dict(self) -> dict:
        """Plain floats/lists for YAML output."""
        return {
            "mode": self.mode,
            "viscosity_sum": None if self.viscosity_sum is None else float(self.viscosity_sum),
            "E": [float(v) for v in self.model.E],
            "c": [float(v) for v in self.model.c],
            "dashpot": float(self.model.dashpot),
            "parameters": to_block(self.estimates),
            "correlation": np.asarray(self.correlation, dtype=float).tolist(),
            "cost_N2": float(self.cost),
            "rmse_N": float(self.rmse),
            "r_squared": float(self.r_squared),
            "n_samples": int(self.n_samples),
            "n_free_parameters": int(self.n_free),
            "aic": float(self.aic),
            "bic": float(self.bic),
            "ci95_method": "log-space",
            "ci95_profiled": list(self.profiled),
            "viscosity_sum_se": float(self.viscosity_sum_se),
            "viscosity_sum_shape": None if self.viscosity_sum_shape is None
            else float(self.viscosity_sum_shape),
            "g_mesh_change": None if self.g_mesh_change is None else float(self.g_mesh_change),
            "mesh_systematic_rel": None if self.mesh_systematic_rel is None
            else float(self.mesh_systematic_rel),
            "warnings": [str(w) for w in self.warnings],
            "bound_notes": list(self.bound_notes),
            "mesh_rel_se": float(self.mesh_rel_se),
            "ci95_rule": _ci95_rule(self.mesh_rel_se > 0, self.profiled),
            "n_starts": int(self.n_starts),
            "start_costs_N2": [float(v) for v in self.start_costs],
            "n_reached_best": int(self.n_reached_best),
            "n_evaluations": int(self.n_evaluations),
            "wall_time_s": float(self.wall_time),
            "g_m": float(self.g),
            "speed_m_per_s": float(self.speed),
            "push_time_s": float(self.push_time),
            "hold_time_s": float(self.hold_time),
            "route": self.route,
            "schedule": None if self.schedule is None else self.schedule.to_dict(),
            "contact": None if self.contact is None else self.contact.to_dict(),
        }


def _ci95_rule(mesh: bool, profiled: tuple[str, ...]) -> str:
    """The fit file's sentence on how the 95 % intervals were built."""
    rule = ("exp(log θ ± q·√((SE/θ)² + mesh_rel_se²)), q the t quantile" if mesh
            else "exp(log θ ± q·SE/θ), q the t quantile")
    if not profiled:
        return rule
    mesh_part = ", each side's log half-width h as √(h² + (q·mesh_rel_se)²)" if mesh else ""
    return (f"{rule}; for {', '.join(profiled)} the profile likelihood (the other constants "
            f"refitted until the misfit rises by q² s²){mesh_part}")


@dataclass(frozen=True)
class LayerSelection:
    """Fits with n = 1..max_layers and their information criteria (lower is better)."""

    fits: tuple[ForceFit, ...]
    aic: np.ndarray
    bic: np.ndarray

    @property
    def best_aic(self) -> int:
        """Number of layers with the lowest AIC."""
        return int(self.fits[int(np.argmin(self.aic))].model.n)

    @property
    def best_bic(self) -> int:
        """Number of layers with the lowest BIC."""
        return int(self.fits[int(np.argmin(self.bic))].model.n)

    def to_dict(self) -> dict:
        return {
            "n_layers": [int(f.model.n) for f in self.fits],
            "aic": [float(v) for v in self.aic],
            "bic": [float(v) for v in self.bic],
            "cost_N2": [float(f.cost) for f in self.fits],
            "best_aic": self.best_aic,
            "best_bic": self.best_bic,
            "fits": [f.to_dict() for f in self.fits],
        }
