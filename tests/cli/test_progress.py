"""Issue 19, item 6: the progress a command reports moves through every long stage (the fit's
starts, the layer comparison, the FE re-simulation) and never moves back.

The fractions are recorded from the ``progress`` callback of the ``run_*`` functions (what the
CLI's bar shows); nothing here depends on wall time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rheosim.commands.fit_force import ForceRequest, run_fit_force
from rheosim.commands.simulate import run_simulate

from .test_schedule_fit_cli import _experiment

ROOT = Path(__file__).resolve().parents[2]
TWO_CYCLES = ("    - {move: 0.004, speed: 1.0e-3}\n    - {move: -0.004, speed: 1.0e-3}\n"
              "    - {hold: 3.0}\n    - {move: 0.004, speed: 1.0e-3}\n"
              "    - {move: -0.004, speed: 1.0e-3}\n")


def _within(seen: list[float], lo: float, hi: float) -> int:
    """How many distinct fractions were reported strictly inside (lo, hi)."""
    return len({round(f, 9) for f in seen if lo < f < hi})


def test_schedule_fit_progress_moves_through_the_fit_and_the_fe_run(tmp_path: Path) -> None:
    """The contact route (FE model checked after the 1D fit): the bar sat at one value for the
    whole fit and the whole FE re-simulation; now each start and each FE step moves it."""
    cfg = _experiment(tmp_path, TWO_CYCLES, seed=2)
    seen: list[float] = []
    run_fit_force(cfg, tmp_path / "fit.yaml", progress=seen.append)
    assert np.all(np.diff(seen) >= 0.0), seen
    assert 0.0 <= seen[0] and seen[-1] <= 1.0
    assert _within(seen, 0.15, 0.6) >= 5  # the starts of the 1D contact fit
    assert _within(seen, 0.6, 0.95) >= 10  # the FE re-simulation, step by step


def test_push_hold_fit_progress_moves_through_the_fe_check(clay_copy: Path,
                                                         tmp_path: Path) -> None:
    """The push-hold fit's FE re-simulation reports into the last half of the bar (it started
    again at 0 before) and the layer comparison moves the bar between its fits."""
    seen: list[float] = []
    run_fit_force(clay_copy, tmp_path / "fit.yaml",
                  request=ForceRequest(free=True, compare_layers=True),
                  overrides=("solver.dt=0.5",), progress=seen.append)
    assert np.all(np.diff(seen) >= 0.0), seen
    assert _within(seen, 0.3, 0.5) >= 2  # n = 1..4 layers
    assert _within(seen, 0.5, 1.0) >= 10  # the FE run with markers (fit.selfcheck)


def test_simulate_progress_reaches_the_end(tmp_path: Path) -> None:
    seen: list[float] = []
    run_simulate(ROOT / "configs" / "clay.yaml", tmp_path / "r.h5",
                 overrides=("solver.dt=0.5",), progress=seen.append)
    assert np.all(np.diff(seen) >= 0.0) and seen[-1] == 1.0 and len(seen) >= 10


def test_fit_shape_progress_moves_through_the_continuum_fit(clay_copy: Path,
                                                            tmp_path: Path) -> None:
    """γ on the given mesh, the refinement levels' solves and γ on them each move the bar
    (0.4 to 0.76: the shape fit's share before the free force fit)."""
    from rheosim.commands.fit_shape import run_fit_shape

    seen: list[float] = []
    run_fit_shape(clay_copy, tmp_path / "shape.yaml",
                  ("geometry.mesh.nx=20", "geometry.mesh.ny=10"), progress=seen.append)
    assert np.all(np.diff(seen) >= 0.0) and seen[-1] == 1.0, seen
    assert _within(seen, 0.4, 0.76) >= 3, seen
