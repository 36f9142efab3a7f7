"""simulate_finite: the finite-strain body under a loading protocol (issue 20 §1).

The same inputs and the same :class:`rheosim.fe.solver.SimulationResult` as the small-strain
engine (rheosim.fe.solver.simulate), so every writer, plot and report works unchanged; the
body is total-Lagrangian on its reference triangles (rheosim.fe.finite.kinematics), the
material a finite-strain law per phase (``rheosim.physics.finite_strain.FiniteLaw``, or any
rheosim.fe.finite.material.PointMaterial), the plate a rigid flat in unilateral contact in the
deformed configuration (rheosim.fe.finite.contact), and every phase is stepped by adaptive
BDF2 with Newton iterations (rheosim.fe.finite.stepper, system, newton).

Phases: move, hold, path (tabulated pieces restart at their kinks, like the small engine),
force (creep: the plate position d is one more unknown, with the plate's balance −Σ λ_y = F
closing the system, rheosim.fe.finite.system) and release. ``Protocol.unilateral = False``
keeps the top nodes under the plate attached (also in tension) until the release, as the
small engine's shorthand does, while every other boundary node may still touch the plate;
``True`` makes every candidate unilateral (lift-off and re-contact).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from math import ceil, isfinite

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

import rheosim.fe.finite.contact as ct
from rheosim.errors import ModelError, ProtocolError
from rheosim.fe.body import Body
from rheosim.fe.finite.kinematics import build_kinematics
from rheosim.fe.finite.material import PointMaterial
from rheosim.fe.finite.newton import NewtonOptions
from rheosim.fe.finite.sensitivity import Sensitivities
from rheosim.fe.finite.stepper import PhaseSpec, PhaseStepper, Point, interpolate, state_rate
from rheosim.fe.finite.system import UNIT_FLOOR, FiniteSystem, StepSolution, elastic_tangent
from rheosim.fe.integrate import WAVE_DAMPING, StepCounts
from rheosim.fe.linsys import single_threaded_blas
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import (
    OutputOptions,
    SimulationResult,
    SolverOptions,
    _check_outputs,
    _check_tolerances,
    _OutputPlan,
)


def as_point_material(law, section: str) -> PointMaterial:
    """A FiniteLaw as a :class:`PointMaterial` of the section; a PointMaterial unchanged."""
    if isinstance(law, PointMaterial):
        return law
    from rheosim.fe.finite.law import LawMaterial  # the physics law, adapted to the section

    return LawMaterial(law, section)


def _laws(law_for_phase, n: int, protocol: Protocol) -> list:
    if callable(law_for_phase):
        return [law_for_phase(i) for i in range(n)]
    loading, unloading = law_for_phase
    return [unloading if p.viscosity_switch else loading for p in protocol.phases]


def _pieces(p: Phase, t0: float, t1: float) -> list[tuple[float, float]]:
    """A phase split at the kinks of a tabulated path (each piece restarts like a phase)."""
    cuts = [t0, t1]
    if p.plate_path is not None and not p.plate_path.is_sine:
        inner = [t0 + t for t in p.plate_path.times if 0.0 < t < t1 - t0 - 1e-12 * (t1 - t0)]
        cuts = [t0, *inner, t1]
    return list(zip(cuts[:-1], cuts[1:], strict=True))


def _check(body: Body, protocol: Protocol, solver: SolverOptions, materials: list) -> None:
    from rheosim.fe.finite.regions import RegionMaterial

    if body.regions and not all(isinstance(m, RegionMaterial) for m in materials):
        raise ModelError("finite strain: a body with material regions needs a RegionMaterial "
                         "(rheosim.fe.finite.regions) in every phase; expected one, or a body "
                         "of one material")
    if solver.mass not in ("lumped", "consistent"):
        raise ModelError(f"mass must be 'lumped' or 'consistent', got {solver.mass!r}")
    _check_tolerances(solver.rtol, solver.atol)
    if solver.dt is not None and not (isfinite(solver.dt) and solver.dt > 0):
        raise ModelError(f"time step dt must be a positive time in s, got {solver.dt!r}")


def slowest_wave(K: sp.csr_matrix, M: sp.csr_matrix, held: np.ndarray) -> float:
    """ω_min in rad/s: the smallest ω of K_ff x = ω² M_ff x (shift-invert Lanczos about 0;
    0 when the free system is empty or singular)."""
    free = np.setdiff1d(np.arange(K.shape[0]), held)
    if free.size < 3:
        return 0.0
    Kf, Mf = K[free][:, free].tocsc(), M[free][:, free].tocsc()
    try:
        w = eigsh(Kf, k=1, M=Mf, sigma=0.0, which="LM", return_eigenvectors=False)
    except (RuntimeError, ValueError):  # a singular K (a free rigid mode): no floor
        return 0.0
    return float(np.sqrt(max(float(w[0]), 0.0)))


@dataclass(frozen=True, eq=False)
class StateOutput:
    """One stored output of a finite-strain run, the event of ``simulate_finite``'s
    ``state_sink``: its index j (the j-th stored displacement), time t in s, displacement u in
    m (n_dof,), internal variables s (n_el, S) and their rate ds/dt in 1/s (the step's own rate
    at a step time, the dense output's derivative between steps), and the material in force
    (a PointMaterial: the phase's law)."""

    index: int
    time: float
    u: np.ndarray
    s: np.ndarray
    s_rate: np.ndarray
    material: PointMaterial


class _Recorder:
    """Plate force, position, contact width, tension and penetration at t = 0 and every
    accepted step; displacements at the output times (quadratic dense output); final shape."""

    def __init__(self, outputs: _OutputPlan, n_dof: int, system: FiniteSystem,
                 progress: Callable[[float], None] | None, monitor=None,
                 n_sens: int = 0) -> None:
        self.outputs, self.system, self.progress, self.monitor = (outputs, system, progress,
                                                                  monitor)
        self.grid = outputs.grid()
        self.time, self.force, self.position = [0.0], [0.0], [0.0]
        self.width, self.tension, self.penetration = [0.0], [0.0], [0.0]
        self.out_t, self.out_u = [0.0], [np.zeros(n_dof)]
        self.final: np.ndarray | None = None
        self.reported = 0.0
        self.phase: PhaseSpec | None = None
        self.dforce = [np.zeros(n_sens)]  # d force/dθ at every sample (sensitivities)
        self.dposition = [np.zeros(n_sens)]  # d plate position/dθ (nonzero under force control)
        self.height = float("inf")  # the body's height, m (a creeping plate must stay above)
        self.state_sink = None      # state_sink(StateOutput) at every stored output

    def force_sensitivity(self, p: Point, attached: bool) -> np.ndarray:
        """d force/dθ (k,) of an accepted point: −Σ dR_y over the nodes in contact."""
        if not attached or p.sens.dR is None:
            return np.zeros(p.sens.du.shape[0])
        cand = self.system.cand
        return -p.sens.dR[:, cand.y_dofs[p.contact.active]].sum(axis=1)

    def contact_figures(self, p: Point, attached: bool, d: float) -> tuple:
        """(force N, width m, tension N, penetration m) of an accepted point."""
        cand = self.system.cand
        if not attached or p.R is None:
            return 0.0, 0.0, 0.0, 0.0
        a = p.contact.active
        lam_y = p.R[cand.y_dofs]
        force = 0.0 - float(lam_y[a].sum())  # 0.0 − (−0.0): no negative zero when off
        # tension only where contact is unilateral (attached plate nodes may pull, by design)
        uni = a if self.system.unilateral else a & ~cand.bilateral
        tension = max(0.0, float(lam_y[uni].max())) if uni.any() else 0.0
        gap = cand.gap(p.u, d)
        inside = ~a & cand.under_plate(p.u)
        depth = max(0.0, float(-gap[inside].min())) if inside.any() else 0.0
        return force, cand.width(a, p.u), tension, depth

    def start(self, p: Point, attached: bool) -> None:
        """The t = 0 sample's contact width (the plate just touching the top)."""
        self.width[0] = self.system.cand.width(p.contact.active, p.u) if attached else 0.0

    def on_accept(self, points: list[Point], sol: StepSolution) -> None:
        spec = self.phase
        new, prev = points[-1], points[-2]
        d = new.d if spec.attached else float("nan")
        if spec.force is not None and not d < self.height:  # NaN too
            raise ProtocolError(
                f"finite strain: at t = {new.t:.4g} s the plate under {spec.force:g} N has sunk "
                f"{d:.4g} m, through the body to the floor; expected a force the body can "
                "carry (N) or a shorter time")
        force, width, tension, depth = self.contact_figures(new, spec.attached, d)
        index = len(self.time)
        if self.monitor is not None:
            self.monitor(new.t, new.u, new.v, new.s)
        self.time.append(new.t)
        self.force.append(force)
        self.position.append(d)
        self.width.append(width)
        self.tension.append(tension)
        self.penetration.append(depth)
        if new.sens is not None:
            self.dforce.append(self.force_sensitivity(new, spec.attached))
            dd = new.sens.dd if spec.force is not None else None
            self.dposition.append(np.zeros_like(self.dforce[-1]) if dd is None else dd.copy())
        o = self.outputs
        if o.interval is None:
            wanted = [new.t] if index % o.every == 0 or new.t == o.end else []
        else:
            i0, i1 = np.searchsorted(self.grid, [prev.t, new.t], side="right")
            wanted = list(self.grid[i0:i1])
        for t in wanted:
            at = new if t == new.t else interpolate(points, t)
            self.out_t.append(t)
            self.out_u.append(at.u.copy())
            if self.state_sink is not None:
                self.state_sink(StateOutput(len(self.out_t) - 1, float(t), self.out_u[-1],
                                            at.s.copy(), state_rate(points, t), spec.material))
        if prev.t < o.final_time <= new.t:
            self.final = (new.u.copy() if o.final_time == new.t
                          else interpolate(points, o.final_time).u)
        if self.progress is not None and (new.t - self.reported >= 0.01 * o.end
                                          or new.t == o.end):
            self.reported = new.t
            self.progress(new.t / o.end)


def simulate_finite(  # noqa: PLR0913 -- the run, its options, two callbacks and a flag
    body: Body,
    law_for_phase: Callable[[int], object] | Sequence,
    protocol: Protocol,
    solver: SolverOptions = SolverOptions(),
    output: OutputOptions = OutputOptions(),
    friction: float | None = None,
    progress: Callable[[float], None] | None = None,
    monitor: Callable[[float, np.ndarray, np.ndarray, np.ndarray], None] | None = None,
    sensitivities: bool = False,
    state_sink: Callable[[StateOutput], None] | None = None,
) -> SimulationResult:
    """Simulate the finite-strain body under a protocol (module docstring).

    Parameters
    ----------
    body : the discretised body (mesh in m, section, density kg/m³); no regions.
    law_for_phase : the material of phase i, ``law_for_phase(i)``, or a pair (loading,
        unloading) chosen by each phase's viscosity switch: FiniteLaw values
        (rheosim.physics.finite_strain) or PointMaterial objects. The internal variables carry
        over from phase to phase, so the laws must share their state layout.
    protocol : phases, plate geometry, contact ("stick"/"slip"), floor, unilateral.
    solver : dt (fixed steps) or rtol/atol (adaptive), mass "lumped"/"consistent"
        (``linear_solver`` is not used: the tangent changes every iteration, sparse LU).
    output : stored shapes (every/interval), final_time. ``layer_forces`` is not available
        (no nodal layer forces in a finite-strain law): the result's layer_forces is None.
    friction : Coulomb coefficient μ ≥ 0 between plate and body (None: ``protocol.contact``).
    progress : optional callback receiving the completed fraction (0..1].
    monitor : optional ``monitor(t, u, v, s)`` at t = 0 and after every accepted step: time s,
        displacement m and velocity m/s (n_dof,), internal variables (n_el, S) — e.g. for an
        energy balance (the work of the plate against stored, dissipated and kinetic energy).
    sensitivities : also return d plate_force/dθ and d plate_position/dθ by direct
        differentiation (rheosim.fe.finite.sensitivity) for θ the law's parameters
        (``rheosim.physics.finite_strain.parameter_names``, the same in every phase; no
        plate path that starts where a force-controlled phase left it): the result's
        ``plate_force_sensitivity``, ``plate_position_sensitivity`` and ``sensitivity_names``.
    state_sink : optional ``state_sink(StateOutput)`` at every stored output (t = 0 first,
        then in time order, as they are made): the state behind each stored displacement, for
        writers of fields (rheosim.fe.finite.fields) — the engine keeps none of it.

    Returns
    -------
    rheosim.fe.solver.SimulationResult (layer_forces None).
    """
    with single_threaded_blas():  # small dense kernels per point: threads only contend
        return _simulate_finite(body, law_for_phase, protocol, solver, output, friction,
                                (progress, monitor, sensitivities, state_sink))


def _simulate_finite(body: Body, law_for_phase, protocol: Protocol, solver: SolverOptions,
                     output: OutputOptions, friction: float | None,
                     callbacks: tuple) -> SimulationResult:
    progress, monitor, sensitivities, state_sink = callbacks
    if friction is not None and not (isfinite(friction) and friction >= 0):
        raise ModelError(f"friction must be a coefficient >= 0, got {friction!r}")
    end = protocol.total_time
    _check_outputs(output, end)
    protocol.check_against(body)
    outputs = _OutputPlan(end, output.every, output.interval,
                          end if output.final_time is None else float(output.final_time))
    mesh, phases = body.mesh, protocol.phases
    materials = [as_point_material(law, body.section) for law in _laws(law_for_phase,
                                                                       len(phases), protocol)]
    _check(body, protocol, solver, materials)
    kin = build_kinematics(mesh, body.section_of)
    M = body.mass(solver.mass == "lumped")
    sets, bd = body.boundary_of(protocol)
    cand = ct.Candidates.build(mesh, sets.floor, sets.plate, protocol.plate_width,
                               protocol.plate_center, body.axisymmetric, not protocol.unilateral)
    K0, unit_force = elastic_tangent(kin, materials[0])
    force_floor = UNIT_FLOOR * unit_force
    # adaptive steps: Newton converges to a share of the step's own error (fixed steps keep
    # the tight defaults: their time error alone is what convergence-order tests measure)
    newton_options = (NewtonOptions.for_step_tolerance(solver.rtol) if solver.dt is None
                      else NewtonOptions())
    system = FiniteSystem(kin, M, bd.floor, cand, ct.Tangential.of(protocol.contact, friction),
                          protocol.unilateral, force_floor, newton_options)
    s0 = materials[0].initial_state(kin.n_elements)
    contact = ct.ContactState.initial(cand, phases[0].plate_attached, kin.n_dof)
    names = _sensitivity_names(materials, protocol) if sensitivities else ()
    sens0 = (Sensitivities.zeros(len(names), kin.n_dof, s0.shape, cand.n) if sensitivities
             else None)
    point = Point(0.0, np.zeros(kin.n_dof), np.zeros(kin.n_dof), s0, contact, None, 0.0, sens0)
    rec = _Recorder(outputs, kin.n_dof, system, progress, monitor, len(names))
    rec.height = mesh.height
    if monitor is not None:
        monitor(0.0, point.u, point.v, point.s)
    if state_sink is not None:
        rec.state_sink = state_sink
        state_sink(StateOutput(0, 0.0, point.u.copy(), s0.copy(), np.zeros_like(s0),
                               materials[0]))
    rec.start(point, phases[0].plate_attached)
    counts, waves = StepCounts(), {}
    ends = np.cumsum([p.duration for p in phases])
    ends[-1] = end
    d_start = protocol.phase_start_displacements()
    held, phase_u, t0 = None, [], 0.0
    for ip, p in enumerate(phases):
        mat = materials[ip]
        if not p.plate_attached:
            point = Point(point.t, point.u, point.v, point.s, point.contact.released(), point.R,
                          point.d, point.sens)
        key = p.plate_attached
        if key not in waves:
            held_dofs = system.held(point.contact, 0.0, key)[0]  # (the dofs, not values)
            waves[key] = slowest_wave(K0, M, held_dofs)
        floor = WAVE_DAMPING / waves[key] if waves[key] > 0 else 0.0
        start = float(d_start[ip]) if isfinite(d_start[ip]) else point.d  # after a creep
        if p.kind == "force" and not point.contact.active.any():
            raise ProtocolError(
                f"phase {p.name!r} (force step) at t = {t0:.6g} s: no node is in contact with "
                "the plate; add a move step to bring the plate into contact first")
        plate = (None if p.kind == "force" else
                 (lambda t, p=p, t0=t0, ds=start: float(p.displacement(t - t0, ds))))
        for a, b in _pieces(p, t0, float(ends[ip])):
            D = b - a
            if D <= 1e-12 * max(1.0, abs(b)):  # shorter than the clock resolves (a 1e-30 s
                continue                       # hold): nothing moves in it
            n_fixed = (max(1, ceil(D / solver.dt - 1e-9)) if solver.dt is not None else None)
            spec = PhaseSpec(
                a, b, plate, p.plate_attached, mat, p.plate_force, n_fixed, solver.rtol,
                solver.atol, _first_step(mat, D, solver.rtol), floor, mesh.height, s0,
                sensitivities)
            rec.phase = spec
            point = PhaseStepper(system, spec, point, counts, rec.on_accept).run()
        phase_u.append(point.u.copy())
        if p.plate_attached:
            held = point.u.copy()
        t0 = float(ends[ip])
    res = _result(body, rec, outputs, protocol, (point, held, phase_u, ends, counts))
    if sensitivities:
        res = replace(res, plate_force_sensitivity=np.array(rec.dforce),
                      plate_position_sensitivity=np.array(rec.dposition),
                      sensitivity_names=names)
    return res


def _sensitivity_names(materials: list, protocol: Protocol) -> tuple[str, ...]:
    """The law parameters every phase's material shares (ModelError otherwise, and for a
    plate path that starts where a force-controlled phase left the plate)."""
    from rheosim.physics.finite_strain import parameter_names

    after_creep, crept = [], False
    for p in protocol.phases:
        if p.plate_path is not None and not p.plate_path.is_sine:
            crept = False                     # an absolute path: its own start
        if p.kind == "force":
            crept = True
        elif crept and p.plate_attached:
            after_creep.append(p.name)
    if after_creep:  # its plate path starts where the creep left it: a θ-dependent start
        raise ModelError(f"sensitivities of a displacement-controlled step that starts where a "
                         f"force-controlled one left the plate ({after_creep[0]}) are not "
                         "available; expected the plate taken away (a release) after a creep "
                         "step, or a tabulated path")
    laws = [getattr(m, "law", None) for m in materials]
    if any(law is None for law in laws):
        raise ModelError("sensitivities need FiniteLaw materials in every phase")
    names = {parameter_names(law) for law in laws}
    if len(names) != 1:
        raise ModelError("sensitivities need the same law parameters in every phase")
    return names.pop()


def _first_step(mat: PointMaterial, duration: float, rtol: float) -> float:
    """The first step D·2^(−j) <= 0.5·√rtol·τ_min and <= D/4 (the rule of
    rheosim.fe.integrate.initial_step: start steps err like (h/τ)²); D/64 without a τ."""
    tau = mat.shortest_time
    guess = min(0.5 * np.sqrt(rtol) * tau if isfinite(tau) else duration / 64, duration / 4)
    return duration * 2.0 ** -max(0, ceil(np.log2(duration / guess)))


def _result(body: Body, rec: _Recorder, outputs: _OutputPlan, protocol: Protocol,
            end_state: tuple) -> SimulationResult:
    """The SimulationResult; end_state = (last point, held u or None, the u at every phase
    end, phase end times, step counts)."""
    last, held, phase_u, ends, counts = end_state
    nodes = body.mesh.nodes
    n = body.mesh.n_nodes
    final_u = rec.final if rec.final is not None else last.u
    held_u = held if held is not None else last.u
    return SimulationResult(
        time=np.array(rec.time), plate_force=np.array(rec.force),
        output_time=np.array(rec.out_t),
        displacement=np.array(rec.out_u).reshape(len(rec.out_u), n, 2),
        initial_shape=nodes.copy(), held_shape=nodes + held_u.reshape(n, 2),
        final_shape=nodes + final_u.reshape(n, 2), phase_end_times=ends.copy(),
        layer_forces=None, counts=counts, final_time=outputs.final_time,
        plate_position=np.array(rec.position, dtype=float),
        contact_width=np.array(rec.width, dtype=float),
        phase_shapes=nodes[None] + np.array(phase_u).reshape(-1, n, 2),
        phase_names=protocol.phase_names,
        contact_tension=np.array(rec.tension, dtype=float),
        penetration=np.array(rec.penetration, dtype=float),
    )
