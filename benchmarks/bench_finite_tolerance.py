"""Time-step tolerance of the finite-strain TPA: cost against the plate force's error.

configs/tpa_large.yaml (axisymmetric cylinder, two 35 % bites with lift-off and re-contact,
Mooney–Rivlin) on its mesh, run at rtol = 1e-4, 5e-4, 1e-3, 3e-3 and compared with rtol = 1e-6 on
the same mesh (the time error alone): CPU time, steps, LU factorizations, and the force error
(RMS and largest over the record, on a 4001-point grid) against the sample's noise SD
(0.047 N). The config's rtol is chosen from this table: the largest whose RMS force error is
well below the noise (a fit's χ² then moves by < 1 % of the noise's own). Run:

    .venv/bin/python benchmarks/bench_finite_tolerance.py [nx ny]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from rheosim.commands.common import simulate_config
from rheosim.io.config import load_config

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "tpa_large.yaml"
NOISE = 0.047  # N, the SD of sample_data/tpa_large's force noise


def _run(nx: int, ny: int, rtol: float):
    loaded = load_config(CONFIG, [f"geometry.mesh.nx={nx}", f"geometry.mesh.ny={ny}",
                                  f"solver.rtol={rtol}"])
    c0 = time.process_time()
    _, res, _ = simulate_config(loaded)
    return res, time.process_time() - c0


def main() -> None:
    nx, ny = (int(sys.argv[1]), int(sys.argv[2])) if len(sys.argv) > 2 else (10, 10)
    ref, cpu = _run(nx, ny, 1e-6)
    grid = np.linspace(0.0, ref.time[-1], 4001)
    f_ref = np.interp(grid, ref.time, ref.plate_force)
    print(f"tpa_large on {nx} x {ny}: reference rtol 1e-6, {ref.counts.accepted} steps, "
          f"CPU {cpu:.1f} s, peak {f_ref.max():.3f} N")
    print("   rtol   CPU s  steps    LU   RMS error N  max error N  RMS/noise")
    for rtol in (1e-4, 5e-4, 1e-3, 3e-3):
        res, cpu = _run(nx, ny, rtol)
        err = np.interp(grid, res.time, res.plate_force) - f_ref
        rms = float(np.sqrt(np.mean(err**2)))
        print(f"  {rtol:5.0e}  {cpu:6.1f}  {res.counts.accepted:5d}  "
              f"{res.counts.factorizations:4d}  {rms:11.4f}  {np.abs(err).max():11.4f}  "
              f"{rms / NOISE:9.3f}")


if __name__ == "__main__":
    main()
