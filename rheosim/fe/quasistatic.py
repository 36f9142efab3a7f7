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

from rheosim.errors import ProtocolError
from rheosim.fe.assembly import connection_matrices, stiffness_per_modulus
from rheosim.fe.constraints import BoundaryDofs, boundary_dofs
from rheosim.fe.linsys import solve_spd
from rheosim.fe.mesh import NodeSets, TriMesh, node_sets
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import residual_strain

if TYPE_CHECKING:  # fe.protocol imports this module (the plate checks)
    from rheosim.fe.protocol import Protocol


def residual_scale(
    model: ParallelModel, speed: float, push_time: float, hold_time: float
) -> float:
    """ε(∞) of the module docstring: u(∞) = ε(∞)·v̂, in m (``physics.residual_strain`` at strain
    rate V: Eq. 27 generalised to dual moduli; 0 with a parallel spring)."""
    return float(residual_strain(model, speed, push_time, hold_time))


@dataclass(frozen=True, eq=False)
class QuasiStatic:
    """Quasi-static elastic solves on a fixed mesh and plate geometry (built once, reused).

    Use :meth:`build`. Caches J_λ, J_μ, node sets and constrained dofs; results per Poisson's
    ratio are cached as well, so γ searches that call push_velocity and plate_force_factor for
    the same γ solve once.
    """

    mesh: TriMesh
    thickness: float
    J_lambda: sp.csr_matrix
    J_mu: sp.csr_matrix
    sets: NodeSets
    dofs: BoundaryDofs
    contact: str
    floor: str
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(
        cls,
        mesh: TriMesh,
        thickness: float,
        plate_width: float,
        plate_center: float,
        contact: str = "stick",
        floor: str = "fixed",
    ) -> QuasiStatic:
        """Assemble J_λ, J_μ and the node sets for a plate of given width (m) and centre x (m)."""
        check_plate_on_body(mesh, plate_width, plate_center)
        J_lambda, J_mu = connection_matrices(mesh, thickness)
        sets = node_sets(mesh, plate_width, plate_center)
        dofs = boundary_dofs(mesh, sets, contact, floor, plate_center)
        return cls(mesh, float(thickness), J_lambda, J_mu, sets, dofs, contact, floor)

    @classmethod
    def for_protocol(cls, mesh: TriMesh, thickness: float, protocol: Protocol) -> QuasiStatic:
        """:meth:`build` with the plate geometry, contact and floor of a protocol value
        (``rheosim.fe.protocol.Protocol``); thickness in m."""
        return cls.build(mesh, thickness, protocol.plate_width, protocol.plate_center,
                         protocol.contact, protocol.floor)

    def stiffness(self, poisson: float) -> sp.csr_matrix:
        """M_γ in m (stiffness per unit Young's modulus), shape (2·n_nodes, 2·n_nodes)."""
        return stiffness_per_modulus(self.J_lambda, self.J_mu, poisson)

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


def check_plate_on_body(mesh: TriMesh, plate_width: float, plate_center: float) -> None:
    """ProtocolError unless the plate (width, centre x in m) lies within the top of the body or,
    wider than the body (a texture analyser's platen), covers the whole top (full contact)."""
    x0, _, x1, _ = mesh.bounding_box
    tol = 1e-9 * (x1 - x0)
    if not np.isfinite(plate_width) or plate_width <= 0:
        raise ProtocolError(f"plate width must be positive in m, got {plate_width!r}")
    lo, hi = plate_center - plate_width / 2, plate_center + plate_width / 2
    if plate_width > (x1 - x0) + tol and (lo > x0 + tol or hi < x1 - tol):
        raise ProtocolError(
            f"the plate ({plate_width} m) is wider than the body ({x1 - x0} m) but spans only "
            f"x = {lo:.6g}..{hi:.6g} m of its top x = {x0:.6g}..{x1:.6g} m; expected a platen "
            "over the whole top or a plate on the body"
        )
    if plate_width <= (x1 - x0) + tol and (lo < x0 - tol or hi > x1 + tol):
        raise ProtocolError(
            f"the plate spans x = {lo:.6g}..{hi:.6g} m, off the body's top x = "
            f"{x0:.6g}..{x1:.6g} m; expected the plate within the body"
        )
