"""Schedule fits through the CLI: wall time, CPU time and peak memory of whole ``rheosim
fit-force`` processes (the fit, g's continuum extrapolation and the FE check included) on the
sample TPA and creep experiments, and of the 1D contact model alone (one evaluation).

Printed, never asserted. Each command runs in its own process (its peak RSS from ``wait4``),
twice; the faster run is shown (the first warms the file cache).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RHEOSIM = Path(sys.executable).with_name("rheosim")


def _process(args: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS MB) of one child process (its own rusage, by wait4)."""
    t0 = time.perf_counter()
    child = subprocess.Popen([str(RHEOSIM), *args], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    _, _, usage = os.wait4(child.pid, 0)
    child.returncode = 0
    wall = time.perf_counter() - t0
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def _one_d() -> float:
    """ms per evaluation of the 1D contact model on the sample TPA (1,250 samples)."""
    from rheosim.physics.models import ParallelModel
    from rheosim.physics.unilateral import MOVE, PlateSegment, unilateral_response

    v = 1e-3
    segs = [PlateSegment(5.0, MOVE, rate=v), PlateSegment(5.0, MOVE, rate=-v),
            PlateSegment(5.0, MOVE), PlateSegment(5.0, MOVE, rate=v),
            PlateSegment(5.0, MOVE, rate=-v)]
    model = ParallelModel(E=(2e4, 5e4), c=(2e5, 2.5e4))
    t = np.arange(1, 1251) * 0.02
    unilateral_response(model, segs, t)
    t0 = time.perf_counter()
    for _ in range(50):
        unilateral_response(model, segs, t)
    return (time.perf_counter() - t0) / 50 * 1e3


def main() -> None:
    print(f"1D contact model, sample TPA (1,250 samples, 3 events): {_one_d():.2f} ms/run")
    print(f"{'fit-force':<28}{'wall s':>8}{'CPU s':>8}{'peak MB':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("tpa", "creep"):
            for label, extra in (("", []), (" --no-check", ["--no-check"])):
                runs = [_process(["fit-force", str(ROOT / "configs" / f"{name}.yaml"), "-o",
                                  str(Path(tmp) / "fit.yaml"), "-q", *extra])
                        for _ in range(2)]
                wall, cpu, peak = min(runs)
                print(f"{name + label:<28}{wall:>8.2f}{cpu:>8.2f}{peak:>9.0f}")


if __name__ == "__main__":
    main()
