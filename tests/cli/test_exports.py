"""Instrument exports as each instrument writes them, the test as the instrument starts it, and
quantised channels (issue 17, items 1-3).

Every export here is written by a fixture from the vendors' documented layouts: Stable Micro
Systems Exponent (.txt/.tab with a title line and a units row, CSV with ``Force (g)``),
Zwick testXpert (latin-1, a preamble, German headers, semicolons, decimal comma), Instron
Bluehill (a units row ``(s),(mm),(N)``), Mecmesin VectorPro, Brookfield CT3 (UTF-16 with its
BOM). The record is a synthetic compression: 1 s of approach (load-cell offset and noise), then
a ramp and a hold, so the expected contact, tare and SI values are known exactly.
"""

from __future__ import annotations

import codecs
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.errors import ConfigError, DataError
from rheosim.io.contact import find_start, quantisation_step
from rheosim.io.data import ReadOptions, read_force, read_plate_path
from rheosim.io.exports import ImportOptions

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()
GF = 9.80665e-3
DT, N_APPROACH, TARE, NOISE = 0.01, 100, 0.3, 0.002  # s, samples, N, N


def _record(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, force N, distance mm) of a test with 1 s of approach: force = TARE + noise until
    contact at t = 1 s, then 2 N/s for 1 s and a hold at 2 N; the plate travels 1 mm/s from
    0 mm (its start) to 1 mm at contact, then 1 mm deeper and stops."""
    rng = np.random.default_rng(seed)
    t = np.arange(300) * DT
    tc = t - N_APPROACH * DT
    force = TARE + np.clip(2.0 * tc, 0.0, 2.0) + rng.normal(0.0, NOISE, t.size)
    distance = np.clip(t, 0.0, 2.0)
    return t, force, distance


def _check_started(data, force_unit: float = 1.0) -> None:
    """The approach cut at t = 1 s, tared, time and distance zeroed there (SI)."""
    assert data.start is not None and data.start.cut
    # the contact instant between samples (the rise's line back to the baseline), to a tenth
    # of a sample here (2 N/s over 2 mN of noise: 1 ms per sample's noise, 5 samples of the
    # rise); the first sample kept is after it
    assert data.start.time == pytest.approx(1.0, abs=0.1 * DT)
    assert data.start.dating == "rise line" and 0 < data.start.time_se < 0.2 * DT
    assert 0.0 < data.time[0] <= DT * (1 + 1e-9)
    # the distance zeroed on the approach's line at contact: 1 mm/s since then
    assert data.distance[0] == pytest.approx(1e-3 * data.time[0], abs=2e-6)
    assert data.start.approach_speed == pytest.approx(1e-3, rel=1e-3)
    assert data.start.tare == pytest.approx(TARE, abs=5 * NOISE / force_unit * force_unit)
    assert data.force[-1] == pytest.approx(2.0, abs=0.02)
    assert data.distance[-1] == pytest.approx(1e-3, abs=2e-5)


def _write(path: Path, lines: list[str], encoding: str = "utf-8", newline: str = "\n") -> Path:
    path.write_bytes((newline.join(lines) + newline).encode(encoding))
    return path


@pytest.fixture
def exponent_tab(tmp_path: Path) -> Path:
    """Exponent .tab: a title line, names, a units row ``g mm sec``, tabs, force in grams, a
    footer line."""
    t, f, d = _record()
    rows = [f"{fi / GF:.3f}\t{di:.4f}\t{ti:.3f}" for ti, fi, di in zip(t, f, d, strict=True)]
    return _write(tmp_path / "gel.tab", ["Gel TPA batch 3", "Force\tDistance\tTime",
                                         "g\tmm\tsec", *rows, "", "End of test data"],
                  newline="\r\n")


def test_exponent_tab_with_title_and_units_row(exponent_tab: Path) -> None:
    data = read_force(exponent_tab)
    assert data.source["instrument"] == "Stable Micro Systems Exponent"
    assert data.source["columns"] == {"time": "Time", "force": "Force", "distance": "Distance"}
    assert data.source["units"] == {"time": "sec", "force": "g", "distance": "mm"}
    assert data.source["delimiter"] == "tab"
    _check_started(data)


@pytest.mark.parametrize("unit, factor", [("g", GF), ("N", 1.0), ("kg", 1e3 * GF)])
def test_exponent_csv_force_units_and_bom(tmp_path: Path, unit: str, factor: float) -> None:
    t, f, d = _record()
    rows = [f"{fi / factor:.6g},{di:.4f},{ti:.3f},{di / 20:.5f}"
            for ti, fi, di in zip(t, f, d, strict=True)]
    p = tmp_path / "e.csv"
    p.write_bytes(codecs.BOM_UTF8 + "\n".join(
        [f"Force ({unit}),Distance (mm),Time (sec),Strain", *rows]).encode())
    data = read_force(p)
    assert data.source["instrument"] == "Stable Micro Systems Exponent"
    assert data.source["units"]["force"] == unit
    _check_started(data)


@pytest.mark.parametrize("english", [False, True])
def test_zwick_testxpert_latin1_preamble_decimal_comma(tmp_path: Path, english: bool) -> None:
    t, f, d = _record()
    head = ("Test time [s];Standard force [N];Standard travel [mm]" if english
            else "Prüfzeit [s];Standardkraft [N];Dehnung [mm]")
    rows = [f"{ti:.3f};{fi:.5f};{di:.5f}".replace(".", ",")
            for ti, fi, di in zip(t, f, d, strict=True)]
    p = _write(tmp_path / "z.csv", ["Prüfprotokoll;Druckversuch", "Prüfer;Mü",
                                    "Probenhöhe;20,0;mm", "", head, *rows], "latin-1", "\r\n")
    data = read_force(p)
    assert data.source["instrument"] == "Zwick testXpert"
    assert data.source["encoding"] in ("Windows-1252", "latin-1")
    assert data.source["decimal"] == "comma" and data.source["delimiter"] == "semicolon"
    assert data.specimen_height == pytest.approx(0.02)
    _check_started(data)


def test_bluehill_units_row_and_negative_compression(tmp_path: Path) -> None:
    # Bluehill writes compression as negative load and extension (the crosshead goes down)
    t, f, d = _record()
    rows = [f'"{ti:.3f}","{-di:.4f}","{-fi:.5f}"' for ti, fi, di in zip(t, f, d, strict=True)]
    p = _write(tmp_path / "b.csv", ['"Time","Extension","Load"', '"(s)","(mm)","(N)"', *rows])
    data = read_force(p)
    assert data.source["instrument"] == "Instron Bluehill"
    assert data.start.flipped_force and data.start.flipped_distance
    _check_started(data)


def test_mecmesin_and_brookfield_utf16(tmp_path: Path) -> None:
    t, f, d = _record()
    rows = [f"{ti:.3f},{fi:.5f},{di:.4f}" for ti, fi, di in zip(t, f, d, strict=True)]
    mec = read_force(_write(tmp_path / "m.csv", ["Time (s),Load (N),Travel (mm)", *rows]))
    assert mec.source["instrument"] == "Mecmesin VectorPro"
    _check_started(mec)
    rows = [f"{ti:.3f}\t{fi / GF:.2f}\t{di:.4f}" for ti, fi, di in zip(t, f, d, strict=True)]
    p = tmp_path / "ct3.txt"
    p.write_bytes("\r\n".join(["Time (s)\tLoad (g)\tDistance (mm)", *rows]).encode("utf-16"))
    ct3 = read_force(p)
    assert ct3.source["instrument"] == "Brookfield CT3" and ct3.source["encoding"] == "UTF-16"
    _check_started(ct3)


def test_quantised_force_trigger_at_least_steps(tmp_path: Path) -> None:
    t, f, d = _record()
    q = 0.01  # N: a coarse load cell display, far above the noise
    fq = np.round(f / q) * q
    assert quantisation_step(fq) == pytest.approx(q)
    rows = [f"{ti:.3f}\t{fi:.2f}\t{di:.3f}" for ti, fi, di in zip(t, fq, d, strict=True)]
    data = read_force(_write(tmp_path / "q.txt", ["Time (s)\tForce (N)\tDistance (mm)", *rows]))
    assert data.start.cut and data.start.trigger >= 3 * q * 0.999
    assert data.start.time == pytest.approx(1.0, abs=3 * DT)


def test_config_columns_and_units_map_any_export(tmp_path: Path) -> None:
    t, f, d = _record()
    rows = [f"{ti * 1e3:.1f};{fi * 1e3:.3f};{di:.4f}" for ti, fi, di in zip(t, f, d, strict=True)]
    p = _write(tmp_path / "x.csv", ["Zeitpunkt;Messwert;Pos", *rows])
    with pytest.raises(DataError, match="set experiment.columns.time"):
        read_force(p)
    opts = ReadOptions(ImportOptions({"time": "Zeitpunkt", "force": "Messwert",
                                      "distance": "Pos"},
                                     {"time": "ms", "force": "mN", "distance": "mm"}))
    data = read_force(p, options=opts)
    _check_started(data)


def test_own_format_read_exactly_as_written() -> None:
    for name in ("tpa/tpa.csv", "creep/creep.csv", "clay/force.csv", "sweets/force.csv"):
        path = ROOT / "sample_data" / name
        raw = np.loadtxt(path, delimiter=",", skiprows=1)
        data = read_force(path)
        assert not data.start.cut and not data.start.flipped_force
        np.testing.assert_array_equal(data.time, raw[:, 0])
        np.testing.assert_array_equal(data.force, raw[:, -1])


@pytest.mark.parametrize("seed", range(2))
def test_own_format_starting_in_contact_is_not_cut(tmp_path: Path, seed: int) -> None:
    """Records that start at first touch, as rheosim's own format does, are not cut: a slow
    relaxing rise under 5 % noise at 500 Hz (its first ~0.25 s look flat within the trigger,
    and cutting them shifted t = 0 and tared the force: a push-hold fit then exited 0 with E1
    14 % high, 30 SE off), and a 120 s creep loaded from t = 0 with 0.5 % noise (a constant
    force: a noise spike was its "contact" and the whole load was tared away)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 140.0 + 1e-9, 0.002)
    ramp = 3.6 * (1.0 - np.exp(-np.minimum(t, 5.0) / 2.0)) * np.exp(-np.maximum(t - 5, 0) / 2)
    creep = np.where((t > 0) & (t <= 120.0), 0.09, 0.0)
    for clean, sd in ((ramp, 0.05 * ramp.max()), (creep, 0.005 * creep.max())):
        noisy = clean + rng.normal(0.0, sd, t.size)
        start = find_start(t, noisy, None)[0]
        assert not start.cut and start.time == 0.0


@pytest.mark.parametrize("seed", range(3))
def test_mains_hum_during_a_long_approach_is_not_contact(tmp_path: Path, seed: int) -> None:
    """An Exponent record as a real cryogel export has it (tbgitoo/textureAnalyzerGels): 200 Hz,
    the probe at rest for 0.25 s (0.4 mN of noise), then 50 s of approach at 0.01 mm/s with
    mains hum (50 Hz, 1.5 mN amplitude) and a slow drift, then contact at 0.5 mm. The hum at
    a quarter of the sampling rate has half its second differences zero, so their MAD, over
    the quiet first samples, set a trigger the hum crossed at once: "contact" at t < 1 s and
    0.5 mm too much travel, silently. Contact must be within 0.01 mm (1 s) of the truth."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 100.0, 0.005)
    d = np.where(t < 0.25, 0.0, 0.01 * (t - 0.25))                        # mm
    hum = np.where(t < 0.25, 0.0, 1.5e-3 * np.sin(2 * np.pi * 50.0 * t + rng.uniform(0, 6)))
    d_touch = 0.5
    force = (1.3e-3 + 1.5e-5 * d / 0.01 / 50.0 + hum + rng.normal(0.0, 4e-4, t.size)
             + np.where(d > d_touch, 0.5 * (d - d_touch), 0.0))          # N: 0.5 N/mm
    rows = [f"{fi / GF:.4f}\t{di:.4f}\t{ti:.3f}" for ti, fi, di in zip(t, force, d, strict=True)]
    path = _write(tmp_path / "gel.tab", ["gel_from_2_251\tgel_from_2_251\tgel_from_2_251",
                                         "Force\tDistance\tTime", "g\tmm\tsec", "", *rows],
                  newline="\r\n")
    data = read_force(path)
    assert data.start.cut
    assert data.start.distance == pytest.approx(d_touch * 1e-3, abs=1e-5)
    assert data.distance[-1] == pytest.approx((d[-1] - d_touch) * 1e-3, abs=1e-5)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_record_that_starts_under_load_keeps_its_load(sign: float) -> None:
    """A creep recorded from the moment the set force was reached (its first sample at the full
    3 N), then unloaded: the unloading is a negative excursion from the first sample whatever
    the convention, which flipped the force, cut the record at the unloading and tared the
    3 N away (a finite-strain creep fit then ended poor for the wrong reason). Compression
    written as negative (sign −1) is still flipped."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 5.0 + 1e-9, 0.005)
    force = sign * (np.where(t <= 4.0, 3.0, 0.0) + rng.normal(0.0, 0.015, t.size))
    distance = np.where(t <= 4.0, 3.0 * (1.0 - np.exp(-t)), 0.0)  # mm
    start, time, f, _ = find_start(t, force, distance)
    assert not start.cut and start.time == 0.0 and start.tare == 0.0
    assert start.flipped_force == (sign < 0)
    assert np.median(f[t <= 4.0]) == pytest.approx(3.0, abs=0.01)
    assert time.size == t.size


def test_plate_path_shares_the_force_zero(exponent_tab: Path) -> None:
    path = read_plate_path(exponent_tab)
    force = read_force(exponent_tab)
    np.testing.assert_array_equal(path.time, force.time)
    np.testing.assert_array_equal(path.displacement, force.distance)


# ----------------------------------------------------------------------- plate paths (file steps)
PATH_CONFIG = """
geometry: {{width: 0.06, height: 0.02, thickness: 0.03, mesh: {{nx: 6, ny: 3}}}}
material: {{density: 1000.0, poisson: 0.3, branches: [{{type: maxwell, E: 2.0e4, c: 2.0e5}}]}}
protocol:
  plate: {{width: 0.06, contact: slip}}
  floor: rollers
  steps:
    - {{file: {file}}}
solver: {{rtol: 1.0e-4, output_interval: 1.0}}
{experiment}"""


def _path_protocol(tmp_path: Path, t: np.ndarray, d_mm: np.ndarray, decimals: int = 6,
                   experiment: str = ""):
    from rheosim.commands.protocol import build_protocol
    from rheosim.io.config import load_config

    rows = [f"{ti:.5f},{di:.{decimals}f}" for ti, di in zip(t, d_mm, strict=True)]
    _write(tmp_path / "path.csv", ["time_s,distance_mm", *rows])
    cfg = tmp_path / "p.yaml"
    cfg.write_text(PATH_CONFIG.format(file="path.csv", experiment=experiment))
    return build_protocol(load_config(cfg)).phases[0].plate_path


def test_quantised_compression_decompression_is_a_handful_of_knots(tmp_path: Path) -> None:
    # 200 Hz, 8,299 samples, 1 µm quantisation, first sample 177 nm off the contact: before,
    # the noise estimate of quantised data was 0: refused, or one knot per step
    t = np.arange(8299) / 200.0
    d = np.interp(t, [0.0, 20.0, 41.5], [0.0, 2.0, 0.0])  # mm
    d = np.round(d * 1e3) / 1e3
    d[0] = 177e-6
    knots = _path_protocol(tmp_path, t, d).times
    assert 3 <= len(knots) <= 6, knots


def test_smooth_quantised_path_makes_few_knots(tmp_path: Path) -> None:
    t = np.arange(4000) / 100.0
    d = np.round(1.5 * (1.0 - np.cos(2 * np.pi * t / 40.0)) * 1e3) / 1e3  # mm, 1 µm steps
    d[0] = -8.6e-6
    knots = _path_protocol(tmp_path, t, d).times
    assert len(knots) < 60, len(knots)


def test_unresolved_oscillation_is_an_error(tmp_path: Path) -> None:
    t = np.arange(1000) / 100.0
    d = 0.5 + 0.2 * np.sin(2 * np.pi * 20.0 * t)
    d[:5] = np.linspace(0, 0.5, 5)
    with pytest.raises(ConfigError, match="faster than the samples resolve"):
        _path_protocol(tmp_path, t, d)


# ------------------------------------------------------------------------ faults through the CLI
FORCE_CONFIG = (ROOT / "configs" / "tpa.yaml").read_text()


def _cli_error(tmp_path: Path, lines: list[str], encoding: str = "utf-8",
               experiment: str = "", config: str | None = None) -> str:
    _write(tmp_path / "force.csv", lines, encoding)
    text = config or FORCE_CONFIG.replace("../sample_data/tpa/tpa.csv", "force.csv")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text + experiment)
    res = runner.invoke(app, ["fit-force", str(cfg), "-o", str(tmp_path / "fit.yaml")])
    err = res.stderr if hasattr(res, "stderr") else res.output
    assert res.exit_code == 2, (res.exit_code, res.output)
    assert len(err.strip().splitlines()) == 1, err
    assert str(tmp_path / "force.csv") in err, err
    return err


def _rows(sep: str = ",", n: int = 40) -> list[str]:
    return [sep.join(f"{v:.3f}" for v in (0.02 * k, 0.1 * k, 0.01 * k, 0.1 * k))
            for k in range(n)]


def test_cli_two_force_columns(tmp_path: Path) -> None:
    err = _cli_error(tmp_path, ["Time (s),Force (N),Distance (mm),Force (g)", *_rows()])
    assert "two candidate force columns" in err and "experiment.columns.force" in err


def test_cli_unknown_unit(tmp_path: Path) -> None:
    err = _cli_error(tmp_path, ["Time (s),Force (oz),Distance (mm),Strain", *_rows()])
    assert "unit 'oz'" in err and "experiment.units.force" in err


def test_cli_decimal_comma_with_comma_delimiters(tmp_path: Path) -> None:
    rows = [f"{0.02 * k:.2f},{0.1 * k:.2f}".replace(".", ",") for k in range(40)]
    err = _cli_error(tmp_path, ["Time (s),Force (N)", *rows])
    assert "semicolons or tabs" in err


def test_cli_specimen_height_mismatch(tmp_path: Path) -> None:
    rows = [r.replace(",", ";").replace(".", ",") for r in _rows()]
    err = _cli_error(tmp_path, ["Probenhöhe;30;mm", "Prüfzeit [s];Standardkraft [N];"
                                "Standardweg [mm];Dehnung [%]", *rows], "latin-1")
    assert "specimen height of 30 mm" in err and "geometry.height" in err


@pytest.mark.parametrize("cut, words", [
    (lambda rows: [*rows[:-1], rows[-1][:-3]], ":42: a quote is not closed"),
    (lambda rows: [*rows[:-1], rows[-1].rsplit(",", 2)[0]], ":42: the last row has 2 of the 4"),
    (lambda rows: [*rows[:20], "Peak found", *rows[20:]], ":23: this line is no header"),
])
def test_cli_truncated_or_spliced_export(tmp_path: Path, cut, words: str) -> None:
    """A Bluehill export cut inside its last row was read (the unclosed quote stripped, the
    number cut short); a row cut before its last cells or a line of text inside the table was
    'no header line found', naming no line."""
    rows = [",".join(f'"{c}"' for c in r.split(",")) for r in _rows()]
    err = _cli_error(tmp_path, ['"Time","Extension","Load","Strain"', '"(s)","(mm)","(N)","%"',
                                *cut(rows)])
    assert words in err, err


def test_cli_shifted_force_clock(tmp_path: Path) -> None:
    plate = tmp_path / "plate.csv"
    _write(plate, ["time_s,distance_mm", *(f"{0.1 * k:.2f},{min(0.1 * k, 2.0):.3f}"
                                            for k in range(60))])
    text = FORCE_CONFIG.replace("../sample_data/tpa/tpa.csv", "force.csv")
    start = text.index("  steps:")
    end = text.index("solver:")
    text = text[:start] + "  steps:\n    - {file: plate.csv}\n\n" + text[end:]
    rows = [f"{10 + 0.1 * k:.2f},{0.2 * k:.3f}" for k in range(60)]
    err = _cli_error(tmp_path, ["time_s,force_N", *rows], config=text)
    assert "starts at t = 10 s" in err and "experiment.time_offset" in err


# ------------------------------------------------------------------------------- end to end
def _zwick_tpa(path: Path) -> None:
    """sample_data/tpa/tpa.csv as testXpert writes it: 1 s of approach at 50 Hz before it, a tare
    offset, compression negative, travel from the test start, latin-1, semicolons, decimal
    commas, a preamble with the specimen height."""
    raw = np.loadtxt(ROOT / "sample_data" / "tpa" / "tpa.csv", delimiter=",", skiprows=1)
    rng = np.random.default_rng(7)
    n, dt, tare = 50, 0.02, 0.35
    ta = np.arange(n) * dt
    t = np.concatenate([ta, raw[:, 0] + n * dt])
    f = -np.concatenate([tare + rng.normal(0.0, 0.029, n), raw[:, 2] + tare])
    d = np.concatenate([ta, raw[:, 1] + 1.0])
    rows = [f"{a:.3f};{b:.5f};{c:.5f}".replace(".", ",") for a, b, c in zip(t, f, d, strict=True)]
    _write(path, ["Prüfprotokoll;TPA Gel", "Probenhöhe;20,0;mm", "Prüfgeschwindigkeit;1;mm/s",
                  "", "Prüfzeit;Standardkraft;Standardweg", "s;N;mm", *rows], "latin-1", "\r\n")


def _fit(tmp_path: Path, force: Path, name: str) -> dict:
    import yaml

    text = FORCE_CONFIG.replace("../sample_data/tpa/tpa.csv", str(force))
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(text)
    out = tmp_path / f"{name}_fit.yaml"
    res = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "--no-check",
                              "--set", "geometry.mesh.nx=6", "--set", "geometry.mesh.ny=3",
                              "--set", "fit.mesh=as-given"])
    assert res.exit_code == 0, res.output
    return yaml.safe_load(out.read_text())


def test_zwick_tpa_export_fits_like_the_own_format(tmp_path: Path) -> None:
    _zwick_tpa(tmp_path / "zwick.csv")
    ours = _fit(tmp_path, ROOT / "sample_data" / "tpa" / "tpa.csv", "own")
    theirs = _fit(tmp_path, tmp_path / "zwick.csv", "zwick")
    for a, b in zip(ours["material"]["branches"], theirs["material"]["branches"], strict=True):
        assert b["E"] == pytest.approx(a["E"], rel=0.01)
        assert b["c"] == pytest.approx(a["c"], rel=0.01)
    imported = theirs["fit"]["provenance"]["data_import"]["experiment.force"]
    assert imported["instrument"] == "Zwick testXpert"
    start = imported["start"]
    assert start["approach_cut"] and start["force_sign_flipped"]
    assert start["contact_time_s"] == pytest.approx(1.0, abs=0.04)
    assert start["tare_N"] == pytest.approx(0.35, abs=0.02)


def test_contact_opt_out_and_explicit_trigger(exponent_tab: Path) -> None:
    written = read_force(exponent_tab, options=ReadOptions(contact="at-start"))
    assert not written.start.cut and written.time.size == 300
    assert written.force[0] == pytest.approx(TARE, abs=5 * NOISE)
    late = read_force(exponent_tab, options=ReadOptions(trigger_force=0.5))
    assert late.start.cut and late.start.trigger == 0.5
    assert late.start.time == pytest.approx(1.0, abs=2 * DT)  # contact, not the crossing


def test_time_offset_aligns_a_shifted_force_clock(tmp_path: Path) -> None:
    from rheosim.commands.common import load_experiment
    from rheosim.io.config import load_config

    _write(tmp_path / "plate.csv", ["time_s,distance_mm", *(f"{0.1 * k:.2f},{0.01 * k:.3f}"
                                                            for k in range(60))])
    _write(tmp_path / "force.csv", ["time_s,force_N", *(f"{10 + 0.1 * k:.2f},{0.2 * k:.3f}"
                                                        for k in range(60))])
    cfg = tmp_path / "p.yaml"
    cfg.write_text(PATH_CONFIG.format(file="plate.csv", experiment="experiment:\n"
                                      "  force: force.csv\n  time_offset: -10.0\n"))
    force, _ = load_experiment(load_config(cfg), None, need_force=True)
    assert force.time[0] == pytest.approx(0.0, abs=1e-9)


# ---- layouts of real exports (each reproduced from a public file's layout; the files' own
# rows are not copied: tbgitoo/textureAnalyzerGels, cduartec/biomech_IFEA_lecture,
# StephenQiu628/Cyclic-compression-quick-data, ekiyotake/Compressive-Moduli-App)

def _relaxation(n: int = 1500, dt: float = 1.0):
    """(time s, load N, extension mm) of a slow stress relaxation reaching 1499 s."""
    t = np.arange(n) * dt
    ext = np.minimum(t, 15.0) * 0.033
    load = 0.06 * np.minimum(t, 15.0) / 15.0 * np.exp(-np.maximum(t - 15.0, 0.0) / 400.0)
    return t, load, ext


def _grouped(v: float, decimals: int) -> str:
    return f"{v:,.{decimals}f}"


def test_bluehill_quoted_thousands_separators(tmp_path: Path) -> None:
    """Bluehill quotes every value and writes times from 1000 s on as "1,000.06200": the comma
    inside the quotes was a delimiter, and a relaxation test past 1000 s was refused as 'no
    header line over rows of numbers' (no option could read it)."""
    t, load, ext = _relaxation()
    rows = [f'"{_grouped(ti, 5)}","{-ei:.5f}","{-fi:.5f}"' for ti, fi, ei in
            zip(t, load, ext, strict=True)]
    p = _write(tmp_path / "relax.csv", ['Strain : Tensile strain (Extension) gauge length,'
                                        '"100.00000",mm', "", "Time,Extension,Load",
                                        "(s),(mm),(N)", *rows])
    data = read_force(p, options=ReadOptions(contact="at-start"))
    assert data.source["instrument"] == "Instron Bluehill"
    np.testing.assert_allclose(data.time, t)
    np.testing.assert_allclose(data.force, load, atol=1e-5)
    assert data.time[-1] == pytest.approx(1499.0)


def test_decimal_comma_with_three_decimals_is_no_thousands_separator(tmp_path: Path) -> None:
    """testXpert with decimal commas: 0,100 is 0.1 (a grouped 100 needs a decimal mark too)."""
    rows = [f"{0.1 * k:.3f};{0.25 * k:.3f}".replace(".", ",") for k in range(40)]
    data = read_force(_write(tmp_path / "z.txt", ["Prüfzeit [s];Standardkraft [N]", *rows],
                             "latin-1"), options=ReadOptions(contact="at-start"))
    assert data.source["decimal"] == "comma"
    np.testing.assert_allclose(data.force, 0.25 * np.arange(40), atol=1e-12)


def test_a_header_wider_than_its_filled_columns(tmp_path: Path) -> None:
    """An export writing 16 header names and 8 values + 8 empty cells per row was refused as
    'no header line'; it is read, and a channel prefix (S:, Ch:) is no part of the name: two
    load channels are then named in one line."""
    t, f, d = _record()
    names = ["Time (sec)", "S:Load (lbs)", "S:Position (in)", "Cycles ()",
             "Time_P&V ()", "S:Load_P&V ()", "S:Position_P&V ()", "Cycles_P&V ()"]
    rows = [f"{ti:.3f},{fi / 4.4482216152605:.6f},{di / 25.4:.6f},0,,,," for ti, fi, di in
            zip(t, f, d, strict=True)]
    data = read_force(_write(tmp_path / "lbs.csv", [",".join(names), *rows]))
    assert data.source["units"]["force"] == "lbs"
    assert data.force[-1] == pytest.approx(2.0, abs=0.02)
    two = [",".join(names[:3] + ["Ch:Load (lbs)"]), *[r.replace(",0,", ",0.1,", 1) for r in rows]]
    with pytest.raises(DataError, match="two candidate force columns, 'S:Load"):
        read_force(_write(tmp_path / "two.csv", two))


def test_stacked_tests_in_one_file_are_refused(tmp_path: Path) -> None:
    """Two Exponent exports joined in one file: the first 300 rows were taken for a preamble and
    only the second test was read, silently."""
    t, f, d = _record()
    rows = [f"{fi / GF:.3f}\t{di:.4f}\t{ti:.3f}" for ti, fi, di in zip(t, f, d, strict=True)]
    block = ["Gel 1", "Force\tDistance\tTime", "g\tmm\tsec", *rows]
    p = _write(tmp_path / "two.tab", [*block, "", *block])
    with pytest.raises(DataError, match=r"two\.tab:4-303: 300 rows of numbers above the table"):
        read_force(p)


def test_one_count_of_a_coarse_load_channel_is_no_spike(tmp_path: Path) -> None:
    """A Mecmesin peel test: load in 2 gf steps, decimal comma, tabs, zeros with a lone count of
    2 gf — refused as a '1,667 noise SDs' spike. A lone count is the channel's resolution; a
    real glitch (50 counts) is still refused. Its Displacement column is the distance."""
    t = np.arange(600) * 0.015
    counts = np.where(t > 5.0, np.round(6 * (t - 5.0)), 0.0)
    counts[200] = 1.0                                              # a lone count, t = 3 s
    rows = [f"{ti:.3f}\t{2 * c:g}\t{0.1 * ti:.3f}".replace(".", ",") for ti, c in
            zip(t, counts, strict=True)]
    head = "Time (s)\tLoad (gf)\tDisplacement (mm)"
    data = read_force(_write(tmp_path / "peel.txt", [head, *rows], newline="\r\n"),
                      options=ReadOptions(contact="at-start"))
    assert data.source["columns"]["distance"] == "Displacement (mm)"
    assert data.force[200] == pytest.approx(2 * GF)
    counts[200] = 50.0
    rows[200] = f"{t[200]:.3f}\t100\t{0.1 * t[200]:.3f}".replace(".", ",")
    with pytest.raises(DataError, match="peel2.txt:202: column Load .* single-sample spike"):
        read_force(_write(tmp_path / "peel2.txt", [head, *rows], newline="\r\n"),
                   options=ReadOptions(contact="at-start"))


def test_gbk_export_detected_and_encodings_named(tmp_path: Path) -> None:
    """A Bluehill export from a Chinese Windows (GBK: 时间, 位移, 载荷) was decoded as
    Windows-1252 ('Ê±¼ä') without a word, its columns then found only by the garbled names; a
    Shimadzu export in Shift-JIS is read with experiment.encoding, and an encoding that does
    not fit the bytes is named with its line."""
    t, f, d = _record()
    rows = [f"{ti:.3f},{di:.4f},{fi:.5f},{100 * di / 10:.3f}" for ti, fi, di in
            zip(t, f, d, strict=True)]
    p = _write(tmp_path / "cn.csv", ["时间,位移,载荷,压缩应变 (位移)", "(s),(mm),(N),(%)",
                                     *rows], "gbk", "\r\n")
    data = read_force(p)
    assert data.source["encoding"] == "GBK" and data.source["instrument"] == "Instron Bluehill"
    assert data.source["columns"] == {"time": "时间", "force": "载荷", "distance": "位移"}
    _check_started(data)
    rows = [f"{ti:.3f}\t{fi:.5f}\t{di:.4f}" for ti, fi, di in zip(t, f, d, strict=True)]
    jp = _write(tmp_path / "jp.txt", ["時間\t試験力\tストローク", "sec\tN\tmm", *rows], "cp932")
    data = read_force(jp, options=ReadOptions(encoding="shift-jis"))
    assert data.source["instrument"] == "Shimadzu Trapezium"
    assert data.source["encoding"] == "Shift-JIS"
    _check_started(data)
    with pytest.raises(DataError, match=r"cn\.csv:1: byte 0x[0-9a-f]{2} is not shift-jis text"):
        read_force(p, options=ReadOptions(encoding="shift-jis"))
    with pytest.raises(DataError, match="read as latin-1: if its names look garbled, set "
                                        "experiment.encoding"):
        read_force(jp)  # Shift-JIS without experiment.encoding: names garbled
    latin = _write(tmp_path / "de.txt", ["Prüfzeit [s];Standardkraft [N];Standardweg [mm]",
                                         *[r.replace("\t", ";") for r in rows]], "latin-1")
    assert read_force(latin).source["encoding"] == "Windows-1252"
