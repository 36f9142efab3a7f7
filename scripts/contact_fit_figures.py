"""Recovery figures of the 1D-contact schedule fit (issue 16).

Data of the independent Radau integration in ``tests/physics/test_unilateral.py`` (not the fitted
code) times a plate-force factor g, with 0.5 % force and 2 µm position noise. Prints each
constant's error and SE (% of the truth), coverage by the 95 % intervals, RMSE / noise, the stop
rule, the starts reaching the best fit, the model runs and the time.

Run: ``.venv/bin/python scripts/contact_fit_figures.py``
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np

from rheosim.fit.contact_fit import ContactForward, ContactOptions, creep_start, fit_contact
from rheosim.fit.fe_loop import Observations
from rheosim.physics.models import ParallelModel
from rheosim.physics.unilateral import FORCE, FREE, MOVE, PlateSegment

ROOT = Path(__file__).resolve().parents[1]
G, V = 0.0556, 1e-3
TPA = (PlateSegment(5.0, MOVE, rate=V), PlateSegment(5.0, MOVE, rate=-V),
       PlateSegment(5.0, MOVE), PlateSegment(5.0, MOVE, rate=V),
       PlateSegment(5.0, MOVE, rate=-V))


def _reference():
    spec = importlib.util.spec_from_file_location(
        "unilateral_reference", ROOT / "tests" / "physics" / "test_unilateral.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.reference


def _show(name: str, fit, truth: ParallelModel, t0: float) -> None:
    tv = np.array([*truth.E, *truth.c] + ([truth.dashpot] if truth.dashpot else []))
    err = np.round(100 * (fit.values / tv - 1), 2).tolist()
    se = np.round(100 * fit.standard_errors / tv, 2).tolist()
    cover = bool(np.all((fit.ci95_low <= tv) & (tv <= fit.ci95_high)))
    ratio = [round(fit.rmse[k] / fit.noise[k], 3) for k in fit.rmse]
    print(f"{name}: errors % {err}; SE % {se}; covered {cover}; RMSE/noise {ratio}; stop "
          f"{fit.stop_reason}; starts {fit.n_reached_best}/{fit.n_starts}; runs "
          f"{fit.n_fe_runs}; {time.perf_counter() - t0:.2f} s")


def main() -> None:
    reference = _reference()
    for name, truth in (("gel", ParallelModel(E=(2e4, 5e4), c=(2e5, 2.5e4))),
                        ("clay, tau1 = 420 s (17 x the record)",
                         ParallelModel(E=(3e4, 7e4), c=(3e4 * 420, 7e4 * 2.0)))):
        t = np.arange(1, 1251) * 0.02
        f = G * reference(truth, TPA, t)[0]
        y = f + np.random.default_rng(1).normal(0, 0.005 * f.max(), t.size)
        kind = np.zeros(t.size, int)
        t0 = time.perf_counter()
        fit = fit_contact(ContactForward(G, TPA, t, kind), Observations.build(t, y, kind),
                          ContactOptions(n_layers=2))
        _show("TPA " + name, fit, truth, t0)
    truth = ParallelModel(E=(8e3, 2e4, 3e4), c=(8e3 * 500, 2e4 * 10, 3e4 * 0.2), dashpot=5e4)
    segs = (PlateSegment(1.0, MOVE, rate=V), PlateSegment(60.0, FORCE, load=8.0 / G),
            PlateSegment(120.0, FREE))
    t = np.arange(1, 3051) * 0.02
    kind = np.where(t > 1.0, 1, 0)
    sigma, e, *_ = reference(truth, segs, t)
    clean = np.where(kind == 0, G * sigma, e)
    rng = np.random.default_rng(4)
    noise = np.where(kind == 0, rng.normal(0, 0.005 * clean[kind == 0].max(), t.size),
                     rng.normal(0, 2e-6, t.size))
    y = clean + noise
    t0 = time.perf_counter()
    start = creep_start(t[kind == 1] - 1.0, y[kind == 1], 8.0 / G, 3, True, 1e-3)
    fit = fit_contact(ContactForward(G, segs, t, kind), Observations.build(t, y, kind),
                      ContactOptions(n_layers=3, dashpot=True, starts=(start,)))
    _show("push + 60 s creep at 8 N, 3 layers + dashpot", fit, truth, t0)


if __name__ == "__main__":
    main()
