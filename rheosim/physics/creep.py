"""1D creep of a parallel model under a constant stress (the creep compliance J(t)).

A parallel model (paper Fig. 2: Maxwell layers E_i, c_i beside a dashpot c_d and a spring E_s)
under a stress σ applied at t = 0 and held: with the layer stresses σ_i,

    σ = Σ σ_i + c_d ε̇ + E_s ε,     σ̇_i = E_i ε̇ − σ_i / τ_i,    τ_i = c_i / E_i.

Without a dashpot the strain jumps to σ / (Σ E_i + E_s) and ε̇ = (Σ σ_i/τ_i) / (Σ E_i + E_s)
follows from the time derivative of the first equation; with one it starts at 0 and
ε̇ = (σ − Σ σ_i − E_s ε) / c_d. Either way x = (ε, σ_1..σ_n) solves a linear system
x' = A x + b, integrated exactly by one matrix exponential of the augmented matrix.
Long-time: ε → σ / E_s for a solid (E_s > 0); without a parallel spring the model is a fluid
and creeps without bound (ε ~ σ t / (Σ c_i + c_d) at long times).

Used to refuse, before a run, creep steps that would push the plate through the body.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from rheosim.physics.models import ParallelModel


def creep_strain(model: ParallelModel, stress: float, t: float) -> float:
    """ε(t) of the model (loading viscosities) under ``stress`` held from t = 0.

    Parameters
    ----------
    model : the parallel model (Pa, Pa·s); stress : σ in Pa (or any unit: ε is linear in it);
    t : time in s (>= 0).

    Returns
    -------
    The strain at t (dimensionless for σ in Pa; for the FE plate, σ = F/g gives the plate
    displacement in m, ``rheosim.fe.quasistatic``).
    """
    m = model.loading()
    E, tau = np.asarray(m.E, dtype=float), np.asarray(m.relaxation_times, dtype=float)
    n, cd, Es = E.size, float(m.dashpot), float(m.spring)
    A = np.zeros((n + 1, n + 1))
    b = np.zeros(n + 1)
    if cd > 0:
        A[0, 0], A[0, 1:], b[0] = -Es / cd, -1.0 / cd, stress / cd
        x0 = np.zeros(n + 1)
    else:
        stiff = float(E.sum()) + Es
        A[0, 1:] = 1.0 / (tau * stiff)
        x0 = np.concatenate([[stress / stiff], E * stress / stiff])
    # σ̇_i = E_i ε̇ − σ_i/τ_i, with ε̇ the first row
    A[1:, :] = E[:, None] * A[0][None, :]
    A[1:, 1:] -= np.diag(1.0 / tau)
    b[1:] = E * b[0]
    aug = np.zeros((n + 2, n + 2))
    aug[: n + 1, : n + 1], aug[: n + 1, n + 1] = A * t, b * t
    x = expm(aug) @ np.append(x0, 1.0)
    return float(x[0])
