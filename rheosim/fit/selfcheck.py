"""Every fit checks itself: re-simulate the fitted material with the FE engine (Eqs. 29-30, 37).

The fits use the analytic surrogate (Eqs. 31-32 force, quasi-static push field, exact 1D
recovery). :func:`selfcheck` runs the full dynamic FE simulation of the same protocol with the
fitted parameters and reports, beside the surrogate's errors against the data:

* force: RMSE (N) and e(θ) (N², Eq. 33) over the force samples with t ≤ t_p + t_h, and the RMSE
  relative to the peak measured force;
* shape: RMS marker distance of the held and final shapes (m), and the residual depth (the
  least-squares amplitude of the final marker displacements along the unit push field at the
  markers, m) with its error relative to the measured residual depth.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np

from rheosim.errors import FitError
from rheosim.fe.protocol import Protocol
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.fit.force import surrogate_force
from rheosim.fit.markers import (
    MarkerData,
    MarkerProjection,
    marker_operator,
    project_markers,
    rms_distance,
)
from rheosim.fit.stats import rmse
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain


@dataclass(frozen=True)
class SelfCheck:
    """FE re-simulation errors beside the surrogate's (N, N², m; relative errors dimensionless)."""

    peak_force: float
    fe_force_rmse: float
    fe_force_cost: float
    surrogate_force_rmse: float
    surrogate_force_cost: float
    fe_held_rms: float
    fe_final_rms: float
    surrogate_held_rms: float
    surrogate_final_rms: float
    measured_residual_depth: float
    fe_residual_depth: float
    surrogate_residual_depth: float
    fe_residual_depth_error: float
    surrogate_residual_depth_error: float
    recovery_time: float
    dt: float  # fixed step, s (0: error-controlled steps)
    n_steps: int
    wall_time: float

    @property
    def fe_force_rmse_relative(self) -> float:
        """FE force RMSE / peak measured force."""
        return self.fe_force_rmse / self.peak_force

    def to_dict(self) -> dict:
        out = {k: float(v) for k, v in self.__dict__.items()}
        out["fe_force_rmse_relative"] = float(self.fe_force_rmse_relative)
        return out


def selfcheck(  # noqa: PLR0913 -- the data, the model and the run; progress for the CLI bar
    body: Body,
    model: ParallelModel,
    poisson: float,
    time: np.ndarray,
    force: np.ndarray,
    markers: MarkerData,
    protocol: Protocol,
    solver: SolverOptions = SolverOptions(),
    progress=None,
    projection: MarkerProjection | None = None,
) -> SelfCheck:
    """Simulate ``model`` with the FE engine and compare force and shapes with the data.

    Parameters
    ----------
    body : the discretised body (:class:`rheosim.fe.body.Body`).
    model, poisson : the fitted material on the body.
    time, force : measured force samples (s, N). markers : measured marker positions.
    protocol : the experiment's push-hold protocol and plate geometry (else ProtocolError); it is
        simulated as given, so its phases after release should last until the final shape was
        measured (``Protocol.with_recovery(markers.final_time)``). The recovery time (> 0 s) is
        its time after release.
    solver : fixed FE time step or error-controlled steps
        (:class:`rheosim.fe.solver.SolverOptions`).
    progress : optional callback receiving the FE run's completed fraction (``simulate``).
    projection : the markers projected onto the body's mesh
        (:func:`rheosim.fit.markers.project_markers`) when the caller has made it; None: here.
    """
    t0 = _time.perf_counter()
    protocol.require_push_hold("selfcheck")
    t_rec = protocol.recovery_time
    if t_rec <= 0:
        raise FitError("selfcheck needs the time after release at which the final shape was "
                       "measured: a protocol with a release phase (> 0 s)")
    speed, push_time, hold_time = protocol.speed, protocol.push_time, protocol.hold_time
    mesh = body.mesh
    sim = simulate(body, model, poisson, protocol, solver,
                   OutputOptions(interval=protocol.total_time / 4), progress=progress)
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    keep = (t >= 0) & (t <= (push_time + hold_time) * (1 + 1e-12))
    t, f = t[keep], f[keep]
    fe_f = sim.force_at(t)
    quasi = QuasiStatic.for_protocol(body, protocol)
    sur_f = surrogate_force(model, t, quasi.plate_force_factor(poisson), speed, push_time)
    if projection is None:
        projection = project_markers(mesh, markers.initial)
    W = marker_operator(mesh, projection.points)
    w = W @ quasi.push_velocity(poisson, 1.0)
    held_fe = markers.initial + W @ (sim.held_shape - sim.initial_shape)
    final_fe = markers.initial + W @ (sim.final_shape - sim.initial_shape)

    def depth(final_positions):
        return float(np.sum((final_positions - markers.initial) * w) / np.sum(w * w))

    s_meas = depth(markers.final)
    s_fe = depth(final_fe)
    s_sur = float(recovery_strain(model, speed, push_time, hold_time, t_rec))
    e_fe, e_sur = fe_f - f, sur_f - f
    return SelfCheck(
        peak_force=float(np.max(np.abs(f))),
        fe_force_rmse=rmse(e_fe), fe_force_cost=float(e_fe @ e_fe),
        surrogate_force_rmse=rmse(e_sur),
        surrogate_force_cost=float(e_sur @ e_sur),
        fe_held_rms=rms_distance(held_fe, markers.held),
        fe_final_rms=rms_distance(final_fe, markers.final),
        surrogate_held_rms=rms_distance(markers.initial + speed * push_time * w, markers.held),
        surrogate_final_rms=rms_distance(markers.initial + s_sur * w, markers.final),
        measured_residual_depth=s_meas, fe_residual_depth=s_fe, surrogate_residual_depth=s_sur,
        fe_residual_depth_error=(s_fe - s_meas) / s_meas,
        surrogate_residual_depth_error=(s_sur - s_meas) / s_meas,
        recovery_time=float(t_rec), dt=0.0 if solver.dt is None else float(solver.dt),
        n_steps=sim.counts.accepted, wall_time=_time.perf_counter() - t0,
    )
