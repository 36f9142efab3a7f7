"""Total-Lagrangian kinematics against independent computations.

* f of an affine displacement u = (F̄ − 1) X is F̄ in every triangle (linear elements hold it
  exactly: to rounding, 1e-12); the axisymmetric hoop row of u_R = a R is F_θθ = 1 + a exactly
  (the centroid rule, exact for this patch).
* K = ∂f_int/∂u against central differences of f_int (step 1e-8 of a 1e-3 displacement:
  truncation ~1e-10 relative, rounding ~1e-8 relative; tolerance 1e-6).
* Objectivity: a rigid rotation of the whole body gives zero stress and internal force (to
  rounding: 1e-9 of the force of the same displacement as a strain) with the physics law, at
  β = 0 and with a viscous update from the relaxed state.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fe.assembly import Section
from rheosim.fe.finite.kinematics import (
    build_kinematics,
    deformation_gradient,
    internal_force,
    tangent,
)
from rheosim.fe.mesh import rectangle_mesh
from rheosim.physics.finite_strain import FiniteLaw, initial_state, respond
from rheosim.physics.models import ParallelModel

from .materials import NeoHookean

MESH = rectangle_mesh(0.02, 0.01, 5, 3, "alternating")
LAW = FiniteLaw(ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4), dashpot=300.0, spring=1e4),
                0.35)


def _affine(Fbar: np.ndarray) -> np.ndarray:
    return ((MESH.nodes @ Fbar.T) - MESH.nodes).ravel()


def test_affine_field_gives_its_gradient_everywhere():
    kin = build_kinematics(MESH, Section("plane-strain", 0.01))
    Fbar = np.array([[0.8, 0.1], [-0.05, 1.3]])
    f = deformation_gradient(kin, _affine(Fbar))
    assert np.allclose(f, [0.8, 0.1, -0.05, 1.3, 1.0], atol=1e-12)


def test_axisymmetric_hoop_stretch_of_uniform_radial_expansion():
    kin = build_kinematics(MESH, Section("axisymmetric"))
    a = 0.07
    u = np.zeros((MESH.n_nodes, 2))
    u[:, 0] = a * MESH.nodes[:, 0]
    f = deformation_gradient(kin, u.ravel())
    assert np.allclose(f, [1 + a, 0.0, 0.0, 1.0, 1 + a], atol=1e-12)


@pytest.mark.parametrize("kind", ["plane-strain", "axisymmetric"])
def test_tangent_is_the_derivative_of_the_internal_force(kind):
    kin = build_kinematics(MESH, Section(kind, 0.01 if kind != "axisymmetric" else None))
    mat = NeoHookean(1e5, 0.3)
    u = 1e-3 * np.random.default_rng(3).standard_normal(kin.n_dof)
    s = mat.initial_state(kin.n_elements)

    def fint(u):
        return internal_force(kin, mat.respond(deformation_gradient(kin, u), s, 0.0).P)[0]

    K = tangent(kin, mat.respond(deformation_gradient(kin, u), s, 0.0).A).toarray()
    e = 1e-8
    eye = np.eye(kin.n_dof)
    Kfd = np.array([(fint(u + e * eye[k]) - fint(u - e * eye[k])) / (2 * e)
                    for k in range(kin.n_dof)]).T
    assert np.abs(K - Kfd).max() <= 1e-6 * np.abs(K).max()


@pytest.mark.parametrize("beta", [0.0, 0.05])
def test_rigid_rotation_gives_no_stress_or_internal_force(beta):
    kin = build_kinematics(MESH, Section("plane-strain", 0.01))
    angle = 0.7  # rad: a large rotation, not an infinitesimal one
    Q = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    f = deformation_gradient(kin, _affine(Q))
    s0 = initial_state(LAW, kin.n_elements)
    r = respond(LAW, f, s0, beta)
    scale = LAW.model.E[1]  # the stress of a unit strain, Pa
    assert np.abs(r.P).max() <= 1e-9 * scale
    fint, unit = internal_force(kin, r.P)
    stretch = internal_force(kin, respond(LAW, deformation_gradient(
        kin, _affine(np.diag([1.0 + angle, 1.0]))), s0, beta).P)[0]
    assert np.abs(fint).max() <= 1e-9 * np.abs(stretch).max()
    assert np.allclose(r.state, s0, atol=1e-12)  # nothing flows under a rotation
