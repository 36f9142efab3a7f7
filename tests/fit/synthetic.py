"""Synthetic experiments generated with rheosim's own FE engine (shared by the FE-based tests).

Geometry (the paper gives none): a 0.06 m wide × 0.02 m high block, 0.03 m thick, density
1200 kg/m³, pushed by a 0.02 m stick plate at the centre of the top, fixed floor; the paper-like
protocol V = 1 mm/s, t_p = 5 s, t_h = 60 s, recovery 200 s. Force is sampled at every FE step
up to the release; markers sit on a 13 × 5 grid that avoids the nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.fe.mesh import TriMesh, rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.fit.markers import MarkerData, marker_operator
from rheosim.physics.models import ParallelModel

WIDTH, HEIGHT, THICKNESS, DENSITY = 0.06, 0.02, 0.03, 1200.0
PLATE_WIDTH, PLATE_CENTER = 0.02, 0.03
V, T_P, T_H, T_R = 1e-3, 5.0, 60.0, 200.0
#: The synthetic experiments' protocol (the fits read V, t_p and t_h from it).
PROTOCOL = push_hold_release(V, T_P, T_H, T_R, PLATE_WIDTH, PLATE_CENTER)


def marker_points() -> np.ndarray:
    x = np.linspace(0.0013, 0.0587, 13)
    y = np.linspace(0.0011, 0.0193, 5)
    X, Y = np.meshgrid(x, y)
    return np.column_stack([X.ravel(), Y.ravel()])


@dataclass(frozen=True)
class Experiment:
    mesh: TriMesh
    quasi: QuasiStatic
    model: ParallelModel
    poisson: float
    time: np.ndarray
    force: np.ndarray
    initial: np.ndarray
    held: np.ndarray
    final: np.ndarray
    dt: float
    recovery_time: float = T_R
    history_time: np.ndarray | None = None
    history_depth: np.ndarray | None = None

    def noisy(self, rng, force_noise=0.01, marker_noise=20e-6):
        """Force with Gaussian noise of ``force_noise`` × peak; markers with ``marker_noise`` m."""
        f = self.force + force_noise * self.force.max() * rng.standard_normal(self.force.size)
        e = [marker_noise * rng.standard_normal(self.initial.shape) for _ in range(3)]
        md = MarkerData(self.initial + e[0], self.held + e[1], self.final + e[2],
                        self.recovery_time)
        return f, md

    def selfcheck_kwargs(self) -> dict:
        return dict(body=Body(self.mesh, THICKNESS, DENSITY),
                    protocol=PROTOCOL.with_recovery(self.recovery_time),
                    solver=SolverOptions(dt=self.dt))


def simulate_experiment(model: ParallelModel, poisson: float, nx: int = 24, ny: int = 12,
                        dt: float = 0.05, recovery_time: float = T_R,
                        history_every: int | None = None) -> Experiment:
    """One FE run. ``history_every`` (steps): also record the recovery history, i.e. the depth
    of the top node at the plate centre (where the unit push field is −1 in y) after release."""
    mesh = rectangle_mesh(WIDTH, HEIGHT, nx, ny, pattern="crossed")
    protocol = push_hold_release(V, T_P, T_H, recovery_time, PLATE_WIDTH, PLATE_CENTER)
    sim = simulate(Body(mesh, THICKNESS, DENSITY), model, poisson, protocol, SolverOptions(dt=dt),
                   OutputOptions(every=history_every or 10**6))
    keep = sim.time <= T_P + T_H + 1e-9
    pts = marker_points()
    W = marker_operator(mesh, pts)
    h_t = h_d = None
    if history_every:
        top = np.flatnonzero(np.isclose(mesh.nodes[:, 1], HEIGHT)
                             & np.isclose(mesh.nodes[:, 0], PLATE_CENTER))[0]
        after = sim.output_time >= T_P + T_H - 1e-9
        h_t = sim.output_time[after] - (T_P + T_H)
        h_d = -sim.displacement[after, top, 1]
    return Experiment(
        mesh=mesh, quasi=QuasiStatic.build(Body(mesh, THICKNESS, 1000.0), PLATE_WIDTH,
                                           PLATE_CENTER),
        model=model, poisson=poisson, time=sim.time[keep], force=sim.plate_force[keep],
        initial=pts, held=pts + W @ (sim.held_shape - sim.initial_shape),
        final=pts + W @ (sim.final_shape - sim.initial_shape), dt=dt,
        recovery_time=recovery_time, history_time=h_t, history_depth=h_d,
    )
