"""Plate displacement schedules for the analytic force route, and the adapter from a Protocol.

The analytic force fit (``rheosim.fit.force``) holds wherever the whole plate stays in contact
and the plate is displacement-controlled: the FE plate force is then F(t) = g · σ_1D(d(t)), g
the plate-force factor (m) and d the plate displacement (m, positive down) used as the strain
(§IV-B, Eqs. 31-32 for the ramp-hold case). A :class:`DisplacementSchedule` is that d(t):
piecewise linear through knots.

:func:`schedule_from_protocol` is the ONE place that knows how a
:class:`rheosim.fe.protocol.Protocol` maps to a schedule, including the protocol features that
the FE engine is gaining (force-controlled creep phases ``Phase.plate_force``, path phases
``Phase.plate_path`` / ``Protocol.plate_displacement(t)``, ``Protocol.unilateral``); they are
read with ``getattr`` so this module works with today's protocol and with the extended one.
:func:`check_full_contact` says whether a fitted model keeps the plate in contact (the 1D stress
never tensile) over a schedule; if not, or if a phase is force-controlled, the FE-in-the-loop
route (``rheosim.fit.fe_loop``) is required.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.errors import ProtocolError
from rheosim.physics.models import ParallelModel
from rheosim.physics.response import stress_response

#: Samples per phase when a path phase (no knots of its own) is read through
#: ``Protocol.plate_displacement(t)`` (piecewise-linear interpolation error ~ (T/n)² d̈/8).
PATH_SAMPLES = 400
#: Evaluation points per schedule segment of the lift-off check (besides knots and data times).
CHECK_POINTS = 64


@dataclass(frozen=True, eq=False)
class DisplacementSchedule:
    """Piecewise-linear plate displacement d(t) through knots (t_k, d_k), plate in contact.

    Parameters
    ----------
    time : (K,) knot times in s, strictly increasing, time[0] = 0 (start of the test, at rest).
    displacement : (K,) plate displacement at the knots in m, positive down, d(0) = 0.

    d is held after the last knot; samples after ``end`` are not part of the schedule.
    """

    time: np.ndarray
    displacement: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.time, dtype=float).ravel()
        d = np.asarray(self.displacement, dtype=float).ravel()
        if t.size < 2 or d.shape != t.shape:
            raise ProtocolError("a displacement schedule needs >= 2 knots (time, displacement) "
                                f"of equal length, got {t.size} and {d.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(d))):
            raise ProtocolError("displacement schedule knots must be finite")
        if np.any(np.diff(t) <= 0.0) or t[0] != 0.0:
            raise ProtocolError("schedule knot times must start at 0 s and strictly increase")
        if d[0] != 0.0:
            raise ProtocolError(f"the schedule must start at rest, d(0) = 0 m, got {d[0]!r}")
        if not np.any(np.diff(d) != 0.0):
            raise ProtocolError("the plate never moves in this schedule")
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "displacement", d)

    @classmethod
    def ramp_hold(cls, speed: float, push_time: float, hold_time: float) -> DisplacementSchedule:
        """The paper's push-hold: d = V t up to t_p, then held to t_p + t_h (Eqs. 31-32)."""
        knots = [0.0, push_time] + ([push_time + hold_time] if hold_time > 0 else [])
        return cls(np.array(knots), speed * np.minimum(knots, push_time))

    @property
    def end(self) -> float:
        """Last knot time, s (the end of the displacement-controlled contact)."""
        return float(self.time[-1])

    @property
    def rates(self) -> np.ndarray:
        """(K−1,) plate speed of each segment, m/s (positive down)."""
        return np.diff(self.displacement) / np.diff(self.time)

    @property
    def reference_speed(self) -> float:
        """Largest |plate speed| of the schedule, m/s (the scale of the fit's basis)."""
        return float(np.max(np.abs(self.rates)))

    @property
    def moving_time(self) -> float:
        """Total duration of moving segments, s (t_p for push-hold)."""
        return float(np.sum(np.diff(self.time)[self.rates != 0.0]))

    @property
    def resting_time(self) -> float:
        """Total duration of resting segments, s (t_h for push-hold)."""
        return self.end - self.moving_time

    def at(self, t) -> np.ndarray:
        """d(t) in m (held after the last knot)."""
        return np.interp(np.asarray(t, dtype=float), self.time, self.displacement)

    def rate_at(self, t) -> np.ndarray:
        """Plate speed in m/s at t: the left limit (the segment ending at t), 0 at t <= 0 (at
        rest) and after the last knot — the dashpot convention of ``physics.response``."""
        t = np.asarray(t, dtype=float)
        seg = np.searchsorted(self.time, t, side="left") - 1
        inside = (seg >= 0) & (seg < self.rates.size)
        return np.where(inside, self.rates[np.clip(seg, 0, self.rates.size - 1)], 0.0)

    def scaled(self, factor: float) -> DisplacementSchedule:
        """The schedule with d multiplied by ``factor`` (e.g. 1/V_ref: a unit-speed basis)."""
        return DisplacementSchedule(self.time, self.displacement * float(factor))

    def truncated(self, t_end: float) -> DisplacementSchedule:
        """The schedule up to t_end (s, > 0), a knot inserted there."""
        keep = self.time < t_end
        t = np.append(self.time[keep], t_end)
        return DisplacementSchedule(t, self.at(t))

    def to_dict(self) -> dict:
        return {"time_s": [float(v) for v in self.time],
                "displacement_m": [float(v) for v in self.displacement]}


def schedule_force(model: ParallelModel, t, g: float, schedule: DisplacementSchedule
                   ) -> np.ndarray:
    """Plate force F(t) = g σ_1D(d(t)) in N of a linear model (loading viscosities) over a
    schedule while the plate is in contact; F(t <= 0) = 0 (the plate at rest, as in
    ``surrogate_force``). Exact: the stress is taken at the knots and the samples together."""
    t = np.asarray(t, dtype=float)
    grid = np.union1d(schedule.time, t[t > 0.0])
    sigma = stress_response(model.loading(), grid, schedule.at(grid))
    out = float(g) * np.interp(t, grid, sigma)       # exact: every t is a grid point
    return np.where(t > 0.0, out, 0.0)


def force_controlled_phases(protocol) -> list[str]:
    """Names of the protocol's force-controlled (creep) phases (``Phase.plate_force`` set)."""
    return [p.name for p in protocol.phases if getattr(p, "plate_force", None) is not None]


def schedule_from_protocol(protocol) -> DisplacementSchedule:
    """The plate displacement schedule of a displacement-controlled protocol (the adapter).

    Walks the phases while the plate is attached: a velocity phase adds a linear segment; a
    tabulated path phase adds its own knots (exact: it is piecewise linear); a sine phase is
    sampled through ``protocol.plate_displacement(t)`` at ``PATH_SAMPLES`` points; the first
    lifted phase ends
    the schedule. ProtocolError for a force-controlled phase (creep: the analytic route does not
    apply, use ``rheosim.fit.fe_loop``). Unilateral contact (``protocol.unilateral``) does not
    change the schedule: whether the plate stays in contact is :func:`check_full_contact`'s.
    """
    creep = force_controlled_phases(protocol)
    if creep:
        raise ProtocolError(f"the analytic force route needs a displacement-controlled plate; "
                            f"the phases {', '.join(creep)} are force-controlled (creep): use the "
                            "FE-in-the-loop fit (rheosim.fit.fe_loop)")
    times, disp = [0.0], [0.0]
    for p in protocol.phases:
        if not p.plate_attached:
            break
        t0 = times[-1]
        path = getattr(p, "plate_path", None)
        if path is not None and not path.is_sine:
            # a tabulated path is piecewise linear: its own knots are exact (and few, once a
            # measured export is reduced to its strokes), where sampling would make 400
            tk = np.asarray(path.times, dtype=float)
            ts = t0 + np.append(tk[(tk > 0.0) & (tk < p.duration)], p.duration)
            times.extend(ts.tolist())
            disp.extend(np.asarray(protocol.plate_displacement(ts), dtype=float).tolist())
        elif path is not None:
            ts = t0 + p.duration * np.linspace(0.0, 1.0, PATH_SAMPLES + 1)[1:]
            times.extend(ts.tolist())
            disp.extend(np.asarray(protocol.plate_displacement(ts), dtype=float).tolist())
        else:
            times.append(t0 + p.duration)
            disp.append(disp[-1] + p.duration * p.plate_velocity)
    if len(times) < 2:
        raise ProtocolError("the protocol has no attached phase: no displacement schedule")
    return DisplacementSchedule(np.array(times), np.array(disp))


def as_schedule(schedule_or_protocol) -> DisplacementSchedule:
    """A DisplacementSchedule as is; a Protocol through :func:`schedule_from_protocol`."""
    if isinstance(schedule_or_protocol, DisplacementSchedule):
        return schedule_or_protocol
    return schedule_from_protocol(schedule_or_protocol)


@dataclass(frozen=True)
class ContactCheck:
    """Whether the analytic route holds for a model over a schedule.

    ``full_contact``: the 1D stress is >= 0 everywhere on the schedule (no lift-off) and no
    phase is force-controlled. ``lift_off_time``: first time (s) the stress turns tensile, None
    if never. ``min_stress_ratio``: min σ / max σ over the schedule. ``reason``: why not, or "".
    """

    full_contact: bool
    lift_off_time: float | None
    min_stress_ratio: float
    reason: str = ""

    def to_dict(self) -> dict:
        return {"full_contact": bool(self.full_contact),
                "lift_off_time_s": None if self.lift_off_time is None
                else float(self.lift_off_time),
                "min_stress_ratio": float(self.min_stress_ratio), "reason": self.reason}


def check_full_contact(model: ParallelModel, schedule, times=None,
                       rtol: float = 1e-9) -> ContactCheck:
    """Check the analytic route's assumption for a model (fitted or not) over a schedule.

    ``schedule``: a DisplacementSchedule or a Protocol (then force-controlled phases are
    reported). The 1D stress (loading viscosities) is evaluated exactly at the knots, at
    ``CHECK_POINTS`` points per segment and at ``times`` (e.g. the data's); it turns tensile
    where σ < −rtol · max σ. Tensile stress means the plate would pull on the body: with
    unilateral contact it lifts off, and the force is no longer g·σ_1D.
    """
    if not isinstance(schedule, DisplacementSchedule):
        creep = force_controlled_phases(schedule)
        if creep:
            return ContactCheck(False, None, float("nan"),
                                f"force-controlled phases: {', '.join(creep)}")
        schedule = schedule_from_protocol(schedule)
    u = np.linspace(0.0, 1.0, CHECK_POINTS + 1)
    grid = (schedule.time[:-1, None] + np.diff(schedule.time)[:, None] * u).ravel()
    if times is not None:
        tt = np.asarray(times, dtype=float)
        grid = np.append(grid, tt[(tt > 0.0) & (tt <= schedule.end)])
    grid = np.unique(grid[grid >= 0.0])                # t = 0 included: the start at rest
    sigma = stress_response(model.loading(), grid, schedule.at(grid))[1:]
    grid = grid[1:]
    peak = float(np.max(np.abs(sigma))) or 1.0
    tensile = np.flatnonzero(sigma < -rtol * peak)
    ratio = float(np.min(sigma) / peak)
    if tensile.size == 0:
        return ContactCheck(True, None, ratio)
    t_off = float(grid[tensile[0]])
    return ContactCheck(False, t_off, ratio,
                        f"the 1D stress turns tensile at t = {t_off:.6g} s (lift-off)")


#: Straight pieces per period of a sine phase in :func:`plate_segments` (chord error
#: ~ (π/32)²/2 ≈ 0.5 % of the amplitude at the crests).
SINE_PIECES = 64


def plate_segments(protocol, g: float) -> list:
    """The protocol as 1D plate segments (``rheosim.physics.unilateral.PlateSegment``), the
    plate force of force steps as the stress q = F/g (Pa·m): move and hold phases one segment
    each, a tabulated path one per knot interval (absolute displacements), a sine phase
    ``SINE_PIECES`` chords per period (relative), a force step one force segment, a release the
    free recovery. The one adapter from a Protocol to the unilateral 1D model."""
    from rheosim.physics.unilateral import FORCE, FREE, MOVE, PlateSegment

    out = []
    for p in protocol.phases:
        kind = p.kind
        if kind == "release":
            out.append(PlateSegment(p.duration, FREE))
        elif kind == "force":
            out.append(PlateSegment(p.duration, FORCE, load=float(p.plate_force) / float(g)))
        elif kind == "path" and not p.plate_path.is_sine:
            tk = np.asarray(p.plate_path.times, dtype=float)
            dk = np.asarray(p.plate_path.displacements, dtype=float)
            keep = tk < p.duration
            tk = np.append(tk[keep], p.duration)
            dk = p.plate_path.displacement(tk)
            for k in range(tk.size - 1):
                dt = tk[k + 1] - tk[k]
                out.append(PlateSegment(dt, MOVE, rate=(dk[k + 1] - dk[k]) / dt,
                                        start=float(dk[k]) if k == 0 else None))
        elif kind == "path":
            n = max(int(np.ceil(SINE_PIECES * p.plate_path.frequency * p.duration)), 1)
            tk = np.linspace(0.0, p.duration, n + 1)
            dk = p.plate_path.displacement(tk, 0.0)
            out.extend(PlateSegment(tk[k + 1] - tk[k], MOVE,
                                    rate=(dk[k + 1] - dk[k]) / (tk[k + 1] - tk[k]))
                       for k in range(n))
        else:
            out.append(PlateSegment(p.duration, MOVE, rate=float(p.plate_velocity)))
    return out
