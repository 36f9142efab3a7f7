"""Records that start with the probe above the sample: the contact instant between samples
(rheosim.io.contact.contact_instant) and its uncertainty in the fitted constants
(rheosim.commands.contact_dating).

The records are made by an independent reduced model (below: numpy/scipy only) of the
homogeneous plane-strain block of the configs: slip plate over the whole top, floor on
rollers, so the FE field is uniform. Each Maxwell branch obeys dσ_i/dt = E_i C1:ε̇ − σ_i/τ_i with
the free sides' Σσ_xx,i = 0. The plate path is prescribed (a ramp, then a hold), or the plate
force is (creep: Σσ_yy,i = −F/A after an elastic jump). Before contact the probe approaches at
1 mm/s over a tared load cell with noise.

Measured before the fix, on such records (an independent check's, 50 Hz): contact was taken
1-2 samples early. The distance was zeroed on one noisy sample. A creep's E1 came out 629 SEs
off and a TPA's E2 34 % off, both with status ok.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.io.contact import find_start

runner = CliRunner()
W, H, THICK = 0.04, 0.02, 0.03  # m
DT = 0.02  # s, 50 Hz
SPEED = 1e-3  # m/s, approach and strokes


def _c1(gamma: float) -> np.ndarray:
    lam = gamma / ((1 + gamma) * (1 - 2 * gamma))
    mu = 1 / (2 * (1 + gamma))
    return np.array([[lam + 2 * mu, lam], [lam, lam + 2 * mu]])


def _block(E, c, gamma, times, mode: str, value: float, t_ramp: float = 0.0):
    """(force N, plate position m) of the homogeneous block at ``times`` (s from contact):
    mode "ramp" (the plate down at SPEED for t_ramp, then held) or "creep" (force ``value``)."""
    E, tau = np.asarray(E, float), np.asarray(c, float) / np.asarray(E, float)
    n, C, Es = E.size, _c1(gamma), float(np.sum(E))

    def split(y):
        return y[:n], y[n:2 * n], y[2 * n:]

    def ramp(t, y):
        sxx, syy, _ = split(y)
        deyy = -SPEED / H if t < t_ramp else 0.0
        dexx = (np.sum(sxx / tau) / Es - C[0, 1] * deyy) / C[0, 0]
        return np.concatenate([E * (C[0, 0] * dexx + C[0, 1] * deyy) - sxx / tau,
                               E * (C[1, 0] * dexx + C[1, 1] * deyy) - syy / tau, [dexx, deyy]])

    def held_force(t, y):  # Σσ_xx = 0 and Σσ_yy constant
        sxx, syy, _ = split(y)
        de = np.linalg.solve(C, np.array([np.sum(sxx / tau), np.sum(syy / tau)]) / Es)
        return np.concatenate([E * (C[0] @ de) - sxx / tau, E * (C[1] @ de) - syy / tau, de])

    y0 = np.zeros(2 * n + 2)
    if mode == "creep":  # the elastic jump to Σσ_yy = −F/A
        de = np.linalg.solve(C, np.array([0.0, -value / (W * THICK)]) / Es)
        y0 = np.concatenate([E * (C[0] @ de), E * (C[1] @ de), de])
    rhs = ramp if mode == "ramp" else held_force
    # the ramp's end is a kink: integrate the two pieces apart
    spans = [(0.0, t_ramp), (t_ramp, times[-1])] if mode == "ramp" else [(0.0, times[-1])]
    force, depth = np.empty(times.size), np.empty(times.size)
    y = y0
    for a, b in spans:
        sel = (times >= a) & (times <= b)
        sol = solve_ivp(rhs, (a, b), y, method="Radau", rtol=1e-10, atol=1e-14,
                        t_eval=times[sel], max_step=0.05)
        force[sel] = -W * THICK * np.sum(sol.y[n:2 * n], axis=0)
        depth[sel] = -H * sol.y[-1]
        y = solve_ivp(rhs, (a, b), y, method="Radau", rtol=1e-10, atol=1e-14).y[:, -1]
    return force, depth


def _record(path: Path, t_contact: float, after, force_sd: float, dist_sd: float, seed: int,
            duration: float) -> Path:
    """A texture-analyser record: the approach from t = 0 (travel 0) at SPEED, contact at
    ``t_contact`` (between samples), then ``after(τ)`` = (force, depth) for τ = t − t_contact;
    the load cell reads a 0.05 N tare."""
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(0.0, t_contact + duration, DT), 9)
    tau = t - t_contact
    force, depth = np.zeros(t.size), np.zeros(t.size)
    on = tau > 0
    force[on], depth[on] = after(tau[on])
    travel = np.where(on, SPEED * t_contact + depth, SPEED * t)
    f = 0.05 + force + rng.normal(0.0, force_sd, t.size)
    d = travel + rng.normal(0.0, dist_sd, t.size)
    rows = [f"{a:.3f},{b * 1e3:.5f},{c:.5f}" for a, b, c in zip(t, d, f, strict=True)]
    path.write_text("time_s,distance_mm,force_N\n" + "\n".join(rows) + "\n")
    return path


CONFIG = """
geometry: {{width: {W}, height: {H}, thickness: {T}, mesh: {{nx: 8, ny: 4, pattern: crossed}}}}
material:
  density: 1100.0
  poisson: {gamma}
  branches:
    - {{type: maxwell, E: 1.0e5, c: 1.0e6}}
    - {{type: maxwell, E: 1.0e3, c: 1.0e3}}
protocol:
  plate: {{width: {W}, center: {half}, contact: slip}}
  floor: rollers
{protocol}
solver: {{rtol: 1.0e-5, output_interval: 0.5}}
experiment: {{force: {csv}}}
fit: {{layers: 2, mode: free}}
"""


def _fit(tmp_path: Path, csv: Path, gamma: float, steps: str | None = None) -> dict:
    """fit-force on the block with a schedule of ``steps`` (YAML list items), or the paper's
    push-hold (5 mm at 1 mm/s, a 60 s hold) without."""
    protocol = (f"  steps:\n{steps}" if steps is not None else
                "  speed: 1.0e-3\n  push_time: 5.0\n  hold_time: 60.0\n  recovery_time: 1.0")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(CONFIG.format(W=W, H=H, T=THICK, half=W / 2, gamma=gamma,
                                 protocol=protocol, csv=csv.name))
    out = tmp_path / "fit.yaml"
    res = runner.invoke(app, ["fit-force", str(cfg), "-o", str(out), "-q", "--no-check"])
    assert res.exit_code == 0, res.output
    return yaml.safe_load(out.read_text())["fit"]


def _within(fit: dict, E, c, k: float = 3.0) -> None:
    params = fit["force"]["parameters"]
    for i, (e, cc) in enumerate(zip(E, c, strict=True), start=1):
        for name, truth in ((f"E{i}", e), (f"c{i}", cc)):
            p = params[name]
            assert abs(p["value"] - truth) <= k * p["standard_error"], (name, p, truth)


@pytest.mark.parametrize("shape", ["rise", "step"])
def test_contact_instant_is_unbiased_and_its_uncertainty_honest(shape: str) -> None:
    """200 records, the contact at a random instant within a sample: a linear rise of 2 N/s
    under 2 mN of noise (its line dates contact to a few ms), or a creep's abrupt step
    (uniform within the sample it falls in: SE Δt/√12). The mean error is below a tenth of its
    SE over √200, and the errors' RMS in SEs is 1 within sampling (0.7-1.3)."""
    rng = np.random.default_rng(7)
    errors, z = [], []
    for _ in range(200):
        tc = 1.0 + rng.uniform(0.0, DT)
        t = np.arange(0.0, 3.0, DT)
        rise = 2.0 * np.clip(t - tc, 0, None) if shape == "rise" else np.where(t > tc, 2.0, 0.0)
        force = 0.3 + rise + rng.normal(0.0, 0.002, t.size)
        start = find_start(t, force, SPEED * t)[0]
        assert start.cut and start.dating == ("rise line" if shape == "rise" else "abrupt rise")
        errors.append(start.time - tc)
        z.append((start.time - tc) / start.time_se)
    errors, z = np.array(errors), np.array(z)
    assert abs(errors.mean()) < 3 * errors.std() / np.sqrt(errors.size)
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.3


def test_creep_record_with_an_approach(tmp_path: Path) -> None:
    """A creep (2 N for 120 s, then the plate taken away) whose force step falls 7 ms after the
    last approach sample. The step dates contact only to ±5.8 ms (Δt/√12), i.e. the distance
    zero to ±5.8 µm, which the creep's instantaneous compliance cannot tell from its own
    depth. Fitted at the cut instant alone, E1 was 171 SEs off (8,025 ± 0.14 Pa against
    8,000). Now every constant is within 3 SE, and the profile's shift and uncertainty are
    recorded."""
    E, c, gamma = (8e3, 2e4), (1.44e7, 2e4), 0.4
    t_contact = 1.0 + 0.35 * DT

    def after(tau):
        f, d = _block(E, c, gamma, tau, "creep", 2.0)
        return np.where(tau <= 120.0, 2.0, 0.0), np.where(tau <= 120.0, d, np.nan)

    duration = 120.0
    csv = _record(tmp_path / "creep.csv", t_contact, after, 0.01, 2e-6, 3, duration)
    fit = _fit(tmp_path, csv, gamma, "    - {force: 2.0, time: 120.0}")
    dating = fit["force"]["contact_dating"]
    assert dating["prior_se_s"] == pytest.approx(DT / np.sqrt(12.0))
    start = fit["provenance"]["data_import"]["experiment.force"]["start"]
    assert start["contact_dating"] == "abrupt rise"
    assert abs(start["contact_time_s"] + dating["shift_s"] - t_contact) <= DT
    _within(fit, E, c)
    # the instantaneous compliance carries the zero's uncertainty: ΣE's SE is at least the
    # 5.8 µm zero over the instantaneous depth (a few hundred ppm here), not the 20 ppm of the
    # record's noise alone
    params = fit["force"]["parameters"]
    assert params["E1"]["standard_error"] / params["E1"]["value"] > 5e-4


@pytest.mark.parametrize("path", ["steps", "file"])
def test_ramp_hold_record_with_an_approach(tmp_path: Path, path: str) -> None:
    """A 5 mm stroke at 1 mm/s then a 20 s hold (the plate never lifts off: the analytic route)
    under 2 % force noise, contact 13 ms into a sample: the hinge dates it, the profile
    refines it against the whole record, and the constants are within 3 SE. With the record's
    own travel as the plate path (``{file: ...}``, cut at the same instant) the path is
    re-zeroed with the force at every shift."""
    E, c, gamma = (2e4, 5e4), (5e6, 2.5e4), 0.35
    t_contact = 1.0 + 0.65 * DT

    def after(tau):
        return _block(E, c, gamma, tau, "ramp", 0.0, t_ramp=5.0)

    peak = float(np.max(_block(E, c, gamma, np.linspace(0.01, 25.0, 200), "ramp", 0.0,
                               t_ramp=5.0)[0]))
    csv = _record(tmp_path / "ramp.csv", t_contact, after, 0.02 * peak, 2e-6, 5, 25.0)
    steps = ("    - {move: 0.005, speed: 1.0e-3}\n    - {hold: 20.0}" if path == "steps"
             else f"    - {{file: {csv.name}}}")
    fit = _fit(tmp_path, csv, gamma, steps)
    assert fit["route"] == "analytic"
    dating = fit["force"]["contact_dating"]
    start = fit["provenance"]["data_import"]["experiment.force"]["start"]
    assert start["contact_dating"] == "rise line"
    assert abs(start["contact_time_s"] + dating["shift_s"] - t_contact) <= 3 * dating["shift_se_s"]
    _within(fit, E, c)


def test_push_hold_record_with_an_approach(tmp_path: Path) -> None:
    """The paper's push-hold (5 mm at 1 mm/s, 60 s hold) recorded with an approach, 2 %
    force noise, contact 13 ms into a sample. Cut at the profiled instant alone, E1 (τ = 250 s,
    a slow layer the hold reads nearly as a spring) was 6 SEs off: the tare (the approach's
    median, ±0.35 % of the peak here) is a force offset the slow layer takes for modulus.
    With the tare's dθ/db·σ_b in the SEs every constant is within 3 SE."""
    E, c, gamma = (2e4, 5e4), (5e6, 2.5e4), 0.35
    t_contact = 1.0 + 0.65 * DT

    def after(tau):
        f, d = _block(E, c, gamma, tau, "ramp", 0.0, t_ramp=5.0)
        return np.where(tau <= 65.0, f, 0.0), d

    peak = float(np.max(_block(E, c, gamma, np.linspace(0.01, 65.0, 400), "ramp", 0.0,
                               t_ramp=5.0)[0]))
    csv = _record(tmp_path / "ph.csv", t_contact, after, 0.02 * peak, 2e-6, 2, 66.0)
    fit = _fit(tmp_path, csv, gamma)
    dating = fit["force"]["contact_dating"]
    assert dating["tare_se_N"] > 0 and dating["tare_relative_systematic"]["E1"] > 0
    _within(fit, E, c)
