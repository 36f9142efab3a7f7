"""Magnitudes that look like a unit slip, refused with the unit rheosim reads (SI).

rheosim reads m, s, N, Pa, Pa·s and kg/m³. A texture analyser's set-up is a few centimetres, a
few mm/s, kPa to MPa; a value typed in the instrument's units (mm, mm/s, kPa) is off by 10³
and the run then fails far from its cause ("the contact set does not settle"). These checks
name the key, its line and the unit::

    clay.yaml:22: protocol.speed: speed 1 m/s is faster than a texture analyser's plate
    (at most 0.1 m/s): did you mean mm/s? rheosim reads SI (m/s)

The limits are generous bounds of real tests, not of the physics: a body larger than 1 m, a
plate (or platen) larger than 1 m or faster than 0.1 m/s, a move deeper than the body, a
modulus stiffer than diamond, a viscous modulus below 1e-9 Pa·s (water is 1e-3 Pa·s), a density
above any material's (osmium: 2.26e4 kg/m³) or an elastic wave faster than in any solid (it
would make the time steps absurdly small).
"""

from __future__ import annotations

from collections.abc import Callable
from math import pi, sqrt

from rheosim.errors import ConfigError

MAX_SIZE = 1.0  # m: body dimensions
MAX_SPEED = 0.1  # m/s: plate speed
MAX_MODULUS = 1e13  # Pa (diamond: 1.2e12 Pa)
MIN_VISCOSITY = 1e-9  # Pa·s (water: 1e-3 Pa·s)
MAX_WAVE_SPEED = 1e5  # m/s (the fastest sound in a solid is ~1.8e4 m/s)
MAX_DENSITY = 1e5  # kg/m³ (osmium: 2.26e4 kg/m³)

Where = Callable[[tuple], str]


def check_magnitudes(cfg, where: Where) -> None:
    """ConfigError (file:line: key: value, the unit rheosim reads) for a value of a config
    (``rheosim.io.config.RunConfig``) that looks like a unit slip."""
    g = cfg.geometry
    keys = ("radius", "height") if g.axisymmetric else ("width", "height", "thickness")
    for key in keys:
        value = getattr(g, key)
        if value > MAX_SIZE:
            raise ConfigError(f"{where(('geometry', key))}: {key} {value:g} m is larger than "
                              f"{MAX_SIZE:g} m: did you mean mm? rheosim reads SI (m)")
    _check_material(cfg.material, where)
    _check_protocol(cfg.protocol, g.height, where)
    _check_plate(cfg.protocol.plate, g, where)


#: a plate (or punch) narrower than this fraction of the body's width (radius) is a unit slip:
#: its grid column would be a sliver, its contact a point
MIN_PLATE_FRACTION = 1e-3


def _check_plate(plate, g, where: Where) -> None:
    key, size = ("radius", plate.radius) if plate.radius is not None else ("width", plate.width)
    body = g.radius if g.axisymmetric else g.width
    if size > MAX_SIZE:
        raise ConfigError(f"{where(('protocol', 'plate', key))}: a plate {key} of {size:g} m is "
                          f"larger than {MAX_SIZE:g} m: did you mean mm? rheosim reads SI (m)")
    if size < MIN_PLATE_FRACTION * body:
        raise ConfigError(f"{where(('protocol', 'plate', key))}: a plate {key} of {size:g} m is "
                          f"less than {MIN_PLATE_FRACTION:g} of the body's "
                          f"({'radius' if g.axisymmetric else 'width'} {body:g} m): did you mean "
                          "mm? rheosim reads SI (m)")


def _speed(value: float, key: tuple, where: Where, what: str = "speed") -> None:
    if value > MAX_SPEED:
        raise ConfigError(f"{where(key)}: {what} {value:g} m/s is faster than a texture "
                          f"analyser's plate (at most {MAX_SPEED:g} m/s): did you mean mm/s? "
                          "rheosim reads SI (m/s)")


def _check_protocol(p, height: float, where: Where) -> None:
    if p.speed is not None:
        _speed(p.speed, ("protocol", "speed"), where)
    for i, step in enumerate(p.steps or ()):
        key = ("protocol", "steps", i)
        if step.speed is not None:
            _speed(step.speed, (*key, "speed"), where)
        if step.move is not None and step.move > height:
            raise ConfigError(f"{where((*key, 'move'))}: a move of {step.move:g} m goes deeper "
                              f"than the body height ({height:g} m, 100 % strain): did you mean "
                              "mm? rheosim reads SI (m)")
        # a retract may end far above the body (an instrument's return distance), not a metre
        if step.move is not None and -step.move > MAX_SIZE:
            raise ConfigError(f"{where((*key, 'move'))}: a retract of {-step.move:g} m lifts "
                              f"the plate more than {MAX_SIZE:g} m: did you mean mm? rheosim "
                              "reads SI (m)")
        if step.sine is not None:
            s = step.sine
            if s.amplitude > height:
                raise ConfigError(f"{where((*key, 'sine', 'amplitude'))}: amplitude "
                                  f"{s.amplitude:g} m is more than the body height "
                                  f"({height:g} m): did you mean mm? rheosim reads SI (m)")
            _speed(2 * pi * s.frequency * s.amplitude, (*key, "sine"), where,
                   "the sine's peak plate speed 2π·frequency·amplitude =")


def _check_material(m, where: Where) -> None:
    moduli: list[tuple[tuple, float]] = []
    viscosities: list[tuple[tuple, float]] = []
    if m.branches is not None:
        for i, b in enumerate(m.branches):
            key = ("material", "branches", i)
            if b.E is not None:
                moduli.append(((*key, "E"), b.E))
            if b.c is not None:
                viscosities.append(((*key, "c"), b.c))
    else:
        s = m.serial
        moduli += [(("material", "serial", "E", i), e) for i, e in enumerate(s.E)]
        viscosities += [(("material", "serial", "c", i), c) for i, c in enumerate(s.c)]
        viscosities.append((("material", "serial", "dashpot"), s.dashpot))
        if s.spring is not None:
            moduli.append((("material", "serial", "spring"), s.spring))
    for key, e in moduli:
        if e > MAX_MODULUS:
            raise ConfigError(f"{where(key)}: modulus {e:g} Pa is stiffer than any solid "
                              f"(diamond: 1.2e12 Pa; limit {MAX_MODULUS:g} Pa); expected Pa "
                              "(rheosim reads SI)")
    for key, c in viscosities:
        if c < MIN_VISCOSITY:
            raise ConfigError(f"{where(key)}: viscous modulus {c:g} Pa·s is numerically no "
                              f"dashpot (water: 1e-3 Pa·s); expected c >= {MIN_VISCOSITY:g} "
                              "Pa·s, or drop the element (rheosim reads SI: Pa·s)")
    if m.density > MAX_DENSITY:
        raise ConfigError(f"{where(('material', 'density'))}: density {m.density:g} kg/m³ is "
                          f"denser than any material (osmium: 2.26e4 kg/m³; limit "
                          f"{MAX_DENSITY:g} kg/m³); expected kg/m³ (rheosim reads SI)")
    total = sum(e for _, e in moduli)
    wave = sqrt(total / m.density)
    if wave > MAX_WAVE_SPEED:
        raise ConfigError(f"{where(('material', 'density'))}: the moduli ({total:g} Pa) and "
                          f"density {m.density:g} kg/m³ give an elastic wave speed of {wave:.3g} "
                          f"m/s, faster than in any solid (limit {MAX_WAVE_SPEED:g} m/s); "
                          "expected Pa and kg/m³ (rheosim reads SI)")
