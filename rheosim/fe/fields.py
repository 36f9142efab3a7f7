"""Element fields of a run: strain and stress per triangle from stored displacements.

The results file stores node displacements at the output times; strain and stress are derived
here, per element (cell data: the P1 triangle has constant strain), with the FE engine's own
strain-displacement matrices B (:func:`rheosim.fe.assembly.strain_displacement`):

* strain ε = B u_e (plane strain: ε_zz = ε_xz = ε_yz = 0), a symmetric 3 × 3 tensor;
* stress of Maxwell branch i (Eq. 29 per element): dσ_i/dt = −r_i σ_i + E_i D_γ ε̇, r_i = E_i/c_i
  (c_i ± α_i for dual-moduli branches, Eq. 36, by the phase's viscosity switch), with
  D_γ ε = λ/E tr(ε) I + 2 μ/E ε the plane-strain law per unit modulus
  (:func:`rheosim.fe.assembly.lame_per_modulus`; σ_zz = λ/E tr ε ≠ 0). The strain is taken
  piecewise linear between output times and the ODE integrated exactly over each interval
  (q ← e^{−rΔ} q + (Δε/Δ)(1 − e^{−rΔ})/r, σ_i = E_i D_γ q): exact for the sampled history, with
  an O(Δ²) error against the solver's own state when outputs are sparse (store every step, the
  default without ``solver.output_interval``, for the solver's accuracy);
* the parallel dashpot c_d D_γ ε̇ (ε̇ the backward difference) and spring E_s D_γ ε;
* the total stress, the sum of all branches.

Everything is vectorised over the elements; a run is fed one output time at a time
(:class:`StressIntegrator`), so memory stays O(n_elements).
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.assembly import (
    element_dofs,
    lame_per_modulus,
    simplex_gradients,
    strain_displacement,
)
from rheosim.physics.models import ParallelModel


def strain_operator(nodes: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """B matrices and element dofs: ``(B (n_el, 3, 6) in 1/m, dofs (n_el, 6))``."""
    grads, _ = simplex_gradients(np.asarray(nodes, float), np.asarray(triangles))
    return strain_displacement(grads), element_dofs(np.asarray(triangles), 2)


def element_strain(operator: tuple[np.ndarray, np.ndarray], u: np.ndarray) -> np.ndarray:
    """Voigt strain (ε_xx, ε_yy, γ_xy) of every element, shape (n_el, 3), from node
    displacements u in m, shape (n_nodes, 2)."""
    B, dofs = operator
    return np.einsum("eij,ej->ei", B, np.asarray(u, float).reshape(-1)[dofs])


def strain_tensor(voigt: np.ndarray) -> np.ndarray:
    """Plane-strain tensors (n_el, 3, 3) from Voigt strains (engineering shear γ_xy = 2 ε_xy)."""
    out = np.zeros((voigt.shape[0], 3, 3))
    out[:, 0, 0], out[:, 1, 1] = voigt[:, 0], voigt[:, 1]
    out[:, 0, 1] = out[:, 1, 0] = 0.5 * voigt[:, 2]
    return out


def unit_stress(voigt: np.ndarray, poisson: float) -> np.ndarray:
    """D_γ ε as tensors (n_el, 3, 3): the plane-strain stress per unit modulus of a Voigt strain
    (1; times a modulus in Pa gives Pa)."""
    lam, mu = lame_per_modulus(poisson)
    eps = strain_tensor(voigt)
    trace = voigt[:, 0] + voigt[:, 1]
    return 2 * mu * eps + lam * trace[:, None, None] * np.eye(3)[None]


class StressIntegrator:
    """Branch stresses of a parallel model per element, fed one output time at a time.

    Parameters
    ----------
    model : the parallel model of the run (Pa, Pa·s).
    poisson : Poisson's ratio γ (plane strain).
    n_elements : number of triangles.

    ``step(t, strain, switch)`` takes the Voigt strain (n_el, 3) at time t (s, increasing, the
    first call at t = 0 with the initial strain) and ``switch`` (True: the unloading viscosities
    c_i − α_i over the interval that ends at t); it returns the branch stresses in Pa as a dict
    name → (n_el, 3, 3): ``branch1`` .. ``branchN`` (Maxwell layers), ``dashpot`` and
    ``spring`` when the model has them, and ``total``.
    """

    def __init__(self, model: ParallelModel, poisson: float, n_elements: int) -> None:
        self.model, self.poisson = model, float(poisson)
        self.q = np.zeros((model.n, n_elements, 3))  # filtered strain of each layer (1)
        self.t: float | None = None
        self.strain = np.zeros((n_elements, 3))
        self.rate = np.zeros((n_elements, 3))

    def _rates(self, switch: bool) -> tuple[np.ndarray, float]:
        m = self.model.unloading() if switch else self.model.loading()
        return np.asarray(m.E, float) / np.asarray(m.c, float), m.dashpot

    def step(self, t: float, strain: np.ndarray, switch: bool = False) -> dict[str, np.ndarray]:
        """Advance to time t (s) with the element strain there; return the stresses (Pa)."""
        strain = np.asarray(strain, float)
        rates, dashpot = self._rates(switch)
        if self.t is not None and t > self.t:
            dt = t - self.t
            slope = (strain - self.strain) / dt
            for i, r in enumerate(rates):
                decay = np.exp(-r * dt)
                gain = -np.expm1(-r * dt) / r
                self.q[i] = decay * self.q[i] + gain * slope
            self.rate = slope
        elif self.t is None:  # the first state: the layers carry the initial strain elastically
            self.q[:] = strain[None]
        self.t, self.strain = float(t), strain
        out = {f"branch{i + 1}": E * unit_stress(self.q[i], self.poisson)
               for i, E in enumerate(self.model.E)}
        if self.model.dashpot > 0:
            out["dashpot"] = dashpot * unit_stress(self.rate, self.poisson)
        if self.model.spring > 0:
            out["spring"] = self.model.spring * unit_stress(strain, self.poisson)
        out["total"] = np.sum(list(out.values()), axis=0)
        return out


class RegionStresses:
    """Branch stresses of a body with regions: one :class:`StressIntegrator` per material, each
    on its own elements with its own model and Poisson's ratio (per-element material).

    Parameters
    ----------
    materials : (elements (int array), parallel model, Poisson's ratio) per material; together
        they cover every element once.
    n_elements : number of triangles.

    ``step`` returns what :meth:`StressIntegrator.step` does, per element: ``branch<i>`` is the
    i-th Maxwell branch of each element's own material (0 Pa where it has fewer), ``dashpot``
    and ``spring`` where any material has one, ``total`` the sum.
    """

    def __init__(self, materials, n_elements: int) -> None:
        self.parts = [(np.asarray(el), StressIntegrator(m, nu, len(el)))
                      for el, m, nu in materials]
        self.n_elements = n_elements

    def step(self, t: float, strain: np.ndarray, switch: bool = False) -> dict[str, np.ndarray]:
        """Advance to time t (s) with the element strain (n_el, 3); the stresses (Pa)."""
        strain = np.asarray(strain, float)
        results = [(el, integ.step(t, strain[el], switch)) for el, integ in self.parts]
        names = sorted({k for _, r in results for k in r if k.startswith("branch")},
                       key=lambda k: int(k[6:]))
        names += [k for k in ("dashpot", "spring") if any(k in r for _, r in results)]
        out = {k: np.zeros((self.n_elements, 3, 3)) for k in [*names, "total"]}
        for el, r in results:
            for k, s in r.items():
                out[k][el] = s
        return out
