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

import numpy as np

from rheosim.errors import ConfigError, ProtocolError
from rheosim.io.config import LoadedConfig, Step, plate_center, plate_width

#: A measured plate path is reduced to knots within this many noise SDs of every sample (the
#: largest of ~10⁴ Gaussian deviates is ~4 SDs: noise then makes no knots, strokes do).
PATH_NOISE = 5.0
#: Fewer samples than this make a table of knots, whose noise is taken as 0.
MIN_MEASURED_SAMPLES = 50


def build_protocol(loaded: LoadedConfig):
    """The test of the config as one value (phases, plate width and centre — default the middle
    of the body —, contact, floor), resolved once per command and passed to fe and fit.

    The final shape's time is not part of it: it is a time of the measurement
    (``experiment.final_time``, the fits' ``MarkerData.final_time``).
    """
    if "protocol" not in loaded.derived:  # the run-size check and the command share it
        loaded.derived["protocol"] = _build_protocol(loaded)
    return loaded.derived["protocol"]


def _build_protocol(loaded: LoadedConfig):
    from rheosim.fe.protocol import Protocol, push_hold_release

    p = loaded.config.protocol
    if not p.is_schedule:
        return push_hold_release(
            speed=p.speed, push_time=p.push_time, hold_time=p.hold_time,
            recovery_time=p.recovery_time, plate_width=plate_width(loaded.config),
            plate_center=plate_center(loaded.config), contact=p.plate.contact, floor=p.floor,
        )
    phases, switch, depth = [], False, 0.0
    for i, step in enumerate(p.steps):
        where = loaded.where(("protocol", "steps", i))
        try:
            phase = _phase(loaded, i, step, switch, depth)
        except ProtocolError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        switch, depth = phase.viscosity_switch, phase.end_displacement(depth)
        phases.append(phase)
    try:
        return Protocol(tuple(phases), plate_width=plate_width(loaded.config),
                        plate_center=plate_center(loaded.config), contact=p.plate.contact,
                        floor=p.floor, unilateral=True)
    except ProtocolError as exc:
        raise ConfigError(f"{loaded.where(('protocol', 'steps'))}: {exc}") from None


def step_name(i: int, step: Step) -> str:
    """The phase name of step i (0-based): ``step<i+1>_<kind>``, e.g. ``step3_move``."""
    return f"step{i + 1}_{step.kind}"


def _phase(loaded: LoadedConfig, i: int, step: Step, switch: bool, depth: float):
    """The fe phase of one step; ``switch``: the previous phase's viscosity switch; ``depth``:
    the plate's displacement when the step begins, m (NaN after a force step)."""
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
    return _file_phase(loaded, (i, step, name), depth)


def _file_phase(loaded: LoadedConfig, which: tuple, depth: float):
    """A ``file`` step: the plate path read, its noise (a measured distance) smoothed away.

    The record is read as :func:`rheosim.io.data.read_plate_path` reads it (an instrument's
    export; with a force column it starts at contact, as the force record does). The path is
    reduced to the fewest knots that keep every sample within PATH_NOISE (5) noise SDs
    (Ramer-Douglas-Peucker on the displacement; noise from second differences,
    ``rheosim.fit.stats.noise_level``, at least the channel's quantisation step, so that the
    steps of a quantised distance make no knots): the plate of a texture analyser moves in
    straight strokes, and the time stepping restarts at every knot. Motion faster than the
    samples resolve (:func:`check_resolved`) is refused. Its first displacement must be the
    plate's position when the step begins, to within 6 noise SDs (a jump of the plate is no
    test); it is then set to it.
    """
    from rheosim.fe.protocol import Phase, PlatePath
    from rheosim.fit.stats import noise_level
    from rheosim.io.contact import channel_noise, quantisation_step
    from rheosim.io.data import read_options, read_plate_path
    from rheosim.io.textfiles import check_regular

    i, step, name = which
    path = loaded.resolve(step.file)
    try:
        check_regular(path, ConfigError, "plate path")
    except ConfigError as exc:
        raise ConfigError(f"{loaded.where(('protocol', 'steps', i, 'file'))}: {exc} (a CSV "
                          "time_s,displacement_mm, relative to the config)") from None
    table = read_plate_path(path, read_options(loaded.config.experiment))
    loaded.derived.setdefault("data_import", {})[f"protocol.steps[{i}].file"] = {
        "file": str(path), **table.source}
    tau, d = table.time - table.time[0], table.displacement.copy()
    start = (table.source or {}).get("start") or {}
    if start.get("approach_cut") and start.get("contact_dating") and table.time[0] > 0:
        # cut at a contact instant between samples: the record's time zero and travel zero
        # are that instant, a fraction of a sample before its first sample kept
        tau = np.concatenate([[0.0], table.time])
        d = np.concatenate([[0.0], d])
    # a measured path (many samples per stroke) has noise to smooth; a table of its knots
    # alone has second differences that are all kinks, not noise
    noise = channel_noise(d, noise_level(d, order=2)) if d.size >= MIN_MEASURED_SAMPLES else 0.0
    slack = 1e-9 + 1e-6 * float(np.max(np.abs(d)))
    if depth == depth and abs(d[0] - depth) > 6.0 * noise + slack:  # NaN: after a force step
        raise ConfigError(f"{loaded.where(('protocol', 'steps', i))}: the plate path {path} "
                          f"starts at {d[0]:.6g} m, but the plate is at {depth:.6g} m when the "
                          "step begins; expected the file's first displacement to be the "
                          "current plate position (m, positive down from first touch)")
    height = loaded.config.geometry.height
    deepest = float(np.max(d))
    if height is not None and deepest >= height:
        # named here, with the file and its column: the body's own check (rheosim.fe.protocol)
        # says only "speed·push_time", which a file step has not (a path in mm under a
        # displacement_m header pushed "2 m deep")
        column = (table.source or {}).get("columns", {}).get("distance", "its displacement")
        raise ConfigError(f"{loaded.where(('protocol', 'steps', i))}: the plate path {path} "
                          f"goes {deepest:.6g} m deep (column {column}), beyond the body's "
                          f"height {height:.6g} m ({loaded.where(('geometry', 'height'))}); "
                          "expected the plate's travel within the height, in the unit the "
                          "column's header names (mm written under a _m header?)")
    if d.size >= MIN_MEASURED_SAMPLES:
        check_resolved(tau, d, quantisation_step(d),
                       f"{loaded.where(('protocol', 'steps', i))}: the plate path {path}")
    keep = simplified_path(tau, d, PATH_NOISE * noise + slack)
    if d.size >= MIN_MEASURED_SAMPLES:
        check_knots(tau, keep, f"{loaded.where(('protocol', 'steps', i))}: the plate path "
                    f"{path}")
    knots = d[keep]
    if depth == depth:
        knots[0] = depth
    return Phase(name, float(tau[-1]), plate_path=PlatePath.tabulated(tau[keep], knots))


#: A narrow spectral line holding this share of the second differences' power is motion, not
#: noise; with fewer than MIN_SAMPLES_PER_CYCLE samples per cycle the samples do not resolve it.
LINE_SHARE = 0.5
MIN_SAMPLES_PER_CYCLE = 8
#: This many consecutive knots at most MAX_KNOT_GAP samples apart: a path the samples do not
#: resolve (each sample its own stroke).
KNOT_RUN = 10
MAX_KNOT_GAP = 2


def check_resolved(t: np.ndarray, d: np.ndarray, step: float, where: str) -> None:
    """Refuse a periodic motion faster than the sampling resolves (ConfigError).

    The second differences of white noise spread their power over all frequencies; an
    oscillation puts it in one line. A line holding LINE_SHARE of the power at fewer than
    MIN_SAMPLES_PER_CYCLE samples per cycle would be taken for noise and smoothed away (a
    flattened path), so it is an error; unless its amplitude is within 3 quantisation steps
    ``step`` (m): a quantised ramp's staircase is periodic too, and no motion.
    """
    d2 = np.diff(d, n=2)
    if d2.size < 16 or not np.any(d2):
        return
    power = np.abs(np.fft.rfft(d2 - d2.mean())) ** 2
    k = int(np.argmax(power[1:])) + 1
    share = float(power[max(k - 2, 1):k + 3].sum() / max(power[1:].sum(), 1e-300))
    per_cycle = d2.size / k
    gain = max(2.0 - 2.0 * np.cos(2.0 * np.pi / per_cycle), 1e-12)  # of d2 on a sine
    amplitude = 2.0 * float(np.sqrt(power[k])) / d2.size / gain
    if share > LINE_SHARE and per_cycle < MIN_SAMPLES_PER_CYCLE and amplitude > 3.0 * step:
        dt = float(np.median(np.diff(t)))
        raise ConfigError(f"{where} moves at about {1.0 / (per_cycle * dt):.3g} Hz, sampled at "
                          f"{1.0 / dt:.3g} Hz ({per_cycle:.2g} samples per cycle): faster than "
                          f"the samples resolve; expected at least {MIN_SAMPLES_PER_CYCLE} "
                          "samples per cycle (sample faster, or use a sine step)")


def check_knots(t: np.ndarray, keep: np.ndarray, where: str) -> None:
    """Refuse a reduced path whose knots are every sample or two over a long stretch."""
    gaps = np.diff(keep) <= MAX_KNOT_GAP
    run = 0
    for j, small in enumerate(gaps):
        run = run + 1 if small else 0
        if run >= KNOT_RUN:
            raise ConfigError(f"{where} changes direction every {MAX_KNOT_GAP} samples or "
                              f"faster near t = {t[keep[j]]:.4g} s: motion faster than the "
                              "samples resolve; expected strokes of several samples each "
                              "(sample faster, or check the distance column)")


def simplified_path(t: np.ndarray, d: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the fewest knots (first and last kept) whose piecewise-linear interpolant is
    within ``tolerance`` of every sample d(t) (Ramer-Douglas-Peucker on the vertical
    distance), increasing."""
    keep = np.zeros(t.size, dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, t.size - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        inner = np.arange(a + 1, b)
        line = d[a] + (d[b] - d[a]) * (t[inner] - t[a]) / (t[b] - t[a])
        dev = np.abs(d[inner] - line)
        k = int(np.argmax(dev))
        if dev[k] > tolerance:
            m = int(inner[k])
            keep[m] = True
            stack += [(a, m), (m, b)]
    return np.flatnonzero(keep)
