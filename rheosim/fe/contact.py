"""Any plate schedule on the FE model: unilateral contact, plate paths, force control (creep).

Used by :func:`rheosim.fe.solver.simulate` for protocols with ``unilateral=True`` or with force
or path phases; the bilateral move/hold/release protocols keep the solver's constant-velocity
path (and its numbers).

Contact (Signorini, node to rigid flat plate). The candidates are the top nodes whose reference
x lies under the plate (``node_sets(...).plate``, floor nodes excluded). A candidate is in contact
while the plate holds it with a compressive reaction r_i = −λ_y,i > 0; the gap of a free
candidate is g_i = (H − d(t)) − (y_i + u_y,i), m (d the plate displacement, positive down), and
g_i < 0 is penetration. In contact: u_y,i = H − y_i − d(t) ("the node sits on the plate"), and
for "stick" u_x,i stays at its value when the node made contact; "slip" leaves x free.

Each step is implicit with the prescribed values u_c(t⁺) of the constrained dofs imposed through
their velocities v_c = (u_c(t⁺) − û_c)/β (u⁺ = û + βv⁺, rheosim.fe.stepping), so paths and sines
need no constant speed, and a node that makes contact is put on the plate exactly.

Active set and events. The contact set is constant between events. After every accepted step
the reactions of the contact nodes and the gaps of the others are checked; a reaction below
−tol_r (tensile) or a gap below −tol_g (penetration) is an event. Its time t* is first the
linear zero of that quantity between the last two accepted points, then refined (regula falsi)
to the zero of the first crossing node's indicator on the BDF2 dense output (the quadratic
through the last points, which all have the old set); the state at t* is that dense output.
The nodes crossing first (within EVENT_WINDOW of the step) change set, and the integration
restarts at t* like a phase start (extrapolated backward-Euler start steps, made for velocity
jumps). If the new set is itself violated at once (the active-set iteration at one time), the
set is changed again at the same time; more than ``4·n + 8`` such changes in a row (n
candidates) raise a ProtocolError (a cycling set). Tolerances: tol_r = CONTACT_RTOL × the
largest nodal reaction so far, tol_g = CONTACT_RTOL × max(largest |d| so far, 10⁻³ H).

Time-step convergence: with events located this way the force and the event times converge at
second order in the step (tests/fe/test_schedule.py).

With one Poisson's ratio for all layers (this engine's model) the quasi-static fields of a fixed
contact set are one pattern times a scalar history, so a set that starts complete (the plate
starts touching) lifts off and re-contacts all at once; partial sets arise from inertia only.

Factorizations: a contact set fixes the constrained dofs, hence the dof ordering and the step
systems; both are cached per (contact set, viscosity set) in a small LRU (CACHE_SETS entries),
each with its own ladder of step coefficients β (SystemLadder), so alternating sets do not
refactorize.

Force control (creep, a ``force`` phase): the plate position w is an unknown shared by the
contact nodes (u_y,i = H − y_i − w). For a fixed set the step is linear in w, so it is solved
for a guess w₀ and, once per factorized system, for a unit change of w with zero history (the
plate's 1-dof Schur complement, dF/dw); w = w₀ + (F − F(w₀))/(dF/dw): one back-substitution
per step as in displacement control, no new factorization.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rheosim.errors import ProtocolError
from rheosim.fe.integrate import PhaseIntegrator, lagrange_weights
from rheosim.fe.protocol import Phase
from rheosim.fe.stepping import Ordering, PhaseSystem, StepKernel, SystemLadder

#: relative tolerance of the contact conditions (tensile reaction, penetration)
CONTACT_RTOL = 1e-6
#: contact sets whose orderings and factorizations are kept (LRU)
CACHE_SETS = 4
#: nodes crossing within this fraction of the step of the first one change set together
EVENT_WINDOW = 1e-4


@dataclass(frozen=True)
class PlateMotion:
    """How the plate moves in one phase: prescribed d(t) (m, positive down) or force (N).

    phase : the protocol phase; t0 : its start time, s; start : d at t0, m (for relative
    motions); force : None (displacement control) or the plate force, N (compressive > 0).
    """

    phase: Phase
    t0: float
    start: float

    @property
    def force(self) -> float | None:
        return self.phase.plate_force

    def displacement(self, t: float) -> float:
        """Prescribed plate displacement at time t (s), m."""
        return float(self.phase.displacement(t - self.t0, self.start))


@dataclass(frozen=True, eq=False)
class Candidates:
    """Plate candidate nodes (top nodes under the plate, no floor nodes), sorted by x.

    nodes : node indices; offset : H − y_i, m (u_y of a node on the plate at d = 0);
    dx : x spacing of consecutive candidates, m (contact width).
    """

    nodes: np.ndarray
    offset: np.ndarray
    dx: np.ndarray

    @classmethod
    def build(cls, mesh_nodes: np.ndarray, plate: np.ndarray, floor: np.ndarray,
              height_top: float) -> Candidates:
        nodes = np.setdiff1d(plate, floor)
        nodes = nodes[np.argsort(mesh_nodes[nodes, 0], kind="stable")]
        x = mesh_nodes[nodes, 0]
        return cls(nodes, height_top - mesh_nodes[nodes, 1], np.diff(x))

    @property
    def n(self) -> int:
        return self.nodes.size

    def width(self, mask: np.ndarray) -> float:
        """Length in m of the top surface in contact: the x-extent of the edges between
        consecutive candidates that are both in contact (0 with fewer than two)."""
        return float(np.dot(self.dx, mask[1:] & mask[:-1]))


class ContactEvent(Exception):  # noqa: N818 (a control-flow signal, not an error)
    """Raised from the step callback: the contact set changes at ``time`` (s) for the candidates
    in ``switch`` (bool mask). ``bracket`` = (t_prev, t_new, indicator at t_prev, index of the
    first crossing candidate) for refining the time (:func:`refine_event`)."""

    def __init__(self, time: float, switch: np.ndarray, bracket: tuple) -> None:
        super().__init__(time)
        self.time, self.switch, self.bracket = time, switch, bracket


def refine_event(ev: ContactEvent, indicator: Callable[[float], float],
                 iterations: int = 4) -> float:
    """The event time as the zero of the first crossing candidate's indicator on the dense
    output (Illinois regula falsi from the linear zero, a few iterations), s."""
    a, b, fa, _ = ev.bracket
    t = ev.time
    if not a < t < b:
        return t
    fb = indicator(b)
    for _ in range(iterations):
        ft = indicator(t)
        if ft == 0.0 or not np.isfinite(ft):
            break
        if (ft > 0) == (fa > 0):
            a, fa, fb = t, ft, fb * 0.5
        else:
            b, fb, fa = t, ft, fa * 0.5
        if fa == fb:
            break
        t = a + (b - a) * fa / (fa - fb)
    return float(min(max(t, ev.bracket[0]), ev.bracket[1]))


class ContactKernel(StepKernel):
    """The step kernel with per-step prescribed values of the contact dofs (module docstring).

    y_offset : H − y_i of the contact rows (positions nf..nf+npy−1), m; x_pos : positions of the
    stuck x dofs; x_target : their fixed u_x, m; motion : the plate motion of the phase.
    Before :meth:`step` the integrator sets ``t_next`` (time of the new point, s) and ``d_guess``
    (a plate position guess, m, used under force control); after it, ``last_d`` (the plate
    position, m) and ``last_r`` (reactions of the contact rows, N) hold the step's values.
    """

    def __init__(self, order: Ordering, n_blocks: int, lumped: bool, contact: tuple,
                 motion: PlateMotion) -> None:
        nf = order.nf
        super().__init__(order, n_blocks, np.zeros(order.perm.size - nf), lumped)
        self.y_offset, self.x_pos, self.x_target = contact
        self.motion = motion
        self.vc = np.zeros(order.perm.size - nf)
        self.t_next, self.d_guess = motion.t0, motion.start
        self.last_d, self.last_r = motion.start, np.zeros(order.npy)
        self._unit: dict[int, tuple] = {}

    def _prescribe(self, system: PhaseSystem, d: float, hat_u: np.ndarray | None):
        """Write v_c for plate position d (hat_u None: the unit response, zero history)."""
        nf, npy, beta = self.order.nf, self.order.npy, system.beta
        vc = self.vc
        if hat_u is None:
            vc[:] = 0.0
            vc[:npy] = -1.0 / beta
        else:
            np.subtract(self.y_offset - d, hat_u[nf : nf + npy], out=vc[:npy])
            vc[:npy] /= beta
            if self.x_pos.size:
                vc[self.x_pos - nf] = (self.x_target - hat_u[self.x_pos]) / beta
        self.v_new[nf:] = vc
        c0 = system.K_fc @ vc
        return c0, float(np.dot(self.m_plate, vc[:npy])) / beta

    def step(self, system: PhaseSystem, out: np.ndarray) -> float:
        constants = self._constants_of(system)
        force = self.motion.force
        d = self.motion.displacement(self.t_next) if force is None else self.d_guess
        c0, momentum_b = self._prescribe(system, d, self.hat[0])
        f = self._step(system, out, c0, momentum_b, constants)
        r = self.plate_reactions(system) if self.order.npy else np.zeros(0)
        if force is not None:
            unit_out, unit_f, unit_r = self._unit_response(system, constants)
            theta = (force - f) / unit_f
            out += theta * unit_out
            r += theta * unit_r
            d, f = d + theta, force
        self.last_d, self.last_r = d, r
        return f

    def _unit_response(self, system: PhaseSystem, constants: tuple) -> tuple:
        """(state, plate force, reactions) of a unit plate displacement with zero history,
        per system (the plate's Schur complement dF/dw and its field)."""
        entry = self._unit.get(id(system))
        if entry is not None:
            return entry[1:]
        saved = self.work.copy()
        self.work[: self.n_blocks] = 0.0
        c0, momentum_b = self._prescribe(system, 0.0, None)
        out = np.empty((self.n_blocks, self.order.perm.size))
        f = self._step(system, out, c0, momentum_b, constants)
        r = self.plate_reactions(system)
        self.work[:] = saved
        if not (np.isfinite(f) and f > 0):
            raise ProtocolError("force control: the plate stiffness is not positive (no node in "
                                "contact?)")
        self._unit[id(system)] = (system, out, f, r)
        return out, f, r


class SegmentIntegrator(PhaseIntegrator):
    """PhaseIntegrator over one stretch of constant contact set, keeping per point the plate
    position (``slot_d``, m) and the contact reactions (``slot_r``, N) for events and output."""

    def __init__(self, kernel: ContactKernel, ladder: SystemLadder, y0: np.ndarray, t0: float,
                 span: tuple[float, float], counts, on_accept: Callable) -> None:
        duration, d0 = span
        super().__init__(kernel, ladder, y0, t0, duration, counts, on_accept)
        self.y_start, self.d_start = y0.copy(), float(d0)
        self.slot_d = np.full(4, float(d0))
        self.slot_r = np.zeros((4, kernel.order.npy))
        self._stash: list[tuple[float, np.ndarray]] = []

    def _backward_euler(self, y: np.ndarray, h_sub: float, n_sub: int, out: np.ndarray) -> float:
        system = self.ladder.get(h_sub)
        k = self.kernel
        k.hat[:] = y
        t = self.slot_time[self.points[-1]]
        k.d_guess = self.slot_d[self.points[-1]]
        force = 0.0
        for i in range(n_sub):
            k.t_next = t + (i + 1) * h_sub
            force = k.step(system, out)
            if i + 1 < n_sub:
                k.hat[:] = out
                k.d_guess = k.last_d
        self._stash.append((k.last_d, k.last_r.copy()))
        return force

    def start_step(self, h: float):
        self._stash.clear()
        spare = self.spare
        result = super().start_step(h)
        (d_f, r_f), (d_c, r_c) = self._stash
        self.slot_d[spare] = 2.0 * d_f - d_c
        self.slot_r[spare] = 2.0 * r_f - r_c
        return result

    def bdf2_step(self, h: float) -> float:
        k = self.kernel
        newest = self.points[-1]
        k.t_next = self.slot_time[newest] + h
        k.d_guess = self.slot_d[newest]
        spare = self.spare
        force = super().bdf2_step(h)
        self.slot_d[spare], self.slot_r[spare] = k.last_d, k.last_r
        return force

    def slot_of(self, t: float) -> int:
        """The point slot holding time t (an accepted point)."""
        pts = self.points
        return pts[int(np.argmin(np.abs(self.slot_time[pts] - t)))]

    def at(self, t: float) -> tuple[np.ndarray, float, np.ndarray]:
        """(state rows, plate position, reactions) at t by dense output (the segment start
        itself exactly)."""
        if t <= self.t0:
            return self.y_start.copy(), self.d_start, np.zeros(self.kernel.order.npy)
        pts = self.points
        w = lagrange_weights(self.slot_time[pts], t)
        y = self.interpolate(t, self.n_blocks)
        return y, float(w @ self.slot_d[pts]), w @ self.slot_r[pts]


class ContactSystems:
    """Orderings and step-system ladders per (contact set, viscosity switch), LRU.

    ordering(M, constrained, plate_y, need_rows, lumped) builds the ordering of a constraint set
    (rheosim.fe.layers: one material's or several); factory(order, switch) its ladder.
    """

    def __init__(self, ordering: Callable[..., Ordering], M, bd, cand: Candidates, contact: str,
                 need_rows: np.ndarray, factory: Callable[[Ordering, bool], SystemLadder],
                 lumped: bool) -> None:
        self.ordering, self.M, self.bd, self.cand = ordering, M, bd, cand
        self.stick = contact == "stick"
        self.need_rows, self.factory, self.lumped = need_rows, factory, lumped
        self.entries: OrderedDict[tuple, tuple] = OrderedDict()
        self.factorizations = 0  # of the evicted ladders
        self.wave: dict[tuple, float] = {}

    def get(self, mask: np.ndarray, switch: bool) -> tuple[Ordering, SystemLadder, tuple]:
        """(ordering, ladder, key) for the candidates in contact (bool mask)."""
        key = (np.packbits(mask).tobytes(), bool(switch))
        entry = self.entries.get(key)
        if entry is not None:
            self.entries.move_to_end(key)
            return (*entry, key)
        nodes = self.cand.nodes[mask]
        plate_y = 2 * nodes + 1
        constrained = np.union1d(self.bd.floor, plate_y)
        if self.stick:
            constrained = np.union1d(constrained, 2 * nodes)
        order = self.ordering(self.M, constrained, plate_y, self.need_rows, self.lumped)
        ladder = self.factory(order, switch)
        if len(self.entries) >= CACHE_SETS:
            _, (_, old) = self.entries.popitem(last=False)
            self.factorizations += old.factorizations
        self.entries[key] = (order, ladder)
        return order, ladder, key

    def total_factorizations(self) -> int:
        return self.factorizations + sum(lad.factorizations for _, lad in self.entries.values())

    def contact_data(self, order: Ordering, mask: np.ndarray, x_target: np.ndarray) -> tuple:
        """(y_offset, x positions, x targets) of a ContactKernel for this set."""
        nodes = self.cand.nodes[mask]
        xp = order.inv[2 * nodes] if self.stick else np.zeros(0, dtype=np.int64)
        xt = x_target[mask] if self.stick else np.zeros(0)
        return self.cand.offset[mask], xp, xt


class ContactWatch:
    """Checks the contact conditions after each accepted step and raises ContactEvent."""

    def __init__(self, cand: Candidates, height: float) -> None:
        self.cand, self.height = cand, height
        self.prev = np.zeros(cand.n)  # reaction (in contact) or gap (free) at the last point
        self.r_scale, self.d_scale = 0.0, 1e-3 * height
        self.worst = (0.0, 0.0)  # (most tensile reaction N, deepest penetration m) last check

    def indicators(self, mask: np.ndarray, u: np.ndarray, inv: np.ndarray, d: float,
                   r: np.ndarray) -> np.ndarray:
        """Reactions of the contact candidates (N), gaps of the free ones (m), (n_cand,)."""
        ind = np.empty(self.cand.n)
        ind[mask] = r
        free = ~mask
        ypos = inv[2 * self.cand.nodes[free] + 1]
        ind[free] = self.cand.offset[free] - d - u[ypos]
        return ind

    def reset(self, mask: np.ndarray, ind: np.ndarray) -> None:
        """Indicators at a segment start (new contact nodes: reaction 0)."""
        self.prev = ind.copy()
        self.prev[mask] = np.maximum(self.prev[mask], 0.0)

    def check(self, mask: np.ndarray, ind: np.ndarray, d: float, t_prev: float,
              t_new: float) -> None:
        """ContactEvent if a reaction is tensile or a gap negative beyond tolerance."""
        if mask.any():
            self.r_scale = max(self.r_scale, float(np.abs(ind[mask]).max()))
        self.d_scale = max(self.d_scale, abs(d))
        tol_r = CONTACT_RTOL * self.r_scale + 1e-300
        tol_g = CONTACT_RTOL * self.d_scale
        self.worst = (float(ind[mask].min()) if mask.any() else 0.0,
                      float(-ind[~mask].min()) if (~mask).any() else 0.0)
        viol = np.where(mask, ind < -tol_r, ind < -tol_g)
        if not viol.any():
            self.prev = ind
            return
        prev = np.maximum(self.prev, 0.0)
        phi = np.ones(self.cand.n)
        phi[viol] = np.clip(prev[viol] / (prev[viol] - ind[viol]), 0.0, 1.0)
        k = int(np.argmin(phi))
        first = float(phi[k])
        switch = viol & (phi <= first + EVENT_WINDOW)
        raise ContactEvent(t_prev + first * (t_new - t_prev), switch,
                           (t_prev, t_new, float(prev[k]), k))
