"""Run configuration: YAML files validated by pydantic v2 schemas (``extra="forbid"``).

A config file has the sections ``geometry``, ``material``, ``protocol``, ``solver`` (optional:
every key has a default) and, for fits, ``experiment`` and ``fit``. All quantities are SI (m, s,
Pa, Pa·s, kg/m³). Every field's ``description`` states its unit; the README's "Configuration
reference" lists them.

Errors are one line naming the file, the line, the YAML path and what is expected, e.g.::

    clay.yaml:14: material.branches[1].E: expected a number > 0 (Young's modulus ..., Pa), got -5

The YAML is parsed with line marks (:mod:`rheosim.io.yaml_marks`), so that pydantic's error
locations (tuples such as ``('material', 'branches', 1, 'E')``) map to lines.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from rheosim.errors import ConfigError
from rheosim.io.yaml_marks import (  # noqa: F401  (format_loc, line_of: part of this module's API)
    Loc,
    _models_in,
    apply_overrides,
    format_loc,
    line_of,
    override_key,
    place,
    read_yaml,
    validate_data,
)

Positive = typing.Annotated[float, Field(gt=0)]


def _has_bool(value: Any) -> bool:
    """True for a YAML boolean (yes/no/on/off/true/false), also inside a list."""
    if isinstance(value, bool):
        return True
    return isinstance(value, list | tuple) and any(isinstance(v, bool) for v in value)


class _Strict(BaseModel):
    # allow_inf_nan=False: YAML's .inf/.nan are numbers to pydantic, never a physical value here;
    # rejecting them in the schema gives the usual "file:line: path: expected" message
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value: Any, info) -> Any:
        """YAML 1.1 reads yes/no/on/off as booleans, which pydantic would take as 1 and 0:
        a number field refuses them (``width: yes`` is a typo, never 1 m)."""
        kind = str(cls.model_fields[info.field_name].annotation)
        if _has_bool(value) and "bool" not in kind and ("float" in kind or "int" in kind):
            raise ValueError(f"expected a number, got {value!r} (YAML reads yes/no/on/off/"
                             "true/false as booleans)")
        return value


# ----------------------------------------------------------------------------------- schemas
class Mesh(_Strict):
    """Either a structured triangulation {nx, ny, pattern} of W × H, or {file: path}."""

    nx: int | None = Field(None, ge=1, le=1000, description="cells across the width (-); the "
                           "grid lines pass through the plate edges")
    ny: int | None = Field(None, ge=1, le=1000, description="cells over the height (-)")
    pattern: str = Field("crossed", description="diagonal pattern: crossed, right, left or "
                         "alternating")
    file: Path | None = Field(None, description="mesh file (.msh or .h5), relative to the config; "
                              "needs top nodes at the plate edges")

    @model_validator(mode="after")
    def _grid_or_file(self) -> Mesh:
        grid = self.nx is not None or self.ny is not None
        if self.file is not None and grid:
            raise ValueError("give either {nx, ny, pattern} or {file}, not both")
        if self.file is None and (self.nx is None or self.ny is None):
            raise ValueError("give both nx and ny (cells across and over the body), or a file")
        return self


SECTION_KINDS = ("plane-strain", "plane-stress", "axisymmetric")


class Geometry(_Strict):
    section: Literal["plane-strain", "plane-stress", "axisymmetric"] = Field(
        "plane-strain", description="what the 2D mesh stands for: plane-strain (a long block, "
        "no strain along z), plane-stress (a thin slab, no stress along z) or axisymmetric (a "
        "cylinder: x is the radius from the axis at x = 0, y the axis)")
    width: float | None = Field(None, gt=0, description="body width W along x (x from 0 to W), "
                                "m; plane sections")
    radius: float | None = Field(None, gt=0, description="cylinder radius R (x = r from 0 to "
                                 "R), m; axisymmetric, instead of width")
    height: float = Field(..., gt=0, description="body height H along y (floor y = 0), m")
    thickness: float | None = Field(None, gt=0, description="out-of-plane thickness h, m; "
                                    "plane sections (not used axisymmetric)")
    mesh: Mesh = Field(..., description="{nx, ny, pattern} (nx cells across the width or the "
                       "radius) or {file: path}")

    @model_validator(mode="after")
    def _section_keys(self) -> Geometry:
        if self.section == "axisymmetric":
            for key in ("width", "thickness"):
                if getattr(self, key) is not None:
                    raise ValueError(f"an axisymmetric body takes no '{key}' (give 'radius', m: "
                                     "the mesh spans x = r from 0 to R)")
            if self.radius is None:
                raise ValueError("an axisymmetric body needs 'radius' (m, the cylinder's)")
            return self
        if self.radius is not None:
            raise ValueError(f"a {self.section} body takes 'width', not 'radius' (radius is "
                             "for section: axisymmetric)")
        for key, what in (("width", "body width along x, m"),
                          ("thickness", "out-of-plane thickness, m")):
            if getattr(self, key) is None:
                raise ValueError(f"a {self.section} body needs '{key}' ({what})")
        return self

    @property
    def axisymmetric(self) -> bool:
        return self.section == "axisymmetric"

    @property
    def extent(self) -> float:
        """The mesh's x extent in m: the width, or the radius of an axisymmetric body."""
        return self.radius if self.axisymmetric else self.width

    @property
    def extent_key(self) -> str:
        """The key that gives :attr:`extent` (for messages)."""
        return "geometry.radius" if self.axisymmetric else "geometry.width"


class Branch(_Strict):
    """One element of a parallel model: a Maxwell branch, a parallel dashpot or a spring."""

    type: Literal["maxwell", "dashpot", "spring"] = Field(
        ..., description="maxwell (E and c), dashpot (c) or spring (E)"
    )
    E: float | None = Field(None, gt=0, description="Young's modulus of the spring, Pa")
    c: float | None = Field(None, gt=0, description="viscous modulus of the dashpot, Pa·s")
    alpha: float = Field(
        0.0, description="dual-moduli offset (Eq. 35): c+alpha up to the end of holding, "
        "c-alpha after, Pa·s"
    )

    @model_validator(mode="after")
    def _fields_of_type(self) -> Branch:
        need = {"maxwell": ("E", "c"), "dashpot": ("c",), "spring": ("E",)}[self.type]
        for name in need:
            if getattr(self, name) is None:
                raise ValueError(f"a {self.type} branch needs '{name}'")
        for name in sorted({"E", "c"} - set(need)):
            if getattr(self, name) is not None:
                raise ValueError(f"a {self.type} branch takes no '{name}'")
        if self.alpha != 0.0 and (self.c is None or not abs(self.alpha) < self.c):
            raise ValueError(
                f"alpha = {self.alpha} Pa·s must satisfy |alpha| < c so that c±alpha stay positive"
            )
        return self


class Serial(_Strict):
    """A generalized serial model (Fig. 3); it is converted to its parallel equivalent."""

    E: list[Positive] = Field(..., description="Kelvin spring moduli E_i, Pa")
    c: list[Positive] = Field(..., description="Kelvin dashpot moduli c_i, Pa·s")
    dashpot: float = Field(..., gt=0, description="series dashpot c_{n+1}, Pa·s")
    spring: float | None = Field(None, gt=0, description="series spring E_{n+1} (type 2), Pa")


class Box(_Strict):
    """An axis-aligned box in the section's coordinates (m): the elements whose centroid lies
    in it (any subset of the bounds; a missing one is unbounded); or a Gmsh physical group of a
    ``geometry.mesh.file`` (.msh)."""

    x_min: float | None = Field(None, description="smallest centroid x (r, axisymmetric), m")
    x_max: float | None = Field(None, description="largest centroid x (r, axisymmetric), m")
    y_min: float | None = Field(None, description="smallest centroid y (height), m")
    y_max: float | None = Field(None, description="largest centroid y (height), m")
    group: str | None = Field(None, min_length=1, description="instead of a box: the name of a "
                              "Gmsh physical group (2D) of the mesh file")

    @model_validator(mode="after")
    def _some_ordered_bounds(self) -> Box:
        bounds = self.bounds()
        if self.group is not None:
            if any(v is not None for v in bounds):
                raise ValueError("give a box {x_min, x_max, y_min, y_max} or a Gmsh physical "
                                 "group {group: NAME}, not both")
            return self
        if all(v is None for v in bounds):
            raise ValueError("expected at least one of x_min, x_max, y_min, y_max (m), or "
                             "{group: NAME} (a Gmsh physical group)")
        for lo, hi, axis in ((bounds[0], bounds[1], "x"), (bounds[2], bounds[3], "y")):
            if lo is not None and hi is not None and not lo < hi:
                raise ValueError(f"expected {axis}_min < {axis}_max, got {lo} and {hi}")
        return self

    def bounds(self) -> tuple[float | None, ...]:
        """(x_min, x_max, y_min, y_max) in m, None where unbounded."""
        return (self.x_min, self.x_max, self.y_min, self.y_max)


class RegionMaterial(_Strict):
    """A material region: the elements in ``where`` with their own parallel model, Poisson's
    ratio and density (the base ``material`` keys apply to the elements no region claims)."""

    name: str = Field(..., min_length=1, description="the region's name (unique), e.g. crust")
    where: Box = Field(..., description="the box {x_min, x_max, y_min, y_max} (any subset, m) "
                       "holding the centroids of the region's elements, or {group: NAME}, a "
                       "Gmsh physical group of the mesh file")
    density: float = Field(..., gt=0, description="mass density, kg/m³")
    poisson: float = Field(..., gt=0, lt=0.5, description="Poisson's ratio γ, 0 < γ < 0.5 (-)")
    branches: list[Branch] = Field(
        ..., min_length=1, description="parallel model: a list of {type, E, c, alpha}")


class Stiffening(_Strict):
    """The elastic law of every spring at finite strain (material.strain: finite)."""

    law: Literal["neo-hookean", "mooney-rivlin"] = Field(
        "neo-hookean", description="neo-hookean (compressible, from E and γ) or mooney-rivlin "
        "(a fraction w of the shear modulus on the second invariant: stiffer in compression)")
    w: float = Field(0.0, ge=0, lt=1, description="Mooney–Rivlin fraction of the shear modulus "
                     "on Ī₂ (0 = neo-Hookean), 0 <= w < 1 (-)")

    @model_validator(mode="after")
    def _w_of_law(self) -> Stiffening:
        if self.law == "neo-hookean" and self.w != 0.0:
            raise ValueError("w is the Mooney–Rivlin fraction: give law: mooney-rivlin, or w: 0")
        return self


class Material(_Strict):
    strain: Literal["small", "finite"] = Field(
        "small", description="small (the paper's linear model, Eq. 29) or finite (large "
        "deformations: each Maxwell branch F = F_e F_v with a hyperelastic spring; for "
        "compressions beyond a few % of the height)")
    stiffening: Stiffening | None = Field(
        None, description="finite strain only: the springs' law {law, w} (default neo-Hookean)")
    density: float = Field(..., gt=0, description="mass density, kg/m³")
    poisson: float = Field(..., gt=0, lt=0.5, description="Poisson's ratio γ, 0 < γ < 0.5 (-)")
    branches: list[Branch] | None = Field(
        None, min_length=1, description="parallel model: a list of {type, E, c, alpha}"
    )
    serial: Serial | None = Field(None, description="serial model {E, c, dashpot, spring}")
    regions: list[RegionMaterial] | None = Field(
        None, min_length=1, description="material regions, each {name, where, density, poisson, "
        "branches}; the keys above apply to the elements no region claims (a body with regions "
        "is simulated; the quasi-static fits refuse it)")

    @model_validator(mode="after")
    def _one_model(self) -> Material:
        if (self.branches is None) == (self.serial is None):
            raise ValueError("give exactly one of 'branches' (parallel model) or 'serial'")
        return self


class Plate(_Strict):
    width: float | None = Field(None, gt=0, description="plate width along x, m (plane "
                                "sections; at least the body's: a platen over the whole top)")
    radius: float | None = Field(None, gt=0, description="plate radius, m (axisymmetric, "
                                 "instead of width; >= the body's radius: a platen over the "
                                 "whole top, smaller: a flat punch on the axis)")
    center: float | None = Field(None, description="x of the plate centre, m (default W/2; "
                                 "plane sections)")

    @model_validator(mode="after")
    def _width_or_radius(self) -> Plate:
        if (self.width is None) == (self.radius is None):
            raise ValueError("give the plate's 'width' (m, plane sections) or its 'radius' (m, "
                             "axisymmetric), one of them")
        return self
    contact: Literal["stick", "slip"] = Field("stick", description="stick (x fixed) or slip")
    friction: float | None = Field(None, ge=0, description="Coulomb friction coefficient μ "
                                   "between plate and body (material.strain: finite only; "
                                   "instead of contact: stick while |tangential| <= μ·normal "
                                   "force, else slip)")

    @model_validator(mode="after")
    def _contact_or_friction(self) -> Plate:
        if self.friction is not None and "contact" in self.model_fields_set:
            raise ValueError("give 'contact' (stick or slip) or 'friction' (Coulomb μ), not both")
        return self


class Sine(_Strict):
    amplitude: float = Field(..., gt=0, description="plate displacement amplitude, m")
    frequency: float = Field(..., gt=0, description="frequency, Hz")
    cycles: float = Field(..., gt=0, description="number of cycles (-)")


#: The kinds of protocol step, each named by its key, with the keys that go with it.
STEP_KINDS = {"move": ("speed",), "hold": (), "force": ("time",), "release": (), "file": (),
              "sine": ()}


class Step(_Strict):
    """One step of ``protocol.steps``: exactly one of move, hold, force, release, file, sine."""

    move: float | None = Field(None, description="move: plate displacement change, m (positive "
                               "down, negative up), at `speed`")
    speed: float | None = Field(None, gt=0, description="move: plate speed, m/s")
    hold: float | None = Field(None, gt=0, description="hold: plate still for this time, s")
    force: float | None = Field(None, gt=0, description="force (creep): plate force held, N "
                                "(compressive), for `time`; the plate moves")
    time: float | None = Field(None, gt=0, description="force: duration, s")
    release: float | None = Field(None, gt=0, description="release: plate taken away, free "
                                  "recovery for this time, s")
    file: Path | None = Field(None, description="file: plate displacement history CSV (time_s, "
                              "displacement_m or _mm / distance_mm), relative to the config")
    sine: Sine | None = Field(None, description="sine: {amplitude m, frequency Hz, cycles} "
                              "about the current plate position")

    @model_validator(mode="after")
    def _one_kind(self) -> Step:
        kinds = [k for k in STEP_KINDS if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError(f"expected exactly one of {', '.join(STEP_KINDS)}, got "
                             f"{' and '.join(kinds) or 'none'}")
        kind = kinds[0]
        for key in ("speed", "time"):
            given = getattr(self, key) is not None
            if given != (key in STEP_KINDS[kind]):
                raise ValueError(f"a {kind} step {'needs' if not given else 'takes no'} `{key}`"
                                 + (f" ({self.model_fields[key].description})" if not given
                                    else ""))
        if kind == "move" and self.move == 0:
            raise ValueError("move: expected a non-zero displacement, m (positive down)")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in STEP_KINDS if getattr(self, k) is not None)


_PAPER_KEYS = ("speed", "push_time", "hold_time", "recovery_time")
#: steps of a schedule at most (the results file keeps one attribute entry per step; a longer
#: history is a file step)
MAX_STEPS_LISTED = 1000


class Protocol(_Strict):
    """The test: the paper's push-hold-release (speed, push_time, hold_time, recovery_time) or a
    schedule of ``steps`` run in order from the plate just touching the top surface."""

    plate: Plate
    floor: Literal["fixed", "rollers"] = Field("fixed", description="fixed, or rollers (x free)")
    speed: float | None = Field(None, gt=0, description="plate speed while pushing (downward), "
                                "m/s")
    push_time: float | None = Field(None, gt=0, description="pushing time t_p, s")
    hold_time: float | None = Field(None, gt=0, description="holding time t_h, s")
    recovery_time: float | None = Field(None, gt=0, description="recovery time t_r after "
                                        "release, s")
    steps: list[Step] | None = Field(None, min_length=1, max_length=MAX_STEPS_LISTED,
                                     description="a schedule instead of the "
                                     "four above: move, hold, force, release, file, sine steps "
                                     "(unilateral contact: the body leaves the plate where it "
                                     "would pull on it and comes back when the plate meets it)")

    @model_validator(mode="after")
    def _paper_or_steps(self) -> Protocol:
        given = [k for k in _PAPER_KEYS if getattr(self, k) is not None]
        if self.steps is not None and given:
            raise ValueError(f"give either steps or {', '.join(_PAPER_KEYS)}, not both (got "
                             f"steps and {', '.join(given)})")
        if self.steps is None and len(given) != len(_PAPER_KEYS):
            missing = [k for k in _PAPER_KEYS if k not in given]
            raise ValueError(f"missing {', '.join(missing)} (the paper's push-hold-release test; "
                             "or give a list of steps)")
        return self

    @property
    def is_schedule(self) -> bool:
        """True for a ``steps`` schedule, False for the paper's push-hold-release shorthand."""
        return self.steps is not None


class Solver(_Strict):
    dt: float | None = Field(None, gt=0, description="fixed time step, s (default: "
                             "error-controlled steps, rtol/atol)")
    rtol: float = Field(1e-5, gt=0, lt=1e-1, description="adaptive steps: relative tolerance of "
                        "each step's local error in the displacement and in every layer force, "
                        "against the field's largest magnitude (-); steps stay above 8/ω of the "
                        "slowest elastic wave, which they damp rather than resolve")
    atol: float = Field(1e-9, gt=0, description="adaptive steps: absolute tolerance of that "
                        "error, m of displacement (layer forces F_i as F_i/(E_i·diag M_γ))")
    output_interval: float = Field(1.0, gt=0, description="time between stored shapes, s "
                                   "(dense output)")
    force_interval: float | None = Field(None, gt=0, description="also store the plate force "
                                         "on a uniform grid of this spacing, s (/force_grid; "
                                         "e.g. the measured sampling interval)")
    mass: Literal["lumped", "consistent"] = Field("lumped", description="mass matrix")


class Columns(_Strict):
    """Header names of an export's columns (exact, as in the file's header line)."""

    time: str | None = Field(None, min_length=1, description="the time column's header")
    force: str | None = Field(None, min_length=1, description="the force column's header")
    distance: str | None = Field(None, min_length=1, description="the plate travel column's "
                                 "header (positive or negative down: the sign is recognised)")


class Units(_Strict):
    """Units of an export's columns where the header does not say them."""

    time: Literal["s", "ms", "min"] | None = Field(None, description="unit of the time column")
    force: Literal["N", "mN", "kN", "g", "gf", "kg", "kgf", "lbf"] | None = Field(
        None, description="unit of the force column (g, kg: gram-, kilogram-force)")
    distance: Literal["m", "mm", "um", "in"] | None = Field(None, description="unit of the "
                                                              "distance column")


class Experiment(_Strict):
    force: Path | None = Field(None, description="force record, relative to the config: "
                               "rheosim's CSV (time_s|ms, force_N|mN|gf|kgf, optional "
                               "distance_mm|m) or an instrument's export (Exponent, testXpert, "
                               "Bluehill, Mecmesin, Brookfield; others through columns/units)")
    columns: Columns = Field(default_factory=Columns, description="header names of the time, "
                             "force and distance columns of an export that is not recognised")
    units: Units = Field(default_factory=Units, description="units of those columns where the "
                         "header does not say them")
    delimiter: Literal["comma", "semicolon", "tab"] | None = Field(
        None, description="the export's delimiter (default: detected)")
    decimal: Literal["point", "comma"] | None = Field(
        None, description="the export's decimal mark (default: detected)")
    encoding: Literal["utf-8", "utf-16", "windows-1252", "latin-1", "gbk", "shift-jis"] | None = (
        Field(None, description="the export's text encoding (default: detected — UTF-8, "
              "UTF-16 with its byte-order mark, GBK, Windows-1252)"))
    contact: Literal["auto", "trigger", "at-start"] = Field(
        "auto", description="where the test starts in a record: auto (at the trigger when the "
        "record begins with a flat pre-contact baseline of >= 10 samples, else at the first "
        "sample) | trigger (always at the trigger) | at-start (the first sample, as written)")
    trigger_force: float | None = Field(
        None, gt=0, description="trigger force above the pre-contact level, N (default: 5 x the "
        "baseline noise, at least 3 quantisation steps)")
    time_offset: float | None = Field(
        None, description="s added to the force record's times (after the contact zero): a "
        "force file whose clock is shifted from the plate path file's")
    markers: Path | None = Field(
        None, description="markers CSV (x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m)"
    )
    final_time: float | None = Field(
        None, gt=0, description="time of the final-shape measurement, s (default: end of run)"
    )
    marker_tolerance: float | None = Field(
        None, gt=0, description="how far a marker's initial position may lie outside the body "
        "and be taken as the nearest boundary point, m (default: 5 × the marker noise that "
        "fit-shape estimates from the held-shape residuals)"
    )


class Bounds(_Strict):
    relaxation_time: tuple[Positive, Positive] | None = Field(
        None, description="search range [low, high] of τ_i = c_i/E_i, s (default: from the "
        "sampling interval to 1000 × the test length)"
    )
    poisson: tuple[Positive, Positive] = Field((0.05, 0.49), description="search range of γ")

    @model_validator(mode="after")
    def _ordered(self) -> Bounds:
        for name in ("relaxation_time", "poisson"):
            b = getattr(self, name)
            if b is not None and not b[0] < b[1]:
                raise ValueError(f"{name}: expected [low, high] with low < high, got {list(b)}")
        if not self.poisson[1] < 0.5:
            raise ValueError(f"poisson: expected an upper bound < 0.5, got {self.poisson[1]}")
        return self


class Weights(_Strict):
    force: float = Field(1.0, ge=0, description="weight of the force error in the joint fit")
    shape: float = Field(1.0, ge=0, description="weight of the residual-shape error")


class Fit(_Strict):
    layers: int = Field(2, ge=1, le=6, description="number of Maxwell layers n")
    mode: Literal["auto", "free", "viscosity-sum", "dual", "joint"] = Field(
        "auto", description="auto (free; Σc fixed when fit-force gets --shape-fit) | free | "
        "viscosity-sum (Σc fixed) | dual (dual moduli) | joint (force + residual shape)"
    )
    dashpot: bool = Field(False, description="add a parallel dashpot (parallel type 1)")
    bounds: Bounds = Field(default_factory=Bounds)
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the deterministic multi-start")
    starts: int = Field(16, ge=1, le=1000, description="number of multi-start initial guesses")
    weights: Weights = Field(default_factory=Weights,
                             description="joint mode: λ = shape / (force + shape)")
    mesh: Literal["continuum", "as-given"] = Field(
        "continuum", description="continuum: constants of the specimen (g, held-shape field "
        "and Σc extrapolated to zero cell size from the mesh and two uniform refinements) | "
        "as-given: constants of the FE model on the given mesh (the paper's Tables I-II)"
    )
    region: str | None = Field(
        None, min_length=1, description="fit-force: fit this material region's branches (its "
        "config values the start) with the FE in the loop on the given mesh, the other "
        "materials held")


class RunConfig(_Strict):
    geometry: Geometry
    material: Material
    protocol: Protocol
    solver: Solver = Field(default_factory=Solver)  # every key has a default
    experiment: Experiment | None = None
    fit: Fit = Field(default_factory=Fit)


class FitFile(_Strict):
    """A fit result file: a ``material:`` block (usable in a config) and a ``fit:`` block."""

    material: Material
    fit: dict[str, Any] = Field(default_factory=dict, description="fit statistics (free form)")


# ------------------------------------------------------------------------------ loaded config
@dataclass(frozen=True)
class LoadedConfig:
    """A validated config with its file, text and the line of every YAML path."""

    config: RunConfig
    path: Path
    text: str
    marks: dict[Loc, int] = field(repr=False, default_factory=dict)
    overrides: tuple[str, ...] = ()
    material_file: Path | None = None
    #: values derived once from this config and reused by every step of a command (the
    #: protocol, whose file steps are read and smoothed: commands.protocol.build_protocol)
    derived: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def resolve(self, p: Path) -> Path:
        """A path from the config, resolved relative to the config file's directory."""
        return p if p.is_absolute() else (self.path.parent / p)

    def where(self, loc: Loc) -> str:
        """``file:line: dotted.path`` for one-line messages."""
        return place(self.path, self.marks, loc)


# ------------------------------------------------------------------------------ cross checks
def plate_center(cfg: RunConfig) -> float:
    """x of the plate centre in m: ``protocol.plate.center``, default the middle of the body
    (0, the axis, for an axisymmetric body)."""
    if cfg.geometry.axisymmetric:
        return 0.0
    center = cfg.protocol.plate.center
    return cfg.geometry.width / 2 if center is None else center


def plate_width(cfg: RunConfig) -> float:
    """The plate's width along x in m: ``protocol.plate.width``, or twice its radius about the
    axis (axisymmetric)."""
    plate = cfg.protocol.plate
    return 2.0 * plate.radius if plate.radius is not None else plate.width


def _check_section(cfg: RunConfig, where) -> None:
    """The plate's keys must match the section (width and center for plane sections, radius
    for axisymmetric)."""
    plate = cfg.protocol.plate
    if cfg.geometry.axisymmetric:
        for key in ("width", "center"):
            if getattr(plate, key) is not None:
                raise ConfigError(
                    f"{where(('protocol', 'plate', key))}: an axisymmetric plate is centred on the "
                    f"axis and takes no '{key}'; expected protocol.plate.radius, m")
    elif plate.radius is not None:
        raise ConfigError(
            f"{where(('protocol', 'plate', 'radius'))}: plate.radius is for geometry.section: "
            f"axisymmetric; a {cfg.geometry.section} body takes protocol.plate.width, m")


def _check_region_names(cfg: RunConfig, where) -> None:
    """Region names are distinct (the elements they select are checked on the mesh:
    ``rheosim.commands.regions``)."""
    seen: dict[str, int] = {}
    for k, r in enumerate(cfg.material.regions or ()):
        if r.name in seen:
            raise ConfigError(
                f"{where(('material', 'regions', k, 'name'))}: region name {r.name!r} is also "
                f"material.regions[{seen[r.name]}]'s; expected distinct names")
        seen[r.name] = k


def _check_strain(cfg: RunConfig, where) -> None:
    """Finite-strain keys need material.strain: finite."""
    m = cfg.material
    if m.strain == "small":
        if m.stiffening is not None:
            raise ConfigError(f"{where(('material', 'stiffening'))}: a stiffening law is for "
                              "large deformations; expected material.strain: finite with it")
        if cfg.protocol.plate.friction is not None:
            raise ConfigError(f"{where(('protocol', 'plate', 'friction'))}: Coulomb friction "
                              "needs material.strain: finite (the small-strain model has "
                              "contact: stick or slip)")


def _cross_check(cfg: RunConfig, where) -> None:
    from rheosim.io.magnitudes import check_magnitudes

    g, p = cfg.geometry, cfg.protocol
    _check_section(cfg, where)
    _check_strain(cfg, where)
    _check_region_names(cfg, where)
    if cfg.fit.region is not None and not cfg.material.regions:
        raise ConfigError(f"{where(('fit', 'region'))}: fit.region {cfg.fit.region!r} names a "
                          "material region, but the config has no material.regions")
    check_magnitudes(cfg, where)
    center = plate_center(cfg)
    width = plate_width(cfg)
    tol = 1e-9 * g.extent  # floating-point slack only
    lo, hi = center - width / 2, center + width / 2
    plane = not g.axisymmetric  # axisymmetric: any radius about the axis (platen or punch)
    if plane and width >= g.width * (1 - 1e-12) and (lo > tol or hi < g.width - tol):
        raise ConfigError(
            f"{where(('protocol', 'plate', 'center'))}: the plate [{lo:g}, {hi:g}] m is wider "
            f"than the body [0, {g.width:g}] m (geometry.width) but does not cover its whole top; "
            "expected a platen over the whole top (center = width/2) or a plate on the body"
        )
    if plane and width < g.width * (1 - 1e-12) and (lo < -tol or hi > g.width + tol):
        raise ConfigError(
            f"{where(('protocol', 'plate', 'center'))}: the plate [{lo:g}, {hi:g}] m is off the "
            f"body [0, {g.width:g}] m (geometry.width); expected center within "
            "[width/2, W - width/2]"
        )
    if p.is_schedule:
        return  # a schedule is checked against the body when it is built (build_protocol)
    depth = p.speed * p.push_time
    if depth >= g.height:
        raise ConfigError(
            f"{where(('protocol', 'speed'))}: push depth speed·push_time = {depth:g} m is not "
            f"less than the body height (geometry.height = {g.height:g} m)"
            + ("; did you mean mm/s? rheosim reads SI (m/s, s)" if depth > 2 * g.height else "")
        )
    if cfg.solver.dt is not None and cfg.solver.dt > p.push_time:
        raise ConfigError(
            f"{where(('solver', 'dt'))}: dt = {cfg.solver.dt:g} s is longer than "
            f"protocol.push_time = {p.push_time:g} s; expected dt well below the push time"
        )


def load_config(path: Path | str, overrides: typing.Sequence[str] = (),
                material: Path | str | None = None) -> LoadedConfig:
    """Read, validate and cross-check a run config.

    Parameters
    ----------
    path : the YAML config file.
    overrides : ``dotted.key=value`` strings applied before validation.
    material : optional fit file (YAML with a ``material:`` block) replacing the config's material.

    Raises
    ------
    ConfigError
        On any problem, with a one-line message naming file, line, YAML path and expectation.
    """
    path = Path(path)
    data, marks, text = read_yaml(path)
    if isinstance(data, dict):
        data = apply_overrides(data, overrides)
        for item in overrides:  # errors at or below an overridden key name the --set
            key = override_key(item.partition("=")[0]) or ()
            for old in [m for m in marks if m[: len(key)] == key]:
                del marks[old]
            for k in range(1, len(key) + 1):
                if key[:k] not in marks or k == len(key):
                    marks[key[:k]] = f"--set {format_loc(key)}"  # type: ignore[assignment]
    if material is not None:
        fit = load_fit_file(material)
        if isinstance(data, dict):
            data = {**data, "material": fit.material.model_dump(exclude_none=True)}
    cfg = validate_data(RunConfig, data, marks, path)
    loaded = LoadedConfig(config=cfg, path=path, text=text, marks=marks,
                          overrides=tuple(overrides),
                          material_file=None if material is None else Path(material))
    _cross_check(cfg, loaded.where)
    return loaded


def load_fit_file(path: Path | str) -> FitFile:
    """Read a fit file written by ``fit-shape`` or ``fit-force`` (material + fit blocks)."""
    from rheosim.io.fitfiles import check_version

    path = Path(path)
    data, marks, _ = read_yaml(path, "fit")
    fit = validate_data(FitFile, data, marks, path)
    check_version(path, fit.fit)  # a hand-written file without fit: is this version's
    return fit


def material_model(material: Material):
    """The parallel model (``rheosim.physics.models.ParallelModel``) of a config material.

    Maxwell branches become the model's layers; dashpot and spring branches add in parallel
    (parallel dashpots add their viscosities, parallel springs their moduli). A serial model is
    converted with ``rheosim.physics.conversion.to_parallel`` (Section II: every serial model has
    a parallel equivalent).
    """
    from rheosim.physics.models import SerialModel

    if material.serial is not None:
        from rheosim.physics.conversion import to_parallel

        s = material.serial
        return to_parallel(SerialModel(E=tuple(s.E), c=tuple(s.c), dashpot=s.dashpot,
                                       spring=s.spring))
    return branches_model(material.branches)


def branches_model(branches: list[Branch]):
    """The ``ParallelModel`` of a list of branches (``material.branches``, a region's)."""
    from rheosim.physics.models import ParallelModel

    maxwell = [b for b in branches if b.type == "maxwell"]
    dashpots = [b for b in branches if b.type == "dashpot"]
    springs = [b for b in branches if b.type == "spring"]
    return ParallelModel(
        E=tuple(b.E for b in maxwell),
        c=tuple(b.c for b in maxwell),
        alpha=tuple(b.alpha for b in maxwell),
        dashpot=sum(b.c for b in dashpots),
        dashpot_alpha=sum(b.alpha for b in dashpots),
        spring=sum(b.E for b in springs),
    )


def material_block(model, density: float, poisson: float) -> dict:
    """A ``material:`` mapping (plain floats) for a parallel model, usable as-is in a config."""
    branches: list[dict] = []
    for E, c, a in zip(model.E, model.c, model.alpha, strict=True):
        b = {"type": "maxwell", "E": float(E), "c": float(c)}
        if a != 0.0:
            b["alpha"] = float(a)
        branches.append(b)
    if model.dashpot > 0:
        b = {"type": "dashpot", "c": float(model.dashpot)}
        if model.dashpot_alpha != 0.0:
            b["alpha"] = float(model.dashpot_alpha)
        branches.append(b)
    if model.spring > 0:
        branches.append({"type": "spring", "E": float(model.spring)})
    return {"density": float(density), "poisson": float(poisson), "branches": branches}


def reference_markdown() -> str:
    """The "Configuration reference" of the README, generated from the schemas' descriptions.

    A test checks that the README holds exactly this text, so the docs follow the code.
    """
    sections = [("geometry", Geometry), ("geometry.mesh", Mesh), ("material", Material),
                ("material.stiffening", Stiffening), ("material.branches[i]", Branch),
                ("material.serial", Serial),
                ("material.regions[i]", RegionMaterial), ("material.regions[i].where", Box),
                ("protocol", Protocol), ("protocol.plate", Plate),
                ("protocol.steps[i]", Step), ("protocol.steps[i].sine", Sine), ("solver", Solver),
                ("experiment", Experiment), ("experiment.columns", Columns),
                ("experiment.units", Units), ("fit", Fit), ("fit.bounds", Bounds),
                ("fit.weights", Weights)]
    out = []
    for name, model in sections:
        out.append(f"`{name}`\n\n| key | default | meaning |\n|---|---|---|")
        for key, info in model.model_fields.items():
            if info.is_required():
                default = "required"
            elif info.default_factory is not None:
                default = "see below"
            else:
                default = "–" if info.default is None else f"`{info.default}`"
            desc = info.description or (f"see `{name}.{key}`" if _models_in(info.annotation)
                                        else "")
            out.append(f"| `{key}` | {default} | {desc} |")
        out.append("")
    return "\n".join(out)
