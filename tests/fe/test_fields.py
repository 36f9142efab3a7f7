"""Element strain and stress (rheosim.fe.fields) against the solver's own layer forces.

The solver carries each Maxwell layer's nodal forces F_i = Σ_e h A_e B_eᵀ σ_i,e; the stresses
derived from the stored displacements must assemble back to them (to the O(Δ²) error of a
piecewise-linear strain between outputs: outputs at every step here).
"""

import numpy as np

from rheosim.fe.assembly import element_dofs, simplex_gradients
from rheosim.fe.fields import StressIntegrator, element_strain, strain_operator
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.physics.models import ParallelModel

W, H, THICK = 0.06, 0.02, 0.03


def test_branch_stresses_assemble_to_the_solver_layer_forces():
    model = ParallelModel(E=(3e4, 7e4), c=(1e6, 7e4), alpha=(2e5, 1e4))
    mesh = rectangle_mesh(W, H, 6, 4, "crossed")
    protocol = push_hold_release(1e-3, 2.0, 2.0, 2.0, 0.02, W / 2)
    res = simulate(Body(mesh, THICK, 1200.0), model, 0.3, protocol, SolverOptions(dt=0.0025),
                   OutputOptions(every=1, layer_forces=True))
    op = strain_operator(mesh.nodes, mesh.triangles)
    _, area = simplex_gradients(mesh.nodes, mesh.triangles)
    dofs = element_dofs(mesh.triangles, 2)
    integ = StressIntegrator(model, 0.3, mesh.n_elements)
    release = protocol.release_time
    worst = 0.0
    for j, t in enumerate(res.output_time):
        s = integ.step(t, element_strain(op, res.displacement[j]), t > release * (1 + 1e-12))
        for i in range(model.n):
            sig = s[f"branch{i + 1}"]
            voigt = np.stack([sig[:, 0, 0], sig[:, 1, 1], sig[:, 0, 1]], axis=1)
            fe = np.einsum("eji,ej->ei", op[0], voigt) * (THICK * area)[:, None]
            nodal = np.zeros(2 * mesh.n_nodes)
            np.add.at(nodal, dofs, fe)
            ref = res.layer_forces[j, i].reshape(-1)
            scale = np.abs(res.layer_forces[:, i]).max()
            worst = max(worst, np.abs(nodal - ref).max() / scale)
    assert worst < 1e-3, worst  # 2e-3 at dt = 0.005 s: the O(dt²) of BDF2 against exact
    np.testing.assert_allclose(s["total"], s["branch1"] + s["branch2"])
