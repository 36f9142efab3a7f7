"""Element fields of a run: strain and stress per triangle from stored displacements.

The results file stores node displacements at the output times; strain and stress are derived
here, per element (cell data: the P1 triangle has constant strain), with the FE engine's own
strain-displacement matrices B (:func:`rheosim.fe.assembly.strain_displacement`):

* strain ε = B u_e of the section (plane strain: ε_zz = 0; plane stress: ε_zz from σ_zz = 0;
  axisymmetric: the hoop strain ε_θθ = u_r/r on the out-of-plane diagonal), a symmetric 3 × 3
  tensor;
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
    Section,
    as_section,
    element_dofs,
    lame_per_modulus,
    section_strain_displacement,
)
from rheosim.physics.models import ParallelModel


def strain_operator(nodes: np.ndarray, triangles: np.ndarray,
                    section: Section | float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """B matrices and element dofs of the section: ``(B (n_el, k, 6) in 1/m, dofs (n_el, 6))``,
    k = 3 rows (ε_xx, ε_yy, γ_xy) for plane sections, 4 (ε_rr, ε_zz, γ_rz, ε_θθ) axisymmetric."""
    nodes, triangles = np.asarray(nodes, float), np.asarray(triangles)
    B, _ = section_strain_displacement(nodes, triangles, as_section(
        1.0 if section is None else section))
    return B, element_dofs(triangles, 2)


def element_strain(operator: tuple[np.ndarray, np.ndarray], u: np.ndarray) -> np.ndarray:
    """Voigt strain of every element, shape (n_el, k) (the rows of :func:`strain_operator`),
    from node displacements u in m, shape (n_nodes, 2)."""
    B, dofs = operator
    return np.einsum("eij,ej->ei", B, np.asarray(u, float).reshape(-1)[dofs])


def strain_tensor(voigt: np.ndarray, section: Section | float | None = None,
                  poisson: float | None = None) -> np.ndarray:
    """Strain tensors (n_el, 3, 3) from Voigt strains (engineering shear γ = 2 ε_xy).

    Plane strain: ε_zz = 0. Plane stress: ε_zz = −γ/(1−γ)·(ε_xx + ε_yy) (σ_zz = 0 in every
    branch of a model with one Poisson's ratio; needs ``poisson``). Axisymmetric (4 rows):
    ε_θθ on the out-of-plane diagonal.
    """
    out = np.zeros((voigt.shape[0], 3, 3))
    out[:, 0, 0], out[:, 1, 1] = voigt[:, 0], voigt[:, 1]
    out[:, 0, 1] = out[:, 1, 0] = 0.5 * voigt[:, 2]
    kind = "plane-strain" if section is None else as_section(section).kind
    if kind == "axisymmetric":
        out[:, 2, 2] = voigt[:, 3]
    elif kind == "plane-stress" and poisson is not None:
        out[:, 2, 2] = -poisson / (1 - poisson) * (voigt[:, 0] + voigt[:, 1])
    return out


def voigt_of(tensors: np.ndarray, section: Section | float | None = None) -> np.ndarray:
    """The inverse of :func:`strain_tensor`: Voigt rows of the section from (n_el, 3, 3)."""
    e = tensors
    rows = [e[:, 0, 0], e[:, 1, 1], 2 * e[:, 0, 1]]
    if section is not None and as_section(section).axisymmetric:
        rows.append(e[:, 2, 2])
    return np.stack(rows, axis=1)


def unit_stress(voigt: np.ndarray, poisson: float,
                section: Section | float | None = None) -> np.ndarray:
    """D_γ ε as tensors (n_el, 3, 3): the section's stress per unit modulus of a Voigt strain
    (1; times a modulus in Pa gives Pa). Plane strain: σ_zz = λ/E tr ε; plane stress: λ*/E =
    γ/(1−γ²) in the plane, σ_zz = 0; axisymmetric: tr ε includes ε_θθ."""
    sec = None if section is None else as_section(section)
    lam, mu = lame_per_modulus(poisson, sec)
    eps = strain_tensor(voigt, sec)
    if sec is not None and sec.axisymmetric:
        trace = voigt[:, 0] + voigt[:, 1] + voigt[:, 3]
        return 2 * mu * eps + lam * trace[:, None, None] * np.eye(3)[None]
    trace = voigt[:, 0] + voigt[:, 1]
    if sec is not None and sec.kind == "plane-stress":
        return 2 * mu * eps + lam * trace[:, None, None] * np.diag([1.0, 1.0, 0.0])[None]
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

    def __init__(self, model: ParallelModel, poisson: float, n_elements: int,
                 section: Section | float | None = None) -> None:
        self.model, self.poisson = model, float(poisson)
        self.section = None if section is None else as_section(section)
        k = 4 if self.section is not None and self.section.axisymmetric else 3
        self.q = np.zeros((model.n, n_elements, k))  # filtered strain of each layer (1)
        self.t: float | None = None
        self.strain = np.zeros((n_elements, k))
        self.rate = np.zeros((n_elements, k))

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
        sec = self.section
        out = {f"branch{i + 1}": E * unit_stress(self.q[i], self.poisson, sec)
               for i, E in enumerate(self.model.E)}
        if self.model.dashpot > 0:
            out["dashpot"] = dashpot * unit_stress(self.rate, self.poisson, sec)
        if self.model.spring > 0:
            out["spring"] = self.model.spring * unit_stress(strain, self.poisson, sec)
        out["total"] = np.sum(list(out.values()), axis=0)
        return out


class RegionStresses:
    """Branch stresses of a body with regions: one :class:`StressIntegrator` per material, each
    on its own elements with its own model and Poisson's ratio (per-element material).

    Parameters
    ----------
    materials : (elements (int array), parallel model, Poisson's ratio) per material; together
        they cover every element once.
    n_elements : number of triangles; section : the body's section (default plane strain).

    ``step`` returns what :meth:`StressIntegrator.step` does, per element: ``branch<i>`` is the
    i-th Maxwell branch of each element's own material (0 Pa where it has fewer), ``dashpot``
    and ``spring`` where any material has one, ``total`` the sum.
    """

    def __init__(self, materials, n_elements: int,
                 section: Section | float | None = None) -> None:
        self.parts = [(np.asarray(el), StressIntegrator(m, nu, len(el), section))
                      for el, m, nu in materials]
        self.n_elements = n_elements

    def step(self, t: float, strain: np.ndarray, switch: bool = False) -> dict[str, np.ndarray]:
        """Advance to time t (s) with the element strain (n_el, k); the stresses (Pa)."""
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
