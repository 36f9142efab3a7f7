"""The FE dynamic model of Eqs. 29-30 and 37 under a loading protocol.

Equations (dofs interleaved, all nodes): u̇ = v, M v̇ = −R + A λ, with the internal force
R = Σ_i F_i + c_d M_γ v + E_s M_γ u of a parallel model (n Maxwell layers, optional parallel
dashpot c_d and spring E_s) and each Maxwell layer dF_i/dt = −r_i F_i + E_i M_γ v, r_i = E_i/c_i
(Eq. 29), with c_i → c_i ± α_i for dual-moduli layers (Eq. 37, κ from the phase). The
constraints A ᵀu = b(t) (floor, plate) are imposed by eliminating the prescribed dofs; λ, the
constraint force, is recovered exactly from the constrained rows of the discrete equations, and
the plate force is −Σ λ_y over the plate nodes (positive when compressing).

Time integration: fixed-step BDF2, restarted at the start of every phase (where the prescribed
velocity jumps) with two one-step steps, each an extrapolated backward Euler,
y⁺ = 2·BE(h/4)⁴ − BE(h/2)², so that both BDF2 history points lie after the jump.
Why BDF2: it is A- and L-stable and second order with one linear solve per step. L-stability
matters here: a parallel dashpot (and the Maxwell layers seen through the mass) create modes far
faster than any practical step; the trapezoidal rule and generalized-α keep their amplification
near −1 for such modes and leave a decaying sawtooth in the plate force after each velocity
jump, while BDF2 damps them within a step or two. TR-BDF2 would need two solves per step. Why
this start: stepping the two-step formula across the kink, or starting with plain backward Euler
(local error O(h²) with a large constant, r²h²/2), measurably lowers the observed order (~1.3 at
r·h ≈ 0.1-1); the extrapolated start has local error O(h³), and its amplification still tends
to 0 for stiff modes. Phases are stepped with the largest step <= dt that divides them.

Speed: the layer forces are carried in force space with the velocity's stiffness image
P = M_γ v taken from the solved equations themselves ((M_γ v)_free = (rhs − M v)_free/(βk)), so a
step costs one back-substitution, vector updates, and a small product for the plate rows only
(with a lumped mass: 10 NumPy calls in all, Stepper._run_lumped).
The free-dof matrix M + βk M_γ is factorized once per (constraint set, viscosities, step) and
reused; push and hold share it. The start steps of each phase (other β) are solved by conjugate
gradients preconditioned with that factor, so only one factor is alive at a time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from math import ceil, isfinite

import numpy as np

from rheosim.errors import ModelError, ProtocolError
from rheosim.fe.assembly import connection_matrices, mass_matrix, stiffness_per_modulus
from rheosim.fe.constraints import boundary_dofs
from rheosim.fe.linsys import single_threaded_blas
from rheosim.fe.mesh import TriMesh, node_sets
from rheosim.fe.protocol import Protocol
from rheosim.fe.stepping import Stepper, make_ordering, phase_system
from rheosim.physics.models import ParallelModel


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """In-memory results of :func:`simulate` (SI units).

    time : step times in s, shape (n_steps+1,).
    plate_force : N, positive when compressing, shape (n_steps+1,) (0 once the plate is lifted).
    output_time : s, shape (n_out,) (every ``output_every`` steps, plus the last step).
    displacement : m, shape (n_out, n_nodes, 2).
    initial_shape, held_shape, final_shape : node positions in m, shape (n_nodes, 2), at t = 0,
        at the release (t_p + t_h; the end for protocols without release) and at the end.
    phase_end_times : s, shape (n_phases,).
    layer_forces : nodal forces F_i of the Maxwell layers in N, shape (n_out, n_layers,
        n_nodes, 2), or None.
    """

    time: np.ndarray
    plate_force: np.ndarray
    output_time: np.ndarray
    displacement: np.ndarray
    initial_shape: np.ndarray
    held_shape: np.ndarray
    final_shape: np.ndarray
    phase_end_times: np.ndarray
    layer_forces: np.ndarray | None = None


def _steps(protocol: Protocol, dt: float) -> list[tuple[int, float]]:
    """(number of steps, step) per phase: the largest step <= dt dividing the phase duration."""
    if not isfinite(dt) or dt <= 0:
        raise ProtocolError(f"time step dt must be a positive time in s, got {dt!r}")
    out = []
    for p in protocol.phases:
        n = max(1, ceil(p.duration / dt - 1e-9))
        out.append((n, p.duration / n))
    return out


def simulate(
    mesh: TriMesh,
    thickness: float,
    density: float,
    model: ParallelModel,
    poisson: float,
    protocol: Protocol,
    dt: float,
    output_every: int = 1,
    mass: str = "lumped",
    store_layer_forces: bool = False,
    progress: Callable[[float], None] | None = None,
    linear_solver: str = "auto",
    displacement_sink: Callable[[int, np.ndarray], None] | None = None,
) -> SimulationResult:
    """Simulate the FE dynamic model (Eqs. 29-30, 37) under a protocol.

    Parameters
    ----------
    mesh : the body (m); thickness : h in m; density : ρ in kg/m³.
    model : parallel model on every element (a serial model enters through its parallel
        equivalent, rheosim.physics.conversion.to_parallel).
    poisson : Poisson's ratio γ shared by all layers (plane strain).
    protocol : phases, plate geometry, contact and floor (rheosim.fe.protocol).
    dt : maximum time step in s; each phase uses the largest step <= dt that divides it.
    output_every : store displacements every this many steps (the last step is always stored).
    mass : "lumped" (diagonal, fastest) or "consistent".
    store_layer_forces : also store every Maxwell layer's nodal forces at output times.
    progress : optional callback receiving the completed fraction (0..1], called <= ~100 times.
    linear_solver : "auto", "banded" (RCM + LAPACK banded Cholesky) or "superlu".
    displacement_sink : optional ``sink(j, u)`` receiving the j-th stored displacement u, m,
        shape (n_nodes, 2), instead of keeping them all (for runs too large for memory; e.g.
        written straight to an HDF5 file). ``displacement`` is then empty, shape (0, n_nodes, 2).

    Returns
    -------
    SimulationResult.
    """
    if not isinstance(model, ParallelModel):
        raise ModelError(
            f"simulate needs a ParallelModel, got {type(model).__name__}; convert serial models "
            "with rheosim.physics.conversion.to_parallel"
        )
    if mass not in ("lumped", "consistent"):
        raise ModelError(f"mass must be 'lumped' or 'consistent', got {mass!r}")
    if int(output_every) != output_every or output_every < 1:
        raise ProtocolError(f"output_every must be a positive integer, got {output_every!r}")
    protocol.check_against(mesh)
    with single_threaded_blas():
        return _simulate(mesh, thickness, density, model, poisson, protocol, dt, int(output_every),
                         mass, store_layer_forces, progress, linear_solver, displacement_sink)


def _simulate(mesh, thickness, density, model, poisson, protocol, dt, output_every, mass,
              store_layer_forces, progress, linear_solver, sink=None) -> SimulationResult:
    steps = _steps(protocol, dt)
    J_lambda, J_mu = connection_matrices(mesh, thickness)
    Mg = stiffness_per_modulus(J_lambda, J_mu, poisson)
    M = mass_matrix(mesh, thickness, density, lumped=(mass == "lumped"))
    sets = node_sets(mesh, protocol.plate_width, protocol.plate_center)
    bd = boundary_dofs(mesh, sets, protocol.contact, protocol.floor, protocol.plate_center)

    n_dof = 2 * mesh.n_nodes
    lumped = mass == "lumped"
    attached = [p.plate_attached for p in protocol.phases]
    always = bd.constrained(True) if all(attached) else bd.floor
    need_rows = np.arange(n_dof) if store_layer_forces else np.setdiff1d(np.arange(n_dof), always)
    orders: dict = {}  # built when first needed, dropped after the last phase using it (memory)

    def ordering(a: bool):
        if a not in orders:
            orders[a] = make_ordering(Mg, M, bd.constrained(a),
                                      bd.plate_y if a else np.zeros(0, np.int64), need_rows,
                                      lumped)
        return orders[a]

    del J_lambda, J_mu

    n_total = sum(n for n, _ in steps)
    time = np.empty(n_total + 1)
    force = np.zeros(n_total + 1)
    out_idx = np.unique(np.append(np.arange(0, n_total + 1, output_every), n_total))
    is_out = np.zeros(n_total + 1, dtype=bool)
    is_out[out_idx] = True
    every = -(-n_total // 100)  # at most ~100 progress calls
    if progress is not None:
        is_out[every::every] = True  # the store callback also reports progress
        is_out[n_total] = True
    disp = np.zeros((out_idx.size if sink is None else 0, mesh.n_nodes, 2))
    n_lay = model.n
    layers = np.zeros((out_idx.size, n_lay, mesh.n_nodes, 2)) if store_layer_forces else None
    n_y = n_lay + (1 if model.spring > 0 else 0)
    state = np.zeros((2 + n_y, n_dof))  # [u, F_1..F_n, (E_s M_γ u), v], original ordering
    held = None

    def store(i: int, y: np.ndarray, inv: np.ndarray) -> None:
        j = int(np.searchsorted(out_idx, i))
        if j < out_idx.size and out_idx[j] == i:
            if sink is None:
                disp[j] = y[0][inv].reshape(-1, 2)
            else:
                sink(j, y[0][inv].reshape(-1, 2))
            if layers is not None and n_lay:
                layers[j] = y[1 : 1 + n_lay][:, inv].reshape(n_lay, mesh.n_nodes, 2)
        if progress is not None and (i % every == 0 or i == n_total) and i > 0:
            progress(i / n_total)

    store(0, state, np.arange(n_dof))
    bdf_cache: dict = {}  # BDF2 systems by (attached, switch, β); push and hold share one

    step0, t0 = 0, 0.0
    for ip, (p, (n, h)) in enumerate(zip(protocol.phases, steps, strict=True)):
        order = ordering(p.plate_attached)
        if all(q.plate_attached == p.plate_attached for q in protocol.phases[ip:]):
            Mg = M = None  # no other ordering will be needed (memory)
        sw = p.viscosity_switch
        vc = np.zeros(n_dof - order.nf)
        vc[: order.npy] = -p.plate_velocity
        key = (p.plate_attached, sw, 2 * h / 3)
        if key not in bdf_cache:
            bdf_cache[key] = phase_system(order, model, sw, 2 * h / 3, linear_solver)
        bdf = bdf_cache[key]
        stepper = Stepper(order, state.shape[0], vc, lumped)  # after the factorization (peak)
        # start steps (β = h/4, h/2) solve by CG preconditioned with the BDF2 factor (no new one)
        time[step0 : step0 + n + 1] = t0 + h * np.arange(n + 1)
        n_start = min(n, 2)
        inv = order.inv
        stepper.start(state[:, order.perm], phase_system(order, model, sw, h / 4, precond=bdf),
                      phase_system(order, model, sw, h / 2, precond=bdf), n_start,
                      force[step0:], is_out[step0:],
                      lambda s, y, i0=step0, inv=inv: store(i0 + s, y, inv))
        if n > n_start:
            i0 = step0 + n_start
            stepper.run(bdf, n - n_start, force[i0:], is_out[i0:],
                        lambda s, y, i0=i0, inv=inv: store(i0 + s, y, inv))
        later = {(q.plate_attached, q.viscosity_switch, 2 * hq / 3)
                 for q, (_, hq) in zip(protocol.phases[ip + 1 :], steps[ip + 1 :], strict=True)}
        for key in [key for key in bdf_cache if key not in later]:
            del bdf_cache[key]  # no later phase uses it (memory)
        state = stepper.current[:, order.inv]
        del stepper, bdf  # buffers and (if evicted) the factor, before the next phase's (memory)
        if all(q.plate_attached != p.plate_attached for q in protocol.phases[ip + 1 :]):
            del orders[p.plate_attached], order  # no later phase uses this ordering
        step0, t0 = step0 + n, t0 + p.duration
        if p.plate_attached:
            held = state[0].reshape(-1, 2).copy()
    time[-1] = t0
    initial = mesh.nodes.copy()
    final = initial + state[0].reshape(-1, 2)
    held_shape = initial + (held if held is not None else state[0].reshape(-1, 2))
    return SimulationResult(
        time=time,
        plate_force=force,
        output_time=time[out_idx],
        displacement=disp,
        initial_shape=initial,
        held_shape=held_shape,
        final_shape=final,
        phase_end_times=np.cumsum([p.duration for p in protocol.phases]),
        layer_forces=layers,
    )
