"""The loading protocol as a value: phases with their plate constraint and duration.

The solver walks the phases in order and knows nothing about "push", "hold" or "release" as
such: each phase says how long it lasts, whether the plate is attached to the top surface, the
plate's downward speed while attached, and which viscosities the dual-moduli elements use
(Eq. 36). Cyclic protocols are lists of more phases.

A ``Protocol`` is the one value for the test that the edge resolves from the config
(``rheosim.workflow.build_protocol``) and passes through fe and fit. The FE engine takes any
protocol; the fits whose closed forms need the paper's push-hold test (Eqs. 31-34) call
:meth:`Protocol.require_push_hold`. The time at which the final shape was measured is not part
of it: it belongs to the measurement (``MarkerData.final_time``); a re-simulation that must end
then uses :meth:`Protocol.with_recovery`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from math import isfinite

from rheosim.errors import ProtocolError
from rheosim.fe.constraints import check_contact_floor
from rheosim.fe.mesh import TriMesh
from rheosim.fe.quasistatic import check_plate_on_body


@dataclass(frozen=True)
class Phase:
    """One phase of a protocol.

    Parameters
    ----------
    name : label, e.g. "push".
    duration : s (> 0).
    plate_velocity : downward plate speed in m/s while attached (0 = hold).
    plate_attached : True if the plate nodes are constrained (u_y prescribed; u_x fixed for
        "stick"); False once the plate is lifted (the top surface is free).
    viscosity_switch : False = loading viscosities c_i + α_i (κ = 1 in Eq. 36), True = unloading
        viscosities c_i − α_i (κ = −1). Irrelevant for linear models.
    """

    name: str
    duration: float
    plate_velocity: float = 0.0
    plate_attached: bool = True
    viscosity_switch: bool = False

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


@dataclass(frozen=True)
class Protocol:
    """A sequence of phases with the plate geometry and the boundary conditions.

    Parameters
    ----------
    phases : the phases in time order.
    plate_width : m; plate_center : x of the plate centre, m.
    contact : "stick" (plate nodes' x fixed while attached) or "slip" (x free).
    floor : "fixed" (floor nodes fixed) or "rollers" (y fixed, one x pinned).
    """

    phases: tuple[Phase, ...]
    plate_width: float
    plate_center: float
    contact: str = "stick"
    floor: str = "fixed"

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
                    f"phase {p.name!r} re-attaches the plate after release; unilateral contact "
                    "(re-attachment) is not supported yet"
                )
            seen_detached |= not p.plate_attached
        object.__setattr__(self, "phases", phases)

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
        ok = (len(ph) >= 2 and ph[0].plate_attached and ph[0].plate_velocity > 0
              and ph[1].plate_attached and ph[1].plate_velocity == 0
              and not any(p.plate_attached for p in ph[2:]))
        if not ok:
            names = ", ".join(f"{p.name}({'attached' if p.plate_attached else 'lifted'}, "
                              f"{p.plate_velocity:g} m/s)" for p in ph)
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

    def check_against(self, mesh: TriMesh) -> None:
        """ProtocolError if the plate is wider than the body, off it, or pushes through it."""
        check_plate_on_body(mesh, self.plate_width, self.plate_center)
        depth, deepest = 0.0, 0.0
        for p in self.phases:
            if p.plate_attached:
                depth += p.duration * p.plate_velocity
                deepest = max(deepest, depth)
        if deepest >= mesh.height:
            raise ProtocolError(
                f"the plate pushes {deepest:.6g} m deep into a body {mesh.height:.6g} m high; "
                "expected speed·push_time < height"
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
