"""The analytic shortcuts of §IV-B: push velocity field, plate-force factor g, Eqs. 31-32 and 34.

All layers of a parallel model share one Poisson's ratio, so every layer's nodal force has the
spatial pattern M_γ·v (FE notes, last section). Quasi-statically the push velocity field solves
(M_γ v)_free = 0 with the plate velocity prescribed; it depends on γ only. Per unit plate speed
call it v̂ (dimensionless) and let g = plate force of M_γ·v̂, in m (= N per Pa·m: force per unit of
"modulus × speed", since M_γ is a stiffness per unit Young's modulus). Then for a 1D stress
history σ(t) obtained with strain rate p = V (the plate speed), the FE plate force is F(t) = g·σ(t)
(Eqs. 31-32, plus c_d·V during pushing for a parallel dashpot, Eq. 20) — i.e. g times
``physics.ramp_hold.ramp_hold_stress`` at strain rate V.

Residual shape (Eq. 34, derived here in FE form). Write each layer force F_i = M_γ w_i and split
the displacement into the layer's elastic and viscous parts, u = w_i/E_i + s_i with
c_i ṡ_i = w_i. After release every non-floor dof is free and the floor dofs carry no layer
force, so quasi-statically M_γ(Σ c_i ṡ_i + c_d u̇) = 0 restricted to the free dofs, whose matrix is
regular: Σ c_i ṡ_i + c_d u̇ = 0 node by node. Integrating from T = t_p + t_h to ∞, where every
w_i → 0 so s_i(∞) = u(∞):

    u(∞) = [Σ c_i⁻ s_i(T) + c_d⁻ u(T)] / (Σ c_i⁻ + c_d⁻),   s_i(T) = (1/c_i⁺) ∫_0^T w_i dt.

During push and hold w_i(t) = σ_i(t)·v̂ (σ_i the 1D branch stress at strain rate V) and
u(T) = V t_p·v̂, so u(∞) = ε(∞)·v̂ with ε(∞) the 1D residual "strain" at strain rate V. For a
linear model (c⁺ = c⁻) the numerator is ∫_0^T σ dt = ∫_0^T F dt / g, which is Eq. 34:
M_γ u(∞) = ∫F dt / Σc (pattern M_γ v̂), i.e. u(∞) = ∫F dt / (Σc·g) · v̂. A parallel spring makes
the recovery complete (u(∞) = 0). Inertia does not change the limit: ∫ M v̇ dt = M(v(∞) − v(T))
with v(T) = 0 at the end of holding.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from rheosim.errors import ModelError
from rheosim.fe.body import Body
from rheosim.fe.constraints import BoundaryDofs
from rheosim.fe.linsys import solve_spd
from rheosim.fe.mesh import NodeSets, TriMesh
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import residual_strain

if TYPE_CHECKING:
    from rheosim.fe.protocol import Protocol


def residual_scale(
    model: ParallelModel, speed: float, push_time: float, hold_time: float
) -> float:
    """ε(∞) of the module docstring: u(∞) = ε(∞)·v̂, in m (``physics.residual_strain`` at strain
    rate V: Eq. 27 generalised to dual moduli; 0 with a parallel spring)."""
    return float(residual_strain(model, speed, push_time, hold_time))


@dataclass(frozen=True, eq=False)
class QuasiStatic:
    """Quasi-static elastic solves on a fixed body and plate geometry (built once, reused).

    Use :meth:`build` or :meth:`for_protocol`. The body (rheosim.fe.body.Body) keeps J_λ, J_μ,
    the node sets and constrained dofs; results per Poisson's ratio are cached here, so γ
    searches that call push_velocity and plate_force_factor for the same γ solve once.
    """

    body: Body
    sets: NodeSets
    dofs: BoundaryDofs
    contact: str
    floor: str
    plate_width: float
    plate_center: float
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(
        cls,
        body: Body,
        plate_width: float,
        plate_center: float,
        contact: str = "stick",
        floor: str = "fixed",
    ) -> QuasiStatic:
        """The solver of a body under a plate of given width (m) and centre x (m) (an
        axisymmetric plate: centre 0, width twice its radius)."""
        if body.regions:
            raise ModelError(
                "the quasi-static shortcuts (v̂, g, Eq. 34) need one material on the whole body; "
                "a body with regions is fitted by the FE-in-the-loop route")
        sets, dofs = body.boundary(plate_width, plate_center, contact, floor)
        return cls(body, sets, dofs, contact, floor, float(plate_width), float(plate_center))

    @classmethod
    def for_protocol(cls, body: Body, protocol: Protocol) -> QuasiStatic:
        """:meth:`build` with the plate geometry, contact and floor of a protocol value
        (``rheosim.fe.protocol.Protocol``)."""
        return cls.build(body, protocol.plate_width, protocol.plate_center,
                         protocol.contact, protocol.floor)

    @property
    def mesh(self) -> TriMesh:
        return self.body.mesh

    def with_body(self, body: Body) -> QuasiStatic:
        """The same plate geometry, contact and floor on another body (e.g. a refinement)."""
        return QuasiStatic.build(body, self.plate_width, self.plate_center, self.contact,
                                 self.floor)

    def refined(self) -> QuasiStatic:
        """The solver on the uniform refinement of the body (``Body.refined``) under this mesh's
        discrete plate: the x-extent of its plate nodes (about the axis, axisymmetric), so that
        refinements differ only in resolution."""
        xs = self.mesh.nodes[self.sets.plate, 0]
        x0, _, x1, _ = self.mesh.bounding_box
        if self.body.axisymmetric:
            width, centre = 2.0 * max(float(xs.max()), 1e-9 * x1), 0.0
        else:
            width = max(float(xs.max() - xs.min()), 1e-9 * (x1 - x0))
            centre = 0.5 * float(xs.max() + xs.min())
        return QuasiStatic.build(self.body.refined(), width, centre, self.contact, self.floor)

    def stiffness(self, poisson: float) -> sp.csr_matrix:
        """M_γ in m (stiffness per unit Young's modulus), shape (2·n_nodes, 2·n_nodes)."""
        return self.body.stiffness(poisson)

    def _unit_push(self, poisson: float) -> tuple[np.ndarray, float]:
        key = float(poisson)
        if key not in self._cache:
            if len(self._cache) > 64:
                self._cache.clear()
            K = self.stiffness(poisson)
            n = K.shape[0]
            fixed = self.dofs.constrained(plate_attached=True)
            free = np.setdiff1d(np.arange(n), fixed)
            v = np.zeros(n)
            v[self.dofs.plate_y] = -1.0
            rhs = -(K[free][:, fixed] @ v[fixed])
            v[free] = solve_spd(K[free][:, free], rhs)
            g = -float((K[self.dofs.plate_y] @ v).sum())
            self._cache[key] = (v, g)
        return self._cache[key]

    def push_velocity(self, poisson: float, speed: float = 1.0) -> np.ndarray:
        """Quasi-static push velocity field v_N^push, (M_γ v)_free = 0, plate moving down.

        Parameters
        ----------
        poisson : γ; speed : plate speed in m/s (downward positive).

        Returns
        -------
        nodal velocities in m/s, shape (n_nodes, 2); the plate nodes have v_y = −speed.
        """
        v, _ = self._unit_push(poisson)
        return (speed * v).reshape(-1, 2)

    def plate_force_factor(self, poisson: float) -> float:
        """g = plate force of M_γ·v̂ per unit speed, in m (N per Pa·m/s·s; Eqs. 31-32)."""
        return self._unit_push(poisson)[1]

    def residual_shape(
        self, poisson: float, force_integral: float, viscosity_sum: float
    ) -> np.ndarray:
        """Residual displacement u(∞) of Eq. 34 for a linear model: ∫F dt / (Σc·g) · v̂.

        Parameters
        ----------
        poisson : γ; force_integral : ∫_0^{t_p+t_h} F dt in N·s; viscosity_sum : Σ c_i including
            a parallel dashpot, Pa·s.

        Returns
        -------
        displacement in m, shape (n_nodes, 2) (add mesh.nodes for the final shape). The plate
        speed cancels: ∫F dt scales with it and v̂ is per unit speed.
        """
        v, g = self._unit_push(poisson)
        return (float(force_integral) / (float(viscosity_sum) * g) * v).reshape(-1, 2)

    def model_residual_shape(
        self, model: ParallelModel, poisson: float, speed: float, push_time: float, hold_time: float
    ) -> np.ndarray:
        """u(∞) = ε(∞)·v̂ for any parallel model, dual-moduli included (module docstring), m."""
        v, _ = self._unit_push(poisson)
        return (residual_scale(model, speed, push_time, hold_time) * v).reshape(-1, 2)
