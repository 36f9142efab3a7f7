"""The FE dynamic model of Eqs. 29-30 and 37 under a loading protocol.

Equations (dofs interleaved, all nodes): u̇ = v, M v̇ = −R + A λ, with the internal force
R = Σ_i F_i + c_d M_γ v + E_s M_γ u of a parallel model (n Maxwell layers, optional parallel
dashpot c_d and spring E_s) and each Maxwell layer dF_i/dt = −r_i F_i + E_i M_γ v, r_i = E_i/c_i
(Eq. 29), with c_i → c_i ± α_i for dual-moduli layers (Eq. 37, κ from the phase). The
constraints A ᵀu = b(t) (floor, plate) are imposed by eliminating the prescribed dofs; λ, the
constraint force, is recovered exactly from the constrained rows of the discrete equations, and
the plate force is −Σ λ_y over the plate nodes (positive when compressing).

Time integration (rheosim.fe.integrate): BDF2, L-stable and second order, restarted at every
phase (where the prescribed velocity jumps) with two extrapolated backward-Euler steps;
error-controlled by default (steps D·2^(−j) chosen by a PI controller from the local error of
the displacement and the layer forces against rtol/atol), or with a fixed step dt (the largest
step <= dt that divides each phase). Shapes are stored at requested times by dense output; the
plate force is sampled at the accepted steps (:meth:`SimulationResult.force_at` interpolates it).

Speed: the layer forces are carried in force space with the velocity's stiffness image
P = M_γ v taken from the solved equations themselves ((M_γ v)_free = (rhs − M v)_free/(βk)), so a
step costs one back-substitution, vector updates, and a small product for the plate rows only
(rheosim.fe.stepping.StepKernel). The free-dof matrix M + βk M_γ is factorized once per
(constraint set, viscosities, β) and kept while it is among the few most recently used.

Bodies with material regions (rheosim.fe.body.Region: their own parallel model and Poisson's
ratio) run the same integrators and contact engine on the step kernel of several materials
(rheosim.fe.regions_step: one product P_r = M_γ^r v per material and step; rheosim.fe.layers
chooses the kernel and scales the error control per material); one material keeps the fast
kernel above unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from math import ceil, isfinite

import numpy as np

from rheosim.errors import ModelError, ProtocolError
from rheosim.fe.body import Body
from rheosim.fe.contact import (
    Candidates,
    ContactEvent,
    ContactSystems,
    ContactWatch,
    PlateMotion,
    SegmentIntegrator,
    refine_event,
)
from rheosim.fe.integrate import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    WAVE_DAMPING,
    ErrorNorm,
    PhaseIntegrator,
    StepCounts,
)
from rheosim.fe.layers import material_plan
from rheosim.fe.linsys import single_threaded_blas
from rheosim.fe.mesh import TriMesh
from rheosim.fe.protocol import Protocol
from rheosim.physics.models import ParallelModel


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """In-memory results of :func:`simulate` (SI units).

    time : times of the plate-force samples (t = 0 and every accepted step) in s, (n_steps+1,).
    plate_force : N, positive when compressing, shape (n_steps+1,) (0 once the plate is lifted).
    output_time : s, shape (n_out,) (the requested output times, the end always included).
    displacement : m, shape (n_out, n_nodes, 2), at output_time (dense output).
    initial_shape, held_shape, final_shape : node positions in m, shape (n_nodes, 2), at t = 0,
        at the release (t_p + t_h; the end for protocols without release) and at final_time.
    phase_end_times : s, shape (n_phases,).
    layer_forces : nodal forces F_i of the Maxwell layers in N, shape (n_out, n_layers,
        n_nodes, 2), or None; with regions, the layers of each material in turn (the order of
        :meth:`rheosim.fe.body.Body.materials`: the regions, then the rest), each zero on the
        nodes its material does not touch.
    counts : accepted and rejected steps and factorizations.
    final_time : time of final_shape, s.
    plate_position : plate displacement from first touch in m, positive down, at ``time``
        (prescribed, or solved in force phases; NaN after a release), (n_steps+1,).
    contact_width : m, at ``time``: the length of the top surface in contact (the x-extent of
        the top edges whose two nodes touch the plate; 0 when off), (n_steps+1,).
    phase_shapes : node positions in m at the end of every phase, (n_phases, n_nodes, 2);
        phase_names : the phases' names.
    contact_tension : N, at ``time``: the largest tensile reaction of a node in contact (0 if
        none; bounded by the contact tolerance, rheosim.fe.contact), (n_steps+1,).
    penetration : m, at ``time``: the deepest penetration of a free node under the plate into
        it (0 if none), (n_steps+1,).
    plate_force_sensitivity : d plate_force/dθ at ``time`` for the parameters
        ``sensitivity_names`` (N per unit θ), (n_steps+1, k), or None (the finite-strain
        engine's direct differentiation, ``simulate_finite(..., sensitivities=True)``).
    plate_position_sensitivity : d plate_position/dθ at ``time`` (m per unit θ), the same
        shape: nonzero in force-controlled (creep) phases, where the position is the response.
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
    counts: StepCounts = field(default_factory=StepCounts)
    final_time: float = float("nan")
    plate_position: np.ndarray | None = None
    contact_width: np.ndarray | None = None
    phase_shapes: np.ndarray | None = None
    phase_names: tuple[str, ...] = ()
    contact_tension: np.ndarray | None = None
    penetration: np.ndarray | None = None
    plate_force_sensitivity: np.ndarray | None = None
    sensitivity_names: tuple[str, ...] = ()
    plate_position_sensitivity: np.ndarray | None = None

    def force_at(self, t: np.ndarray) -> np.ndarray:
        """Plate force in N at times t (s), by the quadratic through the nearest three samples
        of the same phase (the BDF2 interpolant; the force jumps between phases, at velocity
        jumps, so no interpolant spans a phase start). Shape of t."""
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        out = np.empty(flat.size)
        ends = self.phase_end_times
        phase = np.minimum(np.searchsorted(ends, flat * (1 - 1e-14), side="left"), ends.size - 1)
        starts = np.concatenate([[0.0], ends[:-1]])
        for p in np.unique(phase):
            q = phase == p
            lo = int(np.searchsorted(self.time, starts[p], side="right"))  # after the start
            hi = int(np.searchsorted(self.time, ends[p] * (1 + 1e-14), side="right"))
            ts, fs = self.time[lo:hi], self.plate_force[lo:hi]
            if ts.size < 3:
                out[q] = np.interp(flat[q], ts, fs) if ts.size else 0.0
                continue
            k = np.clip(np.searchsorted(ts, flat[q], side="left"), 2, ts.size - 1)  # (k−2..k]
            x, (t0, t1, t2) = flat[q], (ts[k - 2], ts[k - 1], ts[k])
            out[q] = (fs[k - 2] * (x - t1) * (x - t2) / ((t0 - t1) * (t0 - t2))
                      + fs[k - 1] * (x - t0) * (x - t2) / ((t1 - t0) * (t1 - t2))
                      + fs[k] * (x - t0) * (x - t1) / ((t2 - t0) * (t2 - t1)))
        out[flat <= self.time[0]] = self.plate_force[0]  # the sample at t = 0 itself
        return out.reshape(t.shape)


@dataclass(frozen=True)
class SolverOptions:
    """Time-stepping options of :func:`simulate`.

    Parameters
    ----------
    dt : fixed time step in s (each phase uses the largest step <= dt that divides it), or None
        for error-controlled steps (rtol, atol).
    rtol : relative tolerance of the local error per step in the displacement and in every
        layer force, against the field's largest current magnitude (-).
    atol : absolute tolerance of that local error in m: of the displacement, and of each layer
        force's elastic displacement image F_i/(E_i·diag M_γ).
    mass : "lumped" (diagonal, fastest) or "consistent".
    linear_solver : "auto", "banded" (RCM + LAPACK banded Cholesky) or "superlu".
    """

    dt: float | None = None
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    mass: str = "lumped"
    linear_solver: str = "auto"


@dataclass(frozen=True)
class OutputOptions:
    """What :func:`simulate` stores.

    Parameters
    ----------
    every : without ``interval``, store shapes every this many (accepted) steps.
    interval : store shapes every this many s (dense output) instead of ``every``.
    final_time : time of ``final_shape`` in s (default: the end of the protocol).
    layer_forces : also store every Maxwell layer's nodal forces at output times.
    """

    every: int = 1
    interval: float | None = None
    final_time: float | None = None
    layer_forces: bool = False


def _steps(protocol: Protocol, dt: float) -> list[int]:
    """Steps per phase: the largest step <= dt dividing the phase duration."""
    if not isfinite(dt) or dt <= 0:
        raise ProtocolError(f"time step dt must be a positive time in s, got {dt!r}")
    return [max(1, ceil(p.duration / dt - 1e-9)) for p in protocol.phases]


def _check_tolerances(rtol: float, atol: float) -> None:
    if not (isfinite(rtol) and 0 < rtol < 1):
        raise ProtocolError(f"rtol must be a relative tolerance in (0, 1), got {rtol!r}")
    if not (isfinite(atol) and atol > 0):
        raise ProtocolError(f"atol must be a positive displacement in m, got {atol!r}")


def _check_outputs(output: OutputOptions, end: float) -> None:
    every, interval, final_time = output.every, output.interval, output.final_time
    if int(every) != every or every < 1:
        raise ProtocolError(f"output_every must be a positive integer, got {every!r}")
    if interval is not None and not (isfinite(interval) and interval > 0):
        raise ProtocolError(f"output_interval must be a positive time in s, got {interval!r}")
    if final_time is not None and not (isfinite(final_time) and 0 < final_time <= end):
        raise ProtocolError(f"final_time must lie in (0, {end:g}] s (the protocol), got "
                            f"{final_time!r}")


def simulate(
    body: Body,
    model: ParallelModel,
    poisson: float,
    protocol: Protocol,
    solver: SolverOptions = SolverOptions(),
    output: OutputOptions = OutputOptions(),
    progress: Callable[[float], None] | None = None,
    displacement_sink: Callable[[int, np.ndarray], None] | None = None,
) -> SimulationResult:
    """Simulate the FE dynamic model (Eqs. 29-30, 37) under a protocol.

    Parameters
    ----------
    body : the discretised body: mesh (m), section, density (kg/m³), regions
        (:class:`rheosim.fe.body.Body`).
    model : parallel model on every element (a serial model enters through its parallel
        equivalent, rheosim.physics.conversion.to_parallel).
    poisson : Poisson's ratio γ shared by all layers (of the elements no region claims).
    protocol : phases, plate geometry, contact and floor (rheosim.fe.protocol); any number of
        phases.
    solver : fixed or error-controlled steps, mass matrix, linear solver (:class:`SolverOptions`).
    output : stored shapes, final-shape time, layer forces (:class:`OutputOptions`).
    progress : optional callback receiving the completed fraction (0..1], called <= ~100 times.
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
    if solver.mass not in ("lumped", "consistent"):
        raise ModelError(f"mass must be 'lumped' or 'consistent', got {solver.mass!r}")
    end = protocol.total_time
    _check_outputs(output, end)
    steps = _steps(protocol, solver.dt) if solver.dt is not None else None
    _check_tolerances(solver.rtol, solver.atol)
    protocol.check_against(body)
    outputs = _OutputPlan(end, output.every, output.interval,
                          end if output.final_time is None else float(output.final_time))
    run = _Run(steps, solver, outputs, output.layer_forces, progress, displacement_sink)
    with single_threaded_blas():
        if protocol.needs_contact_engine:
            return _ContactRun(body, model, poisson, protocol, run).run()
        return _simulate(body, model, poisson, protocol, run)


@dataclass
class _OutputPlan:
    """Which times get stored shapes: every ``every`` steps or a uniform grid, and final_time."""

    end: float
    every: int
    interval: float | None
    final_time: float

    def grid(self) -> np.ndarray:
        if self.interval is None:
            return np.array([self.end])
        n = int(np.floor(self.end / self.interval * (1 + 1e-12)))
        return np.unique(np.append(self.interval * np.arange(n + 1), self.end))


@dataclass(frozen=True, eq=False)
class _Run:
    """A checked simulate call: steps per phase (None: adaptive), options, callbacks."""

    steps: list[int] | None
    solver: SolverOptions
    outputs: _OutputPlan
    layer_forces: bool
    progress: Callable[[float], None] | None
    sink: Callable[[int, np.ndarray], None] | None


def _ladder_base(first: float, duration: float) -> float:
    """The step ladder's base: the family's first phase duration if it divides this one."""
    ratio = duration / first
    return first if ratio >= 1 and abs(ratio - round(ratio)) < 1e-9 * ratio else duration


class _Recorder:
    """The accepted steps' times and plate forces, the stored (dense-output) states, the final
    shape and the progress calls of one run."""

    def __init__(self, run: _Run, n_nodes: int, store_rows: int, n_dof: int) -> None:
        self.outputs, self.progress, self.sink = run.outputs, run.progress, run.sink
        self.n_nodes, self.store_rows = n_nodes, store_rows
        self.grid = self.outputs.grid()
        self.time, self.force = [0.0], [0.0]
        self.out_t, self.out_y = [0.0], [np.zeros((store_rows, n_dof))]
        if self.sink is not None:  # stream displacements: keep only the layer rows (if any)
            self.sink(0, np.zeros((n_nodes, 2)))
            self.out_y[0] = self.out_y[0][1:]
        self.final = None
        self.reported = 0.0

    def due(self, t_prev: np.ndarray, t_new: np.ndarray) -> np.ndarray:
        """Steps (t_prev, t_new] that need dense output, final_time or a progress call."""
        outputs = self.outputs
        if outputs.interval is None:
            index = len(self.time) + np.arange(t_new.size)  # global step numbers
            mask = (index % outputs.every == 0) | (t_new == outputs.end)
        else:
            grid = self.grid
            mask = np.searchsorted(grid, t_prev, "right") != np.searchsorted(grid, t_new, "right")
        mask |= (t_prev < outputs.final_time) & (outputs.final_time <= t_new)
        if self.progress is not None:
            pct = np.floor(100 * t_new / outputs.end)
            mask |= np.diff(np.concatenate([[np.floor(100 * t_prev[0] / outputs.end)], pct])) > 0
        return mask

    def _wanted(self, t_prev: float, t_new: float, k: int) -> list:
        outputs = self.outputs
        if outputs.interval is None:
            index = len(self.time) + k
            return [t_new] if index % outputs.every == 0 or t_new == outputs.end else []
        i0, i1 = np.searchsorted(self.grid, [t_prev, t_new], side="right")
        return list(self.grid[i0:i1])

    def emit(self, integ: PhaseIntegrator, t_prev: float, t_new: float, k: int = 0) -> None:
        """Dense output for (t_prev, t_new], the step numbered len(time) + k: stored shapes,
        final shape, progress."""
        inv = integ.kernel.order.inv
        outputs = self.outputs
        for t in self._wanted(t_prev, t_new, k):
            self.out_t.append(t)
            y = integ.interpolate(t, self.store_rows)[:, inv]
            if self.sink is not None:
                self.sink(len(self.out_t) - 1, y[0].reshape(-1, 2))
                y = y[1:]
            self.out_y.append(y)
        if t_prev < outputs.final_time <= t_new:
            self.final = integ.interpolate(outputs.final_time, 1)[0, inv]
        if self.progress is not None and (t_new - self.reported >= 0.01 * outputs.end
                                          or t_new == outputs.end):
            self.reported = t_new
            self.progress(t_new / outputs.end)

    def on_accept(self, integ: PhaseIntegrator, t_prev: float, t_new: float, f: float) -> None:
        self.emit(integ, t_prev, t_new)  # before recording: due() counts the steps so far
        self.time.append(t_new)
        self.force.append(f)


def _simulate(body: Body, model: ParallelModel, poisson: float, protocol: Protocol,
              run: _Run) -> SimulationResult:
    mesh, lumped = body.mesh, run.solver.mass == "lumped"
    plan = material_plan(body, model, poisson)
    M = body.mass(lumped)
    sets, bd = body.boundary_of(protocol)

    n_dof = 2 * mesh.n_nodes
    phases = protocol.phases
    always = bd.constrained(True) if all(p.plate_attached for p in phases) else bd.floor
    need_rows = np.arange(n_dof) if run.layer_forces else np.setdiff1d(np.arange(n_dof), always)
    n_lay, n_blocks = plan.n_maxwell, plan.n_blocks
    rec = _Recorder(run, mesh.n_nodes, 1 + (n_lay if run.layer_forces else 0), n_dof)
    ladders: dict = {}  # SystemLadder by (attached, switch), dropped after its last phase
    wave_rate: dict = {}  # ω_min of the slowest elastic wave by (attached, switch), rad/s
    bases: dict = {}  # step-ladder base by (attached, switch), s
    counts = StepCounts()
    ends = np.cumsum([p.duration for p in phases])
    ends[-1] = run.outputs.end
    held = None
    state = np.zeros((n_blocks, n_dof))  # [u, F_1..F_n, (E_s M_γ u), v], original ordering
    rec.phase_u = []

    t0 = 0.0
    for ip, p in enumerate(phases):
        key = (p.plate_attached, p.viscosity_switch)
        if key not in ladders:
            order = plan.ordering(M, bd.constrained(p.plate_attached),
                                  bd.plate_y if p.plate_attached else np.zeros(0, np.int64),
                                  need_rows, lumped)
            ladders[key] = plan.ladder(order, p.viscosity_switch, run.solver.linear_solver)
        ladder = ladders[key]
        order = ladder.order
        later = phases[ip + 1 :]
        if all((q.plate_attached, q.viscosity_switch) == key for q in later):
            M = None  # no other ordering will be needed (memory)
        v_prescribed = np.zeros(n_dof - order.nf)
        v_prescribed[: order.npy] = -p.plate_velocity
        kernel = plan.kernel(order, n_blocks, v_prescribed, lumped)
        duration = float(ends[ip] - t0)
        integ = PhaseIntegrator(kernel, ladder, state[:, order.perm], t0, duration, counts,
                                rec.on_accept)
        if run.steps is not None:
            t_steps, f_steps = integ.run_fixed(run.steps[ip], rec.due, rec.emit)
            rec.time.extend(t_steps.tolist())
            rec.force.extend(f_steps.tolist())
        else:
            to_m = plan.to_displacement(order)
            rtol, atol = run.solver.rtol, run.solver.atol
            base = _ladder_base(bases.setdefault(key, duration), duration)
            h0 = plan.initial_step(duration, base, rtol)
            if key not in wave_rate:  # slowest elastic wave, with the start's first system
                wave_rate[key] = plan.slowest_wave(ladder.get(h0 / 6.0))
            h_floor = WAVE_DAMPING / wave_rate[key] if wave_rate[key] > 0 else 0.0
            integ.run_adaptive(h0, ErrorNorm(to_m, rtol, atol), h_floor)
        state = integ.current[:, order.inv]
        if all((q.plate_attached, q.viscosity_switch) != key for q in later):
            counts.factorizations += ladder.factorizations
            del ladders[key]  # its factors and ordering (memory)
        del integ, kernel, ladder, order
        t0 = float(ends[ip])
        rec.phase_u.append(state[0].copy())
        if p.plate_attached:
            held = state[0].reshape(-1, 2).copy()
    _bilateral_samples(rec, protocol, mesh, sets)
    return _result(mesh, rec, run, (n_lay, held, state, ends, counts), protocol)


def _bilateral_samples(rec: _Recorder, protocol: Protocol, mesh: TriMesh, sets) -> None:
    """Plate position and contact width of the classic bilateral path, from the protocol (the
    plate nodes are attached until the release)."""
    t = np.array(rec.time)
    cand = Candidates.build(mesh.nodes, sets.plate, sets.floor, mesh.bounding_box[3])
    attached = t <= protocol.release_time * (1 + 1e-14)
    rec.position = np.where(attached, protocol.plate_displacement(t), np.nan).tolist()
    rec.width = np.where(attached, cand.width(np.ones(cand.n, dtype=bool)), 0.0).tolist()
    rec.tension = rec.penetration = [0.0] * t.size


def _result(mesh: TriMesh, rec: _Recorder, run: _Run, end_state: tuple,
            protocol: Protocol) -> SimulationResult:
    """The SimulationResult of a finished run; end_state = (n_layers, held displacement or None,
    last state, phase end times, step counts)."""
    n_lay, held, state, ends, counts = end_state
    initial = mesh.nodes.copy()
    final_u = rec.final if rec.final is not None else state[0]
    layers = None
    out_y = rec.out_y
    first = 0 if run.sink is not None else 1  # the layer rows' offset in out_y
    if run.layer_forces:
        layers = np.array([y[first : first + n_lay] for y in out_y]).reshape(
            len(out_y), n_lay, mesh.n_nodes, 2)
    disp = (np.zeros((0, mesh.n_nodes, 2)) if run.sink is not None else
            np.array([y[0] for y in out_y]).reshape(len(out_y), mesh.n_nodes, 2))
    held_u = held if held is not None else state[0].reshape(-1, 2)
    return SimulationResult(
        time=np.array(rec.time), plate_force=np.array(rec.force),
        output_time=np.array(rec.out_t), displacement=disp, initial_shape=initial,
        held_shape=initial + held_u, final_shape=initial + final_u.reshape(-1, 2),
        phase_end_times=ends.copy(), layer_forces=layers, counts=counts,
        final_time=run.outputs.final_time,
        plate_position=np.array(rec.position, dtype=float),
        contact_width=np.array(rec.width, dtype=float),
        phase_shapes=initial[None] + np.array(rec.phase_u).reshape(-1, mesh.n_nodes, 2),
        phase_names=protocol.phase_names,
        contact_tension=np.array(rec.tension, dtype=float),
        penetration=np.array(rec.penetration, dtype=float),
    )


class _AcceptAll:
    """Error norm of fixed steps on the contact path: every step passes, none doubles."""

    def __call__(self, err: np.ndarray, y: np.ndarray) -> float:
        return 1.0


def _pieces(p, t0: float, t1: float) -> list[tuple[float, float]]:
    """A phase split at the kinks of a tabulated path (each piece starts like a phase)."""
    cuts = [t0, t1]
    if p.plate_path is not None and not p.plate_path.is_sine:
        inner = [t0 + t for t in p.plate_path.times if 0.0 < t < t1 - t0 - 1e-12 * (t1 - t0)]
        cuts = [t0, *inner, t1]
    return list(zip(cuts[:-1], cuts[1:], strict=True))


class _ContactRun:
    """A simulation on the contact path (rheosim.fe.contact): any schedule, unilateral contact,
    force control. State in the original dof ordering between segments of constant contact."""

    def __init__(self, body: Body, model: ParallelModel, poisson: float, protocol: Protocol,
                 run: _Run) -> None:
        mesh, lumped = body.mesh, run.solver.mass == "lumped"
        self.plan = plan = material_plan(body, model, poisson)
        M = body.mass(lumped)
        sets, bd = body.boundary_of(protocol)
        n_dof = 2 * mesh.n_nodes
        need_rows = np.arange(n_dof) if run.layer_forces else np.setdiff1d(np.arange(n_dof),
                                                                            bd.floor)
        self.mesh, self.model, self.protocol, self.opts, self.lumped = (mesh, model, protocol,
                                                                         run, lumped)
        self.cand = Candidates.build(mesh.nodes, sets.plate, sets.floor, mesh.bounding_box[3])
        backend = run.solver.linear_solver
        self.systems = ContactSystems(
            plan.ordering, M, bd, self.cand, protocol.contact, need_rows,
            lambda order, switch: plan.ladder(order, switch, backend), lumped)
        self.n_blocks = plan.n_blocks
        self.rec = _Recorder(run, mesh.n_nodes, 1 + (plan.n_maxwell if run.layer_forces else 0),
                             n_dof)
        self.counts = StepCounts()
        self.state = np.zeros((self.n_blocks, n_dof))
        self.mask = np.zeros(self.cand.n, dtype=bool)  # candidates in contact
        self.x_target = np.zeros(self.cand.n)  # stuck u_x of the contact nodes, m
        self.d = 0.0  # plate displacement, m
        self.watch = ContactWatch(self.cand, mesh.height)
        self.phase = protocol.phases[0]
        self.seg = None  # (integrator, mask, ordering) of the running segment
        if protocol.phases[0].plate_attached:  # the plate starts just touching the top
            self.mask[:] = True
        self.r_contact = np.zeros(int(self.mask.sum()))  # their reactions at the last point, N
        self.rec.position, self.rec.width = [0.0], [self.cand.width(self.mask)]
        self.rec.tension, self.rec.penetration = [0.0], [0.0]
        self.rec.phase_u = []

    # ------------------------------------------------------------------------------ the run
    def run(self) -> SimulationResult:
        protocol, held = self.protocol, None
        ends = np.cumsum([p.duration for p in protocol.phases])
        ends[-1] = self.opts.outputs.end
        t0 = 0.0
        for ip, p in enumerate(protocol.phases):
            self.phase = p
            if not p.plate_attached:
                self.mask[:] = False
            elif not protocol.unilateral:
                self.mask[:] = True
            motion = PlateMotion(p, t0, self.d)
            for a, b in _pieces(p, t0, float(ends[ip])):
                self._piece(motion, a, b)
            if p.is_displacement_controlled:
                self.d = motion.displacement(float(ends[ip]))
            self.rec.phase_u.append(self.state[0].copy())
            if p.plate_attached:
                held = self.state[0].reshape(-1, 2).copy()
            t0 = float(ends[ip])
        self.counts.factorizations += self.systems.total_factorizations()
        return _result(self.mesh, self.rec, self.opts,
                       (self.plan.n_maxwell, held, self.state, ends, self.counts), protocol)

    def _piece(self, motion: PlateMotion, a: float, b: float) -> None:
        """Integrate [a, b] of one phase, restarting at every contact event."""
        t, repeats = a, 0
        limit = 4 * self.cand.n + 8
        while t < b - 1e-12 * max(b, 1.0):
            try:
                integ = self._segment(motion, t, b)
            except ContactEvent as ev:
                repeats = repeats + 1 if ev.time <= t + 1e-12 * max(b, 1.0) else 0
                if repeats > limit:
                    raise ProtocolError(
                        f"phase {self.phase.name!r}: the contact set does not settle at "
                        f"t = {t:.6g} s (nodes keep entering and leaving contact); try a "
                        "smaller time step or a finer mesh") from None
                self._event(ev)
                t = ev.time
                continue
            integ_end = integ.slot_of(b)
            self.state = integ.current[:, self.seg[2].inv]
            self.d = float(integ.slot_d[integ_end])
            self.r_contact = integ.slot_r[integ_end].copy()
            t = b

    def _segment(self, motion: PlateMotion, t: float, b: float) -> SegmentIntegrator:
        p, systems = self.phase, self.systems
        mask = self.mask.copy()
        if p.kind == "force" and not mask.any():
            raise ProtocolError(
                f"phase {p.name!r} (force step) at t = {t:.6g} s: no node is in contact with "
                "the plate; add a move step to bring the plate into contact first")
        order, ladder, key = systems.get(mask, p.viscosity_switch)
        kernel = self.plan.contact_kernel(order, self.n_blocks, self.lumped,
                               systems.contact_data(order, mask, self.x_target), motion)
        duration = b - t
        integ = SegmentIntegrator(kernel, ladder, self.state[:, order.perm], t,
                                  (duration, self.d), self.counts, self._on_accept)
        self.seg = (integ, mask, order)
        if self._watching:
            self.watch.reset(mask, self._indicators(mask, self.state[0], np.arange(
                self.state.shape[1]), self.d, self.r_contact))
        solver = self.opts.solver
        if solver.dt is not None:
            n = max(1, ceil(duration / solver.dt - 1e-9))
            integ.run_adaptive(duration / n, _AcceptAll())
            return integ
        to_m = self.plan.to_displacement(order)
        h0 = self.plan.initial_step(duration, duration, solver.rtol)
        if key not in systems.wave:
            systems.wave[key] = self.plan.slowest_wave(ladder.get(h0 / 6.0))
        wave = systems.wave[key]
        h_floor = WAVE_DAMPING / wave if wave > 0 else 0.0
        integ.run_adaptive(h0, ErrorNorm(to_m, solver.rtol, solver.atol), h_floor)
        return integ

    @property
    def _watching(self) -> bool:
        return self.protocol.unilateral and self.phase.plate_attached

    def _indicators(self, mask, u, inv, d, r) -> np.ndarray:
        if not self.phase.plate_attached:
            return np.zeros(self.cand.n)
        return self.watch.indicators(mask, u, inv, d, r)

    # ------------------------------------------------------------------------- callbacks
    def _on_accept(self, integ: SegmentIntegrator, t_prev: float, t_new: float,
                   force: float) -> None:
        _, mask, order = self.seg
        slot = integ.slot_of(t_new)
        d, r = float(integ.slot_d[slot]), integ.slot_r[slot]
        if self.phase.kind == "force" and not d < self.mesh.height:  # NaN too
            raise ProtocolError(
                f"phase {self.phase.name!r}: at t = {t_new:.4g} s the plate under "
                f"{self.phase.plate_force:g} N has sunk {d:.4g} m, through the body "
                f"({self.mesh.height:.4g} m high) to the floor; expected a force the body "
                "can carry (N) or a shorter time")
        if self._watching:
            ind = self.watch.indicators(mask, integ.slots[slot][0], order.inv, d, r)
            self.watch.check(mask, ind, d, t_prev, t_new)  # ContactEvent: see _event
        self._record(integ, t_prev, t_new, force, d)

    def _record(self, integ, t_prev: float, t_new: float, force: float, d: float) -> None:
        rec, mask = self.rec, self.seg[1]
        rec.emit(integ, t_prev, t_new)
        rec.time.append(t_new)
        rec.force.append(force)
        rec.position.append(d if self.phase.plate_attached else np.nan)
        rec.width.append(self.cand.width(mask))
        tension, depth = self.watch.worst if self._watching else (0.0, 0.0)
        rec.tension.append(max(0.0, -tension))
        rec.penetration.append(max(0.0, depth))

    def _event(self, ev: ContactEvent) -> None:
        """Restart state at a contact event: dense output at t*, the new contact set."""
        integ, mask, order = self.seg

        def at(t):
            y, d, r = integ.at(t)
            return y, d, r, self.watch.indicators(mask, y[0], order.inv, d, r)

        if ev.bracket[0] > integ.t0:  # not at the segment start: the indicator's dense zero
            ev.time = refine_event(ev, lambda t: at(t)[3][ev.bracket[3]])
        y, d, r, ind = at(ev.time)
        self.watch.worst = (float(ind[mask].min()) if mask.any() else 0.0,
                            float(-ind[~mask].min()) if (~mask).any() else 0.0)
        if ev.time > self.rec.time[-1] * (1 + 1e-14) + 1e-300:
            self._record(integ, self.rec.time[-1], ev.time, float(r.sum()), d)
        self.state = y[:, order.inv]
        self.d = d
        new = mask ^ ev.switch
        enter = new & ~mask
        self.x_target[enter] = self.state[0][2 * self.cand.nodes[enter]]
        full = np.zeros(self.cand.n)
        full[mask] = r
        self.r_contact = full[new]
        self.mask = new
