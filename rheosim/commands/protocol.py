"""The config's test as one value: ``protocol:`` → ``rheosim.fe.protocol.Protocol``.

Two forms. The paper's shorthand (``speed, push_time, hold_time, recovery_time``): push, hold,
remove the plate, the plate nodes attached until the release (bilateral, as in the paper). A
schedule (``steps``), run in order from the plate just touching the top surface, with
unilateral contact (the body leaves the plate where it would pull on it and comes back where
the plate meets it again):

* ``{move: d, speed: v}`` — plate displacement change d (m, positive down) at v (m/s);
* ``{hold: t}`` — plate still for t s;
* ``{force: F, time: t}`` — creep: plate force F (N, compressive) for t s, the plate moves;
* ``{release: t}`` — plate taken away, free recovery for t s (only releases may follow);
* ``{file: path}`` — plate displacement history from a CSV (``rheosim.io.data.read_plate_path``:
  absolute displacement from first touch, its times shifted to start with the step);
* ``{sine: {amplitude: A, frequency: f, cycles: n}}`` — d + A sin(2π f τ) about the current d.

Dual-moduli viscosities (Eq. 36): a phase uses the unloading viscosities c_i − α_i (κ = −1)
once the plate moves up or is released; hold phases keep the previous phase's; force, file and
sine phases use the loading ones.
"""

from __future__ import annotations

from rheosim.errors import ConfigError, ProtocolError
from rheosim.io.config import LoadedConfig, Step, plate_center


def build_protocol(loaded: LoadedConfig):
    """The test of the config as one value (phases, plate width and centre — default the middle
    of the body —, contact, floor), resolved once per command and passed to fe and fit.

    The final shape's time is not part of it: it is a time of the measurement
    (``experiment.final_time``, the fits' ``MarkerData.final_time``).
    """
    from rheosim.fe.protocol import Protocol, push_hold_release

    p = loaded.config.protocol
    if not p.is_schedule:
        return push_hold_release(
            speed=p.speed, push_time=p.push_time, hold_time=p.hold_time,
            recovery_time=p.recovery_time, plate_width=p.plate.width,
            plate_center=plate_center(loaded.config), contact=p.plate.contact, floor=p.floor,
        )
    phases, switch, depth = [], False, 0.0
    for i, step in enumerate(p.steps):
        where = loaded.where(("protocol", "steps", i))
        try:
            phase = _phase(loaded, i, step, switch)
        except ProtocolError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        _check_path_start(where, phase, depth)
        switch, depth = phase.viscosity_switch, phase.end_displacement(depth)
        phases.append(phase)
    try:
        return Protocol(tuple(phases), plate_width=p.plate.width,
                        plate_center=plate_center(loaded.config), contact=p.plate.contact,
                        floor=p.floor, unilateral=True)
    except ProtocolError as exc:
        raise ConfigError(f"{loaded.where(('protocol', 'steps'))}: {exc}") from None


def _check_path_start(where: str, phase, depth: float) -> None:
    """A file step must start where the plate is (a jump of the plate is no test)."""
    path = phase.plate_path
    if path is None or path.is_sine or depth != depth:  # NaN: after a force step, unknown
        return
    start = path.displacements[0]
    if abs(start - depth) > 1e-9 + 1e-6 * max(abs(d) for d in path.displacements):
        raise ConfigError(f"{where}: the plate path starts at {start:.6g} m, but the plate is at "
                          f"{depth:.6g} m when the step begins; expected the file's first "
                          "displacement to be the current plate position (m, positive down "
                          "from first touch)")


def step_name(i: int, step: Step) -> str:
    """The phase name of step i (0-based): ``step<i+1>_<kind>``, e.g. ``step3_move``."""
    return f"step{i + 1}_{step.kind}"


def _phase(loaded: LoadedConfig, i: int, step: Step, switch: bool):
    """The fe phase of one step; ``switch``: the previous phase's viscosity switch."""
    from rheosim.fe.protocol import Phase, PlatePath

    name, kind = step_name(i, step), step.kind
    if kind == "move":
        velocity = step.speed if step.move > 0 else -step.speed
        return Phase(name, abs(step.move) / step.speed, velocity, True, step.move < 0)
    if kind == "hold":
        return Phase(name, step.hold, 0.0, True, switch)
    if kind == "force":
        return Phase(name, step.time, plate_force=step.force)
    if kind == "release":
        return Phase(name, step.release, 0.0, False, True)
    if kind == "sine":
        s = step.sine
        return Phase(name, s.cycles / s.frequency,
                     plate_path=PlatePath.sine(s.amplitude, s.frequency))
    return _file_phase(loaded, i, step, name)


def _file_phase(loaded: LoadedConfig, i: int, step: Step, name: str):
    from rheosim.fe.protocol import Phase, PlatePath
    from rheosim.io.data import read_plate_path

    path = loaded.resolve(step.file)
    if not path.is_file():
        raise ConfigError(f"{loaded.where(('protocol', 'steps', i, 'file'))}: plate path file "
                          f"{path} not found (a CSV time_s,displacement_mm, relative to the "
                          "config)")
    table = read_plate_path(path)
    tau = table.time - table.time[0]
    return Phase(name, float(tau[-1]), plate_path=PlatePath.tabulated(tau, table.displacement))
