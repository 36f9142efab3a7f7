"""The 2D finite-element dynamic engine (Wang & Hirai §IV, Eqs. 29-34 and 37).

Modules (see docs/architecture.md): ``mesh`` (TriMesh, rectangle_mesh, node sets, marker
location and interpolation), ``grid`` (grid lines through given x, e.g. the plate edges; the
plate-contact edge check), ``mesh_io`` (Gmsh .msh via meshio, rheosim .h5), ``assembly``
(J_λ, J_μ, mass, M_γ), ``constraints`` (floor and plate dofs), ``protocol`` (the protocol as a
value), ``solver`` (``simulate`` → SimulationResult; exact plate reaction), ``integrate``
(fixed or error-controlled BDF2 per phase, dense output), ``stepping`` (the one step kernel and
the factorized step systems), ``linsys`` (banded Cholesky / SuperLU, BLAS threads) and
``quasistatic`` (v_N^push, g, Eqs. 31-32 force, Eq. 34 residual shape). SI units throughout;
no YAML, no result files.
"""
