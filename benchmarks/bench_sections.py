"""The cost of a section: the same TPA on a plane block and on a cylinder of as many cells.

configs/tpa.yaml (plane strain, 40 × 20 crossed: 3,200 triangles) and
configs/cylinder_tpa.yaml (axisymmetric, 20 × 40 crossed: 3,200 triangles), each simulated
three times in this process (best of three, the solve only: no imports, no output), and the
ratio printed. Issue 18 asks the cylinder to take at most 2 × the block's time.
"""

from __future__ import annotations

import time
from pathlib import Path

from rheosim.commands.common import simulate_config
from rheosim.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]


def _best(name: str) -> tuple[float, int, int]:
    best, res = float("inf"), None
    for _ in range(3):
        loaded = load_config(ROOT / "configs" / f"{name}.yaml")
        t0 = time.perf_counter()
        _, res, _ = simulate_config(loaded)
        best = min(best, time.perf_counter() - t0)
    return best, res.counts.accepted, res.counts.factorizations


def main() -> None:
    rows = {name: _best(name) for name in ("tpa", "cylinder_tpa")}
    print(f"{'config':<14} {'section':<13} {'triangles':>9} {'steps':>6} {'factor.':>8} "
          f"{'time (s)':>9}")
    for name, section in (("tpa", "plane-strain"), ("cylinder_tpa", "axisymmetric")):
        t, steps, facts = rows[name]
        print(f"{name:<14} {section:<13} {3200:>9} {steps:>6} {facts:>8} {t:>9.2f}")
    print(f"cylinder / block time: {rows['cylinder_tpa'][0] / rows['tpa'][0]:.2f} (target <= 2)")


if __name__ == "__main__":
    main()
