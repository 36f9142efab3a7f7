"""Experiments without any mesh error, from the stored continuum reference fields.

``tests/data/continuum_<case>.npz`` (made by ``scripts/make_continuum_reference.py`` on a mesh
family 4-16 × finer than any fit mesh, extrapolated to h → 0) give the continuum plate-force
factor g and unit push field v̂ at boundary markers for one γ. Quasi-statically (FE notes), the
plate force is g times the 1D stress of the model at strain rate V (Eqs. 31-32), the held
displacement is V t_p·v̂ and the displacement a time τ after release is ε(T + τ)·v̂ with ε the
1D stress-free recovery curve (``physics.ramp_hold.recovery_strain``). Measurement noise: the
force with σ_F = ``force_noise`` × peak, every photographed marker coordinate (initial, held
and final) with σ = ``marker_noise`` m — so boundary markers land inside or outside the body.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from rheosim.fe.body import Body
from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fit.markers import MarkerData
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress, recovery_strain

DATA = Path(__file__).resolve().parents[1] / "data"
V, T_P, T_H = 1e-3, 5.0, 60.0
#: The protocol the fits read V, t_p and t_h from (plate geometry: the quasi-static solvers').
PROTOCOL = push_hold_release(V, T_P, T_H, 200.0, 1.0, 0.5)
TAU_FINAL = 200.0  # s after release at which the final shape is photographed
RATE = 50.0  # Hz
CLAY = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))


@dataclass(frozen=True)
class Reference:
    """One stored continuum case (SI units)."""

    width: float
    height: float
    thickness: float
    plate_width: float
    plate_center: float
    contact: str
    floor: str
    poisson: float
    g: float
    g_uncertainty: float
    points: np.ndarray
    field: np.ndarray

    def quasi(self, nx: int, ny: int, pattern: str = "crossed") -> QuasiStatic:
        """A fit's solver on an nx × ny mesh of the same body and plate."""
        mesh = rectangle_mesh(self.width, self.height, nx, ny, pattern,
                              x_breaks=plate_edges(self.plate_width, self.plate_center))
        return QuasiStatic.build(Body(mesh, self.thickness, 1000.0), self.plate_width,
                                 self.plate_center,
                                 self.contact, self.floor)


@cache
def reference(name: str) -> Reference:
    d = np.load(DATA / f"continuum_{name}.npz")
    W, H, T, pw, pc = (float(v) for v in d["geometry"])
    return Reference(W, H, T, pw, pc, str(d["contact"]), str(d["floor"]), float(d["poisson"]),
                     float(d["g"]), float(d["g_uncertainty"]), d["points"], d["field"])


@dataclass(frozen=True)
class ContinuumExperiment:
    time: np.ndarray
    force: np.ndarray
    markers: MarkerData
    force_noise: float  # N


def experiment(ref: Reference, model: ParallelModel, rng: np.random.Generator,
               force_noise: float = 0.01, marker_noise: float = 20e-6,
               tau: float | None = TAU_FINAL) -> ContinuumExperiment:
    """Noisy force (push and hold) and boundary markers of the continuum (module docstring)."""
    t = np.arange(1, int(round((T_P + T_H) * RATE)) + 1) / RATE
    clean = ref.g * ramp_hold_stress(model, t, V, T_P)
    sigma = force_noise * float(clean.max())
    f = clean + rng.normal(0.0, sigma, t.size)
    x0 = ref.points
    held = x0 + V * T_P * ref.field
    eps = (recovery_strain(model, V, T_P, T_H, [tau])[0] if tau is not None
           else float(recovery_strain(model, V, T_P, T_H, [1e12])[0]))
    final = x0 + eps * ref.field
    noisy = [p + rng.normal(0.0, marker_noise, p.shape) for p in (x0, held, final)]
    return ContinuumExperiment(t, f, MarkerData(*noisy, final_time=tau), sigma)
