"""Config loading: every sample config validates; every bad input is one precise line."""

from __future__ import annotations

from pathlib import Path

import pytest

from rheosim.errors import ConfigError
from rheosim.io.config import format_loc, load_config, load_fit_file, material_model

from .conftest import CLAY as ROOT_CLAY
from .conftest import CONFIGS, edited


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_sample_config_loads(path: Path) -> None:
    loaded = load_config(path)
    cfg = loaded.config
    assert cfg.experiment is not None
    # experiment paths resolve relative to the config file, so they exist from any cwd
    assert loaded.resolve(cfg.experiment.force).is_file()
    if not cfg.protocol.is_schedule:  # the paper's test has markers; a texture analyser none
        assert loaded.resolve(cfg.experiment.markers).is_file()
    model = material_model(cfg.material)
    assert model.n == len([b for b in cfg.material.branches if b.type == "maxwell"])


def test_format_loc() -> None:
    assert format_loc(("material", "branches", 1, "E")) == "material.branches[1].E"
    assert format_loc(()) == ""


# (old text, new text, substrings the one-line message must contain)
BAD = {
    "malformed YAML": ("  floor: fixed", "  floor: [fixed", ["malformed YAML", ":23:"]),
    "unknown key": ("hold_time:", "hold_tme:", ["protocol.hold_tme", "unknown key",
                                                "did you mean 'hold_time'", ":25:"]),
    "missing field": ("  density: 1800.0    # kg/m³\n", "", ["material.density",
                                                             "missing required field", "kg/m³"]),
    "negative modulus": ("E: 7.2168e4", "E: -5", ["material.branches[1].E", "> 0", ":18:",
                                                  "got -5"]),
    "zero modulus": ("c: 1.3291e7", "c: 0", ["material.branches[0].c", "> 0", ":17:"]),
    "gamma zero": ("poisson: 0.2902", "poisson: 0", ["material.poisson", "> 0"]),
    "gamma half": ("poisson: 0.2902", "poisson: 0.5", ["material.poisson", "< 0.5"]),
    "dt zero": ("rtol: 1.0e-5", "dt: 0", ["solver.dt", "> 0", ":29:"]),
    "dt negative": ("rtol: 1.0e-5", "dt: -0.01", ["solver.dt", "> 0"]),
    "rtol zero": ("rtol: 1.0e-5", "rtol: 0", ["solver.rtol", "> 0", ":29:"]),
    "plate wider": ("{width: 0.02, center: 0.03", "{width: 0.08, center: 0.015",
                    ["protocol.plate.center", "geometry.width", "wider than the body",
                     "whole top"]),
    "plate off body": ("center: 0.03", "center: 0.055", ["protocol.plate.center", "off the body"]),
    "push too deep": ("push_time: 5.0", "push_time: 25.0", ["protocol.speed", "push depth",
                                                            "geometry.height"]),
    "bad enum": ("contact: stick", "contact: glue", ["protocol.plate.contact", "'stick'",
                                                     "'glue'"]),
    "branch field": ("{type: maxwell, E: 3.1753e4, c: 1.3291e7}", "{type: dashpot, E: 1, c: 2}",
                     ["material.branches[0]", "takes no 'E'"]),
    "missing section": ("protocol:\n  plate: {width: 0.02, center: 0.03, contact: stick}\n"
                        "  floor: fixed\n  speed: 1.0e-3      # m/s\n  push_time: 5.0     # s\n"
                        "  hold_time: 60.0    # s\n  recovery_time: 200.0  # s\n", "",
                        ["protocol: missing required section"]),
    "text for number": ("width: 0.06", "width: six", ["geometry.width", "a number", "'six'"]),
    # YAML's .inf/.nan are floats to pydantic: the schema must refuse them with file:line: path
    "infinite modulus": ("E: 7.2168e4", "E: .inf", ["material.branches[1].E",
                                                    "a finite number", ":18:", "got inf"]),
    "nan step": ("rtol: 1.0e-5", "dt: .nan", ["solver.dt", "a finite number", ":29:"]),
    "infinite bound in a list": ("starts: 16",
                                 "starts: 16\n  bounds: {relaxation_time: [1.0, .inf]}",
                                 ["fit.bounds.relaxation_time[1]", "a finite number"]),
    "negative infinite speed": ("speed: 1.0e-3", "speed: -.inf", ["protocol.speed", "finite"]),
    # finite strain (issue 20): its keys need material.strain: finite, and are checked
    "bad strain": ("  density: 1800.0", "  strain: large\n  density: 1800.0",
                   ["material.strain", "'small'", "'finite'"]),
    "stiffening at small strain": ("  density: 1800.0",
                                   "  stiffening: {law: mooney-rivlin, w: 0.2}\n"
                                   "  density: 1800.0",
                                   ["material.stiffening", "material.strain: finite"]),
    "w of neo-Hookean": ("  density: 1800.0", "  strain: finite\n  stiffening: {w: 0.2}\n"
                         "  density: 1800.0", ["material.stiffening", "mooney-rivlin"]),
    "w of one": ("  density: 1800.0", "  strain: finite\n  stiffening: {law: mooney-rivlin, "
                 "w: 1.0}\n  density: 1800.0", ["material.stiffening.w", "< 1"]),
    "friction at small strain": ("contact: stick}", "friction: 0.3}",
                                 ["protocol.plate.friction", "material.strain: finite"]),
    "friction and contact": ("contact: stick}", "contact: stick, friction: 0.3}",
                             ["protocol.plate", "not both"]),
    "negative friction": ("contact: stick}", "friction: -0.3}",
                          ["protocol.plate.friction", ">= 0"]),
}


def test_solver_section_is_optional(clay_copy: Path) -> None:
    """Issue 19: every solver key has a default, so the section may be left out."""
    from rheosim.io.config import Solver, load_config

    edited(clay_copy, "solver:\n  rtol: 1.0e-5       # error-controlled steps (set dt: s for "
           "fixed steps)\n  output_interval: 1.0  # s\n  mass: lumped\n", "")
    assert load_config(clay_copy).config.solver == Solver()
    assert load_config(clay_copy, ["solver.dt=0.5"]).config.solver.dt == 0.5


@pytest.mark.parametrize("case", sorted(BAD), ids=str)
def test_bad_config_is_one_precise_line(case: str, clay_copy: Path) -> None:
    old, new, parts = BAD[case]
    edited(clay_copy, old, new)
    with pytest.raises(ConfigError) as info:
        load_config(clay_copy)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(clay_copy))
    for part in parts:
        assert part in msg, (part, msg)


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path / "nope.yaml")


def test_empty_and_non_mapping_config(tmp_path: Path) -> None:
    (tmp_path / "e.yaml").write_text("")
    with pytest.raises(ConfigError, match="empty file"):
        load_config(tmp_path / "e.yaml")
    (tmp_path / "l.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_config(tmp_path / "l.yaml")


def test_overrides_apply_and_are_validated(clay_copy: Path) -> None:
    cfg = load_config(clay_copy, overrides=["solver.dt=0.5", "fit.layers=3"]).config
    assert cfg.solver.dt == 0.5 and cfg.fit.layers == 3
    with pytest.raises(ConfigError, match=r"solver\.dt.*> 0"):
        load_config(clay_copy, overrides=["solver.dt=-1"])
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_config(clay_copy, overrides=["solver.dt"])


def test_overrides_reach_list_items_by_index(clay_copy: Path) -> None:
    """A list item by its index, dotted or bracketed; an index past the list, a name where an
    index is expected and a malformed bracket are refused naming the list and its size; an
    error in the item's value names the --set with the item's path."""
    cfg = load_config(clay_copy, overrides=["material.branches.1.E=4e4",
                                            "material.branches[0].c=2e7"]).config
    assert cfg.material.branches[1].E == 4e4 and cfg.material.branches[0].c == 2e7
    assert cfg.material.branches[0].E == 3.1753e4  # the rest of the item kept
    for bad, what in (("material.branches.2.E=1", r"list of 2 item\(s\); expected an index 0 "
                       "to 1, got '2'"),
                      ("material.branches.E=1", "list of 2 item"),
                      ("material.branches[0.E=1", "KEY=VALUE"),
                      ("material.branches[1].E=-4", r"--set material\.branches\[1\]\.E .*> 0")):
        with pytest.raises(ConfigError, match=what):
            load_config(clay_copy, overrides=[bad])


def test_serial_model_is_converted(clay_copy: Path) -> None:
    """A serial type-1 model with one Kelvin element is a 3-element model; its parallel
    equivalent must have the same total viscosity seen by a slow creep (c_dashpot) – we only
    check here that the config path reaches the converter and yields a valid parallel model."""
    text = clay_copy.read_text()
    start = text.index("  branches:")
    end = text.index("protocol:")
    clay_copy.write_text(text[:start] + "  serial: {E: [3.0e4], c: [1.0e6], dashpot: 1.0e7}\n\n"
                         + text[end:])
    model = material_model(load_config(clay_copy).config.material)
    assert model.n >= 1
    assert all(e > 0 for e in model.E)


def test_material_override_from_fit_file(clay_copy: Path, tmp_path: Path) -> None:
    fit = tmp_path / "fit.yaml"
    fit.write_text("material:\n  density: 1000.0\n  poisson: 0.3\n  branches:\n"
                   "    - {type: maxwell, E: 1.0e4, c: 1.0e6}\nfit: {mode: free}\n")
    cfg = load_config(clay_copy, material=fit).config
    assert cfg.material.poisson == 0.3 and len(cfg.material.branches) == 1
    assert load_fit_file(fit).fit == {"mode": "free"}
    fit.write_text("material:\n  density: 1000.0\n  poisson: 0.3\n  branches:\n"
                   "    - {type: maxwell, E: -1.0e4, c: 1.0e6}\n")
    with pytest.raises(ConfigError, match=r"fit\.yaml:5: material\.branches\[0\]\.E"):
        load_config(clay_copy, material=fit)


def test_finite_strain_keys_load(clay_copy: Path) -> None:
    """material.strain: finite with a Mooney–Rivlin law and Coulomb friction validate."""
    edited(clay_copy, "  density: 1800.0", "  strain: finite\n  stiffening: {law: mooney-rivlin, "
           "w: 0.25}\n  density: 1800.0")
    edited(clay_copy, "contact: stick}", "friction: 0.4}")
    cfg = load_config(clay_copy).config
    assert cfg.material.strain == "finite"
    assert (cfg.material.stiffening.law, cfg.material.stiffening.w) == ("mooney-rivlin", 0.25)
    assert cfg.protocol.plate.friction == 0.4
    assert load_config(ROOT_CLAY).config.material.strain == "small"  # the default
