"""A fit with fewer layers than the material has: the misfit is systematic, and the fit says so
and whether one more layer is the cause (a warning naming the layer count), while a fit of the
right count stays silent. Data: the exact ramp-hold closed form (Eqs. 20-21,
``physics.ramp_hold``), superposed for a two-step relaxation (linear viscoelasticity), times a
fixed g, 1 % force noise, not the FE engine. The layer count is the only thing wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.commands.fit_checks import (
    MAD_SCATTER,
    FitFacts,
    LayerCheck,
    misfit_warnings,
    systematic_misfit,
)
from rheosim.fit.stats import noise_level
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress

from .conftest import ROOT

G = 0.06  # m, the plate-force factor (any: it scales the moduli, not the misfit's shape)
#: three layers, τ = 50, 3 and 0.2 s: a 65 s push-hold sees all three
THREE = ParallelModel(E=(1.0e4, 3.0e4, 6.0e4), c=(1.0e4 * 50.0, 3.0e4 * 3.0, 6.0e4 * 0.2))


def _config(tmp_path: Path, t, f, layers: int, steps=None) -> Path:
    np.savetxt(tmp_path / "force.csv", np.column_stack([t, f]), delimiter=",",
               header="time_s,force_N", comments="", fmt="%.9e")
    cfg = yaml.safe_load((ROOT / "configs" / "clay.yaml").read_text())
    cfg["experiment"] = {"force": str(tmp_path / "force.csv")}
    cfg["fit"]["layers"] = layers
    if steps is not None:
        for key in ("speed", "push_time", "hold_time", "recovery_time"):
            cfg["protocol"].pop(key)
        cfg["protocol"]["steps"] = steps
    path = tmp_path / f"fit{layers}.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    return path


def _fit(path: Path, tmp_path: Path, code: int = 0) -> dict:
    out = tmp_path / (path.stem + ".out.yaml")
    r = CliRunner().invoke(app, ["fit-force", str(path), "-o", str(out), "--free",
                                 "--no-check"])
    assert r.exit_code == code, r.output
    return yaml.safe_load(out.read_text())["fit"]


def _too_few(fit: dict, n: int) -> None:
    """A fit of n layers that n + 1 explain decisively is poor, with the count to fit."""
    assert fit["status"] == "poor"
    assert any(f"{n} layers do not explain the data" in r and f"fit.layers: {n + 1}" in r
               for r in fit["status_reasons"]), fit["status_reasons"]


def _systematic(fit: dict) -> list[str]:
    return [w for w in fit["warnings"] if "the residuals are systematic" in w]


def _noisy(f: np.ndarray, seed: int) -> np.ndarray:
    return f + np.random.default_rng(seed).normal(0.0, 0.01 * f.max(), f.size)


def test_a_push_hold_fit_with_a_layer_too_few_says_so_and_names_the_count(tmp_path: Path):
    t = np.arange(0.0, 65.0 + 1e-9, 0.02)
    f = _noisy(G * np.where(t > 0, ramp_hold_stress(THREE, t, 1e-3, 5.0), 0.0), 3)
    fit2 = _fit(_config(tmp_path, t, f, 2), tmp_path, code=3)
    two = _systematic(fit2)
    assert len(two) == 1 and "2-layer model" in two[0], two
    assert "a free fit with 3 layers lowers BIC" in two[0] and "fit.layers: 3" in two[0]
    _too_few(fit2, 2)
    fit3 = _fit(_config(tmp_path, t, f, 3), tmp_path)
    assert not _systematic(fit3) and fit3["status"] == "ok"


def test_a_schedule_fit_with_a_layer_too_few_says_so(tmp_path: Path):
    """Two relaxation steps (2 mm at 1 mm/s, hold 10 s, twice): the analytic schedule route."""
    t = np.arange(0.0, 24.0 + 1e-9, 0.01)

    def step(s):
        return np.where(s > 0, ramp_hold_stress(THREE, np.maximum(s, 0.0), 1e-3, 2.0), 0.0)

    f = _noisy(G * (step(t) + step(t - 12.0)), 5)
    steps = [{"move": 0.002, "speed": 1e-3}, {"hold": 10.0},
             {"move": 0.002, "speed": 1e-3}, {"hold": 10.0}]
    fit2 = _fit(_config(tmp_path, t, f, 2, steps), tmp_path, code=3)
    two = _systematic(fit2)
    assert len(two) == 1 and "fit.layers: 3" in two[0], two
    _too_few(fit2, 2)
    fit3 = _fit(_config(tmp_path, t, f, 3, steps), tmp_path)
    assert not _systematic(fit3) and fit3["status"] == "ok"


def _facts(rmse: float, noise: float, n: int) -> FitFacts:
    return FitFacts(names=("E1",), values=np.ones(1), ses=np.ones(1), taus=np.ones(1),
                    rmse={"force": rmse}, noise={"force": noise}, r2={"force": 0.99},
                    converged=True, stop="gradient", n_starts=1, n_reached=1, condition=1.0,
                    times=np.arange(n, dtype=float))


@pytest.mark.parametrize("n", [250, 6000])
def test_a_correct_models_misfit_is_not_systematic(n: int):
    """White noise through the tool's own noise estimate: over 200 draws the RMSE/σ̂ ratio never
    crosses the trigger (3 of its SDs, MAD_SCATTER/√N), which the largest draw stays below by
    the expected margin (the 0.5 % quantile of a 3-SD test is ~0.3 SD)."""
    rng = np.random.default_rng(n)
    ratios = []
    for _ in range(200):
        e = rng.normal(0.0, 0.05, n)
        ratios.append(float(np.sqrt(np.mean(e * e))) / noise_level(e))
        assert not systematic_misfit(_facts(float(np.sqrt(np.mean(e * e))), noise_level(e), n))
    assert np.std(ratios) * np.sqrt(n) < MAD_SCATTER  # the SD the trigger assumes


def test_the_warning_follows_the_evidence():
    """Below MISFIT_WARN a systematic misfit is a warning only when one more layer is decisive
    (BIC lower by > 10, constants determined); above it, always, naming what one more layer did;
    above RMSE_POOR the fit is poor already (fit_quality), not warned twice."""
    small = _facts(1.10, 1.0, 6000)        # 7.7 SDs above 1, below MISFIT_WARN
    assert not misfit_warnings(small, 1)
    assert not misfit_warnings(small, 1, LayerCheck(2, -5.0, {"force": 1.0}, True))
    assert not misfit_warnings(small, 1, LayerCheck(2, -500.0, {"force": 1.0}, False))
    assert "fit.layers: 2" in misfit_warnings(small, 1, LayerCheck(2, -500.0, {"force": 1.0},
                                                                  True))[0]
    large = _facts(1.5, 1.0, 6000)
    assert "does not resolve it" in misfit_warnings(large, 2, LayerCheck(3, 4.0, {}, True))[0]
    assert "try one more layer" in misfit_warnings(large, 4)[0]
    assert not misfit_warnings(_facts(3.5, 1.0, 6000), 2)


def test_a_decisive_extra_layer_is_a_reason_even_when_the_rmse_is_within_the_noise():
    """At 2 % noise a 3-layer material's 2-layer fit had an RMSE 1.003-1.07 × the estimated
    noise, within that estimate's scatter, while a free 3-layer fit lowered BIC by 185 with
    every constant determined (an independent check: constants 12-22 SE off, status ok). The
    extra layer's verdict is a status reason whatever the ratio; a BIC gain short of
    BIC_STRONG, or undetermined constants, is not."""
    import numpy as np

    from rheosim.commands.fit_checks import BIC_STRONG, FitFacts, LayerCheck, layer_count_reasons

    facts = FitFacts(names=("E1", "c1", "E2", "c2"), values=np.ones(4), ses=np.full(4, 0.01),
                     taus=np.array([60.0, 0.3]), rmse={"force": 1.02}, noise={"force": 1.0},
                     r2={"force": 0.999}, converged=True, stop="cost", n_starts=8,
                     n_reached=8, condition=10.0, times=np.linspace(0.0, 25.0, 1250))
    decisive = LayerCheck(3, -185.0, {"force": 0.99}, True)
    reasons = layer_count_reasons(facts, 2, decisive)
    assert len(reasons) == 1 and "1.02× the noise" in reasons[0] and "fit.layers: 3" in reasons[0]
    assert layer_count_reasons(facts, 2, LayerCheck(3, -0.5 * BIC_STRONG, {}, True)) == []
    assert layer_count_reasons(facts, 2, LayerCheck(3, -185.0, {}, False)) == []
    assert layer_count_reasons(facts, 2, None) == []
