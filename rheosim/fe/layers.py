"""The layers of a run's material(s): state rows, dof orderings, step systems, error scaling.

What the solver's two paths (rheosim.fe.solver) ask of the material, in one place:
:class:`OneMaterial` is the paper's model on the whole body (one M_γ, the fast step kernel of
rheosim.fe.stepping, unchanged); :class:`SeveralMaterials` is a body with regions
(rheosim.fe.regions_step: one M_γ^r and one parallel model per material).

Error control and step sizes with several materials: each layer force's displacement image is
F_{r,i}/(E_{r,i}·diag M_γ^r) (its own modulus and its material's stiffness; rows a material
does not touch carry no force and get factor 0); the first step of a phase uses the shortest
relaxation time of all the models; the slowest elastic wave is the Rayleigh quotient of
Σ_r E_r M_γ^r (E_r each material's instantaneous modulus) on the lowest mode of the step
matrix.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from rheosim.fe.body import Body
from rheosim.fe.contact import ContactKernel
from rheosim.fe.integrate import initial_step, slowest_wave
from rheosim.fe.regions_step import (
    Layers,
    RegionContactKernel,
    RegionLadder,
    RegionStepKernel,
    make_region_ordering,
)
from rheosim.fe.stepping import Ordering, StepKernel, SystemLadder, make_ordering
from rheosim.physics.models import ParallelModel


class OneMaterial:
    """One parallel model and one Poisson's ratio on the whole body (the fast path)."""

    kernel = StepKernel
    contact_kernel = ContactKernel

    def __init__(self, body: Body, model: ParallelModel, poisson: float) -> None:
        self.model = model
        self.Mg = body.stiffness(poisson)
        self.n_maxwell = model.n
        self.n_blocks = 2 + model.n + (1 if model.spring > 0 else 0)
        self.E_rows = np.append(np.asarray(model.E, dtype=float),
                                [model.spring] if model.spring else [])

    def ordering(self, M: sp.csr_matrix, constrained: np.ndarray, plate_y: np.ndarray,
                 need_rows: np.ndarray, lumped: bool) -> Ordering:
        return make_ordering(self.Mg, M, constrained, plate_y, need_rows, lumped)

    def ladder(self, order: Ordering, switch: bool, backend: str) -> SystemLadder:
        return SystemLadder(order, self.model, switch, backend)

    def to_displacement(self, order: Ordering) -> np.ndarray:
        """(n_blocks − 1, N) factors of :class:`rheosim.fe.integrate.ErrorNorm`, 1/m·N."""
        to_m = np.ones((self.n_blocks - 1, order.perm.size))
        to_m[1:] = 1.0 / (self.E_rows[:, None] * order.mg_diag[None, :])
        return to_m

    def initial_step(self, duration: float, base: float, rtol: float) -> float:
        return initial_step(self.model, duration, base, rtol)

    def slowest_wave(self, system) -> float:
        """ω_min in rad/s of the elastic waves (rheosim.fe.integrate.slowest_wave)."""
        return slowest_wave(system, float(np.sum(self.model.E) + self.model.spring))


class SeveralMaterials:
    """The materials of a body with regions (:meth:`rheosim.fe.body.Body.materials`)."""

    kernel = RegionStepKernel
    contact_kernel = RegionContactKernel

    def __init__(self, body: Body, model: ParallelModel, poisson: float) -> None:
        mats = body.materials(model, poisson)
        self.materials = mats
        self.stiffnesses = tuple(m.stiffness for m in mats)
        self.layers = Layers(tuple(m.model for m in mats))
        self.n_maxwell = self.layers.n_maxwell
        self.n_blocks = 2 + self.layers.n_layers
        self.E_rows = self.layers.moduli()
        self.E_inst = np.array([float(np.sum(m.model.E) + m.model.spring) for m in mats])

    def ordering(self, M: sp.csr_matrix, constrained: np.ndarray, plate_y: np.ndarray,
                 need_rows: np.ndarray, lumped: bool) -> Ordering:
        return make_region_ordering(self.stiffnesses, M, constrained, plate_y, need_rows,
                                    lumped)

    def ladder(self, order: Ordering, switch: bool, backend: str) -> SystemLadder:
        return RegionLadder(order, self.layers, switch, backend)

    def to_displacement(self, order) -> np.ndarray:
        """Module docstring: 1 for u, 1/(E_{r,i}·diag M_γ^r) per layer row (0 off material r
        and on the constrained rows whose forces are not tracked, which the fast path leaves
        at 0)."""
        diag = order.mg_r_diag[self.layers.material]  # (n_y, N)
        scale = self.E_rows[:, None] * diag
        to_m = np.ones((self.n_blocks - 1, order.perm.size))
        to_m[1:] = np.divide(1.0, scale, out=np.zeros_like(scale), where=scale > 0)
        to_m[1:, order.nf + order.nt :] = 0.0  # untracked constrained rows: as the fast path
        return to_m

    def initial_step(self, duration: float, base: float, rtol: float) -> float:
        return min(initial_step(m, duration, base, rtol) for m in self.layers.models)

    def slowest_wave(self, system, iterations: int = 25) -> float:
        """ω_min in rad/s: power iteration on (M/β + Σ k_r M_γ^r)⁻¹ M, then the Rayleigh
        quotient of Σ_r E_r M_γ^r against M (a factor-of-two estimate)."""
        o = system.order
        nf = o.nf
        if nf == 0 or not np.any(self.E_inst > 0):
            return 0.0

        def mass(x):
            return o.m[:nf] * x if o.M_ff is None else o.M_ff @ x

        x = np.random.default_rng(0).standard_normal(nf)
        for _ in range(iterations):
            x = system.factor.solve(mass(x))
            x /= np.linalg.norm(x)
        stiff = sum(float(E * (x @ (ff @ x))) for E, ff in zip(self.E_inst, o.Mg_r_ff,
                                                               strict=True))
        return float(np.sqrt(max(stiff, 0.0) / float(x @ mass(x))))


def material_plan(body: Body, model: ParallelModel, poisson: float):
    """:class:`OneMaterial` for a body without regions, else :class:`SeveralMaterials`."""
    return SeveralMaterials(body, model, poisson) if body.regions else OneMaterial(
        body, model, poisson)
