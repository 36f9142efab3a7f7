"""The loading protocol as a value: phases with their plate constraint and duration.

The solver walks the phases in order and knows nothing about "push", "hold" or "release" as
such: each phase says how long it lasts, whether the plate is there, how it moves (a constant
downward speed, a tabulated or sine displacement path) or which force it applies (creep), and
which viscosities the dual-moduli elements use (Eq. 36). Cyclic protocols are lists of more
phases. Phase kinds: move / hold / path (displacement-controlled), force (the plate position
is an unknown), release (the plate taken away; only releases may follow).

Contact: ``Protocol.unilateral = False`` is the paper's shorthand (plate nodes attached until the
release, also in tension); ``True`` is unilateral contact with lift-off and re-contact
(rheosim.fe.contact), for step schedules.

A ``Protocol`` is the one value for the test that the edge resolves from the config
(``rheosim.workflow.build_protocol``) and passes through fe and fit. The FE engine takes any
protocol; the fits whose closed forms need the paper's push-hold test (Eqs. 31-34) call
:meth:`Protocol.require_push_hold`. The time at which the final shape was measured is not part
of it: it belongs to the measurement (``MarkerData.final_time``); a re-simulation that must end
then uses :meth:`Protocol.with_recovery`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from math import isfinite, pi
from typing import TYPE_CHECKING

import numpy as np

from rheosim.errors import ProtocolError
from rheosim.fe.constraints import check_contact_floor

if TYPE_CHECKING:  # the protocol checks itself against a body, it does not build one
    from rheosim.fe.body import Body


@dataclass(frozen=True)
class PlatePath:
    """A prescribed plate displacement history of one phase (times relative to the phase start).

    Two kinds (build them with :meth:`tabulated` or :meth:`sine`):

    * tabulated: piecewise-linear d(τ) through (times, displacements), m, positive down,
      *absolute* (measured from the plate just touching the undeformed top surface); times in s
      from the phase start, strictly increasing, the first 0; after the last time d stays at the
      last value.
    * sine: d(τ) = d_start + A·sin(2π f τ), A in m, f in Hz, *relative* to the plate position
      d_start at the phase start.
    """

    times: tuple[float, ...] = ()
    displacements: tuple[float, ...] = ()
    amplitude: float = 0.0
    frequency: float = 0.0

    @classmethod
    def tabulated(cls, times, displacements) -> PlatePath:
        """Piecewise-linear absolute displacement (m, positive down) at times (s) from the
        phase start."""
        return cls(tuple(float(t) for t in times), tuple(float(d) for d in displacements))

    @classmethod
    def sine(cls, amplitude: float, frequency: float) -> PlatePath:
        """d_start + A sin(2π f τ): amplitude A in m, frequency f in Hz."""
        return cls(amplitude=float(amplitude), frequency=float(frequency))

    @property
    def is_sine(self) -> bool:
        return not self.times

    def check(self, name: str) -> None:
        """ProtocolError naming the phase if the path is not a valid history."""
        if self.is_sine:
            if not (isfinite(self.amplitude) and isfinite(self.frequency) and self.frequency > 0):
                raise ProtocolError(f"phase {name!r}: a sine path needs a finite amplitude (m) and "
                                    f"a positive frequency (Hz), got {self.amplitude!r}, "
                                    f"{self.frequency!r}")
            return
        t, d = np.asarray(self.times), np.asarray(self.displacements)
        if t.size < 2 or d.shape != t.shape or not (np.all(np.isfinite(t))
                                                    and np.all(np.isfinite(d))):
            raise ProtocolError(f"phase {name!r}: a displacement path needs >= 2 finite (time, "
                                f"displacement) points of equal count, got {t.size} and {d.size}")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0)) + 1
            raise ProtocolError(f"phase {name!r}: path times must increase, but point {k} "
                                f"(t = {t[k]:g} s) does not come after t = {t[k - 1]:g} s")
        if t[0] != 0.0:
            raise ProtocolError(f"phase {name!r}: path times are relative to the phase start and "
                                f"must begin at 0 s, got {t[0]:g} s")

    def displacement(self, tau, start: float = 0.0) -> np.ndarray:
        """Plate displacement d(τ) in m (positive down) at τ s after the phase start; ``start`` =
        d at the start, used by the sine (relative) kind only."""
        tau = np.asarray(tau, dtype=float)
        if self.is_sine:
            return start + self.amplitude * np.sin(2 * pi * self.frequency * tau)
        return np.interp(tau, self.times, self.displacements)

    def velocity(self, tau) -> np.ndarray:
        """Plate velocity ḋ(τ) in m/s (positive down); at a tabulated point the next segment's."""
        tau = np.asarray(tau, dtype=float)
        if self.is_sine:
            w = 2 * pi * self.frequency
            return self.amplitude * w * np.cos(w * tau)
        t, d = np.asarray(self.times), np.asarray(self.displacements)
        rates = np.append(np.diff(d) / np.diff(t), 0.0)
        return rates[np.clip(np.searchsorted(t, tau, side="right") - 1, 0, t.size - 1)]

    def extremes(self, start: float, duration: float) -> tuple[float, float]:
        """(min, max) of d over the phase, m."""
        if self.is_sine:
            if self.frequency * duration >= 0.5:
                a = abs(self.amplitude)
                return start - a, start + a
            tau = np.linspace(0.0, duration, 257)
            d = self.displacement(tau, start)
        else:
            t = np.asarray(self.times)
            tau = np.append(t[t < duration], duration)
            d = self.displacement(tau)
        return float(d.min()), float(d.max())


@dataclass(frozen=True)
class Phase:
    """One phase of a protocol.

    Parameters
    ----------
    name : label, e.g. "push".
    duration : s (> 0).
    plate_velocity : downward plate speed in m/s while attached (0 = hold; negative = up).
    plate_attached : True while the plate is there (attached, or in unilateral contact); False
        once the plate is taken away (release: the top surface is free for good).
    viscosity_switch : False = loading viscosities c_i + α_i (κ = 1 in Eq. 36), True = unloading
        viscosities c_i − α_i (κ = −1). Irrelevant for linear models.
    plate_force : N (positive compressive) for a force-controlled (creep) phase: the plate's
        vertical position is then an unknown; None for displacement control.
    plate_path : a :class:`PlatePath` (tabulated or sine displacement history) instead of the
        constant ``plate_velocity``; None otherwise.

    The phase's :attr:`kind` is "release", "force", "path", "move" or "hold".
    """

    name: str
    duration: float
    plate_velocity: float = 0.0
    plate_attached: bool = True
    viscosity_switch: bool = False
    plate_force: float | None = None
    plate_path: PlatePath | None = None

    def __post_init__(self) -> None:
        if not isfinite(self.duration) or self.duration <= 0:
            raise ProtocolError(
                f"phase {self.name!r}: duration must be a positive time in s, got {self.duration!r}"
            )
        if not isfinite(self.plate_velocity):
            raise ProtocolError(f"phase {self.name!r}: plate_velocity must be finite")
        if not self.plate_attached and self.plate_velocity != 0.0:
            raise ProtocolError(
                f"phase {self.name!r}: a detached plate cannot prescribe a velocity "
                f"({self.plate_velocity!r} m/s); expected 0"
            )
        given = [self.plate_velocity != 0.0, self.plate_force is not None,
                 self.plate_path is not None]
        if sum(given) > 1:
            raise ProtocolError(f"phase {self.name!r}: give one of plate_velocity, plate_force, "
                                "plate_path, not several")
        if not self.plate_attached and sum(given):
            raise ProtocolError(f"phase {self.name!r}: a released plate can prescribe neither a "
                                "force nor a path")
        if self.plate_force is not None and not isfinite(self.plate_force):
            raise ProtocolError(f"phase {self.name!r}: plate_force must be finite (N), got "
                                f"{self.plate_force!r}")
        if self.plate_path is not None:
            self.plate_path.check(self.name)

    @property
    def kind(self) -> str:
        """"release", "force", "path", "move" or "hold"."""
        if not self.plate_attached:
            return "release"
        if self.plate_force is not None:
            return "force"
        if self.plate_path is not None:
            return "path"
        return "move" if self.plate_velocity != 0.0 else "hold"

    @property
    def is_displacement_controlled(self) -> bool:
        """True for move, hold and path phases (the plate position is prescribed)."""
        return self.kind in ("move", "hold", "path")

    def displacement(self, tau, start: float) -> np.ndarray:
        """Prescribed plate displacement (m, positive down) τ s after the phase start, given the
        displacement ``start`` there; NaN for force and release phases."""
        tau = np.asarray(tau, dtype=float)
        if not self.is_displacement_controlled:
            return np.full(tau.shape, np.nan)
        if self.plate_path is not None:
            return self.plate_path.displacement(tau, start)
        return start + self.plate_velocity * tau

    def velocity(self, tau) -> np.ndarray:
        """Prescribed plate velocity, m/s (positive down); NaN for force and release phases."""
        tau = np.asarray(tau, dtype=float)
        if not self.is_displacement_controlled:
            return np.full(tau.shape, np.nan)
        if self.plate_path is not None:
            return self.plate_path.velocity(tau)
        return np.full(tau.shape, self.plate_velocity)

    def end_displacement(self, start: float) -> float:
        """Plate displacement at the phase end, m (NaN for force and release phases)."""
        return float(self.displacement(self.duration, start))


@dataclass(frozen=True)
class Protocol:
    """A sequence of phases with the plate geometry and the boundary conditions.

    Parameters
    ----------
    phases : the phases in time order.
    plate_width : m; plate_center : x of the plate centre, m.
    contact : "stick" (plate nodes' x fixed while in contact) or "slip" (x free).
    floor : "fixed" (floor nodes fixed) or "rollers" (y fixed, one x pinned).
    unilateral : False (the paper's shorthand): the plate nodes are attached, also in tension,
        from t = 0 until the release. True: unilateral contact — a top node under the plate is in
        contact while the plate pushes it, leaves the plate where its reaction would turn
        tensile and comes back when the plate meets it again (step schedules). The plate starts
        just touching the undeformed top surface (displacement 0); negative displacements
        (plate above the top) are allowed.
    """

    phases: tuple[Phase, ...]
    plate_width: float
    plate_center: float
    contact: str = "stick"
    floor: str = "fixed"
    unilateral: bool = False

    def __post_init__(self) -> None:
        phases = tuple(self.phases)
        if not phases:
            raise ProtocolError("a protocol needs at least one phase")
        check_contact_floor(self.contact, self.floor)
        if not isfinite(self.plate_width) or self.plate_width <= 0:
            raise ProtocolError(f"plate width must be positive in m, got {self.plate_width!r}")
        seen_detached = False
        for p in phases:
            if p.plate_attached and seen_detached:
                raise ProtocolError(
                    f"phase {p.name!r} re-attaches the plate after release; only release phases "
                    "may follow a release (use move steps with unilateral contact to lift the "
                    "plate and bring it back)"
                )
            seen_detached |= not p.plate_attached
        object.__setattr__(self, "phases", phases)

    @property
    def phase_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.phases)

    @property
    def phase_end_times(self) -> np.ndarray:
        """End time of every phase, s, shape (n_phases,)."""
        return np.cumsum([p.duration for p in self.phases])

    @property
    def is_displacement_controlled(self) -> bool:
        """True if no phase prescribes the plate force (the plate position is known a priori)."""
        return all(p.kind != "force" for p in self.phases)

    @property
    def needs_contact_engine(self) -> bool:
        """True unless the protocol is the bilateral move/hold/release kind that the classic
        constant-velocity path of the solver runs (whose numbers stay as they were)."""
        return self.unilateral or any(p.kind in ("force", "path") for p in self.phases)

    def phase_start_displacements(self) -> np.ndarray:
        """Plate displacement at every phase start, m (positive down, 0 = just touching); NaN
        after a force or release phase until a tabulated (absolute) path, shape (n_phases,)."""
        d, out = 0.0, []
        for p in self.phases:
            if p.plate_path is not None and not p.plate_path.is_sine:
                d = float(p.plate_path.displacements[0])  # absolute: starts there
            out.append(d)
            d = p.end_displacement(d)
        return np.array(out)

    def plate_displacement(self, t) -> np.ndarray:
        """The prescribed plate displacement history d(t) in m (positive down) at times t (s):
        NaN in force and release phases and wherever the position depends on a force phase. At a
        phase boundary the value of the phase ending there (t = 0: the first phase). Shape of t."""
        t = np.asarray(t, dtype=float)
        ends = self.phase_end_times
        starts = np.concatenate([[0.0], ends[:-1]])
        k = np.minimum(np.searchsorted(ends, t, side="left"), ends.size - 1)
        d0 = self.phase_start_displacements()
        out = np.full(t.shape, np.nan)
        for i in np.unique(k):
            q = k == i
            out[q] = self.phases[i].displacement(t[q] - starts[i], d0[i])
        return out

    @property
    def push_time(self) -> float:
        """t_p: total duration of attached phases with a moving plate, s."""
        return sum(p.duration for p in self.phases if p.plate_attached and p.plate_velocity != 0)

    @property
    def hold_time(self) -> float:
        """t_h: total duration of attached phases with a resting plate, s."""
        return sum(p.duration for p in self.phases if p.plate_attached and p.plate_velocity == 0)

    @property
    def release_time(self) -> float:
        """Time at which the plate is lifted (end of the last attached phase) = t_p + t_h, s."""
        t = 0.0
        for p in self.phases:
            if not p.plate_attached:
                break
            t += p.duration
        return t

    @property
    def total_time(self) -> float:
        """End time of the protocol, s."""
        return sum(p.duration for p in self.phases)

    @property
    def push_depth(self) -> float:
        """Plate displacement at release, m (downward positive)."""
        return sum(p.duration * p.plate_velocity for p in self.phases if p.plate_attached)

    @property
    def speed(self) -> float:
        """Plate speed of the first moving phase, m/s (0 if the plate never moves)."""
        return next((p.plate_velocity for p in self.phases if p.plate_velocity != 0), 0.0)

    def require_push_hold(self, what: str = "this fit") -> Protocol:
        """The protocol itself if it is the paper's push-hold test, else ProtocolError.

        Push-hold means: a first phase pushing the attached plate at a constant speed > 0, a
        second phase holding it (attached, at rest), and after that only phases with the plate
        lifted (release/recovery). The closed forms of Eqs. 31-34 (force and shape fits, their
        checks) hold for this protocol only; protocols of more phases (cyclic, force-controlled)
        flow through the FE engine unchanged but are refused here with a clear message.
        """
        ph = self.phases
        ok = (len(ph) >= 2 and ph[0].kind == "move" and ph[0].plate_velocity > 0
              and ph[1].kind == "hold"
              and not any(p.plate_attached for p in ph[2:]))
        if not ok:
            names = ", ".join(f"{p.name}({p.kind}, {p.plate_velocity:g} m/s)" for p in ph)
            raise ProtocolError(
                f"{what} needs a push-hold protocol (push at constant speed, hold, then only "
                f"lifted phases; Eqs. 31-34), got the phases {names}"
            )
        return self

    @property
    def recovery_time(self) -> float:
        """Time simulated after the plate is lifted (total − release time), s."""
        return self.total_time - self.release_time

    def with_recovery(self, recovery_time: float) -> Protocol:
        """The same protocol with its lifted phases replaced by one release of this length, s
        (e.g. to end when the final shape was measured)."""
        attached = tuple(p for p in self.phases if p.plate_attached)
        release = Phase("release", float(recovery_time), 0.0, False, True)
        return replace(self, phases=attached + (release,))

    def _deepest_by_phase(self) -> list[tuple[Phase, float]]:
        """(phase, its deepest plate displacement in m) of the displacement-controlled phases
        (a force-controlled phase's depth is the body's answer, not the protocol's)."""
        out = []
        for p, d in zip(self.phases, self.phase_start_displacements(), strict=True):
            if not p.is_displacement_controlled or not isfinite(d):
                continue
            if p.plate_path is not None:
                out.append((p, p.plate_path.extremes(d, p.duration)[1]))
            else:
                out.append((p, max(d, p.end_displacement(d))))
        return out

    @property
    def deepest_displacement(self) -> float:
        """The deepest plate displacement of the displacement-controlled phases, m (0 if
        none)."""
        return max((d for _, d in self._deepest_by_phase()), default=0.0)

    def check_against(self, body: Body) -> None:
        """ProtocolError if the plate is off the body (a platen wider than the body must cover its
        whole top: full contact), or pushes through it (a displacement-controlled phase
        reaching displacement >= height, named). ``body``: rheosim.fe.body.Body."""
        body.check_plate(self.plate_width, self.plate_center)
        mesh = body.mesh
        deepest_by_phase = self._deepest_by_phase()
        if deepest_by_phase and all(p.kind != "force" for p in self.phases) and max(
                d for _, d in deepest_by_phase) <= 0.0:
            # nothing would load the body: a sign slip (moves are positive down), not a test
            raise ProtocolError(
                "the plate never presses the body: it never goes below the body's top (its "
                f"deepest position {max(d for _, d in deepest_by_phase):.6g} m; 0 is the top at "
                "first touch, moves are positive down); expected a first move down into the "
                "body")
        for p, deepest in deepest_by_phase:
            if deepest >= mesh.height:
                raise ProtocolError(
                    f"phase {p.name!r}: the plate pushes {deepest:.6g} m deep into a body "
                    f"{mesh.height:.6g} m high; expected speed·push_time < height"
                )


def push_hold_release(
    speed: float,
    push_time: float,
    hold_time: float,
    recovery_time: float,
    plate_width: float,
    plate_center: float,
    contact: str = "stick",
    floor: str = "fixed",
) -> Protocol:
    """The paper's protocol: push at constant speed for t_p, hold for t_h, lift, recover for t_r.

    Parameters
    ----------
    speed : downward plate speed in m/s (> 0); push_time, hold_time, recovery_time : s (> 0);
    plate_width, plate_center : m; contact : "stick" | "slip"; floor : "fixed" | "rollers".
    """
    if not isfinite(speed) or speed <= 0:
        raise ProtocolError(f"plate speed must be positive in m/s (downward), got {speed!r}")
    return Protocol(
        phases=(
            Phase("push", push_time, speed, True, False),
            Phase("hold", hold_time, 0.0, True, False),
            Phase("release", recovery_time, 0.0, False, True),
        ),
        plate_width=plate_width,
        plate_center=plate_center,
        contact=contact,
        floor=floor,
    )
