"""Plate schedules (``protocol.steps``) through the command line: one-line errors for bad steps,
and the homogeneous test (full-width slip plate, roller floor) against an independent 1D
model with unilateral contact.

The 1D reference is written here from the constitutive law alone (not from rheosim.physics):
a parallel model (spring E_s, Maxwell layers E_i, c_i) in uniform uniaxial plane-strain
compression, strain e = (compression)/H. In contact e = d(t)/H and σ_i' = E_i ė − σ_i/τ_i; the
body leaves the plate when σ = E_s e + Σσ_i turns tensile, and then recovers stress-free:
(E_s + ΣE_i) ė = Σσ_i/τ_i; it meets the plate again when d(t)/H reaches e. The plate force is
F = W·h/(1−γ²)·σ (closed form of g for this setting, tests/fe/test_quasistatic.py). SciPy's
solve_ivp (Radau, rtol 1e-10) with events locates lift-off and re-contact.

Tolerance: 1e-3 of the peak force (the issue's); what separates the FE from the 1D model is
the BDF2 error at rtol 1e-6 and inertia (elastic waves excited at the velocity jumps and at
lift-off, ~1e-4 of the peak, damped by the L-stable steps).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from rheosim.cli import app

runner = CliRunner()
W, H, THICK, RHO, GAMMA = 0.06, 0.02, 0.03, 1200.0, 0.3
E, C = np.array([2.0e4, 6.0e4]), np.array([4.0e5, 3.0e4])  # τ = 20 s, 0.5 s
E_S = 5.0e3
V = 1.0e-3
#: s: a force step makes the (dynamic, Eq. 29) body ring; the L-stable steps damp it within
#: ~0.2 s here (measured: 16 % of the creep depth at the first sample, < 1e-3 after 0.15 s)
SETTLE = 1.0

CONFIG = """
geometry: {{width: {W}, height: {H}, thickness: {T}, mesh: {{nx: {nx}, ny: {ny}}}}}
material:
  density: {rho}
  poisson: {gamma}
  branches:
    - {{type: spring, E: {Es}}}
    - {{type: maxwell, E: {E1}, c: {c1}}}
    - {{type: maxwell, E: {E2}, c: {c2}}}
protocol:
  plate: {{width: {W}, contact: {contact}}}
  floor: {floor}
  steps:
{steps}
solver: {{rtol: {rtol}, output_interval: 1.0}}
"""


def _config(tmp_path: Path, steps: str, name: str = "s.yaml") -> Path:
    """The homogeneous setting (full-width slip plate, roller floor) on a 6 × 3 mesh."""
    text = CONFIG.format(W=W, H=H, T=THICK, nx=6, ny=3, rho=RHO, gamma=GAMMA, Es=E_S,
                         E1=E[0], c1=C[0], E2=E[1], c2=C[1], contact="slip", floor="rollers",
                         steps=steps, rtol=1e-6)
    path = tmp_path / name
    path.write_text(text)
    return path


def _simulate(cfg: Path, out: Path) -> dict:
    r = runner.invoke(app, ["simulate", str(cfg), "-o", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    with h5py.File(out, "r") as f:
        return {k: np.asarray(f[k]) for k in ("time", "plate_force", "plate_position",
                                                "contact_width")}


def _error(cfg: Path, tmp_path: Path) -> str:
    r = runner.invoke(app, ["simulate", str(cfg), "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert err.count("\n") == 0 and "Traceback" not in r.output, err
    assert not (tmp_path / "x.h5").exists()
    return err


# ------------------------------------------------------------------------- 1D reference
def _reference(moves: list[tuple[float, float]], t_eval: np.ndarray) -> np.ndarray:
    """Plate force (N) of the 1D unilateral model for plate moves [(duration s, velocity m/s)]
    starting at d = 0 in contact, at the times t_eval."""
    a_eff = W * THICK / (1 - GAMMA**2)
    tau = C / E

    def stress(y):
        return E_S * y[0] + y[1:].sum()

    t0, d0, y, contact = 0.0, 0.0, np.zeros(1 + E.size), True
    ts, fs = [0.0], [0.0]
    for duration, vel in moves:
        t_end = t0 + duration
        while t0 < t_end - 1e-12:
            def plate(t, t0=t0, d0=d0, vel=vel):
                return d0 + vel * (t - t0)

            if contact:
                def rhs(t, y, vel=vel):
                    edot = vel / H
                    return np.concatenate([[edot], E * edot - y[1:] / tau])

                def event(t, y):
                    return stress(y)
            else:
                def rhs(t, y):
                    edot = (y[1:] / tau).sum() / (E_S + E.sum())
                    return np.concatenate([[edot], E * edot - y[1:] / tau])

                def event(t, y, plate=plate):
                    return plate(t) / H - y[0]
            event.terminal, event.direction = True, -1 if contact else 1
            sol = solve_ivp(rhs, (t0, t_end), y, method="Radau", rtol=1e-10, atol=1e-14,
                            events=event, dense_output=True)
            stop = sol.t_events[0][0] if sol.t_events[0].size and \
                sol.t_events[0][0] > t0 + 1e-9 else t_end
            inside = t_eval[(t_eval > t0) & (t_eval <= stop)]
            yy = sol.sol(inside)
            f = a_eff * (E_S * yy[0] + yy[1:].sum(axis=0)) if contact else 0 * inside
            ts += list(inside)
            fs += list(f)
            y = sol.sol(stop)
            d0 = plate(stop)
            t0 = stop
            if stop < t_end:
                contact = not contact
    return np.interp(t_eval, ts, fs)


def test_lift_off_recovery_and_re_contact_match_the_1d_model(tmp_path: Path) -> None:
    """down 4 mm, up 5 mm (lift-off as the 1D stress turns tensile), wait, down again (meets
    the partly recovered surface), up: force to 1e-3 of the peak throughout."""
    steps = ("    - {move: 0.004, speed: 1.0e-3}\n    - {move: -0.005, speed: 1.0e-3}\n"
             "    - {hold: 4.0}\n    - {move: 0.005, speed: 1.0e-3}\n"
             "    - {move: -0.005, speed: 1.0e-3}\n")
    res = _simulate(_config(tmp_path, steps), tmp_path / "r.h5")
    moves = [(4.0, V), (5.0, -V), (4.0, 0.0), (5.0, V), (5.0, -V)]
    ref = _reference(moves, res["time"])
    peak = ref.max()
    err = np.abs(res["plate_force"] - ref)
    assert err.max() < 1e-3 * peak, (err.max() / peak, res["time"][np.argmax(err)])
    # lift-off: the force is 0 (no tension) and the contact width 0 where the 1D body is free
    free = (ref == 0.0) & (res["time"] > 0.0)  # at t = 0 the plate touches, with no force
    assert free.sum() > 20
    assert np.all(res["plate_force"] >= -1e-3 * peak)
    assert np.all(res["contact_width"][free & (np.abs(res["plate_force"]) < 1e-9)] == 0.0)
    # a shape at the end of every step, named by step, in step order
    with h5py.File(tmp_path / "r.h5") as f:
        names = list(f["shapes/steps"])
        ends = sorted(float(f[f"shapes/steps/{n}"].attrs["end_time"]) for n in names)
        assert f["plate_position"].shape == f["plate_force"].shape == f["contact_width"].shape
    assert sorted(names) == ["step1_move", "step2_move", "step3_hold", "step4_move",
                             "step5_move"]
    np.testing.assert_allclose(ends, np.cumsum([4, 5, 4, 5, 5]))
    # the plate position is the prescribed schedule
    d = np.interp(res["time"], np.cumsum([0, 4, 5, 4, 5, 5]), [0, 4e-3, -1e-3, -1e-3, 4e-3,
                                                                 -1e-3])
    np.testing.assert_allclose(res["plate_position"], d, atol=1e-12)


def test_file_step_equals_the_same_schedule_written_as_steps(tmp_path: Path) -> None:
    steps = ("    - {move: 0.004, speed: 1.0e-3}\n    - {hold: 3.0}\n"
             "    - {move: -0.006, speed: 2.0e-3}\n")
    a = _simulate(_config(tmp_path, steps, name="a.yaml"), tmp_path / "a.h5")
    t = np.array([0.0, 4.0, 7.0, 10.0])
    d_mm = np.array([0.0, 4.0, 4.0, -2.0])
    (tmp_path / "plate.csv").write_text(
        "time_ms,distance_mm,force_N\n" + "".join(f"{1e3 * ti:.1f},{di},0\n"
                                                 for ti, di in zip(t, d_mm, strict=True)))
    b = _simulate(_config(tmp_path, "    - {file: plate.csv}\n", name="b.yaml"),
                  tmp_path / "b.h5")
    peak = a["plate_force"].max()
    grid = np.linspace(0.0, 10.0, 401)
    fa = np.interp(grid, a["time"], a["plate_force"])
    fb = np.interp(grid, b["time"], b["plate_force"])
    assert np.abs(fa - fb).max() < 1e-3 * peak


def test_creep_step_moves_the_plate_under_a_constant_force(tmp_path: Path) -> None:
    """Push 2 mm (7.7 N), then hold 2 N: the plate springs back elastically, recovers a little
    more as the fast layer relaxes, then creeps down (the 1D creep strain under constant
    stress, from the push's internal state), force constant; to 1e-3 of the depth once the
    ringing of the force step has died out."""
    steps = "    - {move: 0.002, speed: 1.0e-3}\n    - {force: 2.0, time: 30.0}\n"
    res = _simulate(_config(tmp_path, steps), tmp_path / "c.h5")
    creep = res["time"] > 2.0 + 1e-9
    np.testing.assert_allclose(res["plate_force"][creep], 2.0, rtol=1e-6)
    d = res["plate_position"][creep]
    # 1D: with σ prescribed constant, (E_s + ΣE_i) ė = Σσ_i/τ_i, from the push's state
    a_eff = W * THICK / (1 - GAMMA**2)
    tau = C / E
    sigma_target = 2.0 / a_eff
    t_push = 2.0
    e_push = V * t_push / H
    s_i = E * V / H * tau * (1 - np.exp(-t_push / tau))  # Maxwell stresses after the ramp
    sigma_push = E_S * e_push + s_i.sum()
    # instantaneous step of the stress to the target: taken elastically by all springs
    de = (sigma_target - sigma_push) / (E_S + E.sum())
    y0 = np.concatenate([[e_push + de], s_i + E * de])

    def rhs(t, y):
        edot = (y[1:] / tau).sum() / (E_S + E.sum())
        return np.concatenate([[edot], E * edot - y[1:] / tau])

    tt = res["time"][creep]
    sol = solve_ivp(rhs, (t_push, tt[-1]), y0, method="Radau", rtol=1e-10, atol=1e-14,
                    t_eval=tt)
    d_ref = sol.y[0] * H
    late = tt > t_push + SETTLE
    assert np.abs(d - d_ref)[late].max() < 1e-3 * d_ref.max()
    assert d[-1] > d[late].min() + 0.25 * (d_ref[-1] - d_ref[late].min())  # it does creep


@pytest.mark.parametrize(("steps", "expect"), [
    ("    - {move: 0.002, hold: 5.0, speed: 1.0e-3}\n", "expected exactly one of move"),
    ("    - {move: 0.002}\n", "needs `speed`"),
    ("    - {hold: 5.0, speed: 1.0e-3}\n", "takes no `speed`"),
    ("    - {force: 2.0}\n", "needs `time`"),
    ("    - {move: 0.0, speed: 1.0e-3}\n", "non-zero displacement"),
    ("    - {release: 5.0}\n    - {move: 0.002, speed: 1.0e-3}\n", "only release"),
    ("    - {file: none.csv}\n", "not found"),
])
def test_bad_steps_are_one_line_errors_naming_the_step(tmp_path: Path, steps: str,
                                                       expect: str) -> None:
    err = _error(_config(tmp_path, steps), tmp_path)
    assert expect in err and "s.yaml" in err, err
    assert "protocol.steps" in err, err


def test_a_retract_beyond_the_body_height_is_an_instruments_return_not_a_unit_slip(
        tmp_path: Path) -> None:
    """A texture analyser returns its probe well above the sample (a return distance of 20 mm
    over a 10 mm sample): a move up longer than the body is simulated — the plate leaves the
    body and the force falls to 0 —, while a move down longer than the body (or up by more than
    1 m) is the mm-for-m slip refused above."""
    cfg = _config(tmp_path, f"    - {{move: {0.1 * H}, speed: 1.0e-3}}\n"
                            f"    - {{move: {-3 * H}, speed: 1.0e-3}}\n")
    r = _simulate(cfg, tmp_path / "r.h5")
    assert r["plate_position"].min() == pytest.approx(-2.9 * H, rel=1e-9)
    assert abs(r["plate_force"][-1]) <= 1e-9 * np.abs(r["plate_force"]).max()


def test_a_protocol_that_never_presses_the_body_is_refused(tmp_path: Path) -> None:
    """A first move up (a sign slip: moves are positive down) left the plate above the body
    for the whole run: 'peak plate force 0 N', exit 0."""
    err = _error(_config(tmp_path, "    - {move: -0.002, speed: 1.0e-3}\n"
                                   "    - {hold: 2.0}\n"), tmp_path)
    assert "never presses the body" in err and "positive down" in err and "s.yaml" in err


def test_bad_plate_files_and_schedules(tmp_path: Path) -> None:
    (tmp_path / "back.csv").write_text("time_s,displacement_mm\n0,0\n1,1\n0.5,2\n")
    err = _error(_config(tmp_path, "    - {file: back.csv}\n"), tmp_path)
    assert "back.csv:4" in err and "strictly increasing" in err
    (tmp_path / "jump.csv").write_text("time_s,displacement_mm\n0,1\n1,2\n")
    err = _error(_config(tmp_path, "    - {file: jump.csv}\n"), tmp_path)
    assert "starts at 0.001 m" in err and "protocol.steps[0]" in err
    err = _error(_config(tmp_path, "    - {move: 0.03, speed: 1.0e-3}\n"), tmp_path)
    assert "protocol.steps[0].move" in err and "deeper" in err and "did you mean mm" in err
    err = _error(_config(tmp_path, "    - {move: 0.002, speed: 1.0e-3}\n"
                                   "    - {move: -2.0, speed: 1.0e-3}\n"), tmp_path)
    assert "protocol.steps[1].move" in err and "retract" in err and "did you mean mm" in err
    text = _config(tmp_path, "    - {hold: 1.0}\n").read_text()
    (tmp_path / "both.yaml").write_text(text.replace("  steps:", "  speed: 1.0e-3\n  steps:"))
    err = _error(tmp_path / "both.yaml", tmp_path)
    assert "either steps or" in err
    err = _error(_config(tmp_path, "    - {move: -0.002, speed: 1.0e-3}\n"
                                   "    - {force: 1.0, time: 5.0}\n"), tmp_path)
    assert "step2_force" in err and "contact" in err


def test_sine_step_steady_amplitude_and_phase_follow_the_complex_modulus(tmp_path: Path) -> None:
    """Preload 2 mm, hold, then 10 cycles of 0.2 mm at 0.5 Hz: over the last 4 cycles the force
    is a slow drift (the preload's relaxation, a quadratic in t here) plus
    a_eff·|E*(ω)|·(A/H)·sin(ωτ + φ), E*(ω) = E_s + Σ E_i iωτ_i/(1 + iωτ_i), φ = arg E*.
    Tolerances: amplitude 1e-3 relative, phase 1e-3 rad (the BDF2 error at rtol 1e-6; the
    quadratic drift model's own error is below 1e-4 over 8 s against τ_1 = 20 s)."""
    amp, freq, cycles = 2.0e-4, 0.5, 10
    steps = ("    - {move: 0.002, speed: 1.0e-3}\n    - {hold: 10.0}\n"
             f"    - {{sine: {{amplitude: {amp}, frequency: {freq}, cycles: {cycles}}}}}\n")
    res = _simulate(_config(tmp_path, steps), tmp_path / "sine.h5")
    t0 = 12.0
    omega = 2 * np.pi * freq
    window = res["time"] >= t0 + (cycles - 4) / freq
    tt, ff = res["time"][window], res["plate_force"][window]
    tau_ = tt - t0
    basis = np.column_stack([np.ones_like(tt), tau_, tau_**2, np.sin(omega * tau_),
                             np.cos(omega * tau_)])
    coef = np.linalg.lstsq(basis, ff, rcond=None)[0]
    amplitude = np.hypot(coef[3], coef[4])
    phase = np.arctan2(coef[4], coef[3])
    tau = C / E
    e_star = E_S + np.sum(E * 1j * omega * tau / (1 + 1j * omega * tau))
    a_eff = W * THICK / (1 - GAMMA**2)
    assert amplitude == pytest.approx(a_eff * abs(e_star) * amp / H, rel=1e-3)
    assert phase == pytest.approx(np.angle(e_star), abs=1e-3)
    assert res["contact_width"][window].min() == pytest.approx(W)  # never lifts off


def test_tpa_report_on_the_sample_texture_analyser_file(tmp_path: Path) -> None:
    """configs/tpa.yaml (the sample's own constants) simulated on its 40 × 20 mesh, reported
    against sample_data/tpa/tpa.csv (continuum data, 2 µm and 0.5 % noise): the texture-profile
    table has the measured and the simulated figures side by side. The ratios agree to 3 %
    (mesh and noise); forces are higher by the mesh's excess stiffness, g_mesh/g − 1 ≈ 2.5 %,
    so hardness agrees to 4 %; the measured noise about zero after lift-off is no adhesion (0
    within noise). Labels and cells changed with the force-time definitions (issue 19)."""
    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "r.h5"
    r = runner.invoke(app, ["simulate", str(root / "configs" / "tpa.yaml"), "-o", str(out),
                            "-q"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["report", str(out), "-o", str(tmp_path / "rep"), "-q"])
    assert r.exit_code == 0, r.output
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Texture profile analysis" in md and "Bourne" in md
    rows = {line.split("|")[1].strip(): line.split("|")[3:5] for line in md.splitlines()
            if line.startswith("| ") and line.count("|") == 6}
    for name, tol in (("hardness", 0.04), ("cohesiveness", 0.03), ("resilience", 0.03),
                      ("springiness", 0.03), ("gumminess", 0.05)):
        measured, simulated = (float(v.split("±")[0]) for v in rows[name])
        assert simulated == pytest.approx(measured, rel=tol), name
        assert "±" in rows[name][0]  # the measured figure with its SE from the noise
    assert "(0 within noise)" in rows["adhesiveness"][0]
    assert "Definitions:" in md and "holds at the bottom included" in md


def test_simplified_path_keeps_the_strokes_and_drops_the_noise() -> None:
    """Ramer-Douglas-Peucker on a noisy three-stroke path (1501 samples): within the tolerance
    of every sample, with the stroke ends among a few knots (5 σ: noise makes next to none)."""
    from rheosim.commands.protocol import simplified_path

    t = np.linspace(0.0, 15.0, 1501)
    true = np.interp(t, [0.0, 5.0, 10.0, 15.0], [0.0, 5e-3, 0.0, 0.0])
    d = true + 2e-6 * np.random.default_rng(0).standard_normal(t.size)
    keep = simplified_path(t, d, 5 * 2e-6)
    assert np.abs(np.interp(t, t[keep], d[keep]) - d).max() <= 1e-5
    assert keep.size <= 12
    assert all(np.min(np.abs(t[keep] - k)) <= 0.05 for k in (0.0, 5.0, 10.0, 15.0))


def test_noisy_texture_analyser_file_step_equals_the_same_strokes(tmp_path: Path) -> None:
    """A texture analyser's export (50 Hz, 2 µm distance noise, its own force column) as a
    {file: ...} step: the plate force equals that of the same strokes written as move steps to
    1e-3 of the peak (the path's knots sit at the stroke ends, its noise smoothed away)."""
    steps = "    - {move: 0.004, speed: 1.0e-3}\n    - {move: -0.004, speed: 1.0e-3}\n"
    a = _simulate(_config(tmp_path, steps, name="a.yaml"), tmp_path / "a.h5")
    t = np.arange(0.0, 8.0 + 1e-9, 0.02)
    d = np.interp(t, [0.0, 4.0, 8.0], [0.0, 4e-3, 0.0])
    d = d + 2e-6 * np.random.default_rng(1).standard_normal(t.size)
    (tmp_path / "ta.csv").write_text("time_s,distance_mm,force_N\n" + "".join(
        f"{ti:.2f},{1e3 * di:.6f},0.0\n" for ti, di in zip(t, d, strict=True)))
    b = _simulate(_config(tmp_path, "    - {file: ta.csv}\n", name="b.yaml"), tmp_path / "b.h5")
    grid = np.linspace(0.0, 8.0, 801)
    fa = np.interp(grid, a["time"], a["plate_force"])
    fb = np.interp(grid, b["time"], b["plate_force"])
    assert np.abs(fa - fb).max() < 1e-3 * fa.max()
