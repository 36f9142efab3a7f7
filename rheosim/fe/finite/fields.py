"""Element fields of a finite-strain run: a stored state as the tensors a viewer shows.

One integration point per triangle, so every field is cell data: the deformation gradient
f = f₀ + G u_e of the element (rheosim.fe.finite.kinematics; plane stress: F_zz from σ_zz = 0,
:func:`rheosim.physics.finite_fields.plane_stress_stretch`) and the law's point fields there
(:func:`rheosim.physics.finite_fields.point_fields`: F, J, Hencky strain, Cauchy stress of the
model and of each part, each branch's b_e). Fed by the engine's output events
(:class:`rheosim.fe.finite.solver.StateOutput`) or by the states a results file stores.
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.finite.kinematics import Kinematics, deformation_gradient
from rheosim.physics.finite_fields import plane_stress_stretch, point_fields


def dashpot_rate(law, s_rate: np.ndarray) -> np.ndarray | None:
    """The dashpot's block of the state rate, Ė (n_el, 4) in 1/s (None without a dashpot)."""
    if not law.has_dashpot:
        return None
    k = 4 * law.n_branches
    return np.asarray(s_rate)[:, k:k + 4]


def element_fields(kin: Kinematics, law, u: np.ndarray, s: np.ndarray,
                   rate: np.ndarray | None) -> dict[str, np.ndarray]:
    """The point fields of every element at displacement u (n_dof,) in m, internal variables
    s (n_el, S) and dashpot strain rate ``rate`` (n_el, 4) in 1/s (None without a dashpot)."""
    f = deformation_gradient(kin, np.asarray(u, dtype=float).reshape(-1))
    if kin.plane_stress:
        f[:, 4] = plane_stress_stretch(law, f[:, :4], s)
    return point_fields(law, f, s, rate)
